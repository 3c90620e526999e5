"""Vectorised (NumPy) versions of the bit-exact IEEE-754 models in :mod:`golden.softfloat`.

Same semantics and the same project policy (canonical NaN, tininess after rounding, x86 integer
indefinite, fast mode), for whole arrays at once.  Operands are array-likes of bit patterns
(converted to ``uint64``); every function returns ``(bits uint64[n], flags uint8[n])``
(comparisons: ``(bool[n], flags uint8[n])``).  ``rm`` and ``ftz`` are scalars for the whole array.

Implementation: operands are decoded and normalised (significand in [2**(p-1), 2**p)), the
operation is computed on uint64 significands and the result is passed to one vectorised
rounding routine, :func:`_vround`.  Where an exact result would need more than 62 bits
(binary64 add, multiply, divide and square root), the bits below the rounding position are
compressed into a sticky bit OR-ed into the least significant bit ("jamming"); every such
significand keeps at least p + 2 bits above the sticky bit, so the jammed value lies in the same
open interval between rounding boundaries as the exact value and rounds identically.  Division
and square root of binary64 use restoring digit recurrences (one vector step per quotient/root
bit).  The scalar module remains the reference: tests compare both on random and TestFloat
operands.
"""

import numpy as np

from rtl.isa import BINARY32, BINARY64, Format

from . import softfloat as _sf

__all__ = [
    "vadd", "vsub", "vmul", "vdiv", "vsqrt", "vminimum_number", "vmaximum_number",
    "vabs", "vneg", "vcopysign", "veq", "vlt", "vle", "vto_i32", "vfrom_i32",
    "vf32_to_f64", "vf64_to_f32", "VECTOR_OPS",
]

U64 = np.uint64
NX, UF, OF, DZ, NV = _sf.NX, _sf.UF, _sf.OF, _sf.DZ, _sf.NV


class _P:
    """Per-format constants."""

    def __init__(self, fmt: Format):
        self.fmt = fmt
        self.W = fmt.width
        self.F = fmt.frac_bits
        self.P = fmt.frac_bits + 1
        self.EM = (1 << fmt.exp_bits) - 1
        self.FM = (1 << self.F) - 1
        self.H = 1 << self.F
        self.QB = 1 << (self.F - 1)
        self.S = 1 << (self.W - 1)
        self.MAG = self.S - 1
        self.INF = self.EM << self.F
        self.MAXF = self.INF - 1
        self.BF = fmt.bias + self.F
        self.DNAN = fmt.default_nan


_PARAMS = {32: _P(BINARY32), 64: _P(BINARY64)}


def _p(fmt) -> _P:
    try:
        p = _PARAMS[fmt.width]
    except (KeyError, AttributeError):
        raise ValueError(f"unsupported floating-point format {fmt!r}") from None
    if p.fmt != fmt:
        raise ValueError(f"unsupported floating-point format {fmt!r}")
    return p


def _u(a):
    return np.atleast_1d(np.asarray(a, dtype=U64))


def bit_length(x):
    """Vectorised int.bit_length for uint64 arrays (0 -> 0)."""
    x = np.asarray(x, dtype=U64)
    _, e = np.frexp(x.astype(np.float64))
    e = e.astype(np.int64)
    # float conversion may round up to the next power of two: correct by one either way
    e = np.clip(e, 0, 64)
    too_big = (e > 0) & ((x >> np.clip(e - 1, 0, 63).astype(U64)) == 0)
    e = e - too_big
    too_small = (e < 64) & ((x >> np.clip(e, 0, 63).astype(U64)) != 0) & (e < 64)
    return e + too_small


class _Dec:
    """Decoded operand array."""
    __slots__ = ("sign", "x", "sig", "nan", "snan", "inf", "zero", "fin")


def _decode(p: _P, a, ftz, normalise=True):
    d = _Dec()
    d.sign = a >> U64(p.W - 1)
    x = ((a >> U64(p.F)) & U64(p.EM)).astype(np.int64)
    f = a & U64(p.FM)
    special = x == p.EM
    d.nan = special & (f != 0)
    d.snan = d.nan & ((f & U64(p.QB)) == 0)
    d.inf = special & (f == 0)
    sub = x == 0
    if ftz:
        f = np.where(sub, U64(0), f)
    d.zero = sub & (f == 0)
    d.fin = ~special & ~d.zero
    sig = np.where(sub, f, f | U64(p.H))
    x = np.where(sub, 1, x)
    if normalise:
        lz = np.where(d.fin, p.P - bit_length(sig), 0)
        sig = sig << lz.astype(U64)
        x = x - lz
    d.sig = np.where(d.fin, sig, U64(0))
    d.x = x
    return d


def _up(rm, sign, rem, half, q, inexact):
    """Round-increment decision (rem/half relative to the discarded part)."""
    if rm == 0:
        return (rem > half) | ((rem == half) & ((q & U64(1)) == 1) & inexact)
    if rm == 1:
        return np.zeros(q.shape, dtype=bool)
    if rm == 2:
        return inexact & (sign == 1)
    return inexact & (sign == 0)


def _round_at(sig, shift, sign, rm):
    """Round sig / 2**shift (shift int64, may be <= 0: exact left shift) -> (q, inexact)."""
    sp = np.clip(shift, 0, 63).astype(U64)
    sn = np.clip(-shift, 0, 63).astype(U64)
    q = sig >> sp
    rem = sig & ((U64(1) << sp) - U64(1))
    half = np.where(sp > 0, U64(1) << (sp - U64(1)), U64(0))
    inexact = rem != 0
    q = q + _up(rm, sign, rem, half, q, inexact).astype(U64)
    return q << sn, inexact


def _vround(p: _P, sign, sig, x, rm, ftz):
    """Round (-1)**sign * sig * 2**(x - BF) (sig > 0, <= 62 bits, sticky already jammed into the
    lsb when inexact beyond it, then with >= p + 2 bits) -> (bits, flags)."""
    sign = sign.astype(U64)
    n = bit_length(sig)
    shift = np.maximum(n - p.P, 1 - x)
    q, inexact = _round_at(sig, shift, sign, rm)
    e = x + shift
    carry = (q >> U64(p.P)) != 0
    q = np.where(carry, q >> U64(1), q)
    e = e + carry
    flags = np.where(inexact, NX, 0).astype(np.uint8)
    tiny = inexact & (q < p.H)
    border = inexact & (q == p.H) & (e == 1) & (x + n <= p.P)
    if border.any():
        q2, _ = _round_at(sig, n - p.P, sign, rm)
        tiny |= border & ((q2 >> U64(p.P)) == 0)
    flags |= np.where(tiny, UF, 0).astype(np.uint8)
    bits = ((np.maximum(e, 1) - 1).astype(U64) << U64(p.F)) + q
    over = e >= p.EM
    if over.any():
        if rm == 0:
            to_inf = np.ones(bits.shape, dtype=bool)
        elif rm == 1:
            to_inf = np.zeros(bits.shape, dtype=bool)
        else:
            to_inf = sign == (1 if rm == 2 else 0)
        bits = np.where(over, np.where(to_inf, U64(p.INF), U64(p.MAXF)), bits)
        flags = np.where(over, OF | NX, flags).astype(np.uint8)
    if ftz:
        flush = ~over & (q < p.H) & (q != 0)
        bits = np.where(flush, U64(0), bits)
        flags = np.where(flush, flags | UF | NX, flags).astype(np.uint8)
    return bits | (sign << U64(p.W - 1)), flags


def _nanflags(da, db=None):
    s = da.snan if db is None else (da.snan | db.snan)
    return np.where(s, NV, 0).astype(np.uint8)


def _finish(p, bits, flags, special_masks):
    """Apply (mask, bits, flags) overrides in order."""
    for mask, b, f in special_masks:
        bits = np.where(mask, U64(b) if np.isscalar(b) else b, bits)
        flags = np.where(mask, f, flags).astype(np.uint8)
    return bits, flags


def _signed_zero(p, sign):
    return sign.astype(U64) << U64(p.W - 1)


# ------------------------------------------------------------------------------- add / sub
_G = 8      # guard bits kept above the sticky bit in add/sub


def vadd(fmt, a, b, rm, ftz=False):
    p = _p(fmt)
    rm = int(rm)
    a = _u(a)
    b = _u(b)
    a, b = np.broadcast_arrays(a, b)
    da = _decode(p, a, ftz)
    db = _decode(p, b, ftz)
    # order by magnitude (flushed operands have zero significands and lose)
    ma = np.where(da.fin, a & U64(p.MAG), U64(0))
    mb = np.where(db.fin, b & U64(p.MAG), U64(0))
    swap = mb > ma
    sig_a = np.where(swap, db.sig, da.sig)
    sig_b = np.where(swap, da.sig, db.sig)
    x_a = np.where(swap, db.x, da.x)
    x_b = np.where(swap, da.x, db.x)
    s_a = np.where(swap, db.sign, da.sign)
    s_b = np.where(swap, da.sign, db.sign)
    big = sig_a << U64(_G)
    d = np.clip(x_a - x_b, 0, 63).astype(U64)
    small_full = sig_b << U64(_G)
    small = small_full >> d
    sticky = (small_full & ((U64(1) << d) - U64(1))) != 0
    small = small | sticky.astype(U64)
    same = s_a == s_b
    s = np.where(same, big + small, big - small)
    both_fin = da.fin & db.fin
    nz = both_fin & (s != 0)
    bits, flags = _vround(p, s_a, np.where(nz, s, U64(1) << U64(40)), x_a - _G, rm, ftz)
    cancel_sign = U64(1 if rm == 2 else 0)
    zero_sum = np.where(same, s_a, cancel_sign)      # exact zero result (x + -x, or 0 + 0)
    zz = da.zero & db.zero
    inf_clash = da.inf & db.inf & (da.sign != db.sign)
    anynan = da.nan | db.nan
    return _finish(p, bits, flags, [
        (both_fin & (s == 0), _signed_zero(p, zero_sum), 0),
        (zz, _signed_zero(p, np.where(da.sign == db.sign, da.sign, cancel_sign)), 0),
        (da.zero & db.fin, b, 0),
        (da.fin & db.zero, a, 0),
        (db.inf, b, 0),
        (da.inf, a, 0),
        (inf_clash, p.DNAN, NV),
        (anynan, p.DNAN, _nanflags(da, db)),
    ])


def vsub(fmt, a, b, rm, ftz=False):
    p = _p(fmt)
    return vadd(fmt, a, _u(b) ^ U64(p.S), rm, ftz)


# ------------------------------------------------------------------------------- mul
def _mul_wide(x, y):
    """Exact x*y for x, y < 2**53 as (hi, lo) uint64 words."""
    m32 = U64(0xFFFFFFFF)
    xh, xl = x >> U64(32), x & m32
    yh, yl = y >> U64(32), y & m32
    lo = xl * yl
    mid = xh * yl + xl * yh
    hi = xh * yh
    lo2 = lo + ((mid & m32) << U64(32))
    carry = (lo2 < lo).astype(U64)
    hi = hi + (mid >> U64(32)) + carry
    return hi, lo2


def vmul(fmt, a, b, rm, ftz=False):
    p = _p(fmt)
    rm = int(rm)
    a, b = np.broadcast_arrays(_u(a), _u(b))
    da = _decode(p, a, ftz)
    db = _decode(p, b, ftz)
    sign = da.sign ^ db.sign
    fin = da.fin & db.fin
    if 2 * p.P <= 62:
        prod = da.sig * db.sig
        x = da.x + db.x - p.BF
    else:
        hi, lo = _mul_wide(da.sig, db.sig)     # product < 2**106: keep the top 62 bits
        k = 44
        prod = (hi << U64(64 - k)) | (lo >> U64(k))
        prod |= ((lo & ((U64(1) << U64(k)) - U64(1))) != 0).astype(U64)
        x = da.x + db.x - p.BF + k
    bits, flags = _vround(p, sign, np.where(fin, prod, U64(1) << U64(40)), x, rm, ftz)
    inv = (da.inf & db.zero) | (da.zero & db.inf)
    return _finish(p, bits, flags, [
        (da.zero | db.zero, _signed_zero(p, sign), 0),
        (da.inf | db.inf, _signed_zero(p, sign) | U64(p.INF), 0),
        (inv, p.DNAN, NV),
        (da.nan | db.nan, p.DNAN, _nanflags(da, db)),
    ])


# ------------------------------------------------------------------------------- div
def vdiv(fmt, a, b, rm, ftz=False):
    p = _p(fmt)
    rm = int(rm)
    a, b = np.broadcast_arrays(_u(a), _u(b))
    da = _decode(p, a, ftz)
    db = _decode(p, b, ftz)
    sign = da.sign ^ db.sign
    fin = da.fin & db.fin
    sa = np.where(fin, da.sig, U64(p.H))
    sb = np.where(fin, db.sig, U64(p.H))
    K = p.P + 2                                # quotient has P+2 or P+3 bits
    if p.P + K <= 63:
        num = sa << U64(K)
        q = num // sb
        r = num - q * sb
    else:
        ge = sa >= sb
        q = ge.astype(U64)
        r = np.where(ge, sa - sb, sa)
        for _ in range(K):
            r = r << U64(1)
            ge = r >= sb
            r = np.where(ge, r - sb, r)
            q = (q << U64(1)) | ge.astype(U64)
    q = q | (r != 0).astype(U64)
    bits, flags = _vround(p, sign, q, da.x - db.x - K + p.BF, rm, ftz)
    inf_r = _signed_zero(p, sign) | U64(p.INF)
    return _finish(p, bits, flags, [
        (da.zero | db.inf, _signed_zero(p, sign), 0),
        (db.zero & da.fin, inf_r, DZ),
        (da.inf, inf_r, 0),
        ((da.zero & db.zero) | (da.inf & db.inf), p.DNAN, NV),
        (da.nan | db.nan, p.DNAN, _nanflags(da, db)),
    ])


# ------------------------------------------------------------------------------- sqrt
def vsqrt(fmt, a, rm, ftz=False):
    p = _p(fmt)
    rm = int(rm)
    a = _u(a)
    da = _decode(p, a, ftz)
    m = np.where(da.fin, da.sig, U64(p.H))
    e = da.x - p.BF                               # value = m * 2**e
    odd = (e & 1) == 1
    m = np.where(odd, m << U64(1), m)             # now e even, m < 2**(P+1)
    e = e - odd
    wm = p.P + 1 + ((p.P + 1) & 1)                # even bit width holding m
    K = p.F // 2 + 3
    root = np.zeros_like(m)
    rem = np.zeros_like(m)
    for j in range(wm // 2 + K):
        pos = wm - 2 - 2 * j
        digit = (m >> U64(pos)) & U64(3) if pos >= 0 else U64(0)
        rem = (rem << U64(2)) | digit
        t = (root << U64(2)) | U64(1)
        ge = rem >= t
        rem = np.where(ge, rem - t, rem)
        root = (root << U64(1)) | ge.astype(U64)
    root = root | (rem != 0).astype(U64)
    bits, flags = _vround(p, np.zeros_like(m), root, (e >> 1) - K + p.BF, rm, ftz)
    neg = (da.sign == 1) & (da.fin | da.inf)
    return _finish(p, bits, flags, [
        (da.zero, _signed_zero(p, da.sign), 0),
        (da.inf, a, 0),
        (neg, p.DNAN, NV),
        (da.nan, p.DNAN, _nanflags(da)),
    ])


# ------------------------------------------------------------------------------- compare, min/max
def _keys(p, a, ftz, signed_zero):
    d = _decode(p, a, ftz, normalise=False)
    mag = np.where(d.zero, U64(0), a & U64(p.MAG)).astype(np.int64)
    if signed_zero:
        key = np.where(d.sign == 1, -mag - 1, mag)
    else:
        key = np.where(d.sign == 1, -mag, mag)
    return d, key


def _cmp(fmt, a, b, signaling, ftz, op):
    p = _p(fmt)
    a, b = np.broadcast_arrays(_u(a), _u(b))
    da, ka = _keys(p, a, ftz, False)
    db, kb = _keys(p, b, ftz, False)
    un = da.nan | db.nan
    res = op(ka, kb) & ~un
    if signaling:
        flags = np.where(un, NV, 0).astype(np.uint8)
    else:
        flags = _nanflags(da, db)
    return res, flags


def veq(fmt, a, b, signaling=False, ftz=False):
    return _cmp(fmt, a, b, signaling, ftz, np.equal)


def vlt(fmt, a, b, signaling=True, ftz=False):
    return _cmp(fmt, a, b, signaling, ftz, np.less)


def vle(fmt, a, b, signaling=True, ftz=False):
    return _cmp(fmt, a, b, signaling, ftz, np.less_equal)


def _minmax(fmt, a, b, ftz, want_max):
    p = _p(fmt)
    a, b = np.broadcast_arrays(_u(a), _u(b))
    da, ka = _keys(p, a, ftz, True)
    db, kb = _keys(p, b, ftz, True)
    if ftz:
        a = np.where(da.zero, a & U64(p.S), a)
        b = np.where(db.zero, b & U64(p.S), b)
    pick_a = (ka >= kb) if want_max else (ka <= kb)
    bits = np.where(pick_a, a, b)
    bits = np.where(da.nan, b, np.where(db.nan, a, bits))
    bits = np.where(da.nan & db.nan, U64(p.DNAN), bits)
    return bits, _nanflags(da, db)


def vminimum_number(fmt, a, b, ftz=False):
    return _minmax(fmt, a, b, ftz, False)


def vmaximum_number(fmt, a, b, ftz=False):
    return _minmax(fmt, a, b, ftz, True)


def vabs(fmt, a):
    a = _u(a)
    return a & U64(fmt.sign_bit - 1), np.zeros(a.shape, np.uint8)


def vneg(fmt, a):
    a = _u(a)
    return a ^ U64(fmt.sign_bit), np.zeros(a.shape, np.uint8)


def vcopysign(fmt, a, b):
    a, b = np.broadcast_arrays(_u(a), _u(b))
    s = U64(fmt.sign_bit)
    return (a & (s - U64(1))) | (b & s), np.zeros(a.shape, np.uint8)


# ------------------------------------------------------------------------------- conversions
def vto_i32(fmt, a, rm, ftz=False):
    p = _p(fmt)
    rm = int(rm)
    a = _u(a)
    d = _decode(p, a, ftz)
    e = d.x - p.BF                                # value = sig * 2**e, sig in [2**F, 2**P)
    big = d.fin & (e + p.F > 31)
    q, inexact = _round_at(d.sig, np.where(big, 0, -e), d.sign.astype(U64), rm)
    out = big | (q > (U64(0x7FFFFFFF) + d.sign))
    res = np.where(d.sign == 1, (U64(1 << 32) - q) & U64(0xFFFFFFFF), q)
    flags = np.where(inexact, NX, 0).astype(np.uint8)
    res = np.where(d.zero, U64(0), res)
    flags = np.where(d.zero, 0, flags).astype(np.uint8)
    bad = out | d.nan | d.inf
    res = np.where(bad & ~d.zero, U64(_sf.INT32_INDEFINITE), res)
    flags = np.where(bad & ~d.zero, NV, flags).astype(np.uint8)
    return res, flags


def vfrom_i32(fmt, i, rm):
    p = _p(fmt)
    i = _u(i) & U64(0xFFFFFFFF)
    neg = (i >> U64(31)) & U64(1)
    mag = np.where(neg == 1, U64(1 << 32) - i, i)
    bits, flags = _vround(p, neg, np.where(i == 0, U64(1), mag), np.full(i.shape, p.BF, np.int64),
                          int(rm), False)
    return _finish(p, bits, flags, [(i == 0, 0, 0)])


def _convert(src, dst, a, rm, ftz):
    a = _u(a)
    d = _decode(src, a, ftz)
    bits, flags = _vround(dst, d.sign, np.where(d.fin, d.sig, U64(1) << U64(40)),
                          d.x - src.BF + dst.BF, rm, ftz)
    return _finish(dst, bits, flags, [
        (d.zero, _signed_zero(dst, d.sign), 0),
        (d.inf, _signed_zero(dst, d.sign) | U64(dst.INF), 0),
        (d.nan, dst.DNAN, _nanflags(d)),
    ])


def vf32_to_f64(a, ftz=False):
    return _convert(_PARAMS[32], _PARAMS[64], a, 0, ftz)


def vf64_to_f32(a, rm, ftz=False):
    return _convert(_PARAMS[64], _PARAMS[32], a, int(rm), ftz)


VECTOR_OPS = {
    "add": vadd, "sub": vsub, "mul": vmul, "div": vdiv, "sqrt": vsqrt,
    "minimum_number": vminimum_number, "maximum_number": vmaximum_number,
    "abs_": vabs, "neg": vneg, "copysign": vcopysign, "eq": veq, "lt": vlt, "le": vle,
    "to_i32": vto_i32, "from_i32": vfrom_i32, "f32_to_f64": vf32_to_f64, "f64_to_f32": vf64_to_f32,
}


_BY_NAME_CMP = {"eq": (False, "eq"), "eq_signaling": (True, "eq"), "lt": (True, "lt"), "lt_quiet": (False, "lt"),
                "le": (True, "le"), "le_quiet": (False, "le")}


def by_name(function, fmt, rm, ftz, ops):
    """Run a TestFloat-named function (``f32_add``, ``f64_le_quiet``, ``f32_to_i32``, ``i32_to_f64``,
    ``f32_to_f64``, ``f64_to_f32``, and ``fNN_min``/``max``/``minimum_number``/``maximum_number``/``abs``/
    ``neg``/``copysign``/``mov``) on the rows of ``ops`` (uint64, shape (n, k)); returns
    (results uint64[n], flags uint8[n]), comparisons as 0/1.  ``fmt`` is the format of the unit
    that runs it (binary64 for the two format conversions).  Other names: NotImplementedError."""
    from rtl.isa import FORMATS
    fmt = fmt if isinstance(fmt, Format) else FORMATS[fmt]
    ops = np.asarray(ops, dtype=np.uint64)
    a = ops[:, 0]
    b = ops[:, 1] if ops.shape[1] > 1 else None
    op = function[4:] if function.startswith(("f32_", "f64_")) else function
    if op in ("add", "sub", "mul", "div"):
        return {"add": vadd, "sub": vsub, "mul": vmul, "div": vdiv}[op](fmt, a, b, rm, ftz)
    if op == "sqrt":
        return vsqrt(fmt, a, rm, ftz)
    if op in _BY_NAME_CMP:
        signaling, base = _BY_NAME_CMP[op]
        r, f = {"eq": veq, "lt": vlt, "le": vle}[base](fmt, a, b, signaling=signaling, ftz=ftz)
        return np.asarray(r).astype(np.uint64), f
    if op in ("min", "minimum_number"):
        return vminimum_number(fmt, a, b, ftz)
    if op in ("max", "maximum_number"):
        return vmaximum_number(fmt, a, b, ftz)
    if op in ("abs", "neg"):
        return (vabs if op == "abs" else vneg)(fmt, a)
    if op == "copysign":
        return vcopysign(fmt, a, b)
    if op == "mov":
        return a.copy(), np.zeros(len(a), dtype=np.uint8)
    if op == "to_i32":
        return vto_i32(fmt, a, rm, ftz)
    if function.startswith("i32_to_"):
        return vfrom_i32(fmt, a, rm)
    if function == "f32_to_f64":
        return vf32_to_f64(a, ftz)
    if function == "f64_to_f32":
        return vf64_to_f32(a, rm, ftz)
    raise NotImplementedError(function)
