"""Host-session speed: calls per second on each engine for a kernel-sized program (the binary32
PUMA 560 `controller` kernel, as `microasm compile controller --robot puma560`), and what one
Verilator call costs beyond the cycles RAP runs (bus transfers, the pipe round trip, Python).

    python benchmarks/bench_session.py [--calls N] [--engines iss,verilator,amaranth]
    python benchmarks/bench_session.py --program prescribed [--k 4]    # periods/s of a control program

Per engine: calls/s, wall time per call, RAP cycles per call; for the bus engines the bus cycles
per call (input writes, CSR accesses, output reads).  For Verilator, also the simulation speed on
a long run (cycles/s) and the per-call overhead = time per call - cycles per call / that speed."""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from golden.robots import load_robot  # noqa: E402
from microasm.assembler import assemble_file  # noqa: E402
from microasm.host import Session, SessionFault  # noqa: E402
from microasm.kernels.kernels import compile_kernel  # noqa: E402
from microasm.kernels.runner import assemble  # noqa: E402

DEFAULT_CALLS = {"iss": 50, "verilator": 2000, "amaranth": 3}


def kernel():
    ck = compile_kernel("controller", load_robot("puma560"), "binary32")
    img = assemble(ck)
    entry = next(n for n, s in img.symbols.items() if s.section == "text" and s.address == img.entry)
    return ck, img, entry


def inputs(ck, rng):
    q = np.array([0.1, -0.6, 0.4, 0.2, 0.5, -0.3]) + 0.01 * rng.standard_normal(6)
    Td = np.eye(4)
    Td[:3, 3] = [0.4, 0.1, 0.3]
    vals = {"q": q, "qd": 0.1 * rng.standard_normal(6), "Td": Td, "vd": np.zeros(6)}
    return {ck.inputs[k][0]: v for k, v in vals.items()}


def bench_calls(engine, ck, img, entry, n):
    rng = np.random.default_rng(1)
    outs = [sym for sym, _ in ck.outputs.values()]
    t0 = time.perf_counter()
    with Session(img, engine) as s:
        t_open = time.perf_counter() - t0
        s.write(ck.inputs["A"][0], np.full(6, 400.0))
        s.write(ck.inputs["B"][0], np.full(6, 40.0))
        batches = [inputs(ck, rng) for _ in range(n)]
        before = s.stats()
        t, c = time.perf_counter(), time.process_time()
        for b in batches:
            r = s.call(entry, inputs=b, outputs=outs)
        dt, dc = time.perf_counter() - t, time.process_time() - c
        after = s.stats()
    row = {"engine": engine, "open_s": t_open, "calls": n, "calls_per_s": n / dt, "ms_per_call": 1e3 * dt / n,
           "cycles": r.cycles, "python_cpu_ms_per_call": 1e3 * dc / n}
    if "engine_cpu_seconds" in after:
        row["engine_cpu_ms_per_call"] = 1e3 * (after["engine_cpu_seconds"] - before["engine_cpu_seconds"]) / n
    if "total_cycles" in after:
        total = after["total_cycles"] - before["total_cycles"]
        run = after["run_cycles"] - before["run_cycles"]
        row["bus_cycles_per_call"] = (total - run) / n
    return row


def bench_program(engine, controller, k, n):
    """Periods per second of a linked control program (microasm.kernels.programs), following its
    per-period protocol: write the inputs, call the entries of ``calls(i)``, read the outputs."""
    from microasm.kernels import programs
    p = programs.build(controller, load_robot("puma560"), fmt="binary32", k=k)
    rng = np.random.default_rng(2)
    with Session(p.image, engine) as s:
        for sym, shape in p.params.values():
            s.write(sym, np.full(int(np.prod(shape)), 10.0))
        for name, v in p.initial_state().items():
            s.write(p.state[name][0], np.ravel(v))
        outs = [sym for sym, _ in p.outputs.values()]
        e0 = s.stats().get("engine_cpu_seconds", 0.0)
        t, c, cycles = time.perf_counter(), time.process_time(), 0
        for i in range(n):
            vals = {"q": 0.3 + 0.01 * rng.standard_normal(6), "qd": 0.1 * rng.standard_normal(6),
                    "Td": np.eye(4), "vd": np.zeros(6), "xdd_ff": np.zeros(6), "F": np.zeros(6)}
            inputs = {sym: np.ravel(vals[name]) for name, (sym, _) in p.inputs.items()}
            roles = p.calls(i)
            for j, role in enumerate(roles):
                r = s.call(p.entries[role], inputs=inputs if j == 0 else None,
                           outputs=outs if j == len(roles) - 1 else ())
                cycles += r.cycles
        dt, dc = time.perf_counter() - t, time.process_time() - c
        de = s.stats().get("engine_cpu_seconds", 0.0) - e0
    print(f"{engine:>10}: {controller} k={k}: {n / dt:9.1f} periods/s  {1e3 * dt / n:8.3f} ms/period  "
          f"{cycles / n:.0f} cycles/period on average ({n} periods)")
    print(f"{'':>10}  CPU per period: Python {1e3 * dc / n:.3f} ms, harness {1e3 * de / n:.3f} ms "
          f"-> {n / (dc + de):.0f} periods per CPU-second")


def verilator_speed(cycles=2_000_000):
    """Cycles per wall-clock and per CPU second of the interactive harness on one long run (a loop
    stopped by CYCLE_LIMIT)."""
    img = assemble_file(ROOT / "tests" / "asm" / "host_state.uasm")
    with Session(img, "verilator") as s:
        c0 = s.stats()["engine_cpu_seconds"]
        t = time.perf_counter()
        try:
            s.call("spin", cycle_limit=cycles)
        except SessionFault as f:
            assert f.cycles == cycles
        wall = time.perf_counter() - t
        return cycles / wall, cycles / (s.stats()["engine_cpu_seconds"] - c0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=None, help="calls per engine (default: per engine)")
    ap.add_argument("--engines", default="iss,verilator,amaranth")
    ap.add_argument("--program", choices=("prescribed", "force", "seraji"), default=None,
                    help="measure periods/s of this control program instead of calls/s of the kernel")
    ap.add_argument("--k", type=int, default=4, help="LE-term refresh interval of --program")
    args = ap.parse_args(argv)
    if args.program:
        for engine in args.engines.split(","):
            bench_program(engine, args.program, args.k, args.calls or DEFAULT_CALLS[engine])
        return None
    ck, img, entry = kernel()
    print(f"program: controller kernel, puma560, binary32: {len(img.ucode)} microinstructions, "
          f"{ck.cycles} cycles; inputs {', '.join(ck.inputs)}; outputs {', '.join(ck.outputs)}")
    rows = []
    for engine in args.engines.split(","):
        row = bench_calls(engine, ck, img, entry, args.calls or DEFAULT_CALLS[engine])
        rows.append(row)
        extra = f", {row['bus_cycles_per_call']:.0f} bus cycles/call" if "bus_cycles_per_call" in row else ""
        print(f"{engine:>10}: {row['calls_per_s']:9.1f} calls/s  {row['ms_per_call']:8.3f} ms/call  "
              f"{row['cycles']} cycles/call{extra}  (open {row['open_s']:.2f} s, {row['calls']} calls)")
        cpu = f"Python {row['python_cpu_ms_per_call']:.3f} ms"
        if "engine_cpu_ms_per_call" in row:
            cpu += f", harness {row['engine_cpu_ms_per_call']:.3f} ms"
        print(f"{'':>10}  CPU per call: {cpu}")
        if engine == "verilator":
            wall, cpu_rate = verilator_speed()
            sim_ms = 1e3 * row["cycles"] / cpu_rate
            print(f"{'':>10}  long run: {wall / 1e6:.3f} M cycles/s wall, {cpu_rate / 1e6:.3f} M per CPU-second "
                  f"-> {sim_ms:.3f} ms of harness CPU per call for the cycles, "
                  f"{row['engine_cpu_ms_per_call'] - sim_ms:.3f} ms for the bus transfers and the protocol")
    return rows


if __name__ == "__main__":
    main()
