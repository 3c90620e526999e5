"""Verilator model work per control period, counted in machine instructions (valgrind's cachegrind):
a figure that does not move with the load of a shared machine, so model variants can be compared
side by side where wall-clock and even CPU-second rates scatter by 20 % and more.

    python benchmarks/bench_verilator_work.py [--periods 150] [--k 1] [--exe "OTHER_HARNESS [ARGS]" ...]

It records the host-bus command stream of ``--periods`` binary32 PUMA 560 controller periods (the
session of ``bench_loop.py``'s controller rate: sensors written, entries called, torques read), then
replays that stream into this tree's Verilator harness (``microasm.host.host_command``) and into
every ``--exe`` (the command line of another model variant's interactive harness with the same bus,
e.g. "PATH --host"), under cachegrind.  Printed per
executable: instructions per period and per simulated cycle, and whether its answers equal the
first executable's (bit for bit; they must, for a variant of the same design).  Needs valgrind."""

import argparse
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import microasm.host as host  # noqa: E402
from golden import robot as ref  # noqa: E402
from microasm.loop import LoopConfig  # noqa: E402
from microasm.loop.config import load, start_pose  # noqa: E402
from microasm.loop.controllers import Sense, make_controller  # noqa: E402


def record(periods, k, tmp):
    """Run the controller through a wrapper that tees the harness's input; return the stream."""
    argv = host.host_command("binary32")
    stream = tmp / "commands.txt"
    wrapper = tmp / "tee_harness.sh"
    wrapper.write_text(f'#!/bin/sh\ntee "{stream}" | {shlex.join(argv)} "$@"\n')
    wrapper.chmod(0o755)
    host.host_command = lambda *a: [str(wrapper)]          # this process only
    cfg = LoopConfig(robot="puma560", controller="prescribed", engine="verilator", fmt="binary32", k=k,
                     trajectory="step")
    robot = load(cfg)
    q0 = start_pose(cfg, robot)
    T0 = ref.fk(robot, q0)["T"]
    ctrl = make_controller(cfg, robot, list(robot.task), q0, T0[:3, :3])
    rng = np.random.default_rng(0)
    try:
        for n in range(periods):
            ctrl.period(n, Sense(0.0, q0 + rng.normal(0, 0.01, robot.n), rng.normal(0, 0.1, robot.n), T0,
                                 np.zeros(6), np.zeros(6), np.zeros(6)))
    finally:
        ctrl.close()
    return argv, stream


def replay(argv, stream):
    """(instructions, answers without the statistics lines, simulated cycles) of one replay."""
    with open(stream) as fin:
        proc = subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=no", "--cachegrind-out-file=/dev/null",
                               *argv], stdin=fin, capture_output=True, text=True)
    m = re.search(r"I\s+refs:\s+([\d,]+)", proc.stderr)
    if proc.returncode != 0 or not m:
        sys.exit(f"bench_verilator_work: the replay into {shlex.join(argv)} failed:\n{proc.stderr[-2000:]}")
    answers = [ln for ln in proc.stdout.splitlines() if not ln.startswith("s ")]
    stats = [ln for ln in proc.stdout.splitlines() if ln.startswith("s ")]
    cycles = int(stats[-1].split()[1], 16) if stats else 0
    return int(m.group(1).replace(",", "")), answers, cycles


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=150)
    ap.add_argument("--k", type=int, default=1)
    ap.add_argument("--exe", action="append", default=[], help="another harness's command line to compare (repeatable)")
    args = ap.parse_args(argv)
    if shutil.which("valgrind") is None:
        ap.error("valgrind is not installed (Debian package valgrind)")
    with tempfile.TemporaryDirectory() as tmp:
        argv, stream = record(args.periods, args.k, Path(tmp))
        lines = [ln for ln in stream.read_text().splitlines() if ln != "q"]
        stream.write_text("\n".join(lines + ["s", "q"]) + "\n")      # end with the cycle count
        first = None
        for cmd in [argv, *map(shlex.split, args.exe)]:
            instr, answers, cycles = replay(cmd, stream)
            same = "reference" if first is None else ("identical answers" if answers == first else
                                                      "ANSWERS DIFFER")
            first = answers if first is None else first
            print(f"{instr / args.periods / 1e6:8.2f} M instructions per period  "
                  f"{instr / max(cycles, 1):8.0f} per cycle  ({cycles / args.periods:.0f} cycles per period)  "
                  f"{same}  {shlex.join([os.path.relpath(cmd[0]), *cmd[1:]])}", flush=True)


if __name__ == "__main__":
    main()
