"""Bit-exact IEEE-754 binary32/binary64 reference models (RAP's floating-point golden model).

Written independently of any RTL algorithm: every operation computes the *exact* result as an
integer significand and a power-of-two exponent (plus, for division and square root, a sticky
bit meaning "strictly more than this"), then passes it to one rounding routine.  Values are
unsigned ``int`` bit patterns; flags are :class:`rtl.isa.Flag` bit values (``int``).

Project floating-point policy (``docs/floating-point.md``):

* the four IEEE rounding directions (:class:`rtl.isa.RoundingMode`), all five flags, tininess
  detected *after* rounding, full subnormal support;
* every NaN result is ``fmt.default_nan`` (canonical positive quiet NaN); a signalling-NaN
  operand raises NV;
* float -> int32: NaN, infinities and out-of-range values give 0x80000000 with NV only
  ("integer indefinite"); an in-range inexact conversion raises NX (TestFloat ``-exact``);
* fast mode (``ftz=True``): subnormal operands are read as zero of the same sign (no flag); a
  result that IEEE rounding would deliver as a subnormal is replaced by zero of the same sign
  and raises UF|NX in addition to the flags of the IEEE result;
* minimum_number/maximum_number are IEEE 754-2019 minimumNumber/maximumNumber;
* abs_/neg/copysign are bit operations without flags.

The scalar functions take the :class:`rtl.isa.Format` first.  Per-format specialised versions
(no format dispatch) are available from :func:`ops` for hot loops such as the ISS.
Vectorised NumPy versions live in :mod:`golden.softfloat_vec`.
"""

from math import isqrt
from types import SimpleNamespace

from rtl.isa import BINARY32, BINARY64, Flag, Format, RoundingMode

__all__ = [
    "add", "sub", "mul", "div", "sqrt", "minimum_number", "maximum_number",
    "abs_", "neg", "copysign", "eq", "lt", "le", "to_i32", "from_i32", "f32_to_f64", "f64_to_f32",
    "ops", "is_nan", "is_snan", "Flag", "RoundingMode",
]

NX = int(Flag.NX)
UF = int(Flag.UF)
OF = int(Flag.OF)
DZ = int(Flag.DZ)
NV = int(Flag.NV)

INT32_INDEFINITE = 0x80000000


def _round_int(sig, shift, sticky, rm, sign):
    """Round ``sig / 2**shift`` (+ a sticky fraction) to an integer: returns (q, inexact)."""
    if shift <= 0:
        return sig << -shift, bool(sticky)
    q = sig >> shift
    rem = sig & ((1 << shift) - 1)
    inexact = bool(rem or sticky)
    if inexact:
        if rm == 0:
            half = 1 << (shift - 1)
            if rem > half or (rem == half and (sticky or q & 1)):
                q += 1
        elif rm != 1 and rm - 2 != sign:
            q += 1
    return q, inexact


def _build(fmt: Format):
    """Build the per-format operation closures (constants bound as cell variables)."""
    W = fmt.width
    F = fmt.frac_bits
    P = F + 1
    EM = (1 << fmt.exp_bits) - 1          # all-ones biased exponent
    FM = (1 << F) - 1                     # fraction mask
    H = 1 << F                            # hidden bit
    QB = 1 << (F - 1)                     # quiet bit
    S = 1 << (W - 1)                      # sign bit
    MAG = S - 1
    BF = fmt.bias + F                     # value = sig * 2**(x - BF) with x the biased exponent
    INF = EM << F
    MAXF = INF - 1
    DNAN = fmt.default_nan
    CAP = P + 3                           # add: alignment distance beyond which only stickiness matters
    ONE_X = BF                            # biased-exponent offset of an integer (exp 0)

    # ---------------------------------------------------------------- rounding (the one routine)
    def rnd(sign, sig, x, sticky, rm, ftz):
        """Round (-1)**sign * (sig + sticky fraction) * 2**(x - BF), sig > 0, to this format.

        ``sticky`` means the exact value lies strictly between sig and sig + 1 (callers then
        provide at least P + 2 significant bits).  Returns (bits, flags)."""
        n = sig.bit_length()
        shift = n - P
        if x + shift < 1:                 # below the normal range: subnormal quantum
            shift = 1 - x
        if shift <= 0:
            q = sig << -shift
            inexact = False
        else:
            q = sig >> shift
            rem = sig & ((1 << shift) - 1)
            inexact = rem or sticky
            if inexact:
                if rm == 0:
                    half = 1 << (shift - 1)
                    if rem > half or (rem == half and (sticky or q & 1)):
                        q += 1
                elif rm != 1 and rm - 2 != sign:
                    q += 1
        e = x + shift
        if q >> P:                        # carry out of the significand
            q >>= 1
            e += 1
        if e >= EM:
            if rm == 0 or (rm != 1 and rm - 2 != sign):
                return (S | INF) if sign else INF, OF | NX
            return (S | MAXF) if sign else MAXF, OF | NX
        if not inexact:
            if q < H and ftz and q:
                return S if sign else 0, UF | NX
            bits = ((e - 1) << F) + q
            return (S | bits) if sign else bits, 0
        flags = NX
        if q < H:                         # subnormal or zero after rounding: tiny
            if ftz and q:
                return S if sign else 0, UF | NX
            flags = UF | NX
        elif q == H and e == 1 and x + n <= P:
            # rounded up to the smallest normal from below 2**emin: tiny unless rounding to
            # P bits with an unbounded exponent range also reaches 2**emin
            q2, _ = _round_int(sig, n - P, sticky, rm, sign)
            if not (q2 >> P):
                flags = UF | NX
        bits = ((e - 1) << F) + q
        return (S | bits) if sign else bits, flags

    def nan_result(a, b):
        """Canonical NaN, NV when either operand is a signalling NaN."""
        if ((a & MAG) > INF and not a & QB) or ((b & MAG) > INF and not b & QB):
            return DNAN, NV
        return DNAN, 0

    # ---------------------------------------------------------------- add / sub
    def add(a, b, rm, ftz=False):
        xa = (a >> F) & EM
        xb = (b >> F) & EM
        if xa == EM or xb == EM:
            return add_special(a, b, rm)
        sgna = a >> (W - 1)
        sgnb = b >> (W - 1)
        if xa:
            sa = (a & FM) | H
        else:
            sa = 0 if ftz else a & FM
            xa = 1
        if xb:
            sb = (b & FM) | H
        else:
            sb = 0 if ftz else b & FM
            xb = 1
        if not sb:
            if not sa:
                if sgna == sgnb:
                    return (S if sgna else 0), 0
                return (S if rm == 2 else 0), 0
            return a, 0
        if not sa:
            return b, 0
        # exact sum at the smaller exponent
        d = xa - xb
        if d >= 0:
            if d > CAP:                   # b only contributes a sticky amount (see notes)
                sb = 1
                d = 4
            x = xa - d
            sa <<= d
        else:
            d = -d
            if d > CAP:
                sa = 1
                d = 4
            x = xb - d
            sb <<= d
        if sgna == sgnb:
            return rnd(sgna, sa + sb, x, False, rm, ftz)
        s = sa - sb
        if s > 0:
            return rnd(sgna, s, x, False, rm, ftz)
        if s < 0:
            return rnd(sgnb, -s, x, False, rm, ftz)
        return (S if rm == 2 else 0), 0

    def add_special(a, b, rm):
        ma = a & MAG
        mb = b & MAG
        if ma > INF or mb > INF:
            return nan_result(a, b)
        if ma == INF:
            if mb == INF and (a ^ b) & S:
                return DNAN, NV
            return a, 0
        return b, 0

    def sub(a, b, rm, ftz=False):
        return add(a, b ^ S, rm, ftz)

    # ---------------------------------------------------------------- mul
    def mul(a, b, rm, ftz=False):
        xa = (a >> F) & EM
        xb = (b >> F) & EM
        sign = (a ^ b) >> (W - 1)
        if xa == EM or xb == EM:
            ma = a & MAG
            mb = b & MAG
            if ma > INF or mb > INF:
                return nan_result(a, b)
            # one is infinite: invalid if the other is zero (or a flushed subnormal)
            other = mb if ma == INF else ma
            if other == 0 or (ftz and other < H):
                return DNAN, NV
            return (S | INF) if sign else INF, 0
        if xa:
            sa = (a & FM) | H
        else:
            sa = 0 if ftz else a & FM
            xa = 1
        if xb:
            sb = (b & FM) | H
        else:
            sb = 0 if ftz else b & FM
            xb = 1
        if not sa or not sb:
            return (S if sign else 0), 0
        return rnd(sign, sa * sb, xa + xb - BF, False, rm, ftz)

    # ---------------------------------------------------------------- div
    def div(a, b, rm, ftz=False):
        xa = (a >> F) & EM
        xb = (b >> F) & EM
        sign = (a ^ b) >> (W - 1)
        ma = a & MAG
        mb = b & MAG
        if ftz:
            if not xa:
                ma = 0
            if not xb:
                mb = 0
        if xa == EM or xb == EM:
            if ma > INF or mb > INF:
                return nan_result(a, b)
            if ma == INF:
                if mb == INF:
                    return DNAN, NV
                return (S | INF) if sign else INF, 0
            return (S if sign else 0), 0          # finite / inf
        if not mb:
            if not ma:
                return DNAN, NV
            return (S | INF) if sign else INF, DZ
        if not ma:
            return (S if sign else 0), 0
        if xa:
            sa = (a & FM) | H
        else:
            sa = a & FM
            xa = 1
        if xb:
            sb = (b & FM) | H
        else:
            sb = b & FM
            xb = 1
        k = P + 2 + sb.bit_length() - sa.bit_length()
        if k < 0:
            k = 0
        q, r = divmod(sa << k, sb)
        return rnd(sign, q, xa - xb - k + BF, r != 0, rm, ftz)

    # ---------------------------------------------------------------- sqrt
    def sqrt(a, rm, ftz=False):
        xa = (a >> F) & EM
        ma = a & MAG
        if xa == EM:
            if ma > INF:
                return nan_result(a, 0)
            if a & S:
                return DNAN, NV
            return a, 0
        if xa:
            sa = (a & FM) | H
        else:
            sa = 0 if ftz else a & FM
            xa = 1
        if not sa:
            return (S if a & S else 0), 0
        if a & S:
            return DNAN, NV
        e = xa - BF                       # value = sa * 2**e
        if e & 1:
            sa <<= 1
            e -= 1
        k = P + 3 - (sa.bit_length() >> 1)
        if k < 0:
            k = 0
        m = sa << (2 * k)
        r = isqrt(m)
        return rnd(0, r, (e >> 1) - k + BF, r * r != m, rm, ftz)

    # ---------------------------------------------------------------- comparisons, min/max
    def flush_in(a):
        """Fast-mode operand read: subnormal -> zero of the same sign."""
        if (a >> F) & EM == 0:
            return a & S
        return a

    def order_keys(a, b, signaling, ftz):
        """Integers ordered like the two (non-NaN) operands, or None and the flags of an
        unordered comparison (NV when signalling or when either operand is a signalling NaN)."""
        ma = a & MAG
        mb = b & MAG
        if ma > INF or mb > INF:
            return None, (NV if signaling else nan_result(a, b)[1])
        if ftz:
            if ma < H:
                ma = 0
            if mb < H:
                mb = 0
        return (-ma if a & S else ma, -mb if b & S else mb), 0

    def eq(a, b, signaling=False, ftz=False):
        k, fl = order_keys(a, b, signaling, ftz)
        return k is not None and k[0] == k[1], fl

    def lt(a, b, signaling=True, ftz=False):
        k, fl = order_keys(a, b, signaling, ftz)
        return k is not None and k[0] < k[1], fl

    def le(a, b, signaling=True, ftz=False):
        k, fl = order_keys(a, b, signaling, ftz)
        return k is not None and k[0] <= k[1], fl

    def minmax(a, b, ftz, want_max):
        ma = a & MAG
        mb = b & MAG
        if ma > INF or mb > INF:
            if ma > INF and mb > INF:
                return nan_result(a, b)
            flags = nan_result(a, b)[1]
            r = b if ma > INF else a
            return (flush_in(r) if ftz else r), flags
        if ftz:
            a = flush_in(a)
            b = flush_in(b)
            ma = a & MAG
            mb = b & MAG
        # total order on numbers with -0 < +0
        ka = -ma - 1 if a & S else ma
        kb = -mb - 1 if b & S else mb
        if want_max:
            return (a if ka >= kb else b), 0
        return (a if ka <= kb else b), 0

    def minimum_number(a, b, ftz=False):
        return minmax(a, b, ftz, False)

    def maximum_number(a, b, ftz=False):
        return minmax(a, b, ftz, True)

    def abs_(a):
        return a & MAG, 0

    def neg(a):
        return a ^ S, 0

    def copysign(a, b):
        return (a & MAG) | (b & S), 0

    # ---------------------------------------------------------------- conversions
    def to_i32(a, rm, ftz=False):
        xa = (a >> F) & EM
        if xa == EM:
            return INT32_INDEFINITE, NV
        sign = a >> (W - 1)
        if xa:
            sa = (a & FM) | H
        else:
            sa = 0 if ftz else a & FM
            xa = 1
        if not sa:
            return 0, 0
        e = xa - BF                       # value = sa * 2**e
        if e > 31:
            return INT32_INDEFINITE, NV
        if e >= 0:
            q = sa << e
            inexact = False
        else:
            q, inexact = _round_int(sa, -e, False, rm, sign)
        if q > 0x7FFFFFFF + sign:
            return INT32_INDEFINITE, NV
        if sign:
            q = (-q) & 0xFFFFFFFF
        return q, NX if inexact else 0

    def from_i32(i, rm):
        i &= 0xFFFFFFFF
        if not i:
            return 0, 0
        if i & 0x80000000:
            return rnd(1, 0x100000000 - i, ONE_X, False, rm, False)
        return rnd(0, i, ONE_X, False, rm, False)

    def decode(a, ftz=False):
        """(kind, sign, sig, x): kind 'nan'/'snan'/'inf'/'zero'/'num'; value = sig * 2**(x - BF)."""
        sign = a >> (W - 1)
        xa = (a >> F) & EM
        f = a & FM
        if xa == EM:
            if f:
                return ("nan" if f & QB else "snan"), sign, f, xa
            return "inf", sign, 0, xa
        if xa:
            return "num", sign, f | H, xa
        if not f or ftz:
            return "zero", sign, 0, 1
        return "num", sign, f, 1

    return SimpleNamespace(
        fmt=fmt, rnd=rnd, decode=decode, add=add, sub=sub, mul=mul, div=div, sqrt=sqrt,
        eq=eq, lt=lt, le=le, minimum_number=minimum_number, maximum_number=maximum_number,
        abs_=abs_, neg=neg, copysign=copysign, to_i32=to_i32, from_i32=from_i32,
        flush_in=flush_in, BF=BF, P=P, F=F, EM=EM, S=S, INF=INF, DNAN=DNAN, MAG=MAG, QB=QB,
    )


_OPS = {32: _build(BINARY32), 64: _build(BINARY64)}
_F32 = _OPS[32]
_F64 = _OPS[64]


def ops(fmt: Format):
    """The per-format namespace of specialised functions (same signatures minus ``fmt``)."""
    try:
        o = _OPS[fmt.width]
    except (KeyError, AttributeError):
        raise ValueError(f"unsupported floating-point format {fmt!r}") from None
    if o.fmt != fmt:
        raise ValueError(f"unsupported floating-point format {fmt!r}")
    return o


def _o(fmt):
    try:
        return _OPS[fmt.width]
    except (KeyError, AttributeError):
        raise ValueError(f"unsupported floating-point format {fmt!r}") from None


# ------------------------------------------------------------------------- public scalar API
class _ByWidth(dict):
    def __missing__(self, key):
        raise ValueError(f"unsupported floating-point format width {key!r}")


_ADD = _ByWidth({32: _F32.add, 64: _F64.add})
_SUB = _ByWidth({32: _F32.sub, 64: _F64.sub})
_MUL = _ByWidth({32: _F32.mul, 64: _F64.mul})
_DIV = _ByWidth({32: _F32.div, 64: _F64.div})
_SQRT = _ByWidth({32: _F32.sqrt, 64: _F64.sqrt})


def add(fmt, a, b, rm, ftz=False):
    """a + b rounded: (bits, flags)."""
    return _ADD[fmt.width](a, b, rm, ftz)


def sub(fmt, a, b, rm, ftz=False):
    """a - b rounded: (bits, flags)."""
    return _SUB[fmt.width](a, b, rm, ftz)


def mul(fmt, a, b, rm, ftz=False):
    """a * b rounded: (bits, flags)."""
    return _MUL[fmt.width](a, b, rm, ftz)


def div(fmt, a, b, rm, ftz=False):
    """a / b rounded: (bits, flags)."""
    return _DIV[fmt.width](a, b, rm, ftz)


def sqrt(fmt, a, rm, ftz=False):
    """squareRoot(a) rounded: (bits, flags); sqrt(-0) = -0."""
    return _SQRT[fmt.width](a, rm, ftz)


def minimum_number(fmt, a, b, ftz=False):
    """IEEE 754-2019 minimumNumber: (bits, flags)."""
    return _o(fmt).minimum_number(a, b, ftz)


def maximum_number(fmt, a, b, ftz=False):
    """IEEE 754-2019 maximumNumber: (bits, flags)."""
    return _o(fmt).maximum_number(a, b, ftz)


def abs_(fmt, a):
    return a & (fmt.sign_bit - 1), 0


def neg(fmt, a):
    return a ^ fmt.sign_bit, 0


def copysign(fmt, a, b):
    s = fmt.sign_bit
    return (a & (s - 1)) | (b & s), 0


def eq(fmt, a, b, signaling=False, ftz=False):
    """compareQuietEqual (signaling=False) / compareSignalingEqual: (bool, flags)."""
    return _o(fmt).eq(a, b, signaling, ftz)


def lt(fmt, a, b, signaling=True, ftz=False):
    """compareSignalingLess (default) / compareQuietLess: (bool, flags)."""
    return _o(fmt).lt(a, b, signaling, ftz)


def le(fmt, a, b, signaling=True, ftz=False):
    """compareSignalingLessEqual (default) / compareQuietLessEqual: (bool, flags)."""
    return _o(fmt).le(a, b, signaling, ftz)


def to_i32(fmt, a, rm, ftz=False):
    """convertToInteger (int32, rounding ``rm``, inexact signalled): (uint32 pattern, flags)."""
    return _o(fmt).to_i32(a, rm, ftz)


def from_i32(fmt, i, rm):
    """convertFromInt (two's-complement int32 pattern): (bits, flags)."""
    return _o(fmt).from_i32(i, rm)


def f32_to_f64(a, ftz=False):
    """binary32 -> binary64 (exact): (bits, flags)."""
    kind, sign, sig, x = _F32.decode(a, ftz)
    if kind == "num":
        return _F64.rnd(sign, sig, x - _F32.BF + _F64.BF, False, 0, False)
    if kind == "zero":
        return (_F64.S if sign else 0), 0
    if kind == "inf":
        return (_F64.S | _F64.INF) if sign else _F64.INF, 0
    return _F64.DNAN, (NV if kind == "snan" else 0)


def f64_to_f32(a, rm, ftz=False):
    """binary64 -> binary32 rounded: (bits, flags)."""
    kind, sign, sig, x = _F64.decode(a, ftz)
    if kind == "num":
        return _F32.rnd(sign, sig, x - _F64.BF + _F32.BF, False, rm, ftz)
    if kind == "zero":
        return (_F32.S if sign else 0), 0
    if kind == "inf":
        return (_F32.S | _F32.INF) if sign else _F32.INF, 0
    return _F32.DNAN, (NV if kind == "snan" else 0)


def is_nan(fmt, a):
    return (a & (fmt.sign_bit - 1)) > (((1 << fmt.exp_bits) - 1) << fmt.frac_bits)


def is_snan(fmt, a):
    return is_nan(fmt, a) and not (a >> (fmt.frac_bits - 1)) & 1
