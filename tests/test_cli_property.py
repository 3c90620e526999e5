"""Property test of ``microasm run`` (issue 11, item 4): random JSON bundles and random hex files,
on every engine.  The command exits 0 (HALT), 3 (another halt reason) or 2 with one line on
stderr, never with a traceback or an engine failure; a word wider than its field is refused, never
truncated; and a program stopped before its first instruction (``--cycle-limit 1``) leaves data
memory exactly as the file gave it.

The ISS gets many examples, edited bundles included; the RTL engines get a few bundles that pass
validation (their configurations are fixed: the Amaranth simulator at small depths, which
elaborates quickly, Verilator at the default depths, whose model the suite builds anyway)."""

import contextlib
import io
import json
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from microasm.cli import main
from rtl import isa

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])

DEPTHS = [1 << k for k in range(1, 17)]
FIELD_MAX = {f.name: (1 << f.width) - 1 for f in isa.FIELDS}


def run_cli(files, *argv):
    """Write ``files`` (name -> text) into a fresh folder, run ``microasm run`` in-process on the first;
    (status, stdout, stderr).  An exception escaping main() fails the test (that is a traceback)."""
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for name, text in files.items():
            (Path(tmp) / name).write_text(text)
            paths.append(Path(tmp) / name)
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(["run", str(paths[0]), *map(str, argv)])
        return rc, out.getvalue(), err.getvalue()


def check_outcome(rc, out, err):
    assert rc in (0, 2, 3), (rc, err)
    if rc == 2:
        errors = [line for line in err.splitlines() if not line.startswith("microasm: warning:")
                  and "data memory from" not in line]
        assert out == "" and len(errors) == 1 and errors[0].startswith("microasm: error: "), err
        return None
    obj = json.loads(out)
    assert (rc == 0) == (obj["halt_reason"] == "HALT")
    if rc == 3:
        assert f"stopped with {obj['halt_reason']}" in err
    return obj


# -- strategies -----------------------------------------------------------------------------

def field_words():
    """Microinstructions from random field values (every field in range: realistic programs)."""
    return st.fixed_dictionaries({}, optional={name: st.integers(0, mx) for name, mx in FIELD_MAX.items()}) \
        .map(isa.encode)


def ucode_words(wide=False):
    top = isa.WORD_BITS + (3 if wide else 0)
    return st.one_of(field_words(), st.integers(0, (1 << top) - 1),
                     st.just(isa.encode({"sq_op": isa.SeqOp.HALT})))


def data_words(width, wide=False):
    return st.integers(0, (1 << (width + (4 if wide else 0))) - 1)


@st.composite
def bundles(draw, ucode_depth=None, dmem_depth=None, wide=False, formats=tuple(isa.FORMATS)):
    fmt = draw(st.sampled_from(formats))
    width = isa.FORMATS[fmt].width
    ud = ucode_depth or draw(st.sampled_from(DEPTHS))
    dd = dmem_depth or draw(st.sampled_from(DEPTHS))
    ucode = draw(st.lists(ucode_words(wide), min_size=1, max_size=min(ud, 24)))
    if draw(st.booleans()):       # the LOOP hints of each word's address, as the assembler sets them
        ucode = [isa.with_loop_hints(w, a) if w >> isa.WORD_BITS == 0 else w for a, w in enumerate(ucode)]
    data = draw(st.lists(data_words(width, wide), max_size=min(dd, 24)))
    digits = draw(st.sampled_from([None, 0, 2]))       # None: natural width, else padded or exact
    hexw = (lambda w, n: f"{w:0{n}x}") if digits is None else (lambda w, n: f"{w:0{digits}x}")
    syms = {}
    if data:
        syms["buf"] = {"section": "data", "address": 0, "size": len(data)}
    syms["start"] = {"section": "text", "address": 0, "size": 1}
    return {"rap_bundle": 1, "format": fmt, "word_bits": isa.WORD_BITS, "ucode_depth": ud, "dmem_depth": dd,
            "entry": draw(st.integers(0, len(ucode) - 1)), "ucode": [hexw(w, isa.HEX_DIGITS) for w in ucode],
            "data": [hexw(w, width // 4) for w in data], "symbols": syms, "source_map": {}}


JSON_LEAF = st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=False, allow_infinity=False) \
    | st.text(max_size=6) | st.sampled_from(["binary16", "binary32", "4096", "ff", "1" * 60])
JSON = st.recursive(JSON_LEAF, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=4), c, max_size=3),
                    max_leaves=6)
HEXISH = "0123456789abcdefABCDEFx_ -"
KEYS = ("rap_bundle", "format", "word_bits", "ucode_depth", "dmem_depth", "entry", "ucode", "data", "symbols",
        "source_map")


@st.composite
def edited_bundles(draw):
    """A valid bundle with one field replaced, deleted, or one word replaced by random text."""
    b = draw(bundles())
    kind = draw(st.sampled_from(["replace", "delete", "word", "symbol", "whole"]))
    if kind == "whole":
        return draw(JSON)
    if kind == "replace":
        b[draw(st.sampled_from(KEYS))] = draw(JSON)
    elif kind == "delete":
        del b[draw(st.sampled_from(KEYS))]
    elif kind == "word":
        key = draw(st.sampled_from(["ucode", "data"]))
        if b[key]:
            b[key][draw(st.integers(0, len(b[key]) - 1))] = draw(JSON | st.text(HEXISH, max_size=50))
    else:
        b["symbols"][draw(st.sampled_from(["buf", "start", "new"]))] = draw(JSON)
    return b


def too_wide(b):
    """True if some word of a well-typed bundle is wider than its field (must be refused)."""
    if not isinstance(b, dict) or not isinstance(b.get("format"), str) or b["format"] not in isa.FORMATS:
        return False
    width = isa.FORMATS[b["format"]].width
    for key, bits in (("ucode", isa.WORD_BITS), ("data", width)):
        for w in b.get(key) if isinstance(b.get(key), list) else ():
            if isinstance(w, str) and w and all(c in "0123456789abcdefABCDEF" for c in w) and int(w, 16) >> bits:
                return True
    return False


def memory_check(b, obj, limit):
    """Stopped before the first instruction: data memory is the bundle's data, word for word."""
    if limit > isa.PIPELINE_FILL or not b["data"]:
        return
    assert obj["halt_reason"] == "CYCLE_LIMIT"
    got = [int(w, 16) for w in obj["memory"]["buf"]["bits"]]
    assert got == [int(w, 16) for w in b["data"]]


def run_bundle(b, engine, limit, with_err=False):
    argv = ["--engine", engine, "--json", "--cycle-limit", limit]
    if isinstance(b, dict) and isinstance(b.get("symbols"), dict) and "buf" in b["symbols"]:
        argv += ["--sym", "buf"]
    rc, out, err = run_cli({"b.json": json.dumps(b)}, *argv)
    obj = check_outcome(rc, out, err)
    if too_wide(b):
        assert rc == 2 and "wider than" in err, err
    return (rc, obj, err) if with_err else (rc, obj)


LIMITS = st.integers(1, 400)


# -- bundles ---------------------------------------------------------------------------------

@FAST
@given(b=bundles(wide=True), limit=LIMITS)
def test_random_bundles_iss(b, limit):
    rc, obj, err = run_bundle(b, "iss", limit, with_err=True)
    if not too_wide(b) and not early_issue(rc, err):
        assert rc != 2, "a well-formed bundle was refused"
        memory_check(b, obj, limit)


def early_issue(rc, err):
    """The ISS's refusal of a program that issues a folded unit (an issue interval above 1, e.g.
    a binary64 CORDIC) again too early, or that runs a LOOP whose hints disagree with it: the
    hardware result is undefined there."""
    return rc == 2 and ("before its issue interval" in err or "carries hints that disagree" in err) \
        and "undefined on the hardware" in err


@FAST
@given(b=edited_bundles(), limit=LIMITS)
def test_edited_bundles_iss(b, limit):
    run_bundle(b, "iss", limit)


RTL_CONFIGS = {"amaranth": (16, 16, tuple(isa.FORMATS)),
               "verilator": (isa.DEFAULT_UCODE_DEPTH, isa.DEFAULT_DMEM_DEPTH, ("binary32",))}


RTL_ENGINES = [pytest.param("amaranth", marks=pytest.mark.slow), "verilator"]   # amaranth: seconds a run


@pytest.mark.parametrize("engine", RTL_ENGINES)
def test_random_bundles_rtl(engine):
    """Valid bundles (some stopped before their first instruction) on the RTL engines; the result
    equals the ISS's, field for field."""
    ud, dd, formats = RTL_CONFIGS[engine]

    @FEW
    @given(b=bundles(ud, dd, formats=formats), limit=st.sampled_from([1, 30, 200]))
    def check(b, limit):
        rc_iss, ref, err = run_bundle(b, "iss", limit, with_err=True)
        assume(not early_issue(rc_iss, err))          # nothing defined to compare
        rc, obj = run_bundle(b, engine, limit)
        assert rc != 2
        memory_check(b, obj, limit)
        assert rc_iss == rc and {**obj, "engine": "iss"} == ref
    check()


# -- hex files -------------------------------------------------------------------------------

HEX_LINE = st.one_of(
    ucode_words(wide=True).map(lambda w: f"{w:x}"),
    ucode_words().map(lambda w: f"{w:0{isa.HEX_DIGITS}x}  // comment"),
    st.just(""), st.just("@10"), st.text("0123456789abcdefxg_ \t", min_size=1, max_size=50))


def hex_words(lines, bits):
    """What a hex file holds, or None if it is malformed or a word is wider than ``bits``."""
    words = []
    for line in lines:
        line = line.split("//")[0].strip()
        if not line:
            continue
        if not all(c in "0123456789abcdefABCDEF" for c in line) or int(line, 16) >> bits:
            return None
        words.append(int(line, 16))
    return words


@FAST
@given(lines=st.lists(HEX_LINE, max_size=12), data=st.lists(data_words(32, wide=True), max_size=8),
       fmt=st.sampled_from(list(isa.FORMATS)), limit=LIMITS)
def test_random_hex_files_iss(lines, data, fmt, limit):
    width = isa.FORMATS[fmt].width
    files = {"p.hex": "\n".join(lines) + "\n", "p.data.hex": "".join(f"{w:x}\n" for w in data)}
    argv = ["--json", "--format", fmt, "--cycle-limit", limit] + (["--mem", f"0:{len(data)}"] if data else [])
    rc, out, err = run_cli(files, *argv)
    obj = check_outcome(rc, out, err)
    ucode = hex_words(lines, isa.WORD_BITS)
    mem = hex_words([f"{w:x}" for w in data], width)
    if ucode is None or mem is None:
        assert rc == 2
        return
    if early_issue(rc, err):
        return
    assert rc != 2, err
    assert "data memory from" in err
    if limit <= isa.PIPELINE_FILL and data:
        assert [int(w, 16) for w in obj["memory"][f"mem[0:{len(data)}]"]["bits"]] == mem


@pytest.mark.parametrize("engine", RTL_ENGINES)
def test_hex_file_on_rtl_engines(engine):
    """The hex path on the RTL engines: the same run as on the ISS (the cached Verilator model's
    depths; Amaranth at small depths)."""
    words = [f"{isa.encode({'sq_op': isa.SeqOp.RET}):x}"]
    ud, dd, _ = RTL_CONFIGS[engine]
    results = []
    for e in (engine, "iss"):
        rc, out, err = run_cli({"p.hex": "\n".join(words) + "\n"}, "--engine", e, "--json", "--ucode-depth", ud,
                               "--dmem-depth", dd)
        results.append((rc, {**check_outcome(rc, out, err), "engine": None}))
    assert results[0] == results[1] and results[0][0] == 3
