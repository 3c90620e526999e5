"""Simulation speed of the RAP core on both engines.

    python benchmarks/bench_core.py [--repeat N] [--amaranth] [--untraced] [PROGRAM.uasm ...]

Runs kernel-sized programs (default: every ``examples/*.uasm``) on the Verilator engine, each
``--repeat`` times in one harness launch, and prints simulated cycles per second: ``total`` counts
every clock cycle of the harness (bus transfers of microcode, data and results included, which
cost the same per cycle) per CPU second of the harness, ``run`` only the cycles between START
and done per CPU second spent in them; ``wall`` is the total wall-clock rate (lower on a shared
machine).  ``--amaranth`` also
times one run of each program on the Amaranth simulator.  ``--untraced`` also builds the same model
without ``--trace`` (the project's model is built with it and traces only when asked) and prints
the run-rate ratio traced/untraced, the cost of tracing support in untraced runs.  The first Verilator run of a design
builds it (cached by content, see rtl/sim/verilator.py); build time is not included.
"""

import argparse
import contextlib
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from golden import iss  # noqa: E402
from microasm import engines  # noqa: E402
from microasm.assembler import assemble_file  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("programs", nargs="*", type=Path)
    ap.add_argument("--repeat", type=int, default=200)
    ap.add_argument("--amaranth", action="store_true")
    ap.add_argument("--untraced", action="store_true")
    args = ap.parse_args(argv)
    paths = args.programs or sorted((ROOT / "examples").glob("*.uasm"))
    images = [(p, assemble_file(p)) for p in paths]
    for config in {(img.format, img.ucode_depth, img.dmem_depth) for _, img in images}:
        engines.verilator_executable(*config)     # build (or fetch from the cache) outside the timing
        if args.untraced:
            with _untraced():
                engines.verilator_executable(*config)
    print(f"{'program':<16} {'cycles':>7} {'verilator run c/s':>18} {'verilator total c/s':>20} {'wall c/s':>10}"
          + (f" {'untraced run c/s':>17} {'ratio':>6}" if args.untraced else "")
          + (f" {'amaranth c/s':>13}" if args.amaranth else ""))
    for p, img in images:
        ref = iss.run(img)
        stats = {}
        t0 = time.perf_counter()
        outs = engines.run_batch([img] * args.repeat, stats=stats)
        wall = time.perf_counter() - t0
        assert all(o.state() == ref.state() for o in outs), f"{p.name}: RTL differs from the ISS"
        rate = stats['run_cycles'] / stats['run_cpu_seconds']
        line = (f"{p.stem:<16} {ref.cycles:>7} {rate:>18,.0f} "
                f"{stats['total_cycles'] / stats['cpu_seconds']:>20,.0f} "
                f"{stats['total_cycles'] / stats['seconds']:>10,.0f}")
        if args.untraced:
            st = {}
            with _untraced():
                outs = engines.run_batch([img] * args.repeat, stats=st)
            assert all(o.state() == ref.state() for o in outs)
            plain = st['run_cycles'] / st['run_cpu_seconds']
            line += f" {plain:>17,.0f} {rate / plain:>6.2f}"
        if args.amaranth:
            st = {}
            out = engines.run_batch_amaranth([img], stats=st)[0]
            assert out.state() == ref.state()
            line += f" {st['total_cycles'] / st['seconds']:>13,.0f}"
        print(line + f"   (wall {wall:.2f} s for {args.repeat} runs)")
    return 0


@contextlib.contextmanager
def _untraced():
    """Build and run the model without ``--trace`` (for the comparison only)."""
    saved = engines.VERILATOR_FLAGS
    engines.VERILATOR_FLAGS = tuple(f for f in saved if f != "--trace")
    try:
        yield
    finally:
        engines.VERILATOR_FLAGS = saved


if __name__ == "__main__":
    sys.exit(main())
