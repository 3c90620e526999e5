"""Closed-loop speed: periods per second on each engine, for the controller alone and for the whole
loop (controller + plant + bookkeeping), side by side on one machine.

    python benchmarks/bench_loop.py [--engines reference,float64,iss,verilator] [--controller prescribed]
                                    [--robot puma560] [--periods 200] [--repeat 5] [--json sim_out/bench_loop.json]

"controller" times one period of RAP's work as the host sees it (write the sensors, call the entries,
read the torque) on the engine, at sampled arm states of a step response; "loop" times
``microasm.loop.run`` end to end (the plant integrates 4 RK4 steps per period).  Each is given per
wall-clock second and per CPU second, where the CPU time counts this process *and* the Verilator
harness's own process (the harness reports its CPU time over the bus protocol).  On a shared machine
the wall-clock rates fall with the load (the engines wait for a core); the CPU rates do not.
Goals for a binary32 PUMA 560 controller period (issue 9): reference >= 2,000/s, ISS >= 300/s,
Verilator >= 500/s; the verdict is printed for both clocks, on the median of ``--repeat`` samples of
the controller rate (each ``--periods`` periods on one session; min-max printed beside it).  The
machine's load average is printed with the figures.
"""

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from golden import robot as ref  # noqa: E402
from microasm.loop import LoopConfig, run  # noqa: E402
from microasm.loop.config import load, start_pose  # noqa: E402
from microasm.loop.controllers import Sense, make_controller  # noqa: E402
from microasm.loop.run import engine_cpu  # noqa: E402

GOALS = {"reference": 2000.0, "iss": 300.0, "verilator": 500.0}


def controller_rate(cfg, periods, repeat=1):
    """(wall, CPU) periods per second of the controller alone (CPU: this process + the engine's),
    each a list of ``repeat`` samples of ``periods`` periods on one session."""
    robot = load(cfg)
    q0 = start_pose(cfg, robot)
    T0 = ref.fk(robot, q0)["T"]
    rows = list(robot.task)
    ctrl = make_controller(cfg, robot, rows, q0, T0[:3, :3])
    rng = np.random.default_rng(0)
    senses = [Sense(0.0, q0 + rng.normal(0, 0.01, robot.n), rng.normal(0, 0.1, robot.n), T0, np.zeros(6),
                    np.zeros(6), np.zeros(6)) for _ in range(periods)]
    walls, cpus = [], []
    try:
        for n in range(3):                            # warm up: the ISS compiles its trace on the 2nd call
            ctrl.period(n, senses[n])
        for _ in range(repeat):
            e = engine_cpu(ctrl)
            t, c = time.perf_counter(), time.process_time()
            for n, s in enumerate(senses):
                ctrl.period(n, s)
            wall, cpu = time.perf_counter() - t, time.process_time() - c + engine_cpu(ctrl) - e
            walls.append(periods / wall)
            cpus.append(periods / cpu)
        return walls, cpus
    finally:
        if hasattr(ctrl, "close"):
            ctrl.close()


def _spread(rates):
    """"median [min-max]" of a list of rates."""
    if len(rates) == 1:
        return f"{rates[0]:8.1f}"
    return f"{statistics.median(rates):8.1f} [{min(rates):.0f}-{max(rates):.0f}]"


def _verdict(goal, wall, cpu):
    if goal is None:
        return ""
    said = lambda rate: "met" if rate >= goal else "NOT met"          # noqa: E731
    return f"  goal {goal:.0f}/s: {said(wall)} (wall), {said(cpu)} (CPU)"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engines", default="reference,float64,iss,verilator")
    ap.add_argument("--controller", default="prescribed", choices=("prescribed", "force", "seraji"))
    ap.add_argument("--robot", default="puma560")
    ap.add_argument("--format", default="binary32", choices=("binary32", "binary64"))
    ap.add_argument("--k", type=int, default=1)
    ap.add_argument("--periods", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=5,
                    help="samples of the controller rate (the median is judged; min-max shown)")
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args(argv)
    load = os.getloadavg()
    print(f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on {os.cpu_count()} cores", flush=True)
    out = {"load_average": load}
    for engine in args.engines.split(","):
        cfg = LoopConfig(robot=args.robot, controller=args.controller, engine=engine, fmt=args.format, k=args.k,
                         trajectory="circle" if args.controller == "seraji" else "step")
        walls, cpus = controller_rate(cfg, args.periods, args.repeat)
        c_wall, c_cpu = statistics.median(walls), statistics.median(cpus)
        cfg.duration = args.periods * cfg.period
        res = run(cfg, progress=False)
        s = res.summary
        goal = GOALS.get(engine)
        out[engine] = {"controller_per_s": c_wall, "controller_per_cpu_s": c_cpu,
                       "controller_per_s_samples": walls, "controller_per_cpu_s_samples": cpus,
                       "loop_per_s": s["periods_per_second"], "loop_per_cpu_s": s["periods_per_cpu_second"],
                       "goal": goal, "cycles": s["cycles_worst"]}
        print(f"{engine:<10} controller {_spread(walls)}/s wall {_spread(cpus)}/s CPU   "
              f"loop {s['periods_per_second']:7.1f}/s wall {s['periods_per_cpu_second']:7.1f}/s CPU   "
              f"cycles {s['cycles_worst']}"
              + _verdict(goal, c_wall, c_cpu), flush=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
