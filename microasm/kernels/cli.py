"""``microasm robots``, ``microasm compile``, ``microasm eval`` and ``microasm report``."""

import json
import sys
from pathlib import Path

import numpy as np

from rtl import isa

from .. import options
from ..errors import UsageError
from ..options import PROGRAM_ENGINES

__all__ = ["register", "report_data", "controller_split"]

ENGINES = ("reference",) + PROGRAM_ENGINES
DEFAULT_CLOCK_MHZ = 50.0
REPORT_KERNELS = ("fk", "jacobian", "kinematics", "cartesian_error", "controller", "rnea", "le_terms",
                  "le_accumulate", "force_loop", "seraji")
# what the control program runs every period: the controller kernel computes the kinematics (fk, the
# Jacobian and J q') itself, so fk and jacobian are not counted again
PER_PERIOD = ("controller", "le_accumulate")


def register(sub):
    from .kernels import KERNELS
    names = ", ".join(KERNELS)
    p = sub.add_parser("robots", help="list the built-in robot descriptions",
                       description="List the built-in robots (name, joints, description).")
    options.add_json(p, "print a JSON array instead of text")
    p.set_defaults(handler=cmd_robots)

    p = sub.add_parser("compile", help="compile a robot kernel or a linked program to .uasm",
                       description=f"Trace KERNEL ({names}) for a robot, schedule it and write RAP assembly. "
                                   "KERNEL+KERNEL+... links several kernels into one program (one entry point "
                                   "per kernel, one data layout: outputs and inputs of the same name share a "
                                   "symbol); --program writes a control program (prescribed, force, seraji). "
                                   "A compile that takes more than a few seconds reports its progress on "
                                   "standard error.")
    p.add_argument("kernel", metavar="KERNEL", nargs="?",
                   help=f"the kernel ({names}), or KERNEL+KERNEL+... for a linked program")
    p.add_argument("--program", metavar="CONTROLLER",
                   help="a linked control program: prescribed, force or seraji (see docs/kernels.md)")
    options.add_robot(p)
    options.add_output(p, "OUT.uasm", "the assembly file to write")
    options.add_format(p)
    p.add_argument("--registers", type=_regs, default=isa.NUM_FREGS, metavar="N",
                   help=f"f-registers the allocator may use (3..{isa.NUM_FREGS}; default all)")
    p.add_argument("--with", dest="optional", action="append", default=None, metavar="INPUT",
                   help="compile in an optional input (repeatable; default: none, seraji: J and the state)")
    p.set_defaults(handler=cmd_compile)

    p = sub.add_parser("eval", help="evaluate a robot kernel",
                       description="Evaluate KERNEL on the inputs of a JSON file (an object of named arrays of "
                                   "numbers) with the float64 reference, or compiled and run on the ISS, the "
                                   "Amaranth simulator or Verilator. Prints each output as text, or one JSON "
                                   "object of named arrays with --json ('cycles' added for the engines that run "
                                   "the program). " + options.EXIT_STATUS_HELP + ".")
    p.add_argument("kernel", metavar="KERNEL", help=f"the kernel: {names}")
    options.add_robot(p)
    p.add_argument("--inputs", required=True, metavar="IN.json",
                   help="a JSON object: input name -> number or (nested) array of numbers")
    options.add_engine(p, ENGINES, "reference")
    options.add_format(p, help="number format of the compiled kernel (not used by reference)")
    options.add_json(p, "print one compact JSON object (one line) instead of text")
    p.set_defaults(handler=cmd_eval)

    p = sub.add_parser("report", help="operation counts and cycles of every kernel",
                       description="Compile every kernel for a robot and print operation counts, scheduled "
                                   "cycles, the lower bound and the time at a clock, beside the RAP paper's "
                                   "Table 1.")
    options.add_robot(p)
    p.add_argument("--clock-mhz", type=_clock, default=DEFAULT_CLOCK_MHZ, metavar="F",
                   help=f"clock frequency for the times (default {DEFAULT_CLOCK_MHZ:g})")
    options.add_format(p)
    options.add_json(p, "print one JSON object instead of the tables")
    p.set_defaults(handler=cmd_report)


def _regs(text):
    try:
        v = int(text, 0)
    except ValueError:
        raise UsageError(f"--registers: not an integer: {text!r}") from None
    from .compile import MIN_REGS
    if not MIN_REGS <= v <= isa.NUM_FREGS:
        raise UsageError(f"--registers must be between {MIN_REGS} and {isa.NUM_FREGS}, not {v}")
    return v


def _clock(text):
    try:
        v = float(text)
    except ValueError:
        raise UsageError(f"--clock-mhz: not a number: {text!r}") from None
    if not v > 0 or v == float("inf"):
        raise UsageError(f"--clock-mhz must be a positive number, not {text}")
    return v


def _robot(spec):
    from golden.robots import RobotError, load_robot
    try:
        return load_robot(spec)
    except RobotError as e:
        raise UsageError(str(e)) from None


def _kernel(name):
    from .kernels import KERNELS
    if name not in KERNELS:
        raise UsageError(f"unknown kernel '{name}' (known: {', '.join(KERNELS)})")
    return KERNELS[name]


def cmd_robots(args):
    from golden.robots import builtin_robots, load_robot
    rows = []
    for name in builtin_robots():
        r = load_robot(name)
        rows.append({"name": name, "title": r.name, "joints": r.n,
                     "types": "".join("R" if link.revolute else "P" for link in r.links),
                     "description": r.description})
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    for row in rows:
        print(f"{row['name']:<10} {row['joints']} joints ({row['types']})  {row['title']}: {row['description']}")
    return 0


class Progress:
    """Progress of a long compile on stderr: each scheduling strategy once the compile has run
    for ``quiet`` seconds, and a line every ``beat`` seconds while one runs (short compiles say
    nothing)."""

    def __init__(self, what, quiet=2.0, beat=15.0, out=None):
        import threading
        import time
        self.what, self.quiet, self.beat, self.out = what, quiet, beat, out
        self.clock = time.monotonic
        self.t0 = self.clock()
        self.stage = "tracing"
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._beats, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        self.thread.join()

    def _say(self, text):
        print(f"microasm: compile {self.what}: {text} ({self.clock() - self.t0:.0f} s)",
              file=self.out or sys.stderr, flush=True)

    def _beats(self):
        while not self.done.wait(self.beat):
            self._say(f"{self.stage}, still running")

    def kernel(self, what):
        """The same reporter for the next kernel of a multi-kernel command (report)."""
        self.what, self.stage, self.t0 = what, "tracing", self.clock()
        return self

    def __call__(self, k, n, strategy, instructions):
        if instructions is None:
            self.stage = f"scheduling with strategy {k}/{n} ({strategy})"
        elif self.clock() - self.t0 >= self.quiet:
            self._say(f"strategy {k}/{n} ({strategy}): {instructions} instructions")


def _compile(kernel, robot, fmt, optional=None, nregs=isa.NUM_FREGS, progress=None):
    from .compile import CompileError
    from .kernels import compile_kernel
    try:
        return compile_kernel(kernel, robot, fmt, optional=optional, nregs=nregs, progress=progress)
    except (CompileError, ValueError) as e:
        raise UsageError(f"compile {kernel}: {e}") from None


def cmd_compile(args):
    if args.program is not None or (args.kernel and "+" in args.kernel):
        return _compile_program(args)
    if args.kernel is None:
        raise UsageError("compile: give a KERNEL (or KERNEL+KERNEL..., or --program CONTROLLER)")
    spec = _kernel(args.kernel)
    robot = _robot(args.robot)
    if args.optional is not None:
        bad = [k for k in args.optional if k not in spec.optional]
        if bad:
            raise UsageError(f"--with {bad[0]}: kernel '{args.kernel}' has no optional input {bad[0]!r}"
                             + (f" (optional: {', '.join(spec.optional)})" if spec.optional else ""))
    out = options.output_path(args.output)
    with Progress(f"{args.kernel} for {robot.name}") as progress:
        ck = _compile(args.kernel, robot, args.format, args.optional, args.registers, progress)
    try:
        out.write_text(ck.uasm)
    except OSError as e:
        raise UsageError(f"cannot write {out}: {e.strerror}") from None
    c = ck.counts
    print(f"{out}: {args.kernel} for {robot.name}, {ck.fmt}: {ck.cycles} cycles (lower bound {ck.lower_bound}); "
          f"{c['mul']} mul, {c['add']} add/sub, {c['div']} div, {c['sqrt']} sqrt, {c['sincos']} sin/cos, "
          f"{c['atan2']} atan2; inputs {', '.join(ck.inputs)}; outputs {', '.join(ck.outputs)}")
    return 0


def _compile_program(args):
    """``compile A+B+...`` and ``compile --program CONTROLLER``: one linked .uasm."""
    from .compile import CompileError
    from .programs import ProgramError, build, link_kernels, summary
    if args.program is not None and args.kernel is not None:
        raise UsageError("compile: give KERNEL+KERNEL... or --program, not both")
    if args.optional is not None or args.registers != isa.NUM_FREGS:
        raise UsageError("compile: --with and --registers apply to a single kernel, not to a linked program")
    robot = _robot(args.robot)
    out = options.output_path(args.output)
    try:
        if args.program is not None:
            linked, what = build(args.program, robot, args.format).linked, f"program {args.program}"
        else:
            linked, what = link_kernels(args.kernel.split("+"), robot, args.format), args.kernel
    except (ProgramError, CompileError) as e:
        raise UsageError(f"compile: {e}") from None
    try:
        out.write_text(linked.uasm)
    except OSError as e:
        raise UsageError(f"cannot write {out}: {e.strerror}") from None
    count = len(linked.entries)
    print(f"{args.output}: {what} for {robot.name}, {args.format}: {count} entr{'y' if count == 1 else 'ies'}")
    print("\n".join(summary(linked)))
    return 0


def _read_inputs(path):
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"cannot read {path}: it is a directory")
    if not p.is_file():
        raise UsageError(f"cannot read {path}: no such file")
    try:
        obj = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"cannot read {path}: {getattr(e, 'strerror', None) or 'not UTF-8 text'}") from None
    except json.JSONDecodeError as e:
        raise UsageError(f"{path}: invalid JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
    if not isinstance(obj, dict):
        raise UsageError(f"{path}: expected a JSON object of named arrays")
    return obj


def cmd_eval(args):
    from .kernels import input_shapes
    from .runner import InputError, check_inputs, decode, json_value, run_compiled
    spec = _kernel(args.kernel)
    robot = _robot(args.robot)
    raw = _read_inputs(args.inputs)
    shapes = input_shapes(robot, args.kernel)
    try:
        values = check_inputs(args.kernel, spec, shapes, raw, allow_matrix_gains=args.engine == "reference")
    except InputError as e:
        raise UsageError(f"{args.inputs}: {e}") from None
    if args.engine == "reference":
        from golden import robot as ref
        try:
            if args.kernel == "kinematics":
                out = {**ref.fk(robot, values["q"]), **ref.jacobian(robot, values["q"], values["qd"])}
            else:
                out = ref.evaluate(args.kernel, robot, values)
        except (KeyError, ValueError, np.linalg.LinAlgError) as e:
            raise UsageError(f"{args.kernel}: {e}") from None
        obj = {k: json_value(np.asarray(v)) for k, v in out.items()}
    else:
        optional = tuple(k for k in spec.optional if k in values)
        with Progress(f"{args.kernel} for {robot.name}") as progress:
            ck = _compile(args.kernel, robot, args.format, optional, progress=progress)
        outs, res = run_compiled(ck, values, args.engine)
        if res.halt_reason != isa.HaltReason.HALT:
            print(f"microasm: {args.kernel}: the program stopped with {res.halt_reason.name} at pc "
                  f"{res.halt_pc}, not at a HALT (exit status {options.EXIT_FAULT})", file=sys.stderr)
            return options.EXIT_FAULT
        F = isa.FORMATS[ck.fmt]
        obj = {k: json_value(decode(outs[k], F, ck.outputs[k][1])) for k in ck.outputs}
        obj["cycles"] = res.cycles
    if args.json:
        print(json.dumps(obj, separators=(",", ":")))
        return 0
    for k, v in obj.items():
        if k == "cycles":
            print(f"cycles: {v}")
        else:
            text = np.array2string(np.asarray(v, dtype=np.float64), precision=9, max_line_width=110)
            print(f"{k}:" + ("\n" + text if "\n" in text else " " + text))
    return 0


def controller_split(robot):
    """Operation counts of the controller beyond the kinematics kernel: the control law (eq. 21: x_e,
    x'_e = v_d - J q', A x_e + B x'_e, minus J' q') and the damped solve of eq. 22."""
    from .kernels import build_union
    from .trace import op_counts
    kin = op_counts(build_union([("kinematics", None)], robot))
    law = op_counts(build_union([("kinematics", None), ("controller", ("xdd", "xe", "xde", "_rhs"))], robot))
    full = op_counts(build_union([("kinematics", None), ("controller", None)], robot))
    return {"control_law": {k: law[k] - kin[k] for k in law}, "solve": {k: full[k] - law[k] for k in law}}


def report_data(robot, fmt="binary32", clock_mhz=DEFAULT_CLOCK_MHZ, kernels=REPORT_KERNELS, progress=None):
    """Per kernel: counts, cycles, lower bound; Table 1 rows; per-period totals (a dict).
    ``progress``: a :class:`Progress` for long compiles."""
    from .kernels import PAPER_CLOCK_MHZ, TABLE1
    rows = {}
    for name in kernels:
        ck = _compile(name, robot, fmt, progress=progress.kernel(f"{name} for {robot.name}") if progress else None)
        c = ck.counts
        rows[name] = {
            "mul": c["mul"], "add": c["add"], "div": c["div"], "sqrt": c["sqrt"], "sincos": c["sincos"],
            "atan2": c["atan2"], "sign": c["sign"], "transcendental": c["sincos"] + c["atan2"] + c["sqrt"],
            "cycles": ck.cycles, "lower_bound": ck.lower_bound, "bounds": ck.bounds,
            "ratio": round(ck.cycles / ck.lower_bound, 3), "time_us": round(ck.cycles / clock_mhz, 3),
            "time_us_1986_clock": round(ck.cycles / PAPER_CLOCK_MHZ, 2),
            "spill_stores": ck.stats["spill_stores"], "reloads": ck.stats["reloads"],
        }
    split = controller_split(robot)
    table = []
    for term, t in TABLE1.items():
        ours = {"mul": 0, "add": 0, "transcendental": 0, "cycles": 0}
        for k in t["kernels"]:
            if k in rows:
                for f in ours:
                    ours[f] += rows[k][f]
        entry = {"term": term, "paper_mul": t["mul"], "paper_add": t["add"],
                 "paper_transcendental": t["transcendental"], "paper_time_ms": t["time_ms"],
                 "kernels": list(t["kernels"]), "mul": ours["mul"], "add": ours["add"],
                 "transcendental": ours["transcendental"], "cycles": ours["cycles"],
                 "time_us": round(ours["cycles"] / clock_mhz, 3)}
        if term == "controller":
            # the paper's row is the control law (eq. 21) given the kinematic quantities: compare that part
            entry["kernel_mul"], entry["kernel_add"] = entry["mul"], entry["add"]
            entry["mul"], entry["add"] = split["control_law"]["mul"], split["control_law"]["add"]
            entry["transcendental"] = split["control_law"]["sincos"] + split["control_law"]["atan2"] + \
                split["control_law"]["sqrt"]
            entry["control_law_mul"] = split["control_law"]["mul"]
            entry["control_law_add"] = split["control_law"]["add"]
            entry["solve_mul"] = split["solve"]["mul"]
            entry["solve_add"] = split["solve"]["add"]
            entry["solve_div"] = split["solve"]["div"]
        table.append(entry)
    period = sum(rows[k]["cycles"] for k in PER_PERIOD if k in rows)
    per_period = {"kernels": list(PER_PERIOD), "cycles": period, "time_us": round(period / clock_mhz, 3)}
    if all(k in rows for k in PER_PERIOD):        # the same period in one schedule (a compile of its own)
        one = _period_work(robot, fmt)
        per_period.update(one_schedule_cycles=one, one_schedule_time_us=round(one / clock_mhz, 3))
    return {"robot": robot.name, "format": fmt, "clock_mhz": clock_mhz, "kernels": rows, "table1": table,
            "controller_split": split, "per_period": per_period}


def _period_work(robot, fmt):
    from .compile import CompileError
    from .programs import ProgramError, period_work
    try:
        return period_work(robot, fmt)
    except (CompileError, ProgramError) as e:
        raise UsageError(f"compile the control period: {e}") from None


def cmd_report(args):
    robot = _robot(args.robot)
    with Progress(f"report for {robot.name}") as progress:
        data = report_data(robot, args.format, args.clock_mhz, progress=progress)
    if args.json:
        print(json.dumps(data, indent=1))
        return 0
    clk = args.clock_mhz
    print(f"robot {data['robot']}, {data['format']}, clock {clk:g} MHz")
    print(f"{'kernel':<16}{'mul':>6}{'add':>6}{'div':>5}{'sqrt':>5}{'sc':>4}{'atan2':>6}{'cycles':>8}"
          f"{'bound':>7}{'ratio':>7}{'time us':>9}")
    for name, r in data["kernels"].items():
        print(f"{name:<16}{r['mul']:>6}{r['add']:>6}{r['div']:>5}{r['sqrt']:>5}{r['sincos']:>4}{r['atan2']:>6}"
              f"{r['cycles']:>8}{r['lower_bound']:>7}{r['ratio']:>7.2f}{r['time_us']:>9.2f}")
    print()
    print("RAP paper Table 1 (PUMA 560, 1986 RAP at 90 ns) beside this RAP:")
    print(f"{'term':<16}{'paper mul':>10}{'add':>6}{'trans':>6}{'time ms':>8}   {'ours mul':>9}{'add':>6}"
          f"{'trans':>6}{'cycles':>7}{'time us':>9}  kernels")
    for t in data["table1"]:
        tr = "-" if t["paper_transcendental"] is None else t["paper_transcendental"]
        print(f"{t['term']:<16}{t['paper_mul']:>10}{t['paper_add']:>6}{tr:>6}{t['paper_time_ms']:>8}   "
              f"{t['mul']:>9}{t['add']:>6}{t['transcendental']:>6}{t['cycles']:>7}{t['time_us']:>9.2f}  "
              f"{'+'.join(t['kernels'])}")
        if "control_law_mul" in t:
            print(f"{'':<16}controller row: the control law (eq. 21, with x_e and J q') over the kinematics; the "
                  f"kernel also runs the kinematics\n{'':<16}and the damped solve of eq. 22 ({t['solve_mul']} mul, "
                  f"{t['solve_add']} add, {t['solve_div']} div): {t['kernel_mul']} mul, {t['kernel_add']} add in all")
    pp = data["per_period"]
    print()
    print(f"per-period work ({' + '.join(pp['kernels'])}; the controller includes the kinematics): "
          f"{pp['cycles']} cycles, {pp['time_us']:.2f} us as separate kernels; "
          f"{pp['one_schedule_cycles']} cycles, {pp['one_schedule_time_us']:.2f} us in one schedule")
    sys.stdout.flush()
    return 0
