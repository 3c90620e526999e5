"""Differential tests: the RTL (Verilator and Amaranth engines) against the ISS, on random legal
programs (microasm/randprog.py) and on every example program, comparing the final f-registers,
address registers, strides, Z/N/fcc, data memory, flags, halt reason, halt pc and the exact cycle
count.

Cost (normal run): one Verilator build of the binary32 core (cached by content, ~1.5-2 min the
first time, shared with test_core_engines), then ~35-75 s for 2,000 random programs (assembly,
static check and ISS in Python dominate; one harness launch runs them all); ~30-50 s for the
Amaranth programs.  The normal tier runs a tenth of each seed range, the slow tier the rest.
The binary64 Verilator run (400 programs) is marked slow: its own build.
"""

from pathlib import Path

import pytest

from golden import iss
from microasm import engines, randprog
from microasm.assembler import assemble_file
from rtl import isa

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.uasm"))

# Random programs per engine.  The normal tier runs the first QUICK share of each range; the slow
# tier runs the rest, so the whole suite covers every seed.
N_VERILATOR = 2000
N_AMARANTH32 = 40
N_AMARANTH64 = 12
QUICK = 10                 # the normal tier runs 1/QUICK of each range


def _tiers(start, n):
    """(quick seeds, slow seeds) of range(start, start + n)."""
    cut = start + max(1, n // QUICK)
    return range(start, cut), range(cut, start + n)


TIERS = {"verilator32": _tiers(0, N_VERILATOR), "amaranth32": _tiers(20_000, N_AMARANTH32),
         "amaranth64": _tiers(30_000, N_AMARANTH64), "amaranth32_gated": _tiers(25_000, N_AMARANTH32)}
TIER_PARAMS = [pytest.param(0, id="quick"), pytest.param(1, id="rest", marks=pytest.mark.slow)]


def _settings(seed, cycles_hint=None):
    kw = {"rounding": isa.RoundingMode(seed % 4), "ftz": bool((seed >> 2) & 1)}
    if cycles_hint is not None and seed % 17 == 5:
        kw["cycle_limit"] = max(1, cycles_hint // 2)
    return kw


def _jobs(seeds, fmt, size, **depths):
    jobs, refs, texts = [], [], []
    for seed in seeds:
        text, img = randprog.generate_image(seed, fmt, size, **depths)
        kw = _settings(seed)
        ref = iss.run(img, **kw)
        kw = _settings(seed, ref.cycles)
        if "cycle_limit" in kw:
            ref = iss.run(img, **kw)
        jobs.append(engines.HarnessJob(img, **kw))
        refs.append(ref)
        texts.append(text)
    return jobs, refs, texts


def _compare(refs, outs, texts, what):
    bad = []
    for k, (r, o) in enumerate(zip(refs, outs)):
        if r.state() != o.state():
            bad.append(k)
    if bad:
        k = bad[0]
        r, o = refs[k], outs[k]
        diffs = []
        for name in ("cycles", "halt_reason", "halt_pc", "flags", "fregs", "aregs", "strides", "zflag", "nflag",
                     "fcc", "dmem"):
            a, b = getattr(r, name), getattr(o, name)
            if a != b:
                if isinstance(a, list):
                    idx = [i for i, (x, y) in enumerate(zip(a, b)) if x != y][:4]
                    diffs.append(f"{name}[{idx}]: iss {[hex(a[i]) for i in idx]} rtl {[hex(b[i]) for i in idx]}")
                else:
                    diffs.append(f"{name}: iss {a} rtl {b}")
        out = ROOT / "sim_out" / f"diff_fail_{what}_{k}.uasm"
        out.parent.mkdir(exist_ok=True)
        out.write_text(texts[k])
        pytest.fail(f"{len(bad)} of {len(refs)} {what} programs differ; first: #{k} (saved to {out}): "
                    + "; ".join(diffs))


def test_generator_is_reproducible_and_legal():
    a = randprog.generate(1234)
    assert a == randprog.generate(1234)
    assert a != randprog.generate(1235)
    # every slot kind and control construct appears across a handful of programs
    text = "\n".join(randprog.generate(s) for s in range(30))
    for needle in ("add", "mul", "div", "sqrt", "sin", "atan2", "sincos", "ld ", "st ", "]+", "+ li]", "ldli",
                   "loop ", "call ", "ret", "br nz", "jmp", "halt", "cmpi", "stride", "cle", "br ft", "br ff"):
        assert needle in text, needle
    for s in range(30):
        randprog.generate_image(s)       # assembles: the static checker accepts it


def test_examples_verilator():
    imgs = [assemble_file(p) for p in EXAMPLES]
    assert imgs, "no example programs"
    refs = [iss.run(i) for i in imgs]
    outs = engines.run_batch(imgs)
    _compare(refs, outs, [p.read_text() for p in EXAMPLES], "example-verilator")


@pytest.mark.parametrize("tier", TIER_PARAMS)
def test_random_verilator_binary32(tier):
    jobs, refs, texts = _jobs(TIERS["verilator32"][tier], "binary32", 0.3)
    stats = {}
    outs = engines.run_batch(jobs, stats=stats)
    _compare(refs, outs, texts, "verilator32")
    assert stats["run_cycles"] > 0


@pytest.mark.slow
def test_random_verilator_binary64():
    jobs, refs, texts = _jobs(range(10_000, 10_400), "binary64", 0.3)
    outs = engines.run_batch(jobs)
    _compare(refs, outs, texts, "verilator64")


@pytest.mark.parametrize("tier", TIER_PARAMS)
def test_random_amaranth_binary32(tier):
    jobs, refs, texts = _jobs(TIERS["amaranth32"][tier], "binary32", 0.25, ucode_depth=256, dmem_depth=64)
    outs = engines.run_batch_amaranth(jobs)
    _compare(refs, outs, texts, "amaranth32")


@pytest.mark.parametrize("tier", TIER_PARAMS)
def test_random_amaranth_gated_binary32(tier):
    """The gated unit clocks of the Verilator model (``RAP(gated_units=...)``) in the Amaranth
    simulator: the same results and cycles as the ISS (and so as the ungated core)."""
    jobs, refs, texts = _jobs(TIERS["amaranth32_gated"][tier], "binary32", 0.25, ucode_depth=256, dmem_depth=64)
    outs = engines.run_batch_amaranth(jobs, gated=True)
    _compare(refs, outs, texts, "amaranth32-gated")


@pytest.mark.slow          # the binary64 core in the Amaranth simulator: slow to elaborate and run
@pytest.mark.parametrize("tier", TIER_PARAMS)
def test_random_amaranth_binary64(tier):
    jobs, refs, texts = _jobs(TIERS["amaranth64"][tier], "binary64", 0.25, ucode_depth=256,
                              dmem_depth=64)
    outs = engines.run_batch_amaranth(jobs)
    _compare(refs, outs, texts, "amaranth64")


@pytest.mark.slow          # the public run() on Amaranth; the normal tier runs the engine in test_core_programs
def test_examples_amaranth_small():
    """The examples on the Amaranth engine, through the public ``run`` (one is enough: they all
    run on Verilator above)."""
    img = assemble_file(EXAMPLES[0])
    ref = iss.run(img, rounding=isa.RoundingMode.RTZ)
    out = engines.run(img, "amaranth", rounding=isa.RoundingMode.RTZ)
    assert out.state() == ref.state()
