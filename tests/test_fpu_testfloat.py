"""Every Berkeley TestFloat-3 file in tests/testfloat/ through the RTL units.

* verilator engine: every case of every file, bit-exact results and flags (a NaN matches any
  expected NaN: RAP returns the canonical NaN, SoftFloat's x86 NaNs differ);
* amaranth engine: a 200-case sample of each function (every 4th function file by rounding mode).

Cost: ~2.1 M cases, ~15 s on one core once the Verilator builds are cached (~12 builds, ~20 s
each the first time); the Amaranth samples ~20 s.
"""

import gzip
import re

import numpy as np
import pytest

from golden import stimulus
from rtl import isa
from rtl.fpu import engines

from .conftest import tf_expected_names, tf_files, tf_folder

TESTFLOAT = tf_folder()        # tests/testfloat, or $RAP_TESTFLOAT
FILES = tf_files()          # what the RTL units need; a missing file fails its test
MODES = {"rnear_even": isa.RoundingMode.RNE, "rminMag": isa.RoundingMode.RTZ,
         "rmin": isa.RoundingMode.RDN, "rmax": isa.RoundingMode.RUP}


def parse_name(path):
    stem = path.name[:-len(".txt.gz")]
    m = re.fullmatch(r"(.*?)(?:_(rnear_even|rminMag|rmin|rmax))?", stem)
    return m.group(1), MODES.get(m.group(2), isa.RoundingMode.RNE)


def load(path):
    function, rm = parse_name(path)
    info = engines.FUNCTIONS[function]
    toks = gzip.open(path).read().split()
    arr = np.fromiter((int(t, 16) for t in toks), np.uint64, len(toks)).reshape(-1, info.arity + 2)
    return function, rm, info, arr


def check(function, rm, info, arr, engine):
    fmt = isa.FORMATS[info.build]
    got, got_flags = engines.ENGINES[engine](function, fmt, rm, False, arr[:, :info.arity])
    want, want_flags = arr[:, info.arity], arr[:, info.arity + 1].astype(np.uint8)
    ok = stimulus.compare(function, got, got_flags, want, want_flags, nan_any=True)
    bad = np.nonzero(~ok)[0]
    detail = "\n".join(
        f"  {' '.join(f'{int(v):x}' for v in arr[i, :info.arity])}: expected {int(want[i]):x} "
        f"flags {int(want_flags[i]):02x}, got {int(got[i]):x} flags {int(got_flags[i]):02x}" for i in bad[:10])
    assert bad.size == 0, f"{function} rm={rm.name}: {bad.size} of {len(arr)} cases failed\n{detail}"
    # RAP's NaN policy: NaN results are exactly the canonical NaN
    kind = stimulus.result_kind(function)
    nan = stimulus.nan_mask(kind, got)
    if nan.any():
        canonical = {"f32": isa.BINARY32.default_nan, "f64": isa.BINARY64.default_nan}[kind]
        assert (got[nan] == canonical).all(), f"{function}: non-canonical NaN result"


def test_files_present():
    present = {p.name[:-len(".txt.gz")] for p in TESTFLOAT.glob("*.txt.gz")}
    missing = tf_expected_names() - present
    assert not missing, f"TestFloat files missing from {TESTFLOAT}: {sorted(missing)}"
    for name in present:
        assert parse_name(TESTFLOAT / f"{name}.txt.gz")[0] in engines.FUNCTIONS, name


@pytest.mark.parametrize("path", FILES, ids=[p.name[:-len(".txt.gz")] for p in FILES])
def test_verilator(path):
    check(*load(path), "verilator")


def _sample_files():
    by_fn = {}
    for path in FILES:
        by_fn.setdefault(parse_name(path)[0], []).append(path)
    out = []
    for k, (_fn, paths) in enumerate(sorted(by_fn.items())):
        out.append(paths[k % len(paths)])
    return out


SAMPLES = _sample_files()


@pytest.mark.parametrize("path", SAMPLES, ids=[p.name[:-len(".txt.gz")] for p in SAMPLES])
def test_amaranth_sample(path):
    function, rm, info, arr = load(path)
    n = 100 if info.unit == "divsqrt" else 200
    rng = np.random.default_rng(3)
    pick = np.sort(rng.choice(len(arr), size=min(n, len(arr)), replace=False))
    check(function, rm, info, arr[pick], "amaranth")


def test_microasm_vectors_cli_verilator(capsys):
    """``microasm vectors --engine verilator`` uses these engines (integration with microasm)."""
    from microasm.cli import main
    files = [TESTFLOAT / "f64_to_f32_rmin.txt.gz", TESTFLOAT / "f32_sqrt_rmax.txt.gz",
             TESTFLOAT / "i32_to_f64_rnear_even.txt.gz"]
    cases = sum(gzip.open(p).read().count(b"\n") for p in files)
    status = main(["vectors", *map(str, files), "--engine", "verilator"])
    out = capsys.readouterr().out.strip().splitlines()
    assert status == 0
    assert out[-1] == f"{cases} passed, 0 failed"
