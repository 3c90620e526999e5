"""Accuracy harness for the CORDIC golden model (``golden.cordic``): ULP error against a
higher-precision reference, printed as a histogram.

    python -m golden.cordic_accuracy [--format binary32|binary64] [--points N] [--seed S]
                                     [--function sin|cos|atan2|all] [--reference double|exact]

References:

* ``exact`` (default for binary64): Python integers.  sin/cos: the input (an exact dyadic
  rational) is reduced modulo pi/2 with 1400-bit constants and the Taylor series is summed in
  320-bit fixed point (tiny arguments: a rational series), giving more than 200 correct bits even
  at the hardest reduction case of either format.  atan2: the rational ratio is reduced by
  argument halving and summed in 320-bit fixed point (tiny ratios: a rational series).
* ``double`` (default for binary32): NumPy float64 sin/cos/arctan2 of the float32 inputs (exact in
  float64).  Their error (< 1 ulp of float64, i.e. 2**-29 ulp of float32, relative, also near the
  zeros of sin/cos since float64 reduction is exact) is negligible at the reported resolution.

The ULP of a reference value v is 2**(max(floor(log2|v|), emin) - frac_bits).  Sweeps: sin/cos
on uniform points in [-64 pi, 64 pi], log-uniform magnitudes in [2**-40, 64 pi], the floats
nearest to every multiple of pi/2 up to 128 (and their neighbours), and every special value;
atan2 on log-uniform magnitudes over the whole finite range for both operands with every sign
combination, near-equal operands, and every zero/infinity/NaN combination (checked bit-exactly
against C99 Annex F).
"""

import argparse
import math
import sys
from fractions import Fraction

import numpy as np

from golden import cordic
from rtl.cordic_params import PI_BITS as _PI_BITS
from rtl.cordic_params import PI_FIXED as _PI
from rtl.isa import FORMATS

R = 320          # fixed-point fraction bits of the exact reference

__all__ = ["ref_sin_cos", "ref_atan2", "ulp_error", "bits_to_fraction", "min_reduced_argument", "run", "main"]


# --------------------------------------------------------------------------------------------
# Exact references
# --------------------------------------------------------------------------------------------

def bits_to_fraction(fmt, b):
    """The exact value of a finite bit pattern as a Fraction (None for inf/NaN)."""
    b = int(b) & fmt.mask
    s = b >> (fmt.width - 1)
    e = (b >> fmt.frac_bits) & ((1 << fmt.exp_bits) - 1)
    f = b & ((1 << fmt.frac_bits) - 1)
    if e == (1 << fmt.exp_bits) - 1:
        return None
    if e == 0:
        v = Fraction(f) * Fraction(2) ** (1 - fmt.bias - fmt.frac_bits)
    else:
        v = Fraction(f | (1 << fmt.frac_bits)) * Fraction(2) ** (e - fmt.bias - fmt.frac_bits)
    return -v if s else v


def _pi_r(bits):
    return _PI >> (_PI_BITS - bits)


_NBIG = 1320
_C2P_BIG = (1 << (_NBIG + 1 + _PI_BITS)) // _PI     # floor(2/pi * 2**1320)


def _sin_cos_fixed(r):
    """sin(r), cos(r) for |r| <= 1 in R-bit fixed point (r scaled by 2**R)."""
    one = 1 << R
    r2 = (r * r) >> R
    # sin
    term = r
    s = r
    k = 1
    while term:
        term = -(term * r2 >> R) // ((k + 1) * (k + 2))
        s += term
        k += 2
    term = one
    c = one
    k = 0
    while term:
        term = -(term * r2 >> R) // ((k + 1) * (k + 2))
        c += term
        k += 2
    return s, c


def ref_sin_cos(v: Fraction):
    """(sin v, cos v) as Fractions with relative error < 2**-200 for any float v."""
    if v == 0:
        return Fraction(0), Fraction(1)
    a = abs(v)
    if a < Fraction(1, 1 << 20):
        a2 = a * a
        s = a * (1 - a2 / 6 + a2 * a2 / 120 - a2 ** 3 / 5040 + a2 ** 4 / 362880)
        c = 1 - a2 / 2 + a2 * a2 / 24 - a2 ** 3 / 720 + a2 ** 4 / 40320
        return (s if v > 0 else -s), c
    num, den = a.numerator, a.denominator       # den is a power of two
    dl = den.bit_length() - 1
    # X = a * 2/pi mod 4, with R + 80 fraction bits
    fb = R + 80
    X = (num * _C2P_BIG) >> (_NBIG + dl - fb) if _NBIG + dl - fb >= 0 else (num * _C2P_BIG) << (fb - _NBIG - dl)
    X &= (4 << fb) - 1
    q = (X + (1 << (fb - 1))) >> fb
    t = X - (q << fb)                 # signed, |t| <= 1/2 with fb fraction bits
    q &= 3
    # r = t * pi/2 to R bits
    r = (t * _pi_r(fb)) >> (fb + fb + 1 - R)
    s, c = _sin_cos_fixed(r)
    scale = Fraction(1, 1 << R)
    if q == 0:
        sv, cv = s, c
    elif q == 1:
        sv, cv = c, -s
    elif q == 2:
        sv, cv = -s, -c
    else:
        sv, cv = -c, s
    sv = Fraction(sv) * scale
    cv = Fraction(cv) * scale
    return (sv if v > 0 else -sv), cv


def _atan_fixed(u):
    """atan(u) for 0 <= u <= 1 in R-bit fixed point."""
    one = 1 << R
    halvings = 0
    while u > one >> 6:
        # u <- u / (1 + sqrt(1 + u^2))
        u = (u << R) // (one + math.isqrt((one << R) + u * u))
        halvings += 1
    u2 = (u * u) >> R
    term = u
    s = u
    k = 1
    while term:
        term = -(term * u2 >> R)
        s += term // (2 * k + 1)
        k += 1
    return s << halvings


def ref_atan2(y: Fraction, x: Fraction):
    """atan2(y, x) for finite nonzero operands, relative error < 2**-200."""
    ay, ax = abs(y), abs(x)
    pi = Fraction(_pi_r(R + 64), 1 << (R + 64))
    if ay <= ax:
        u = ay / ax
        if u < Fraction(1, 1 << 40):
            u2 = u * u
            th = u * (1 - u2 / 3 + u2 * u2 / 5 - u2 ** 3 / 7 + u2 ** 4 / 9)
        else:
            th = Fraction(_atan_fixed((u.numerator << R) // u.denominator), 1 << R)
    else:
        u = ax / ay
        if u < Fraction(1, 1 << 40):
            u2 = u * u
            th = pi / 2 - u * (1 - u2 / 3 + u2 * u2 / 5 - u2 ** 3 / 7)
        else:
            th = pi / 2 - Fraction(_atan_fixed((u.numerator << R) // u.denominator), 1 << R)
    if x < 0:
        th = pi - th
    return th if y > 0 else -th


def ulp_error(fmt, bits, ref: Fraction):
    """|value(bits) - ref| in units of the ulp of ref (float)."""
    v = bits_to_fraction(fmt, bits)
    if ref == 0:
        return 0.0 if v == 0 else math.inf
    a = abs(ref)
    e = a.numerator.bit_length() - a.denominator.bit_length()
    if Fraction(2) ** e > a:
        e -= 1
    e = max(e, 1 - fmt.bias)
    ulp = Fraction(2) ** (e - fmt.frac_bits)
    return float(abs(v - ref) / ulp)


def min_reduced_argument(fmt):
    """A lower bound on |t| = distance of |x| 2/pi to the nearest integer over every finite x >= 1/2
    of the format, and the exponent E (x = M 2**E, M the integer significand) where it occurs.

    For each E, alpha = frac(2**E 2/pi); for integers M < 2**p, ||M alpha|| >= ||q alpha|| where q
    is the largest continued-fraction convergent denominator below 2**p (best approximation
    property), so the minimum over the convergents is a rigorous bound (with the 2/pi constant of
    golden.cordic, accurate far beyond the 2p bits this needs)."""
    P = cordic.params(fmt)
    emax_int = (1 << fmt.exp_bits) - 2 - fmt.bias - fmt.frac_bits
    worst, w_e = Fraction(1), None
    for E in range(-P.p, emax_int + 1):
        sh = P.N2P - E
        num, den = P.C2P & ((1 << sh) - 1), 1 << sh
        p1, q1, p0, q0 = 1, 0, 0, 1
        n, d = num, den
        while d:
            a = n // d
            n, d = d, n - a * d
            p2, q2 = a * p1 + p0, a * q1 + q0
            if q2 >= (1 << P.p):
                break
            p0, q0, p1, q1 = p1, q1, p2, q2
        r = (q1 * num) % den
        dist = Fraction(min(r, den - r), den)
        if 0 < dist < worst:
            worst, w_e = dist, E
    return worst, w_e


# --------------------------------------------------------------------------------------------
# Point sets
# --------------------------------------------------------------------------------------------

def _f32_bits(vals):
    return np.asarray(vals, dtype=np.float32).view(np.uint32)


def _bits(fmt, vals):
    if fmt.width == 32:
        return np.asarray(vals, dtype=np.float32).view(np.uint32).astype(np.uint64)
    return np.asarray(vals, dtype=np.float64).view(np.uint64)


def special_values(fmt):
    """Every special operand class: zeros, subnormal extremes, normal extremes, infinities, NaNs."""
    w = fmt.width
    sgn = 1 << (w - 1)
    expm = ((1 << fmt.exp_bits) - 1) << fmt.frac_bits
    fm = (1 << fmt.frac_bits) - 1
    vals = [0, 1, fm, 1 << fmt.frac_bits, expm - 1, expm, expm | 1, expm | (1 << (fmt.frac_bits - 1)),
            expm | fm, fmt.bias << fmt.frac_bits, (fmt.bias - 1) << fmt.frac_bits]
    return vals + [v | sgn for v in vals]


def near_pio2(fmt, kmax=128, nb=3):
    """Floats nearest k*pi/2 for k = 1..kmax and their nb neighbours on each side."""
    out = []
    for k in range(1, kmax + 1):
        v = k * math.pi / 2
        b = int(_bits(fmt, [v])[0])
        for d in range(-nb, nb + 1):
            out.append(b + d)
    return out


def sincos_points(fmt, n, rng):
    lim = 64 * math.pi
    n1 = n // 2
    u = rng.uniform(-lim, lim, n1)
    mags = np.exp2(rng.uniform(-40, math.log2(lim), n - n1)) * rng.choice([-1.0, 1.0], n - n1)
    pts = _bits(fmt, np.concatenate([u, mags]))
    if fmt.width == 32:
        pts = pts & np.uint64(0xFFFFFFFF)
    return pts


def atan2_points(fmt, n, rng):
    """log-uniform magnitudes over the whole finite range (incl. subnormals), all sign combos."""
    emin = 1 - fmt.bias - fmt.frac_bits
    emax = fmt.bias + 1

    def mags(k):
        e = rng.integers(emin, emax, k)
        m = rng.random(k) + 1.0
        if fmt.width == 32:
            vals = np.ldexp(m, e).astype(np.float64)
            b = _bits(fmt, vals.astype(np.float32))
        else:
            b = _bits(fmt, np.ldexp(m, e))
        return b

    ys = mags(n)
    xs = mags(n)
    # a quarter of the points: near-equal magnitudes (|y|/|x| within [1/16, 16])
    k = n // 4
    xs[:k] = ys[:k] + ((rng.integers(-4, 5, k) << fmt.frac_bits).astype(np.uint64))
    sign = np.uint64(1 << (fmt.width - 1))
    sy = rng.integers(0, 2, n).astype(bool)
    sx = rng.integers(0, 2, n).astype(bool)
    ys = np.where(sy, ys | sign, ys)
    xs = np.where(sx, xs | sign, xs)
    ok = ((ys & ~sign) < np.uint64(fmt.mask >> 1 & ~((1 << fmt.frac_bits) - 1))) & \
         ((xs & ~sign) < np.uint64(fmt.mask >> 1 & ~((1 << fmt.frac_bits) - 1)))
    return ys[ok], xs[ok]


# --------------------------------------------------------------------------------------------
# Measurement
# --------------------------------------------------------------------------------------------

BINS = (0.5, 0.501, 0.6, 0.75, 0.9, 1.0, 1.5, 2.0, math.inf)


class Hist:
    def __init__(self, name):
        self.name = name
        self.counts = [0] * len(BINS)
        self.n = 0
        self.max = 0.0
        self.argmax = None

    def add(self, err, arg):
        self.n += 1
        for i, b in enumerate(BINS):
            if err <= b:
                self.counts[i] += 1
                break
        if err > self.max:
            self.max = err
            self.argmax = arg

    def text(self):
        out = [f"{self.name}: {self.n} points, max error {self.max:.4f} ulp"
               + (f" at {self.argmax}" if self.argmax is not None else "")]
        lo = 0.0
        for b, c in zip(BINS, self.counts):
            bar = "#" * (0 if not c else max(1, round(40 * c / max(1, self.n))))
            out.append(f"  ({lo:5.3f}, {b:5.3f}] {c:9d}  {bar}")
            lo = b
        return "\n".join(out)


def _float_of(fmt, b):
    if fmt.width == 32:
        return float(np.array([b], dtype=np.uint32).view(np.float32)[0])
    return float(np.array([b], dtype=np.uint64).view(np.float64)[0])


def _ulp_np(fmt, ref):
    """ulp of float64 reference values (array) in fmt."""
    a = np.abs(ref)
    _, e = np.frexp(a)
    e = np.maximum(e - 1, 1 - fmt.bias)
    return np.ldexp(1.0, e - fmt.frac_bits)


def measure_sincos(fmt, pts, reference, hs, hc, check_specials=True):
    P = cordic.params(fmt)
    pts = [int(p) for p in pts]
    res = [cordic.sincos(fmt, p) for p in pts]
    if reference == "double":
        x = np.array(pts, dtype=np.uint32).view(np.float32).astype(np.float64)
        sb = np.array([r[0] for r in res], dtype=np.uint32).view(np.float32).astype(np.float64)
        cb = np.array([r[1] for r in res], dtype=np.uint32).view(np.float32).astype(np.float64)
        es = np.abs(sb - np.sin(x)) / _ulp_np(fmt, np.sin(x))
        ec = np.abs(cb - np.cos(x)) / _ulp_np(fmt, np.cos(x))
        for i, p in enumerate(pts):
            hs.add(float(es[i]), hex(p))
            hc.add(float(ec[i]), hex(p))
        return
    for p, (sb, cb, _) in zip(pts, res):
        v = bits_to_fraction(fmt, p)
        rs, rc = ref_sin_cos(v)
        hs.add(ulp_error(fmt, sb, rs), hex(p))
        hc.add(ulp_error(fmt, cb, rc), hex(p))
    del P


def measure_atan2(fmt, ys, xs, reference, h):
    ys = [int(v) for v in ys]
    xs = [int(v) for v in xs]
    res = [cordic.atan2(fmt, a, b)[0] for a, b in zip(ys, xs)]
    if reference == "double":
        yv = np.array(ys, dtype=np.uint32).view(np.float32).astype(np.float64)
        xv = np.array(xs, dtype=np.uint32).view(np.float32).astype(np.float64)
        r = np.arctan2(yv, xv)
        got = np.array(res, dtype=np.uint32).view(np.float32).astype(np.float64)
        err = np.abs(got - r) / _ulp_np(fmt, r)
        for i in range(len(ys)):
            h.add(float(err[i]), f"({hex(ys[i])}, {hex(xs[i])})")
        return
    for a, b, g in zip(ys, xs, res):
        ref = ref_atan2(bits_to_fraction(fmt, a), bits_to_fraction(fmt, b))
        h.add(ulp_error(fmt, g, ref), f"({hex(a)}, {hex(b)})")


def check_special_cases(fmt):
    """Bit-exact IEEE/C99 special cases; return a list of failure strings."""
    P = cordic.params(fmt)
    w = fmt.width
    S = 1 << (w - 1)
    inf = ((1 << fmt.exp_bits) - 1) << fmt.frac_bits
    qnan = fmt.default_nan
    snan = inf | 1
    one = fmt.bias << fmt.frac_bits
    NX, NV = cordic.NX, cordic.NV
    fails = []

    def chk(name, got, want):
        if got != want:
            fails.append(f"{name}: got {tuple(hex(g) for g in got)}, want {tuple(hex(v) for v in want)}")

    for s in (0, S):
        chk(f"sin({'-' if s else '+'}0)", cordic.sin(fmt, s), (s, 0))
        chk(f"cos({'-' if s else '+'}0)", cordic.cos(fmt, s), (one, 0))
        chk("sin(inf)", cordic.sin(fmt, s | inf), (qnan, NV))
        chk("cos(inf)", cordic.cos(fmt, s | inf), (qnan, NV))
        chk("sincos(inf)", cordic.sincos(fmt, s | inf), (qnan, qnan, NV))
        chk("sin(qnan)", cordic.sin(fmt, s | qnan), (qnan, 0))
        chk("sin(snan)", cordic.sin(fmt, s | snan), (qnan, NV))
        chk("cos(snan)", cordic.cos(fmt, s | snan), (qnan, NV))
        chk("sin(min subnormal)", cordic.sin(fmt, s | 1), (s | 1, NX | cordic.UF))
        chk("sin(min subnormal) ftz", cordic.sin(fmt, s | 1, ftz=True), (s, 0))
        chk("cos(min subnormal) ftz", cordic.cos(fmt, s | 1, ftz=True), (one, 0))
    fin = one  # 1.0
    for sy in (0, S):
        for sx in (0, S):
            chk("atan2(0, 0)", cordic.atan2(fmt, sy, sx), ((sy | P.K_PI, NX) if sx else (sy, 0)))
            chk("atan2(0, fin)", cordic.atan2(fmt, sy, sx | fin), ((sy | P.K_PI, NX) if sx else (sy, 0)))
            chk("atan2(0, inf)", cordic.atan2(fmt, sy, sx | inf), ((sy | P.K_PI, NX) if sx else (sy, 0)))
            chk("atan2(fin, 0)", cordic.atan2(fmt, sy | fin, sx), (sy | P.K_PIO2, NX))
            chk("atan2(inf, 0)", cordic.atan2(fmt, sy | inf, sx), (sy | P.K_PIO2, NX))
            chk("atan2(inf, fin)", cordic.atan2(fmt, sy | inf, sx | fin), (sy | P.K_PIO2, NX))
            chk("atan2(inf, inf)", cordic.atan2(fmt, sy | inf, sx | inf),
                (sy | (P.K_3PIO4 if sx else P.K_PIO4), NX))
            chk("atan2(fin, inf)", cordic.atan2(fmt, sy | fin, sx | inf), ((sy | P.K_PI, NX) if sx else (sy, 0)))
            chk("atan2(nan, x)", cordic.atan2(fmt, sy | qnan, sx | fin), (qnan, 0))
            chk("atan2(y, nan)", cordic.atan2(fmt, sy | fin, sx | qnan), (qnan, 0))
            chk("atan2(snan, x)", cordic.atan2(fmt, sy | snan, sx | qnan), (qnan, NV))
            chk("atan2(y, snan)", cordic.atan2(fmt, sy | inf, sx | snan), (qnan, NV))
    # the constants are the correctly rounded values
    for name, val, k in (("pi", P.K_PI, Fraction(1)), ("pi/2", P.K_PIO2, Fraction(1, 2)),
                         ("pi/4", P.K_PIO4, Fraction(1, 4)), ("3pi/4", P.K_3PIO4, Fraction(3, 4))):
        ref = Fraction(_pi_r(R), 1 << R) * k
        if ulp_error(fmt, val, ref) > 0.5:
            fails.append(f"constant {name} not correctly rounded")
    return fails


def run(fmt_name="binary32", points=1_000_000, seed=1, function="all", reference=None, out=None):
    out = sys.stdout if out is None else out
    fmt = FORMATS[fmt_name]
    if reference is None:
        reference = "double" if fmt.width == 32 else "exact"
    if reference == "double" and fmt.width != 32:
        raise ValueError("the double reference is only adequate for binary32")
    rng = np.random.default_rng(seed)
    results = {}
    print(f"# CORDIC accuracy, {fmt_name}, reference {reference}, seed {seed}", file=out)
    fails = check_special_cases(fmt)
    print(f"special cases: {'all bit-exact' if not fails else 'FAILURES'}", file=out)
    for f in fails:
        print("  " + f, file=out)
    if function in ("all", "sin", "cos"):
        hs, hc = Hist(f"sin {fmt_name}"), Hist(f"cos {fmt_name}")
        extra = np.array([p for p in special_values(fmt) if _is_finite(fmt, p)] + near_pio2(fmt),
                         dtype=np.uint64)
        pts = np.concatenate([sincos_points(fmt, points, rng), extra])
        chunk = 50_000
        for i in range(0, len(pts), chunk):
            measure_sincos(fmt, pts[i:i + chunk], reference, hs, hc)
        # the hardest reduction cases (|t| minimal) are always checked with the exact reference
        hard = _hard_cases(fmt)
        measure_sincos(fmt, hard, "exact", hs, hc)
        if function in ("all", "sin"):
            print(hs.text(), file=out)
            results["sin"] = hs
        if function in ("all", "cos"):
            print(hc.text(), file=out)
            results["cos"] = hc
    if function in ("all", "atan2"):
        h = Hist(f"atan2 {fmt_name}")
        ys, xs = atan2_points(fmt, points, rng)
        chunk = 50_000
        for i in range(0, len(ys), chunk):
            measure_atan2(fmt, ys[i:i + chunk], xs[i:i + chunk], reference, h)
        print(h.text(), file=out)
        results["atan2"] = h
    return results, fails


def _is_finite(fmt, b):
    return ((int(b) >> fmt.frac_bits) & ((1 << fmt.exp_bits) - 1)) != (1 << fmt.exp_bits) - 1


def _hard_cases(fmt):
    """Known worst cases of reduction mod pi/2 and their neighbours (both signs)."""
    if fmt.width == 32:
        cases = [(16367173, 72), (13176795, -1)]
    else:
        cases = [(6381956970095103, 797), (5261692873635770, 499)]
    out = []
    for m, e in cases:
        for d in (-1, 0, 1):
            v = Fraction(m + d) * Fraction(2) ** e
            mm, ee = m + d, e
            be = ee + fmt.frac_bits + fmt.bias
            b = (be << fmt.frac_bits) | (mm & ((1 << fmt.frac_bits) - 1))
            del v
            out += [b, b | (1 << (fmt.width - 1))]
    return np.array(out, dtype=np.uint64)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m golden.cordic_accuracy", description=__doc__.splitlines()[0])
    ap.add_argument("--format", default="binary32", choices=sorted(FORMATS))
    ap.add_argument("--points", type=int, default=None,
                    help="random points per function (default 10**6 for binary32, 10**5 for binary64)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--function", default="all", choices=["all", "sin", "cos", "atan2"])
    ap.add_argument("--reference", default=None, choices=["double", "exact"])
    args = ap.parse_args(argv)
    if args.points is not None and args.points < 1:
        print("error: --points must be positive", file=sys.stderr)
        return 2
    if args.reference == "double" and args.format != "binary32":
        print("error: the double reference is only adequate for binary32", file=sys.stderr)
        return 2
    points = args.points or (1_000_000 if args.format == "binary32" else 100_000)
    results, fails = run(args.format, points, args.seed, args.function, args.reference)
    bound = 1.0 if args.format == "binary32" else 2.0
    worst = max((h.max for h in results.values()), default=0.0)
    ok = not fails and worst <= bound
    print(f"{'PASS' if ok else 'FAIL'}: max {worst:.4f} ulp (bound {bound} ulp)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
