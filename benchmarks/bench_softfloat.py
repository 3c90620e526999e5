"""Throughput of the golden floating-point models: scalar (golden.softfloat) and vectorised
(golden.softfloat_vec), in operations per second.

    python benchmarks/bench_softfloat.py [--n N] [--formats binary32,binary64]

Operands: random finite values with exponents spread over +-2**40 plus 5 % subnormals, zeros,
infinities and NaNs (a mix like the robot kernels see, with the slow paths represented).  The
rounding mode cycles through all four modes.  The issue's target is >= 200,000 binary32 scalar
operations per second.
"""

import argparse
import random
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from golden import softfloat as sf  # noqa: E402
from golden import softfloat_vec as sv  # noqa: E402
from rtl.isa import FORMATS, RoundingMode  # noqa: E402

TARGET = 200_000


def operands(fmt, n, seed):
    rng = random.Random(seed)
    F = fmt.frac_bits
    out = []
    for _ in range(n):
        k = rng.random()
        sign = rng.getrandbits(1) << (fmt.width - 1)
        if k < 0.03:
            out.append(sign | rng.getrandbits(F))                       # subnormal
        elif k < 0.05:
            out.append(sign | rng.choice([0, fmt.default_nan, ((1 << fmt.exp_bits) - 1) << F]))
        else:
            e = fmt.bias + rng.randint(-40, 40)
            out.append(sign | (e << F) | rng.getrandbits(F))
    return out


def scalar_ops(fmt):
    R = list(RoundingMode)
    return {
        "add": lambda a, b, i: sf.add(fmt, a, b, R[i & 3]),
        "sub": lambda a, b, i: sf.sub(fmt, a, b, R[i & 3]),
        "mul": lambda a, b, i: sf.mul(fmt, a, b, R[i & 3]),
        "div": lambda a, b, i: sf.div(fmt, a, b, R[i & 3]),
        "sqrt": lambda a, b, i: sf.sqrt(fmt, a & (fmt.sign_bit - 1), R[i & 3]),
        "lt": lambda a, b, i: sf.lt(fmt, a, b),
        "min": lambda a, b, i: sf.minimum_number(fmt, a, b),
        "to_i32": lambda a, b, i: sf.to_i32(fmt, a, R[i & 3]),
        "from_i32": lambda a, b, i: sf.from_i32(fmt, b & 0xFFFFFFFF, R[i & 3]),
    }


def direct_ops(fmt):
    """The per-format functions without the format dispatch (what a hot loop can bind)."""
    o = sf.ops(fmt)
    return {"add": o.add, "mul": o.mul}


def vector_ops(fmt):
    return {
        "add": lambda a, b: sv.vadd(fmt, a, b, RoundingMode.RNE),
        "sub": lambda a, b: sv.vsub(fmt, a, b, RoundingMode.RDN),
        "mul": lambda a, b: sv.vmul(fmt, a, b, RoundingMode.RNE),
        "div": lambda a, b: sv.vdiv(fmt, a, b, RoundingMode.RNE),
        "sqrt": lambda a, b: sv.vsqrt(fmt, a & np.uint64(fmt.sign_bit - 1), RoundingMode.RNE),
        "lt": lambda a, b: sv.vlt(fmt, a, b),
        "min": lambda a, b: sv.vminimum_number(fmt, a, b),
        "to_i32": lambda a, b: sv.vto_i32(fmt, a, RoundingMode.RTZ),
        "from_i32": lambda a, b: sv.vfrom_i32(fmt, b & np.uint64(0xFFFFFFFF), RoundingMode.RNE),
    }


def best_of(fn, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=50_000, help="scalar operations per measurement")
    ap.add_argument("--vn", type=int, default=200_000, help="vector length")
    ap.add_argument("--formats", default="binary32,binary64")
    args = ap.parse_args(argv)
    worst32 = None
    for name in args.formats.split(","):
        fmt = FORMATS[name]
        a = operands(fmt, args.n, 1)
        b = operands(fmt, args.n, 2)
        idx = list(range(args.n))
        print(f"{name} scalar (golden.softfloat, format dispatch + all rounding modes):")
        for op, fn in scalar_ops(fmt).items():
            def run(fn=fn, a=a, b=b, idx=idx):
                for x, y, i in zip(a, b, idx):
                    fn(x, y, i)
            # the lambda wrapper costs about 0.1 us; it is included (as for a real caller)
            rate = args.n / best_of(run)
            if name == "binary32":
                worst32 = rate if worst32 is None else min(worst32, rate)
            print(f"  {op:9s} {rate:12,.0f} ops/s")
        for op, fn in direct_ops(fmt).items():
            def run(fn=fn, a=a, b=b):
                for x, y in zip(a, b):
                    fn(x, y, 0)
            print(f"  {op + '*':9s} {args.n / best_of(run):12,.0f} ops/s"
                  f"   (* sf.ops(fmt).{op}, RNE, no dispatch)")
        va = np.array(operands(fmt, args.vn, 3), dtype=np.uint64)
        vb = np.array(operands(fmt, args.vn, 4), dtype=np.uint64)
        print(f"{name} vectorised (golden.softfloat_vec, {args.vn:,} elements):")
        for op, fn in vector_ops(fmt).items():
            rate = args.vn / best_of(lambda fn=fn, va=va, vb=vb: fn(va, vb))
            print(f"  {op:9s} {rate:12,.0f} ops/s")
    if worst32 is not None:
        verdict = "meets" if worst32 >= TARGET else "MISSES"
        print(f"slowest binary32 scalar op: {worst32:,.0f} ops/s ({verdict} the {TARGET:,} ops/s target)")
        return 0 if worst32 >= TARGET else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
