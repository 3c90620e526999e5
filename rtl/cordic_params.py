"""The CORDIC unit's definition: datapath modes, widths, iteration counts and constant tables.

Part of the ISA layer (like :mod:`rtl.isa`): plain integer arithmetic, no Amaranth, no other
project imports.  The bit-exact model (:mod:`golden.cordic`) and the RTL (:mod:`rtl.cordic`) are
both built from these numbers, so neither depends on the other.
"""

import math

from rtl.isa import BINARY32, BINARY64, FORMATS, Flag

__all__ = ["PARAMS", "params", "MODE_SC", "MODE_SC_TINY", "MODE_AT", "MODE_AT_TINY", "NX", "UF", "NV",
           "PI_BITS", "PI_FIXED"]

NX, UF, NV = int(Flag.NX), int(Flag.UF), int(Flag.NV)

# Datapath modes (2 bits): bit0 = vectoring, bit1 = linear.
MODE_SC = 0        # circular rotation, quarter-turn angle table (sin/cos)
MODE_AT = 1        # circular vectoring, radian angle table (atan2)
MODE_SC_TINY = 2   # linear rotation: y = x0 * z0 (r = t * pi/2 for tiny reduced arguments)
MODE_AT_TINY = 3   # linear vectoring: z = y0 / x0 (atan2 of tiny ratios)


# --------------------------------------------------------------------------------------------
# Exact constants from integer arithmetic
# --------------------------------------------------------------------------------------------

def _atan_inv(n, bits):
    """atan(1/n) * 2**bits, truncated, for integer n >= 2 (Taylor series on integers)."""
    total = 0
    power = (1 << bits) // n
    k = 0
    n2 = n * n
    while power:
        term = power // (2 * k + 1)
        total += -term if k & 1 else term
        power //= n2
        k += 1
    return total


def _pi_fixed(bits):
    """pi * 2**bits truncated to an integer, within one unit (Machin's formula, 64 guard bits)."""
    g = bits + 64
    pi = 16 * _atan_inv(5, g) - 4 * _atan_inv(239, g)
    return pi >> 64


_PI_BITS = 1400
_PI = _pi_fixed(_PI_BITS)          # pi * 2**1400, within one unit


def _atan_pow2(k, bits):
    """atan(2**-k) * 2**bits, truncated, within one unit."""
    if k == 0:
        return _pi_fixed(bits) >> 2
    g = bits + 64
    # atan(u) = u - u^3/3 + ..., u = 2**-k
    total = 0
    n = 0
    while True:
        e = k * (2 * n + 1)
        if e > g:
            break
        term = (1 << (g - e)) // (2 * n + 1)
        total += -term if n & 1 else term
        n += 1
    return total >> 64


def _round_shift(v, s):
    """round(v / 2**s) to nearest (ties up)."""
    return (v + (1 << (s - 1))) >> s


class _Params:
    def __init__(self, fmt, T, N, F, Ft, g, fold_step):
        self.fmt = fmt
        # iterations per cycle of a folded CORDIC stage (issue interval above 1; rtl/cordic.py):
        # 2 keeps binary32's latency, 1 keeps binary64's 99-bit carry chains one per cycle
        self.fold_step = fold_step
        self.p = fmt.precision
        self.fb = fmt.frac_bits
        self.bias = fmt.bias
        self.emin = 1 - fmt.bias                # unbiased exponent of the smallest normal
        self.T = T                               # tiny threshold: |x| < 2**-T, |y/x| < 2**-T
        self.N = N                               # CORDIC iterations
        self.F = F                               # fraction bits of x, y, z
        self.W = F + 3                           # width of x, y, z (signed, |v| < 4)
        self.Ft = Ft                             # fraction bits of the reduced argument t
        self.g = g                               # guard bits of the reduction product
        self.Lw = Ft + self.p + g + 2            # 2/pi window width
        emax_int = (1 << fmt.exp_bits) - 2 - fmt.bias - self.fb   # largest E of x = M * 2**E
        self.N2P = emax_int + self.p + Ft + g   # 2/pi is held as floor(2/pi * 2**N2P)
        # floor(2/pi * 2**N2P): pi is known to 2**-1400, far below what N2P needs
        self.C2P = (1 << (self.N2P + 1 + _PI_BITS)) // _PI
        assert self.N2P + 64 < _PI_BITS
        # lo = N2P - E - Ft - p - g >= 0 for every E <= emax_int
        self.lo_min = self.N2P - emax_int - Ft - self.p - g
        assert self.lo_min == 0
        e_small = -T - self.fb                  # smallest E reaching the reduction (|x| >= 2**-T)
        self.lo_max = self.N2P - e_small - Ft - self.p - g
        assert self.C2P < (1 << self.N2P)
        # CORDIC tables, F fraction bits, rounded to nearest
        B = F + 80
        pi_b = _pi_fixed(B)
        self.ATAN_R = [_round_shift(_atan_pow2(k, B), B - F) for k in range(N)]
        # quarter turns: atan(2**-k) * 2/pi * 2**F
        self.ATAN_Q = [(2 * _atan_pow2(k, B) * (1 << F) + pi_b // 2) // pi_b for k in range(N)]
        self.ATAN_L = [1 << (F - k) for k in range(N)]
        # gain compensation K = prod 1/sqrt(1 + 2**-2k)
        v = 1 << B
        for k in range(N):
            s = math.isqrt((1 << (2 * B)) + (1 << (2 * B - 2 * k)))
            v = (v << B) // s
        self.KF = _round_shift(v, B - F)
        self.PIO2F = _round_shift(pi_b, B - F + 1)    # pi/2 * 2**F
        self.PIF = _round_shift(pi_b, B - F)          # pi * 2**F
        self.ONE = (fmt.bias) << self.fb             # 1.0
        self.QNAN = fmt.default_nan
        # correctly rounded constants for atan2 special cases (|value| bits, RNE)
        self.K_PI = _const_bits(fmt, pi_b, B)
        self.K_PIO2 = _const_bits(fmt, pi_b, B + 1)
        self.K_PIO4 = _const_bits(fmt, pi_b, B + 2)
        self.K_3PIO4 = _const_bits(fmt, 3 * pi_b, B + 2)


def _const_bits(fmt, v, s):
    """RNE of v * 2**-s (v > 0 integer, value in [0.5, 4)) to fmt bits."""
    p = fmt.precision
    msb = v.bit_length() - 1
    e = msb - s
    sh = msb - (p - 1)
    m = v >> sh
    rem = v - (m << sh)
    half = 1 << (sh - 1)
    if rem > half or (rem == half and m & 1):
        m += 1
    if m >> p:
        m >>= 1
        e += 1
    return ((e + fmt.bias - 1) << fmt.frac_bits) + m


PARAMS = {
    "binary32": _Params(BINARY32, T=13, N=44, F=52, Ft=72, g=6, fold_step=2),
    "binary64": _Params(BINARY64, T=28, N=88, F=96, Ft=128, g=6, fold_step=1),
}


def params(fmt):
    name = fmt if isinstance(fmt, str) else fmt.name
    try:
        return PARAMS[name]
    except KeyError:
        raise ValueError(f"unknown format {fmt!r}; expected one of {sorted(FORMATS)}") from None


PI_BITS = _PI_BITS
PI_FIXED = _PI
