"""Bit-exact model of the RAP CORDIC unit (``rtl/cordic.py``): sin, cos, sincos and atan2.

Everything here is integer arithmetic on Python ints; the RTL performs the same operations on the
same widths, so the two agree on every result bit and flag.  The algorithm (see ``docs/cordic.md``):

* **sin / cos**.  ``|x| < 2**-T``: sin(x) = x, cos(x) = 1 (both correctly rounded, NX).  Otherwise
  Payne-Hanek reduction: the integer significand ``M`` times a window of ``Lw`` bits of 2/pi chosen
  by the exponent gives ``X = |x| * 2/pi mod 4`` with ``Ft`` fraction bits, exact to < 2 ulp of
  ``2**-Ft`` for *every* finite input.  ``q`` = nearest integer mod 4, ``t = X - q`` (|t| <= 1/2,
  quarter turns).  If ``|t| >= 2**-(T+1)``: circular rotation CORDIC on ``z0 = |t|`` with an
  arctangent table in quarter turns gives cos and sin of ``r = |t| pi/2``.  Otherwise ("tiny r")
  ``t`` is normalised and a linear-rotation CORDIC (a shift-add multiply on the same datapath)
  computes ``r = t * pi/2`` with full relative precision: sin(r) = r, cos(r) = 1.
* **atan2**.  C99 Annex F special cases; otherwise both operands are normalised.  If x > 0 and
  ``ey - ex <= -(T+1)`` ("tiny ratio"), a linear-vectoring CORDIC (a shift-add divide) gives
  ``y/x`` (= atan(y/x) to well below 1 ulp).  Otherwise the operands are aligned to a common
  exponent and a circular vectoring CORDIC with a radian table gives ``theta = atan(|y|/|x|)``;
  the result is ``theta`` or ``pi - theta`` with the sign of y.
* All four modes run on one datapath of ``N`` iterations (x, y, z signed, ``F`` fraction bits, 2
  integer bits), two iterations per pipeline stage.  Results are normalised and rounded to
  nearest-even once (faithful rounding overall; the rounding mode is ignored).

Flags: NV for sNaN inputs and for sin/cos of infinity; NX on every inexact result (all results
except sin(+-0), cos(+-0), and atan2 cases with exact zero results); UF when a result is tiny
after rounding (only sin of a subnormal and atan2 of tiny ratios); fast mode flushes subnormal
inputs to zero and subnormal results to zero with UF|NX.
"""


import numpy as np

from rtl.cordic_params import MODE_AT, MODE_AT_TINY, MODE_SC, MODE_SC_TINY, NV, NX, PARAMS, UF, params
from rtl.isa import FORMATS

__all__ = ["PARAMS", "params", "sin", "cos", "sincos", "atan2", "vsin", "vcos", "vsincos", "vatan2",
           "MODE_SC", "MODE_SC_TINY", "MODE_AT", "MODE_AT_TINY", "cordic_iterate"]

# --------------------------------------------------------------------------------------------
# Datapath pieces (shared by the scalar model and mirrored by the RTL)
# --------------------------------------------------------------------------------------------

def cordic_iterate(P, mode, x, y, z, k0=0, k1=None):
    """Iterations k0..k1-1 of the shared datapath (signed ints, P.W bits each)."""
    if k1 is None:
        k1 = P.N
    linear = mode >> 1
    vec = mode & 1
    table = (P.ATAN_Q, P.ATAN_R, P.ATAN_L, P.ATAN_L)[mode]
    half, mask = 1 << (P.W - 1), (1 << P.W) - 1      # ((v + half) & mask) - half: v wrapped to W bits, signed
    for k in range(k0, k1):
        neg = (y >= 0) if vec else (z < 0)      # d = -1
        xs = x >> k
        ys = 0 if linear else y >> k
        a = table[k]
        if neg:
            x, y, z = ((x + ys + half) & mask) - half, ((y - xs + half) & mask) - half, ((z + a + half) & mask) - half
        else:
            x, y, z = ((x - ys + half) & mask) - half, ((y + xs + half) & mask) - half, ((z - a + half) & mask) - half
    return x, y, z


def _round_pack(P, sign, mag, e_sc, ftz):
    """Round mag * 2**e_sc (mag >= 0, < 2**P.W) to nearest-even; return (bits, flags).
    Always inexact (NX).  UF when tiny after rounding; fast mode flushes subnormals."""
    p = P.p
    fmt = P.fmt
    sbit = sign << (fmt.width - 1)
    if mag == 0:
        return (sbit, NX | UF)
    msb = mag.bit_length() - 1
    e = msb + e_sc
    if msb >= p:
        sh = msb - p
        m_ext = mag >> sh
        sticky = (mag & ((1 << sh) - 1)) != 0
    else:
        m_ext = mag << (p - msb)
        sticky = False
    # m_ext: p+1 bits (mantissa and round bit)
    tiny = e < P.emin and not (e == P.emin - 1 and (m_ext >> 1) == (1 << p) - 1 and (m_ext & 1))
    if e < P.emin:
        ds = min(P.emin - e, p + 2)
        sticky = sticky or (m_ext & ((1 << ds) - 1)) != 0
        m_ext >>= ds
        be_zero = True
    else:
        be_zero = False
    mant = m_ext >> 1
    if (m_ext & 1) and (sticky or (mant & 1)):
        mant += 1
    if be_zero:
        bits = mant
    else:
        bits = ((e + fmt.bias - 1) << fmt.frac_bits) + mant
    flags = NX | (UF if tiny else 0)
    if ftz and (bits >> fmt.frac_bits) == 0:
        return (sbit, NX | UF)
    return (sbit | bits, flags)


def _unpack(fmt, a, ftz):
    a = int(a) & fmt.mask
    s = a >> (fmt.width - 1)
    e = (a >> fmt.frac_bits) & ((1 << fmt.exp_bits) - 1)
    f = a & ((1 << fmt.frac_bits) - 1)
    if e == (1 << fmt.exp_bits) - 1:
        if f:
            return s, "nan", (f >> (fmt.frac_bits - 1)) == 0, 0, 0   # is_snan
        return s, "inf", False, 0, 0
    if e == 0:
        if f == 0 or ftz:
            return s, "zero", False, 0, 0
        return s, "sub", False, e, f
    return s, "norm", False, e, f


def _check(fmt):
    if isinstance(fmt, str):
        if fmt not in FORMATS:
            raise ValueError(f"unknown format {fmt!r}; expected one of {sorted(FORMATS)}")
        return FORMATS[fmt]
    return fmt


# --------------------------------------------------------------------------------------------
# sin / cos
# --------------------------------------------------------------------------------------------

def reduce(P, e, f):
    """Payne-Hanek reduction of the positive normal |x| = (biased e, fraction f) with
    |x| >= 2**-T: return (q, neg_t, tmag) with |x| 2/pi ~ q + (-1)**neg_t * tmag * 2**-Ft."""
    M = f | (1 << P.fb)
    E = e - P.bias - P.fb
    lo = P.N2P - E - P.Ft - P.p - P.g
    W = (P.C2P >> lo) & ((1 << P.Lw) - 1)
    X = ((M * W) >> (P.p + P.g)) & ((1 << (P.Ft + 2)) - 1)
    L = X & ((1 << P.Ft) - 1)
    qi = X >> P.Ft
    if L >> (P.Ft - 1):
        return (qi + 1) & 3, 1, (1 << P.Ft) - L
    return qi, 0, L


def _sincos_core(fmt, a, ftz):
    """Return (sin_bits, sin_flags, cos_bits, cos_flags)."""
    fmt = _check(fmt)
    P = params(fmt)
    s, cls, snan, e, f = _unpack(fmt, a, ftz)
    if cls == "nan":
        fl = NV if snan else 0
        return P.QNAN, fl, P.QNAN, fl
    if cls == "inf":
        return P.QNAN, NV, P.QNAN, NV
    if cls == "zero":
        return s << (fmt.width - 1), 0, P.ONE, 0
    if e < P.bias - P.T:            # |x| < 2**-T (includes subnormals)
        a = int(a) & fmt.mask
        return a, NX | (UF if cls == "sub" else 0), P.ONE, NX
    q, neg_t, tmag = reduce(P, e, f)
    if tmag >= (1 << (P.Ft - P.T - 1)):
        mode = MODE_SC
        x0, y0, z0 = P.KF, 0, tmag >> (P.Ft - P.F)
        sh = 0
    else:
        mode = MODE_SC_TINY
        sh = P.Ft + 1 - tmag.bit_length()            # Ft+1 when tmag == 0
        tnorm = (tmag << sh) & ((1 << (P.Ft + 1)) - 1)
        x0, y0, z0 = P.PIO2F, 0, tnorm >> (P.Ft - P.F)
    xn, yn, _ = cordic_iterate(P, mode, x0, y0, z0)
    smag, s_esc = abs(yn), -P.F - sh
    if mode == MODE_SC:
        cmag = abs(xn)
    else:
        cmag = 1 << P.F
    c_esc = -P.F
    odd = q & 1
    sin_sign = s ^ (neg_t, 0, 1 - neg_t, 1)[q]
    cos_sign = (0, 1 - neg_t, 1, neg_t)[q]
    sb, sf = _round_pack(P, sin_sign, cmag if odd else smag, c_esc if odd else s_esc, ftz)
    cb, cf = _round_pack(P, cos_sign, smag if odd else cmag, s_esc if odd else c_esc, ftz)
    return sb, sf, cb, cf


def sin(fmt, a, ftz=False):
    """sin of the bit pattern ``a``: return (bits, flags)."""
    sb, sf, _, _ = _sincos_core(fmt, a, ftz)
    return sb, sf


def cos(fmt, a, ftz=False):
    """cos of the bit pattern ``a``: return (bits, flags)."""
    _, _, cb, cf = _sincos_core(fmt, a, ftz)
    return cb, cf


def sincos(fmt, a, ftz=False):
    """(sin_bits, cos_bits, flags) with flags = sin flags | cos flags."""
    sb, sf, cb, cf = _sincos_core(fmt, a, ftz)
    return sb, cb, sf | cf


# --------------------------------------------------------------------------------------------
# atan2
# --------------------------------------------------------------------------------------------

def _normalise(P, e, f):
    """(unbiased exponent, p-bit significand with its msb set) of a finite nonzero operand."""
    if e == 0:
        sh = P.p - f.bit_length()
        return P.emin - sh, f << sh
    return e - P.bias, f | (1 << P.fb)


def atan2(fmt, y, x, ftz=False):
    """atan2(y, x) of bit patterns: return (bits, flags)."""
    fmt = _check(fmt)
    P = params(fmt)
    sy, cy, sny, ey, fy = _unpack(fmt, y, ftz)
    sx, cx, snx, ex, fx = _unpack(fmt, x, ftz)
    sbit = sy << (fmt.width - 1)
    if cy == "nan" or cx == "nan":
        return P.QNAN, NV if (sny or snx) else 0
    if cy == "zero":
        if sx:                            # x = -0 or x < 0 (finite or -inf)
            return sbit | P.K_PI, NX
        return sbit, 0
    if cy == "inf":
        if cx == "inf":
            return sbit | (P.K_3PIO4 if sx else P.K_PIO4), NX
        return sbit | P.K_PIO2, NX
    if cx == "zero":
        return sbit | P.K_PIO2, NX
    if cx == "inf":
        if sx:
            return sbit | P.K_PI, NX
        return sbit, 0
    ey, my = _normalise(P, ey, fy)
    ex, mx = _normalise(P, ex, fx)
    d = ey - ex
    sh_in = P.F - P.p + 1
    if not sx and d <= -(P.T + 1):
        mode = MODE_AT_TINY
        x0, y0 = mx << sh_in, my << sh_in
    else:
        mode = MODE_AT
        emax = max(ex, ey)
        x0 = (mx << (sh_in - 1)) >> min(emax - ex, P.W)
        y0 = (my << (sh_in - 1)) >> min(emax - ey, P.W)
    _, _, zn = cordic_iterate(P, mode, x0, y0, 0)
    if mode == MODE_AT_TINY:
        mag, esc = abs(zn), -P.F + d
    else:
        v = P.PIF - zn if sx else zn
        mag, esc = abs(v), -P.F
    return _round_pack(P, sy, mag, esc, ftz)


# --------------------------------------------------------------------------------------------
# Vectorised forms (NumPy arrays of bit patterns in, arrays out; loops over the scalar model)
# --------------------------------------------------------------------------------------------

def _dtype(fmt):
    return np.uint32 if _check(fmt).width == 32 else np.uint64


def _vmap(fn, fmt, args, ftz, n=2):
    """Apply the scalar ``fn(fmt, *operands, ftz)`` element-wise over broadcast arrays; returns its
    ``n`` results as arrays (bit patterns in the format's dtype, the last one the uint8 flags)."""
    args = np.broadcast_arrays(*(np.asarray(x) for x in args))
    shape = args[0].shape
    out = [fn(fmt, *map(int, ops), ftz) for ops in zip(*(x.ravel().tolist() for x in args))]
    dts = [_dtype(fmt)] * (n - 1) + [np.uint8]
    return tuple(np.array([o[k] for o in out], dtype=dts[k]).reshape(shape) for k in range(n))


def vsin(fmt, a, ftz=False):
    """Arrays (bits, flags) of sin over the array of bit patterns ``a``."""
    return _vmap(sin, fmt, (a,), ftz)


def vcos(fmt, a, ftz=False):
    """Arrays (bits, flags) of cos over the array of bit patterns ``a``."""
    return _vmap(cos, fmt, (a,), ftz)


def vsincos(fmt, a, ftz=False):
    """Arrays (sin_bits, cos_bits, flags)."""
    return _vmap(sincos, fmt, (a,), ftz, n=3)


def vatan2(fmt, y, x, ftz=False):
    """Arrays (bits, flags) of atan2(y, x) (broadcast)."""
    return _vmap(atan2, fmt, (y, x), ftz)
