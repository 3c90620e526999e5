"""golden.softfloat / golden.softfloat_vec: special cases, every rounding mode, subnormals, fast
mode, against an independent exact reference (Python fractions) and NumPy (RNE).

Cost: about 10 s on one core (reference checks with Fractions dominate)."""

import math
import random
import struct
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from golden import softfloat as sf
from golden import softfloat_vec as sv
from rtl.isa import BINARY32, BINARY64, Flag, RoundingMode

F32, F64 = BINARY32, BINARY64
NX, UF, OF, DZ, NV = (int(f) for f in (Flag.NX, Flag.UF, Flag.OF, Flag.DZ, Flag.NV))
RNE, RTZ, RDN, RUP = RoundingMode.RNE, RoundingMode.RTZ, RoundingMode.RDN, RoundingMode.RUP
MODES = list(RoundingMode)
FMTS = [F32, F64]


def f2b(x):
    return struct.unpack("<I", struct.pack("<f", x))[0]


def d2b(x):
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def b2d(b):
    return struct.unpack("<d", struct.pack("<Q", b))[0]


def b2f(b):
    return struct.unpack("<f", struct.pack("<I", b))[0]


# ------------------------------------------------------------------------------------------
# Independent reference: exact rational arithmetic and a straightforward rounding by cases
# ------------------------------------------------------------------------------------------

def consts(fmt):
    emax = fmt.bias
    emin = 1 - fmt.bias
    return emin, emax, fmt.frac_bits


def is_nan(fmt, b):
    return sf.is_nan(fmt, b)


def to_frac(fmt, b, ftz=False):
    """Finite bits -> Fraction (None for inf/NaN); returns (sign, value)."""
    emin, _, F = consts(fmt)
    sign = b >> (fmt.width - 1)
    e = (b >> F) & ((1 << fmt.exp_bits) - 1)
    f = b & ((1 << F) - 1)
    if e == (1 << fmt.exp_bits) - 1:
        return sign, None
    if e == 0:
        v = Fraction(0) if ftz else Fraction(f, 1 << F) * Fraction(2) ** emin
    else:
        v = Fraction((1 << F) | f, 1 << F) * Fraction(2) ** (e - fmt.bias)
    return sign, (-v if sign else v)


def floor_log2(v):
    """floor(log2(v)) for a positive Fraction."""
    e = v.numerator.bit_length() - v.denominator.bit_length()
    if Fraction(2) ** e > v:
        e -= 1
    if Fraction(2) ** (e + 1) <= v:
        e += 1
    return e


def round_frac(v, rm):
    """Round a Fraction to an integer."""
    fl = math.floor(v)
    if fl == v:
        return fl
    if rm == RTZ:
        return fl if v > 0 else fl + 1
    if rm == RDN:
        return fl
    if rm == RUP:
        return fl + 1
    d = v - fl
    if d > Fraction(1, 2):
        return fl + 1
    if d < Fraction(1, 2):
        return fl
    return fl if fl % 2 == 0 else fl + 1


def encode(fmt, neg, mag_int, e_q):
    """mag_int * 2**e_q (representable) -> bits."""
    emin, _, F = consts(fmt)
    s = (1 << (fmt.width - 1)) if neg else 0
    if mag_int == 0:
        return s
    # normalise
    while mag_int >= (1 << (F + 1)):
        assert mag_int & 1 == 0
        mag_int >>= 1
        e_q += 1
    while mag_int < (1 << F) and e_q > emin - F:
        mag_int <<= 1
        e_q -= 1
    if mag_int < (1 << F):
        return s | mag_int
    return s | ((e_q + F + fmt.bias) << F) | (mag_int - (1 << F))


def ref_round(fmt, v, rm, ftz=False, sticky_neg_zero=False):
    """Round exact Fraction v to fmt: (bits, flags), IEEE with tininess after rounding, then the
    project's fast-mode rule (subnormal result -> signed zero, UF|NX)."""
    emin, emax, F = consts(fmt)
    sgn = 1 << (fmt.width - 1)
    if v == 0:
        return (sgn if sticky_neg_zero else 0), 0
    neg = v < 0
    a = -v if neg else v
    e = max(floor_log2(a), emin)
    q = Fraction(2) ** (e - F)
    r = round_frac(v / q, rm)
    inexact = r * q != v
    flags = NX if inexact else 0
    mag = abs(r)
    if mag >= (1 << (F + 1)):            # carried into the next binade
        mag //= 2
        e += 1
        q *= 2
    if e > emax:
        to_inf = rm == RNE or (rm == RDN and neg) or (rm == RUP and not neg)
        inf = ((1 << fmt.exp_bits) - 1) << F
        return (sgn if neg else 0) | (inf if to_inf else inf - 1), OF | NX
    # tininess after rounding: round with unbounded exponent range
    if inexact:
        eu = floor_log2(a)
        qu = Fraction(2) ** (eu - F)
        ru = abs(round_frac(v / qu, rm)) * qu
        if ru < Fraction(2) ** emin:
            flags |= UF
    bits = encode(fmt, neg, mag, e - F) if mag else (sgn if neg else 0)
    if ftz and (bits & ~sgn) and ((bits >> F) & ((1 << fmt.exp_bits) - 1)) == 0:
        return (sgn if neg else 0), flags | UF | NX
    return bits, flags


def ref_sqrt_frac(v, fmt):
    """sqrt of a positive Fraction as a Fraction with a sticky tail far below any quantum."""
    scale = 2 * (fmt.bias + fmt.frac_bits + 64)
    n = v.numerator << (2 * scale)
    root, extra = divmod(n, v.denominator)
    r = math.isqrt(root)
    exact = r * r * v.denominator == n
    val = Fraction(r, 1 << scale)
    if not exact:
        val += Fraction(1, 1 << (scale + 1))
    return val


def snan(fmt, b):
    return sf.is_snan(fmt, b)


def ref_arith(op, fmt, a, b, rm, ftz):
    """Reference for add/sub/mul/div/sqrt on bit patterns."""
    sgn = 1 << (fmt.width - 1)
    dn = fmt.default_nan
    nan_a, nan_b = is_nan(fmt, a), (b is not None and is_nan(fmt, b))
    if nan_a or nan_b:
        return dn, NV if (snan(fmt, a) or (b is not None and snan(fmt, b))) else 0
    sa, va = to_frac(fmt, a, ftz)
    if op == "sqrt":
        if va is None:
            return (dn, NV) if sa else (a, 0)
        if va == 0:
            return (sgn if sa else 0), 0
        if va < 0:
            return dn, NV
        return ref_round(fmt, ref_sqrt_frac(va, fmt), rm, ftz)
    sb, vb = to_frac(fmt, b, ftz)
    inf = ((1 << fmt.exp_bits) - 1) << fmt.frac_bits
    if op == "sub":
        sb ^= 1
        vb = None if vb is None else -vb
        b ^= sgn
        op = "add"
    if op == "add":
        if va is None or vb is None:
            if va is None and vb is None and sa != sb:
                return dn, NV
            return (a if va is None else b), 0
        s = va + vb
        if s == 0:
            if va == 0 and vb == 0 and sa == sb:
                return (sgn if sa else 0), 0
            return (sgn if rm == RDN else 0), 0
        return ref_round(fmt, s, rm, ftz)
    sign = sa ^ sb
    if op == "mul":
        if va is None or vb is None:
            other = vb if va is None else va
            if other == 0:
                return dn, NV
            return (sgn if sign else 0) | inf, 0
        if va == 0 or vb == 0:
            return (sgn if sign else 0), 0
        return ref_round(fmt, va * vb, rm, ftz)
    if op == "div":
        if va is None:
            if vb is None:
                return dn, NV
            return (sgn if sign else 0) | inf, 0
        if vb is None:
            return (sgn if sign else 0), 0
        if vb == 0:
            if va == 0:
                return dn, NV
            return (sgn if sign else 0) | inf, DZ
        if va == 0:
            return (sgn if sign else 0), 0
        return ref_round(fmt, va / vb, rm, ftz)
    raise ValueError(op)


# ------------------------------------------------------------------------------------------
# Operand generators biased to the interesting patterns
# ------------------------------------------------------------------------------------------

def special_values(fmt):
    F = fmt.frac_bits
    emaxb = (1 << fmt.exp_bits) - 1
    inf = emaxb << F
    s = 1 << (fmt.width - 1)
    vals = [0, 1, 2, (1 << F) - 1, 1 << F, (1 << F) + 1, inf - 1, inf, inf | 1, fmt.default_nan,
            inf | (1 << (F - 1)) | 5, (fmt.bias << F), (fmt.bias << F) | 1,
            ((fmt.bias - 1) << F) | ((1 << F) - 1), ((fmt.bias + 1) << F), (1 << F) - 2, 3 << (F - 2)]
    return vals + [v | s for v in vals]


def rand_bits(rng, fmt):
    W, F = fmt.width, fmt.frac_bits
    k = rng.random()
    sign = rng.getrandbits(1) << (W - 1)
    if k < 0.15:
        return rng.choice(special_values(fmt))
    if k < 0.35:   # subnormal
        return sign | rng.getrandbits(F)
    if k < 0.5:    # near the bottom of the normal range
        e = rng.randint(1, F + 3)
    elif k < 0.6:  # near overflow
        e = rng.randint((1 << fmt.exp_bits) - F - 4, (1 << fmt.exp_bits) - 2)
    else:
        e = rng.randint(fmt.bias - 40, fmt.bias + 40)
    pat = rng.random()
    if pat < 0.3:  # runs of ones / zeros
        lo, hi = sorted((rng.randint(0, F), rng.randint(0, F)))
        frac = ((1 << hi) - 1) ^ ((1 << lo) - 1)
    else:
        frac = rng.getrandbits(F)
    return sign | (e << F) | frac


def related_pair(rng, fmt):
    """Pairs with close exponents (cancellation) or boundary magnitudes."""
    a = rand_bits(rng, fmt)
    if rng.random() < 0.3:
        b = (a ^ (1 << (fmt.width - 1))) + rng.randint(-3, 3)
        b &= fmt.mask
    else:
        b = rand_bits(rng, fmt)
    return a, b


def same_result(fmt, got, exp):
    if is_nan(fmt, got) or is_nan(fmt, exp):
        return got == fmt.default_nan and is_nan(fmt, exp) and got == exp
    return got == exp


# ------------------------------------------------------------------------------------------
# Hand-written special cases
# ------------------------------------------------------------------------------------------

ONE32 = 0x3F800000
TWO32 = 0x40000000
INF32 = 0x7F800000
NINF32 = 0xFF800000
QNAN32 = 0x7FC00000
SNAN32 = 0x7F800001
NEGQNAN32 = 0xFFC12345
MAX32 = 0x7F7FFFFF
MINN32 = 0x00800000
MINS32 = 0x00000001


@pytest.mark.parametrize("case", [
    # (function, args, expected bits, expected flags)
    (sf.add, (F32, INF32, NINF32, RNE), QNAN32, NV),
    (sf.sub, (F32, INF32, INF32, RNE), QNAN32, NV),
    (sf.add, (F32, INF32, ONE32, RNE), INF32, 0),
    (sf.add, (F32, ONE32, NEGQNAN32, RNE), QNAN32, 0),        # canonical NaN, no flag
    (sf.add, (F32, ONE32, SNAN32, RNE), QNAN32, NV),
    (sf.mul, (F32, 0, INF32, RNE), QNAN32, NV),
    (sf.mul, (F32, 0x80000000, ONE32, RNE), 0x80000000, 0),
    (sf.div, (F32, 0, 0, RNE), QNAN32, NV),
    (sf.div, (F32, INF32, NINF32, RNE), QNAN32, NV),
    (sf.div, (F32, ONE32, 0x80000000, RNE), NINF32, DZ),
    (sf.div, (F32, INF32, 0, RNE), INF32, 0),
    (sf.div, (F32, ONE32, INF32, RNE), 0, 0),
    (sf.sqrt, (F32, 0xBF800000, RNE), QNAN32, NV),
    (sf.sqrt, (F32, 0x80000000, RNE), 0x80000000, 0),
    (sf.sqrt, (F32, NINF32, RNE), QNAN32, NV),
    (sf.sqrt, (F32, INF32, RNE), INF32, 0),
    (sf.sqrt, (F32, 0x40800000, RNE), TWO32, 0),
    (sf.sqrt, (F32, SNAN32, RNE), QNAN32, NV),
    # exact cancellation: +0 except toward -inf
    (sf.sub, (F32, ONE32, ONE32, RNE), 0, 0),
    (sf.sub, (F32, ONE32, ONE32, RTZ), 0, 0),
    (sf.sub, (F32, ONE32, ONE32, RUP), 0, 0),
    (sf.sub, (F32, ONE32, ONE32, RDN), 0x80000000, 0),
    (sf.add, (F32, 0x80000000, 0x80000000, RNE), 0x80000000, 0),
    (sf.add, (F32, 0x80000000, 0, RNE), 0, 0),
    (sf.add, (F32, 0x80000000, 0, RDN), 0x80000000, 0),
    # overflow by mode
    (sf.mul, (F32, MAX32, TWO32, RNE), INF32, OF | NX),
    (sf.mul, (F32, MAX32, TWO32, RTZ), MAX32, OF | NX),
    (sf.mul, (F32, MAX32, TWO32, RDN), MAX32, OF | NX),
    (sf.mul, (F32, MAX32, TWO32, RUP), INF32, OF | NX),
    (sf.mul, (F32, MAX32 | 0x80000000, TWO32, RDN), NINF32, OF | NX),
    (sf.mul, (F32, MAX32 | 0x80000000, TWO32, RUP), MAX32 | 0x80000000, OF | NX),
    # underflow: exact subnormal results raise nothing, inexact tiny ones UF|NX
    (sf.mul, (F32, MINN32, 0x3F000000, RNE), 0x00400000, 0),
    (sf.mul, (F32, MINS32, 0x3F000000, RNE), 0, UF | NX),          # tie to even: 0
    (sf.mul, (F32, MINS32, 0x3F000000, RUP), MINS32, UF | NX),
    (sf.mul, (F32, 0x00000003, 0x3F000000, RNE), 0x00000002, UF | NX),
    (sf.div, (F32, MINS32, TWO32, RDN), 0, UF | NX),
    (sf.div, (F32, MINS32 | 0x80000000, TWO32, RDN), 0x80000001, UF | NX),
    # tininess after rounding: 2**-126 * (1 - 2**-25) rounds (RNE) to 2**-126, not tiny
    (sf.f64_to_f32, (d2b(2.0 ** -126 * (1 - 2.0 ** -25)), RNE), MINN32, NX),
    (sf.f64_to_f32, (d2b(2.0 ** -126 * (1 - 2.0 ** -25)), RTZ), 0x007FFFFF, UF | NX),
    # 2**-126 * (1 - 3 * 2**-26): subnormal rounding reaches 2**-126 but 24-bit rounding does not
    (sf.f64_to_f32, (d2b(2.0 ** -126 * (1 - 3 * 2.0 ** -26)), RNE), MINN32, UF | NX),
    (sf.f64_to_f32, (d2b(2.0 ** -126 * (1 - 5 * 2.0 ** -26)), RNE), 0x007FFFFF, UF | NX),
    (sf.f64_to_f32, (d2b(2.0 ** -126 * (1 - 2.0 ** -25)), RUP), MINN32, NX),
    (sf.f64_to_f32, (d2b(-(2.0 ** -126) * (1 - 2.0 ** -25)), RDN), MINN32 | 0x80000000, NX),
    (sf.f64_to_f32, (d2b(2.0 ** -150), RNE), 0, UF | NX),
    (sf.f64_to_f32, (d2b(2.0 ** -150 * 1.5), RNE), MINS32, UF | NX),
    (sf.f64_to_f32, (d2b(1e300), RNE), INF32, OF | NX),
    (sf.f64_to_f32, (d2b(1e300), RTZ), MAX32, OF | NX),
    (sf.f64_to_f32, (0x7FF0000000000001, RNE), QNAN32, NV),
    (sf.f64_to_f32, (0xFFF8000000000000, RNE), QNAN32, 0),
    (sf.f32_to_f64, (SNAN32,), 0x7FF8000000000000, NV),
    (sf.f32_to_f64, (MINS32,), d2b(2.0 ** -149), 0),
    (sf.f32_to_f64, (NINF32,), 0xFFF0000000000000, 0),
    # min/max: IEEE 754-2019 minimumNumber / maximumNumber
    (sf.minimum_number, (F32, QNAN32, ONE32), ONE32, 0),
    (sf.minimum_number, (F32, ONE32, NEGQNAN32), ONE32, 0),
    (sf.maximum_number, (F32, SNAN32, ONE32), ONE32, NV),
    (sf.minimum_number, (F32, QNAN32, SNAN32), QNAN32, NV),
    (sf.maximum_number, (F32, NEGQNAN32, QNAN32), QNAN32, 0),
    (sf.minimum_number, (F32, 0, 0x80000000), 0x80000000, 0),
    (sf.minimum_number, (F32, 0x80000000, 0), 0x80000000, 0),
    (sf.maximum_number, (F32, 0x80000000, 0), 0, 0),
    (sf.maximum_number, (F32, 0, 0x80000000), 0, 0),
    (sf.minimum_number, (F32, NINF32, MAX32), NINF32, 0),
    (sf.maximum_number, (F32, 0xBF800000, 0xC0000000), 0xBF800000, 0),
    # bit operations never raise and never canonicalise
    (sf.abs_, (F32, SNAN32 | 0x80000000), SNAN32, 0),
    (sf.neg, (F32, SNAN32), SNAN32 | 0x80000000, 0),
    (sf.copysign, (F32, NEGQNAN32, ONE32), NEGQNAN32 & 0x7FFFFFFF, 0),
    (sf.copysign, (F64, 0x3FF0000000000000, 0x8000000000000000), 0xBFF0000000000000, 0),
])
def test_special_cases(case):
    fn, args, bits, flags = case
    assert fn(*args) == (bits, flags)


@pytest.mark.parametrize("x,rm,expected,flags", [
    (2147483647.0, RNE, 0x7FFFFFFF, 0),
    (2147483647.5, RTZ, 0x7FFFFFFF, NX),
    (2147483647.5, RNE, 0x80000000, NV),          # rounds to 2**31: out of range
    (2147483647.5, RDN, 0x7FFFFFFF, NX),
    (2147483647.5, RUP, 0x80000000, NV),
    (-2147483648.0, RNE, 0x80000000, 0),
    (-2147483648.5, RNE, 0x80000000, NX),         # tie to even
    (-2147483648.5, RTZ, 0x80000000, NX),
    (-2147483648.5, RUP, 0x80000000, NX),
    (-2147483648.5, RDN, 0x80000000, NV),
    (-2147483649.0, RTZ, 0x80000000, NV),
    (2.5, RNE, 2, NX), (3.5, RNE, 4, NX), (-2.5, RNE, 0xFFFFFFFE, NX), (-2.5, RDN, 0xFFFFFFFD, NX),
    (-0.25, RUP, 0, NX), (-0.25, RDN, 0xFFFFFFFF, NX), (0.25, RUP, 1, NX), (-0.0, RNE, 0, 0),
    (5e-324, RUP, 1, NX), (5e-324, RNE, 0, NX), (1e300, RTZ, 0x80000000, NV),
    (float("inf"), RNE, 0x80000000, NV), (float("-inf"), RNE, 0x80000000, NV),
    (float("nan"), RNE, 0x80000000, NV),
])
def test_to_i32(x, rm, expected, flags):
    assert sf.to_i32(F64, d2b(x), rm) == (expected, flags)
    got = sv.vto_i32(F64, [d2b(x)], rm)
    assert (int(got[0][0]), int(got[1][0])) == (expected, flags)


def test_to_i32_ftz_and_f32():
    assert sf.to_i32(F32, MINS32, RUP) == (1, NX)
    assert sf.to_i32(F32, MINS32, RUP, ftz=True) == (0, 0)
    assert sf.to_i32(F32, 0xCF000000, RNE) == (0x80000000, 0)       # -2**31 exactly
    assert sf.to_i32(F32, 0x4F000000, RNE) == (0x80000000, NV)      # +2**31
    assert sf.to_i32(F32, 0x7F800001, RNE) == (0x80000000, NV)


@pytest.mark.parametrize("fmt", FMTS)
def test_from_i32_all_modes(fmt):
    rng = random.Random(5)
    vals = [0, 1, 0xFFFFFFFF, 0x7FFFFFFF, 0x80000000, 0x80000001, 0x01000001, 0x00FFFFFF, 0xFF000001]
    vals += [rng.getrandbits(32) for _ in range(300)]
    for rm in MODES:
        for i in vals:
            signed = i - (1 << 32) if i & 0x80000000 else i
            exp = ref_round(fmt, Fraction(signed), rm)
            assert sf.from_i32(fmt, i, rm) == exp, (hex(i), rm)
        got = sv.vfrom_i32(fmt, vals, rm)
        assert [(int(b), int(f)) for b, f in zip(*got)] == [sf.from_i32(fmt, i, rm) for i in vals]


def test_compare_semantics():
    for fmt, one, q, s in [(F32, ONE32, QNAN32, SNAN32), (F64, 0x3FF0000000000000, 0x7FF8000000000000,
                                                          0x7FF0000000000001)]:
        nz = fmt.sign_bit
        assert sf.eq(fmt, 0, nz) == (True, 0)
        assert sf.lt(fmt, nz, 0) == (False, 0)
        assert sf.le(fmt, nz, 0) == (True, 0)
        assert sf.eq(fmt, q, q) == (False, 0)
        assert sf.eq(fmt, q, one, signaling=True) == (False, NV)
        assert sf.eq(fmt, s, one) == (False, NV)
        assert sf.lt(fmt, q, one) == (False, NV)
        assert sf.lt(fmt, q, one, signaling=False) == (False, 0)
        assert sf.le(fmt, one, s, signaling=False) == (False, NV)
        assert sf.lt(fmt, one | nz, one) == (True, 0)
        # fast mode: subnormals compare as zeros
        assert sf.eq(fmt, 1, 0) == (False, 0)
        assert sf.eq(fmt, 1, 0, ftz=True) == (True, 0)
        assert sf.lt(fmt, nz | 1, 1, ftz=True) == (False, 0)
        assert sf.lt(fmt, nz | 1, 1) == (True, 0)


def test_ftz_cases():
    # subnormal operands read as signed zeros, no flag
    assert sf.add(F32, MINS32, MINS32, RNE) == (2, 0)
    assert sf.add(F32, MINS32, MINS32, RNE, ftz=True) == (0, 0)
    assert sf.add(F32, MINS32 | 0x80000000, 0x80000001, RNE, ftz=True) == (0x80000000, 0)
    assert sf.mul(F32, INF32, MINS32, RNE, ftz=True) == (QNAN32, NV)
    assert sf.div(F32, ONE32, MINS32, RNE, ftz=True) == (INF32, DZ)
    assert sf.div(F32, MINS32, MINS32, RNE, ftz=True) == (QNAN32, NV)
    assert sf.sqrt(F32, 0x80000001, RNE, ftz=True) == (0x80000000, 0)
    assert sf.minimum_number(F32, 0x80000001, 0, ftz=True) == (0x80000000, 0)
    assert sf.maximum_number(F32, QNAN32, 0x00000005, ftz=True) == (0, 0)
    assert sf.f32_to_f64(0x80000001, ftz=True) == (0x8000000000000000, 0)
    # subnormal results flushed to signed zero with UF|NX, even when exact
    assert sf.mul(F32, MINN32, 0x3F000000, RNE, ftz=True) == (0, UF | NX)
    assert sf.mul(F32, MINN32 | 0x80000000, 0x3F000000, RNE, ftz=True) == (0x80000000, UF | NX)
    assert sf.sub(F32, 0x00800001, MINN32, RNE, ftz=True) == (0, UF | NX)
    assert sf.mul(F32, MINS32 | 0x80000000, 0x3F000000, RUP) == (0x80000000, UF | NX)
    # results that round to the smallest normal are normal: kept
    v = d2b(2.0 ** -126 * (1 - 2.0 ** -25))
    assert sf.f64_to_f32(v, RNE, ftz=True) == (MINN32, NX)
    assert sf.f64_to_f32(v, RTZ, ftz=True) == (0, UF | NX)
    # normal results unaffected
    assert sf.mul(F32, TWO32, TWO32, RNE, ftz=True) == (0x40800000, 0)
    # bit operations ignore fast mode (no ftz parameter at all)
    assert sf.abs_(F32, 0x80000001) == (1, 0)


# ------------------------------------------------------------------------------------------
# Random operands against the Fraction reference, every mode, IEEE and fast mode
# ------------------------------------------------------------------------------------------

REF_CASES = 300


@pytest.mark.parametrize("fmt", FMTS, ids=lambda f: f.short)
@pytest.mark.parametrize("op", ["add", "sub", "mul", "div", "sqrt"])
def test_against_fraction_reference(fmt, op):
    rng = random.Random(hash((fmt.width, op)) & 0xFFFF)
    fn = getattr(sf, op)
    for ftz in (False, True):
        for rm in MODES:
            for _ in range(REF_CASES):
                a, b = related_pair(rng, fmt)
                if op == "sqrt":
                    a &= fmt.sign_bit - 1 if rng.random() < 0.9 else fmt.mask
                    got = fn(fmt, a, rm, ftz)
                    exp = ref_arith(op, fmt, a, None, rm, ftz)
                else:
                    got = fn(fmt, a, b, rm, ftz)
                    exp = ref_arith(op, fmt, a, b, rm, ftz)
                assert got[1] == exp[1] and same_result(fmt, got[0], exp[0]), \
                    (op, fmt.short, hex(a), hex(b), rm, ftz, [hex(got[0]), got[1]], [hex(exp[0]), exp[1]])


@pytest.mark.parametrize("ftz", [False, True])
def test_format_conversions_against_reference(ftz):
    rng = random.Random(11)
    for rm in MODES:
        for _ in range(300):
            a = rand_bits(rng, F64)
            if rng.random() < 0.5:   # exponents around the binary32 range
                a = (a & ~(0x7FF << 52)) | ((rng.randint(1023 - 160, 1023 + 130)) << 52)
            got = sf.f64_to_f32(a, rm, ftz)
            sa, va = to_frac(F64, a, ftz)
            if va is None:
                exp = sf.f64_to_f32(a, rm, ftz)      # specials are covered by the TestFloat files
            elif va == 0:
                exp = (0x80000000 if sa else 0), 0
            else:
                exp = ref_round(F32, va, rm, ftz)
            assert got[1] == exp[1] and same_result(F32, got[0], exp[0]), (hex(a), rm, ftz)
            b = rand_bits(rng, F32)
            sb, vb = to_frac(F32, b, ftz)
            if vb is not None and vb != 0:
                assert sf.f32_to_f64(b, ftz) == (d2b(float(vb)), 0)


# ------------------------------------------------------------------------------------------
# Hypothesis: RNE against NumPy's IEEE arithmetic
# ------------------------------------------------------------------------------------------

def np_result(fmt, op, a, b):
    dt, it = (np.float32, np.uint32) if fmt.width == 32 else (np.float64, np.uint64)
    x = np.array([a], dtype=it).view(dt)
    y = np.array([b], dtype=it).view(dt)
    with np.errstate(all="ignore"):
        r = {"add": x + y, "sub": x - y, "mul": x * y, "div": x / y, "sqrt": np.sqrt(x)}[op]
    return int(r.view(it)[0])


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["add", "sub", "mul", "div", "sqrt"]), st.sampled_from([32, 64]),
       st.integers(0, 2 ** 64 - 1), st.integers(0, 2 ** 64 - 1))
def test_hypothesis_rne_matches_numpy(op, width, a, b):
    fmt = F32 if width == 32 else F64
    a &= fmt.mask
    b &= fmt.mask
    got = sf.sqrt(fmt, a, RNE) if op == "sqrt" else getattr(sf, op)(fmt, a, b, RNE)
    exp = np_result(fmt, op, a, b)
    if is_nan(fmt, exp):
        assert got[0] == fmt.default_nan
    else:
        assert got[0] == exp


@settings(max_examples=200, deadline=None)
@given(st.floats(width=32, allow_nan=False), st.floats(width=32, allow_nan=False))
def test_hypothesis_float32_values(x, y):
    a, b = f2b(x), f2b(y)
    for op in ("add", "sub", "mul", "div"):
        got = getattr(sf, op)(F32, a, b, RNE)
        exp = np_result(F32, op, a, b)
        assert got[0] == (F32.default_nan if is_nan(F32, exp) else exp)
        # NX exactly when the rounded result differs from the exact one
        if math.isfinite(x) and math.isfinite(y) and not (op == "div" and y == 0):
            fx, fy = Fraction(x), Fraction(y)
            exact = {"add": fx + fy, "sub": fx - fy, "mul": fx * fy, "div": fx / fy if y else 0}[op]
            r = b2f(got[0])
            if math.isfinite(r):
                assert bool(got[1] & NX) == (Fraction(r) != exact)


@settings(max_examples=200, deadline=None)
@given(st.floats(allow_nan=False), st.sampled_from(MODES))
def test_hypothesis_to_i32(x, rm):
    got = sf.to_i32(F64, d2b(x), rm)
    if math.isinf(x):
        assert got == (0x80000000, NV)
        return
    r = round_frac(Fraction(x), rm)
    if -2 ** 31 <= r < 2 ** 31:
        assert got == (r & 0xFFFFFFFF, NX if r != Fraction(x) else 0)
    else:
        assert got == (0x80000000, NV)


# ------------------------------------------------------------------------------------------
# Vectorised versions against the scalar model (bit-for-bit, flags included)
# ------------------------------------------------------------------------------------------

VEC_N = 3000


def _vec_operands(fmt, seed):
    rng = random.Random(seed)
    pairs = [related_pair(rng, fmt) for _ in range(VEC_N)]
    sv_ = special_values(fmt)
    pairs += [(x, y) for x in sv_ for y in sv_]
    a = np.array([p[0] for p in pairs], dtype=np.uint64)
    b = np.array([p[1] for p in pairs], dtype=np.uint64)
    return a, b


@pytest.mark.parametrize("fmt", FMTS, ids=lambda f: f.short)
def test_vectorised_matches_scalar(fmt):
    a, b = _vec_operands(fmt, fmt.width)
    al, bl = [int(v) for v in a], [int(v) for v in b]
    for ftz in (False, True):
        for rm in MODES:
            for op in ("add", "sub", "mul", "div"):
                vb, vf = getattr(sv, "v" + op)(fmt, a, b, rm, ftz)
                exp = [getattr(sf, op)(fmt, x, y, rm, ftz) for x, y in zip(al, bl)]
                assert vb.tolist() == [e[0] for e in exp], (op, rm, ftz)
                assert vf.tolist() == [e[1] for e in exp], (op, rm, ftz)
            vb, vf = sv.vsqrt(fmt, a, rm, ftz)
            exp = [sf.sqrt(fmt, x, rm, ftz) for x in al]
            assert list(zip(vb.tolist(), vf.tolist())) == exp, ("sqrt", rm, ftz)
            vb, vf = sv.vto_i32(fmt, a, rm, ftz)
            exp = [sf.to_i32(fmt, x, rm, ftz) for x in al]
            assert list(zip(vb.tolist(), vf.tolist())) == exp, ("to_i32", rm, ftz)
        for name, vfn in (("minimum_number", sv.vminimum_number), ("maximum_number", sv.vmaximum_number)):
            vb, vf = vfn(fmt, a, b, ftz)
            exp = [getattr(sf, name)(fmt, x, y, ftz) for x, y in zip(al, bl)]
            assert list(zip(vb.tolist(), vf.tolist())) == exp, (name, ftz)
        for name in ("eq", "lt", "le"):
            for signaling in (False, True):
                vb, vf = getattr(sv, "v" + name)(fmt, a, b, signaling=signaling, ftz=ftz)
                exp = [getattr(sf, name)(fmt, x, y, signaling, ftz) for x, y in zip(al, bl)]
                assert list(zip(vb.tolist(), vf.tolist())) == exp, (name, signaling, ftz)
    for name in ("abs_", "neg"):
        vb, vf = getattr(sv, "v" + name.rstrip("_"))(fmt, a)
        assert list(zip(vb.tolist(), vf.tolist())) == [getattr(sf, name)(fmt, x) for x in al]
    vb, vf = sv.vcopysign(fmt, a, b)
    assert list(zip(vb.tolist(), vf.tolist())) == [sf.copysign(fmt, x, y) for x, y in zip(al, bl)]


def test_vectorised_conversions_match_scalar():
    rng = random.Random(3)
    a64 = [rand_bits(rng, F64) for _ in range(VEC_N)]
    a64 += [(v & ~(0x7FF << 52)) | (rng.randint(1023 - 160, 1023 + 130) << 52) for v in a64[:1500]]
    a32 = [rand_bits(rng, F32) for _ in range(VEC_N)]
    for ftz in (False, True):
        for rm in MODES:
            vb, vf = sv.vf64_to_f32(a64, rm, ftz)
            assert list(zip(vb.tolist(), vf.tolist())) == [sf.f64_to_f32(x, rm, ftz) for x in a64]
        vb, vf = sv.vf32_to_f64(a32, ftz)
        assert list(zip(vb.tolist(), vf.tolist())) == [sf.f32_to_f64(x, ftz) for x in a32]


def test_vectorised_bit_length():
    vals = [0, 1, 2, 3, 2 ** 53 - 1, 2 ** 53, 2 ** 53 + 1, 2 ** 62 - 1, 2 ** 63, 2 ** 64 - 1, 2 ** 63 - 1]
    assert sv.bit_length(np.array(vals, dtype=np.uint64)).tolist() == [v.bit_length() for v in vals]


def test_unsupported_format_rejected():
    from rtl.isa import Format
    half = Format("binary16", "f16", 16, 5, 10)
    with pytest.raises(ValueError):
        sf.add(half, 0, 0, RNE)
    with pytest.raises(ValueError):
        sv.vadd(half, [0], [0], RNE)


def test_float_helpers_roundtrip():
    assert b2d(d2b(1.5)) == 1.5
