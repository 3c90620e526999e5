"""Throughput of the CORDIC golden model and of the Verilator-simulated RTL unit.

    python -m benchmarks.bench_cordic [--format binary32|binary64|both] [--n N] [--no-verilator]

Golden: scalar calls per second of golden.cordic.sin/cos/sincos/atan2 (vsin etc. loop over
them, so the same figure applies).  Verilator: cases per second streamed through the unit by
rtl.sim.verilator.run_stream (one operation per cycle, all four functions mixed; the build,
cached after the first run, is not counted).
"""

import argparse
import random
import sys
import time

from golden import cordic as g
from rtl import isa


def bench_golden(fmt, n, seed=1):
    from tests.test_cordic_rtl import case_list
    cases = case_list(fmt, n, seed, ops=[isa.XOp.SIN])
    res = {}
    for name, fn in (("sin", lambda c: g.sin(fmt, c[1])), ("cos", lambda c: g.cos(fmt, c[1])),
                     ("sincos", lambda c: g.sincos(fmt, c[1]))):
        t = time.perf_counter()
        for c in cases:
            fn(c)
        res[name] = n / (time.perf_counter() - t)
    at = case_list(fmt, n, seed, ops=[isa.XOp.ATAN2])
    t = time.perf_counter()
    for c in at:
        g.atan2(fmt, c[1], c[2])
    res["atan2"] = n / (time.perf_counter() - t)
    return res


def bench_verilator(fmt, n, seed=1):
    import numpy as np

    from tests.test_cordic_rtl import build_cordic_exe, case_list
    t = time.perf_counter()
    V, exe = build_cordic_exe(fmt)
    build = time.perf_counter() - t
    cases = case_list(fmt, n, seed)
    rows = np.array([[int(op), a, b, ftz] for op, a, b, ftz in cases], dtype=np.uint64)
    t = time.perf_counter()
    V.run_stream(exe, rows, 3)
    dt = time.perf_counter() - t
    return n / dt, build


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_cordic", description=__doc__.splitlines()[0])
    ap.add_argument("--format", default="both", choices=["binary32", "binary64", "both"])
    ap.add_argument("--n", type=int, default=20000, help="cases per measurement (default 20000)")
    ap.add_argument("--no-verilator", action="store_true")
    args = ap.parse_args(argv)
    if args.n < 1:
        print("error: --n must be positive", file=sys.stderr)
        return 2
    random.seed(0)
    fmts = [isa.BINARY32, isa.BINARY64] if args.format == "both" else [isa.FORMATS[args.format]]
    for fmt in fmts:
        r = bench_golden(fmt, args.n)
        print(f"golden {fmt.name}: " + ", ".join(f"{k} {v:,.0f}/s" for k, v in r.items()))
        if not args.no_verilator:
            rate, build = bench_verilator(fmt, max(args.n, 100_000))
            print(f"verilator {fmt.name}: {rate:,.0f} cases/s (build or cache lookup {build:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
