"""The robot kernels: operation counts, scheduled cycles against the lower bounds, the goals of
issue 6, and (optionally) a check that the ISS reproduces the graph evaluation bit for bit.

    python benchmarks/bench_kernels.py [--robots puma560,stanford] [--format binary32] [--run N]
                                       [--json sim_out/bench_kernels.json]

Goals checked (PUMA 560): operation counts at or below the RAP paper's Table 1 for the kinematics
and the accumulation (and the dynamics terms, reported); rnea <= 300 mul and <= 250 add; scheduled
cycles within 1.2x of the lower bound max(operations per unit incl. memory transfers, critical path)
(and of the tighter bound that includes release times); the per-period work (fk + jacobian +
controller + le_accumulate) under 2,000 cycles.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from golden.robots import load_robot  # noqa: E402
from microasm.kernels.cli import PER_PERIOD, controller_split  # noqa: E402
from microasm.kernels.kernels import KERNELS, TABLE1, compile_kernel, sample_inputs  # noqa: E402
from microasm.kernels.runner import assemble, expected_bits, run_compiled  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="puma560,stanford")
    ap.add_argument("--format", default="binary32", choices=("binary32", "binary64"))
    ap.add_argument("--run", type=int, default=1, metavar="N", help="ISS runs per kernel (0: compile only)")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    results = {}
    ok = True
    for rname in args.robots.split(","):
        robot = load_robot(rname)
        rows = {}
        print(f"== {robot.name} ({args.format})")
        print(f"{'kernel':<16}{'mul':>6}{'add':>6}{'div':>5}{'sqrt':>5}{'sc':>4}{'at2':>4}{'cycles':>8}{'bound':>7}"
              f"{'ratio':>7}{'rel.bd':>7}{'ratio':>7}{'spill':>6}{'compile s':>10}{'iss':>6}")
        for name in KERNELS:
            t0 = time.perf_counter()
            ck = compile_kernel(name, robot, args.format)
            tc = time.perf_counter() - t0
            exact = "-"
            if args.run:
                img = assemble(ck)
                rng = np.random.default_rng(1)
                exact = "ok"
                for _ in range(args.run):
                    v = sample_inputs(name, robot, rng)
                    outs, res = run_compiled(ck, v, image=img)
                    exp = expected_bits(ck, v)
                    if res.cycles != ck.cycles or any(list(outs[k]) != list(exp[k]) for k in outs):
                        exact = "FAIL"
                        ok = False
            c = ck.counts
            rel = ck.stats["lower_bound_release"]
            rows[name] = dict(c, cycles=ck.cycles, lower_bound=ck.lower_bound, lower_bound_release=rel,
                              ratio=ck.cycles / ck.lower_bound, ratio_release=ck.cycles / rel,
                              spill_stores=ck.stats["spill_stores"], compile_s=tc, iss=exact)
            print(f"{name:<16}{c['mul']:>6}{c['add']:>6}{c['div']:>5}{c['sqrt']:>5}{c['sincos']:>4}{c['atan2']:>4}"
                  f"{ck.cycles:>8}{ck.lower_bound:>7}{ck.cycles / ck.lower_bound:>7.3f}{rel:>7}"
                  f"{ck.cycles / rel:>7.3f}{ck.stats['spill_stores']:>6}{tc:>10.2f}{exact:>6}")
        period = sum(rows[k]["cycles"] for k in PER_PERIOD)
        print(f"per-period work ({' + '.join(PER_PERIOD)}): {period} cycles "
              f"({'meets' if period < 2000 else 'misses'} the 2,000-cycle goal)")
        if rname == "puma560":
            law = controller_split(robot)["control_law"]
            for term, kernel in (("kinematics", "kinematics"), ("dynamics_terms", "le_terms"),
                                 ("accumulation", "le_accumulate"), ("controller", "control law")):
                t = TABLE1[term]
                r = law if kernel == "control law" else rows[kernel]
                verdict = "at or below" if r["mul"] <= t["mul"] and r["add"] <= t["add"] else "ABOVE"
                print(f"Table 1 {term:<15} paper {t['mul']:>5} mul {t['add']:>5} add; {kernel:<14} "
                      f"{r['mul']:>5} mul {r['add']:>5} add: {verdict}")
            r = rows["rnea"]
            print(f"rnea {r['mul']} mul, {r['add']} add (goal <= 300 / <= 250): "
                  f"{'met' if r['mul'] <= 300 and r['add'] <= 250 else 'MISSED'}")
        worst = max(rows.items(), key=lambda kv: kv[1]["ratio"])
        worst_rel = max(rows.items(), key=lambda kv: kv[1]["ratio_release"])
        print(f"worst cycles / lower bound: {worst[0]} {worst[1]['ratio']:.3f}; "
              f"worst cycles / release-time bound: {worst_rel[0]} {worst_rel[1]['ratio_release']:.3f}")
        results[rname] = {"kernels": rows, "per_period_cycles": period}
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
