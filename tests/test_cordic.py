"""Golden CORDIC model (golden/cordic.py): IEEE/C99 special cases, flags, fast mode, the
vectorised API, and the accuracy bounds (binary32 <= 1 ulp, binary64 <= 2 ulp).

Cost: the default tests take ~5 s; the ``slow`` sweeps ~1 min (250,000 binary32 points per
function against float64 references, 30,000 binary64 points per function against the exact
integer reference).  The 10**6-point binary32 sweep of docs/cordic.md is
``python -m golden.cordic_accuracy --points 1000000``, which also prints the histograms.
"""

import io
import math
import struct

import numpy as np
import pytest

from golden import cordic as g
from golden import cordic_accuracy as acc
from rtl import isa

F32, F64 = isa.BINARY32, isa.BINARY64
NX, UF, NV = int(isa.Flag.NX), int(isa.Flag.UF), int(isa.Flag.NV)
BOUND = {"binary32": 1.0, "binary64": 2.0}


def b32(v):
    return struct.unpack("<I", struct.pack("<f", v))[0]


def f32(b):
    return struct.unpack("<f", struct.pack("<I", b))[0]


def b64(v):
    return struct.unpack("<Q", struct.pack("<d", v))[0]


@pytest.mark.parametrize("fmt", [F32, F64], ids=lambda f: f.name)
def test_special_cases_bit_exact(fmt):
    assert acc.check_special_cases(fmt) == []


def test_examples_binary32():
    assert g.sin(F32, b32(1.0)) == (b32(0.84147096), NX)
    assert g.cos(F32, b32(1.0)) == (b32(0.5403023), NX)
    assert g.atan2(F32, b32(1.0), b32(1.0)) == (b32(0.7853982), NX)
    assert g.atan2(F32, b32(1.0), b32(-1.0)) == (b32(2.3561945), NX)
    s, c, f = g.sincos(F32, b32(-2.0))
    assert (f32(s), f32(c), f) == (pytest.approx(-0.9092974, rel=2e-7), pytest.approx(-0.41614684, rel=2e-7), NX)


def test_sign_symmetry_and_sincos_consistency():
    rng = np.random.default_rng(3)
    for fmt in (F32, F64):
        pts = acc.sincos_points(fmt, 300, rng)
        for p in pts.tolist():
            s, sf = g.sin(fmt, p)
            c, cf = g.cos(fmt, p)
            assert g.sin(fmt, p ^ fmt.sign_bit) == (s ^ fmt.sign_bit, sf)
            assert g.cos(fmt, p ^ fmt.sign_bit) == (c, cf)
            assert g.sincos(fmt, p) == (s, c, sf | cf)
        ys, xs = acc.atan2_points(fmt, 300, rng)
        for y, x in zip(ys.tolist(), xs.tolist()):
            r, f = g.atan2(fmt, y, x)
            assert g.atan2(fmt, y ^ fmt.sign_bit, x) == (r ^ fmt.sign_bit, f)


def test_tiny_arguments_and_underflow():
    # sin(x) = x for tiny x, exactly; subnormal x underflows (UF|NX), ftz flushes the input
    for fmt in (F32, F64):
        one = fmt.bias << fmt.frac_bits
        tiny = (fmt.bias - 40) << fmt.frac_bits
        assert g.sin(fmt, tiny) == (tiny, NX)
        assert g.cos(fmt, tiny) == (one, NX)
        assert g.sin(fmt, 5) == (5, NX | UF)
        assert g.sin(fmt, 5 | fmt.sign_bit, ftz=True) == (fmt.sign_bit, 0)
        assert g.sincos(fmt, 5, ftz=True) == (0, one, 0)
    # atan2 with a subnormal result: IEEE mode keeps it (UF|NX), fast mode flushes it
    y, x = 1 << F32.frac_bits, b32(1024.0)                  # 2**-126 / 2**10
    r, f = g.atan2(F32, y, x)
    assert (r, f) == (1 << (F32.frac_bits - 10), NX | UF)
    assert g.atan2(F32, y, x, ftz=True) == (0, NX | UF)
    assert g.atan2(F32, y | F32.sign_bit, x, ftz=True) == (F32.sign_bit, NX | UF)
    # ratio below the smallest subnormal: rounds to zero
    assert g.atan2(F32, 1, b32(3e38)) == (0, NX | UF)
    assert g.atan2(F32, 1, b32(-3e38)) == (acc.cordic.params(F32).K_PI, NX)
    # subnormal operands are normalised in IEEE mode, zero in fast mode
    assert g.atan2(F32, 3, 3) == (b32(math.pi / 4), NX)
    assert g.atan2(F32, 3, 3, ftz=True) == (0, 0)


def test_hardest_reduction_cases_exact_reference():
    for fmt in (F32, F64):
        hs, hc = acc.Hist("sin"), acc.Hist("cos")
        acc.measure_sincos(fmt, acc._hard_cases(fmt), "exact", hs, hc)
        assert hs.max <= BOUND[fmt.name] and hc.max <= BOUND[fmt.name]
        # near multiples of pi/2 (results near zero) stay within the relative bound
        acc.measure_sincos(fmt, np.array(acc.near_pio2(fmt, 128, 1), dtype=np.uint64), "exact", hs, hc)
        assert hs.max <= BOUND[fmt.name] and hc.max <= BOUND[fmt.name], (hs.text(), hc.text())


@pytest.mark.parametrize("fmt", [F32, F64], ids=lambda f: f.name)
def test_reduction_precision_covers_worst_case(fmt):
    """Ft fraction bits of t leave >= p + 12 significant bits at the closest approach of any
    float to a multiple of pi/2 (bound by continued fractions over every exponent)."""
    bound, e = acc.min_reduced_argument(fmt)
    P = g.params(fmt)
    lg = math.log2(bound)
    assert (fmt.name, e) in (("binary32", 72), ("binary64", 797))   # the known worst cases
    assert P.Ft + lg >= P.p + 12, (lg, P.Ft)
    # the tiny-r path needs t normalised, the CORDIC path needs |t| >= 2**-(T+1) to F bits
    assert P.F - P.T - 1 >= P.p + 12


def _sweep(fmt, n, reference, seed):
    results, fails = acc.run(fmt.name, n, seed, "all", reference, out=io.StringIO())
    assert fails == []
    for h in results.values():
        assert h.max <= BOUND[fmt.name], h.text()
    return results


def test_accuracy_sample_binary32():
    _sweep(F32, 8000, "double", seed=11)


def test_accuracy_sample_binary64():
    _sweep(F64, 600, "exact", seed=12)


def test_double_reference_agrees_with_exact_binary32():
    rng = np.random.default_rng(5)
    pts = acc.sincos_points(F32, 400, rng)
    h1, h2, h3, h4 = (acc.Hist(n) for n in "abcd")
    acc.measure_sincos(F32, pts, "double", h1, h2)
    acc.measure_sincos(F32, pts, "exact", h3, h4)
    assert abs(h1.max - h3.max) < 1e-6 and abs(h2.max - h4.max) < 1e-6


def test_vectorised_api_matches_scalar():
    rng = np.random.default_rng(9)
    for fmt in (F32, F64):
        pts = acc.sincos_points(fmt, 50, rng).astype(np.uint32 if fmt.width == 32 else np.uint64)
        sb, sf = g.vsin(fmt, pts)
        cb, cf = g.vcos(fmt, pts, ftz=True)
        s2, c2, f2 = g.vsincos(fmt, pts)
        for i, p in enumerate(pts.tolist()):
            assert (int(sb[i]), int(sf[i])) == g.sin(fmt, p)
            assert (int(cb[i]), int(cf[i])) == g.cos(fmt, p, ftz=True)
            assert (int(s2[i]), int(c2[i]), int(f2[i])) == g.sincos(fmt, p)
        ys, xs = acc.atan2_points(fmt, 50, rng)
        ab, af = g.vatan2(fmt.name, ys, xs)
        assert ab.shape == ys.shape and ab.dtype == (np.uint32 if fmt.width == 32 else np.uint64)
        for i in range(len(ys)):
            assert (int(ab[i]), int(af[i])) == g.atan2(fmt, int(ys[i]), int(xs[i]))
    b, f = g.vsin("binary32", np.zeros((2, 3), dtype=np.uint32))
    assert b.shape == (2, 3) and not b.any() and not f.any()


def test_bad_format():
    with pytest.raises(ValueError, match="unknown format"):
        g.sin("binary16", 0)
    with pytest.raises(ValueError, match="unknown format"):
        g.params("f32")


def test_harness_cli(capsys):
    assert acc.main(["--format", "binary32", "--points", "300", "--function", "atan2"]) == 0
    out = capsys.readouterr().out
    assert "atan2 binary32" in out and "PASS" in out
    assert acc.main(["--format", "binary64", "--reference", "double", "--points", "3"]) == 2


@pytest.mark.slow
def test_accuracy_sweep_binary32():
    _sweep(F32, 250_000, "double", seed=21)


@pytest.mark.slow
def test_accuracy_sweep_binary64():
    _sweep(F64, 30_000, "exact", seed=22)
