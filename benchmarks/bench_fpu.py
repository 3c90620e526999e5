"""Throughput of the RTL engines of ``microasm vectors`` (rtl/fpu/engines.py), per unit.

    python benchmarks/bench_fpu.py [--cases N] [--amaranth-cases M] [--only f32_add,...]

For each function: the verilator engine on N cases (default 200 000; one process run streaming
every row, text I/O included; the one-time builds are excluded by a warm-up call) and the
Amaranth simulator on M cases (default 300).  Prints cases per second.
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from golden import stimulus  # noqa: E402
from rtl import isa  # noqa: E402
from rtl.fpu import engines  # noqa: E402

DEFAULT = ["f32_add", "f32_mul", "f32_div", "f32_sqrt", "f32_lt", "f32_to_i32", "f32_abs",
           "f64_add", "f64_mul", "f64_div", "f64_sqrt", "f64_le_quiet", "f64_to_f32", "f64_neg"]


def measure(engine, function, n, seed=1):
    info = engines.FUNCTIONS[function]
    fmt = isa.FORMATS[info.build]
    ops = stimulus.operands(fmt, n, info.arity, seed=seed)
    run = engines.ENGINES[engine]
    run(function, fmt, isa.RoundingMode.RNE, False, ops[:10])       # warm-up: build, elaborate
    t = time.perf_counter()
    run(function, fmt, isa.RoundingMode.RNE, False, ops)
    return n / (time.perf_counter() - t)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=200_000)
    ap.add_argument("--amaranth-cases", type=int, default=300)
    ap.add_argument("--only", default="")
    args = ap.parse_args(argv)
    names = [s for s in args.only.split(",") if s] or DEFAULT
    for name in names:
        if name not in engines.FUNCTIONS:
            print(f"bench_fpu: unknown function {name!r}", file=sys.stderr)
            return 2
    print(f"{'function':<14} {'verilator cases/s':>18} {'amaranth cases/s':>17}")
    for name in names:
        v = measure("verilator", name, args.cases)
        a = measure("amaranth", name, args.amaranth_cases) if args.amaranth_cases else float("nan")
        print(f"{name:<14} {v:>18,.0f} {a:>17,.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
