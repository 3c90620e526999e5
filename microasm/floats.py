"""Exact conversion of decimal float literals to IEEE bit patterns (round to nearest, ties to
even), independent of the host's float type so binary32 constants are rounded once."""

from fractions import Fraction

__all__ = ["literal_to_bits", "bits_to_literal"]


def literal_to_bits(text: str, fmt, negative=False) -> int:
    """``text`` is a decimal literal (``1.5``, ``2e-3``, ``7``) or ``inf``/``nan``."""
    sign = fmt.sign_bit if negative else 0
    low = text.lower()
    if low in ("inf", "infinity"):
        return sign | (((1 << fmt.exp_bits) - 1) << fmt.frac_bits)
    if low == "nan":
        return sign | fmt.default_nan
    value = Fraction(text)
    return sign | _round_fraction(value, fmt)


def _round_fraction(x: Fraction, fmt) -> int:
    if x == 0:
        return 0
    p = fmt.precision
    emin = 1 - fmt.bias
    # exponent e with 2^e <= x < 2^(e+1)
    e = x.numerator.bit_length() - x.denominator.bit_length()
    if Fraction(2) ** e > x:
        e -= 1
    e = max(e, emin)
    # significand scaled so that the integer part has p bits (or fewer when subnormal)
    scaled = x / (Fraction(2) ** (e - p + 1))
    q, r = divmod(scaled.numerator, scaled.denominator)
    half = Fraction(r, scaled.denominator)
    if half > Fraction(1, 2) or (half == Fraction(1, 2) and q & 1):
        q += 1
    if q >> p:          # carried into a new binade
        q >>= 1
        e += 1
    emax = fmt.bias
    if e > emax:
        return ((1 << fmt.exp_bits) - 1) << fmt.frac_bits
    if q >> (p - 1):    # normal
        return ((e + fmt.bias) << fmt.frac_bits) | (q & ((1 << fmt.frac_bits) - 1))
    return q            # subnormal (e == emin)


def bits_to_literal(bits: int, fmt) -> str:
    """A literal that assembles back to exactly ``bits``: the hex pattern."""
    return f"0x{bits:0{fmt.width // 4}x}"
