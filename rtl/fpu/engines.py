"""Hardware engines for ``microasm vectors``: run test cases through the RTL units.

``ENGINES = {"amaranth": run_amaranth, "verilator": run_verilator}``; each engine is
``fn(function, fmt, rm, ftz, operands) -> (results, flags)`` where

* ``function`` is a TestFloat-style name (``"f32_add"``, ``"f64_le_quiet"``, ``"i32_to_f64"``, ...;
  see :data:`FUNCTIONS`),
* ``fmt`` is the format of the function (a :class:`rtl.isa.Format` or its name; ``None`` derives
  it from ``function``); it must agree with the function name,
* ``rm`` is an :class:`rtl.isa.RoundingMode` (or its int value, or a TestFloat mode name such as
  ``"near_even"``/``"rnear_even"``; ignored by exact operations),
* ``ftz`` the fast (flush-to-zero) mode,
* ``operands`` a uint64 array of shape (n, k) (k = 1 or 2 operands; a 1-D array means k = 1).

Results are a uint64 array (n,) — the result bits, or 0/1 for comparisons, int32 results as
their 32-bit two's-complement pattern — and a uint8 array (n,) of IEEE flags (TestFloat bit order).

Which unit and build runs a function: :data:`FUNCTIONS` maps it to (unit, build format, opcode).
``f32_to_f64``/``f64_to_f32``/``i32_to_f64``/``f64_to_i32`` run on the binary64 convert unit, all
other ``f32_*``/``i32_to_f32`` on the binary32 units; ``fNN_sin``/``fNN_cos``/``fNN_atan2`` (operands
y, x) on the CORDIC unit (``rtl.cordic.Cordic``).  :data:`UNITS` says how each unit is built and
driven (its class, input and output ports).  The verilator engine builds one executable per
(unit, format) with :func:`rtl.sim.verilator.stream_harness` (cached by content, also the Verilog
text, keyed by the hash of the RTL sources) and streams all rows through it in one process run.
"""

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import isa

__all__ = ["ENGINES", "FUNCTIONS", "UNITS", "FunctionInfo", "UnitSpec", "UnknownFunction", "function_info",
           "unit_class", "run_verilator", "run_amaranth", "verilog_for", "executable_for", "ROUNDING_NAMES"]


class UnknownFunction(NotImplementedError):
    """An engine cannot run this function (``microasm vectors`` reports it as bad input)."""
    pass


@dataclass(frozen=True)
class FunctionInfo:
    name: str
    unit: str          # a key of UNITS: "add", "mul", "divsqrt", "convert", "compare", "sign", "cordic"
    build: str         # format of the unit build ("binary32"/"binary64")
    op: int            # opcode presented on i_op
    arity: int         # operands
    fcc: bool = False  # result is the compare condition (0/1)
    rounds: bool = True


def _make_functions():
    fns = {}

    def add(name, unit, build, op, arity, fcc=False, rounds=True):
        fns[name] = FunctionInfo(name, unit, build, int(op), arity, fcc, rounds)

    for short, fname in (("f32", "binary32"), ("f64", "binary64")):
        add(f"{short}_add", "add", fname, isa.AOp.ADD, 2)
        add(f"{short}_sub", "add", fname, isa.AOp.SUB, 2)
        add(f"{short}_mul", "mul", fname, isa.MOp.MUL, 2)
        add(f"{short}_div", "divsqrt", fname, isa.XOp.DIV, 2)
        add(f"{short}_sqrt", "divsqrt", fname, isa.XOp.SQRT, 1)
        for tf, op in (("eq", isa.AOp.CEQ), ("eq_signaling", isa.AOp.CEQS), ("lt", isa.AOp.CLT),
                       ("lt_quiet", isa.AOp.CLTQ), ("le", isa.AOp.CLE), ("le_quiet", isa.AOp.CLEQ)):
            add(f"{short}_{tf}", "compare", fname, op, 2, fcc=True, rounds=False)
        for tf, op in (("min", isa.AOp.MIN), ("max", isa.AOp.MAX)):
            add(f"{short}_{tf}", "compare", fname, op, 2, rounds=False)
        add(f"{short}_minimum_number", "compare", fname, isa.AOp.MIN, 2, rounds=False)
        add(f"{short}_maximum_number", "compare", fname, isa.AOp.MAX, 2, rounds=False)
        for tf, op, ar in (("abs", isa.AOp.ABS, 1), ("neg", isa.AOp.NEG, 1), ("copysign", isa.AOp.CPSGN, 2),
                           ("mov", isa.AOp.MOV, 1)):
            add(f"{short}_{tf}", "sign", fname, op, ar, rounds=False)
        add(f"{short}_to_i32", "convert", fname, isa.AOp.FTOI, 1)
        add(f"i32_to_{short}", "convert", fname, isa.AOp.ITOF, 1)
        for tf, op, ar in (("sin", isa.XOp.SIN, 1), ("cos", isa.XOp.COS, 1), ("atan2", isa.XOp.ATAN2, 2)):
            add(f"{short}_{tf}", "cordic", fname, op, ar, rounds=False)       # atan2: operands y, x
    add("f32_to_f64", "convert", "binary64", isa.AOp.FTOD, 1, rounds=False)
    add("f64_to_f32", "convert", "binary64", isa.AOp.DTOF, 1)
    return fns


FUNCTIONS = _make_functions()

ROUNDING_NAMES = {"near_even": isa.RoundingMode.RNE, "minMag": isa.RoundingMode.RTZ,
                  "min": isa.RoundingMode.RDN, "max": isa.RoundingMode.RUP}


def function_info(function, fmt=None):
    try:
        info = FUNCTIONS[function]
    except KeyError:
        raise UnknownFunction(f"{function!r} is not an operation of the RTL FPU units "
                              f"(rtl.fpu.engines.FUNCTIONS)") from None
    if fmt is not None:
        name = fmt.name if isinstance(fmt, isa.Format) else str(fmt)
        if name in ("f32", "f64"):
            name = {"f32": "binary32", "f64": "binary64"}[name]
        if name not in isa.FORMATS:
            raise UnknownFunction(f"unknown format {fmt!r}")
        natural = {"f32": "binary32", "f64": "binary64"}.get(function[:3])
        if function.startswith("i32_to_"):
            natural = {"f32": "binary32", "f64": "binary64"}[function[-3:]]
        if natural is not None and name != natural and function not in ("f32_to_f64", "f64_to_f32"):
            raise UnknownFunction(f"function {function} is a {natural} operation, not {name}")
    return info


def _resolve_rm(rm):
    if rm is None:
        return int(isa.RoundingMode.RNE)
    if isinstance(rm, str):
        key = rm[1:] if rm.startswith("r") and rm[1:] in ROUNDING_NAMES else rm
        if key in ROUNDING_NAMES:
            return int(ROUNDING_NAMES[key])
        try:
            return int(isa.RoundingMode[rm])
        except KeyError:
            raise UnknownFunction(f"unknown rounding mode {rm!r}") from None
    value = int(rm)
    if value not in {int(r) for r in isa.RoundingMode}:
        raise UnknownFunction(f"unknown rounding mode {rm!r}")
    return value


@dataclass(frozen=True)
class UnitSpec:
    """How a unit is built and driven: its class, its input ports in the row order
    (op, a, b, rm, ftz; ``rm`` absent where the unit does not round), its output ports (``None``
    width: the format width), whether it needs the wrapper that adds a ``sync`` domain, its
    busy output (non-pipelined units), and the ``rtl.isa`` unit whose issue interval spaces the
    rows (a folded unit: a new row at most every ``isa.issue_interval`` cycles)."""
    module: str
    cls: str
    op_bits: int = 5
    has_rm: bool = True
    outputs: tuple = (("o_result", None), ("o_flags", 5))
    wrap: bool = True
    busy: str | None = None
    isa_unit: str | None = None


def issue_interval(unit, fmt_name):
    """Cycles between two rows presented to ``unit`` (1 unless the ISA folds it)."""
    spec = unit_spec(unit)
    return isa.issue_interval(spec.isa_unit, fmt_name) if spec.isa_unit else 1


UNITS = {
    "add": UnitSpec(".add", "FPAdd"),
    "mul": UnitSpec(".mul", "FPMul"),
    "divsqrt": UnitSpec(".divsqrt", "FPDivSqrt", busy="o_busy"),
    "convert": UnitSpec(".convert", "FPConvert"),
    "compare": UnitSpec(".compare", "FPCompare", outputs=(("o_result", None), ("o_flags", 5), ("o_fcc", 1))),
    "sign": UnitSpec(".sign", "FPSign"),
    # the same top level and ports as tests/test_cordic_rtl.py's harness, so the build is shared
    "cordic": UnitSpec("..cordic", "Cordic", op_bits=3, has_rm=False, wrap=False,
                       outputs=(("o_result", None), ("o_result2", None), ("o_flags", 5)), isa_unit="cordic"),
}


def unit_spec(unit):
    try:
        return UNITS[unit]
    except KeyError:
        raise UnknownFunction(f"unknown unit {unit!r}") from None


def unit_class(unit):
    import importlib
    spec = unit_spec(unit)
    return getattr(importlib.import_module(spec.module, __package__), spec.cls)


def _ports(unit):
    return [(name, width) for name, width in unit_spec(unit).outputs]


def _inputs(unit, fmt_name):
    """Input ports and the row column each one takes (rows are op, a, b, rm, ftz)."""
    spec, w = unit_spec(unit), isa.FORMATS[fmt_name].width
    ports = [("i_op", spec.op_bits, 0), ("i_a", w, 1), ("i_b", w, 2)]
    if spec.has_rm:
        ports.append(("i_rm", 2, 3))
    return ports + [("i_ftz", 1, 4)]


def _top_name(unit):
    return "cordic" if not unit_spec(unit).wrap else f"fpu_{unit}"


# --------------------------------------------------------------------------------------------
# Verilator
# --------------------------------------------------------------------------------------------

_SRC_DIR = Path(__file__).resolve().parent


def _source_hash():
    h = hashlib.sha256()
    import amaranth
    h.update(amaranth.__version__.encode())
    extra = [_SRC_DIR.parent / "isa.py", _SRC_DIR.parent / "sim" / "verilator.py", _SRC_DIR.parent / "cordic.py",
             _SRC_DIR.parents[1] / "golden" / "cordic.py"]
    for path in sorted(_SRC_DIR.glob("*.py")) + extra:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:20]


def _wrapped(unit, fmt_name):
    from amaranth.hdl import Module, Signal
    from amaranth.lib import wiring

    cls = unit_class(unit)
    if not unit_spec(unit).wrap:
        return cls(fmt_name)

    # A component around the unit with the same ports that also guarantees a ``sync`` domain
    # (clk/rst ports) for the combinational FPSign, so every unit has the same harness interface.
    class Top(wiring.Component):
        def __init__(self):
            self.unit = cls(fmt_name)
            super().__init__(wiring.Signature(dict(self.unit.signature.members.items())))

        def elaborate(self, platform):
            m = Module()
            m.submodules.unit = self.unit
            for name in self.signature.members:
                if name.startswith("i_"):
                    m.d.comb += getattr(self.unit, name).eq(getattr(self, name))
                else:
                    m.d.comb += getattr(self, name).eq(getattr(self.unit, name))
            tick = Signal(name="tick")         # keeps the sync domain (clk, rst) in every build
            m.d.sync += tick.eq(~tick)
            return m

    return Top()


def verilog_for(unit, fmt_name):
    """Verilog text of ``unit`` (top module ``fpu_<unit>``, or ``cordic``) built for ``fmt_name``,
    cached by the hash of the RTL sources."""
    from ..sim.verilator import cache_dir, to_verilog
    cdir = cache_dir().parent / "verilog"
    cdir.mkdir(parents=True, exist_ok=True)
    path = cdir / f"fpu_{unit}_{fmt_name}_{_source_hash()}.v"
    if path.exists():
        return path.read_text()
    text = to_verilog(_wrapped(unit, fmt_name), name=_top_name(unit))
    tmp = path.with_suffix(f".tmp{id(text)}")
    tmp.write_text(text)
    tmp.replace(path)
    return text


_EXE = {}


def executable_for(unit, fmt_name):
    from ..sim.verilator import build_executable, stream_harness
    key = (unit, fmt_name)
    if key not in _EXE:
        top = _top_name(unit)
        fmt = isa.FORMATS[fmt_name]
        inputs = [(name, width) for name, width, _col in _inputs(unit, fmt_name)]
        outs = [(n, fmt.width if w is None else w) for n, w in _ports(unit)]
        harness = stream_harness(top, inputs, outs, busy=unit_spec(unit).busy,
                                 interval=issue_interval(unit, fmt_name))
        _EXE[key] = build_executable(f"{top}_{fmt_name}", {f"{top}.v": verilog_for(unit, fmt_name)}, top, harness)
    return _EXE[key]


def _rows(info, rm, ftz, operands):
    ops = np.asarray(operands, dtype=np.uint64)
    if ops.ndim == 1:
        ops = ops[:, None]
    if ops.ndim != 2 or ops.shape[1] < info.arity:
        raise ValueError(f"{info.name}: operands must have shape (n, {info.arity}), got {ops.shape}")
    n = ops.shape[0]
    rows = np.zeros((n, 5), dtype=np.uint64)
    rows[:, 0] = info.op
    rows[:, 1] = ops[:, 0]
    if info.arity > 1:
        rows[:, 2] = ops[:, 1]
    rm_arr = np.asarray(rm, dtype=np.uint64) if isinstance(rm, np.ndarray) else np.uint64(_resolve_rm(rm))
    rows[:, 3] = rm_arr
    rows[:, 4] = np.asarray(ftz, dtype=np.uint64) if isinstance(ftz, np.ndarray) else np.uint64(bool(ftz))
    return rows


def _finish(info, out):
    names = [name for name, _ in _ports(info.unit)]
    flags = out[:, names.index("o_flags")].astype(np.uint8)
    return out[:, names.index("o_fcc" if info.fcc else "o_result")].astype(np.uint64), flags


_HEX = np.frombuffer(b"0123456789abcdef", dtype=np.uint8)


def hex_rows(rows, digits):
    """The stdin text of a :func:`rtl.sim.verilator.stream_harness` executable, formatted with
    NumPy (fixed-width hex fields, ``digits[j]`` digits for column j): the same text format as
    :func:`rtl.sim.verilator.run_stream` writes, ~20x faster than per-value Python formatting."""
    rows = np.asarray(rows, dtype=np.uint64)
    n = rows.shape[0]
    total = sum(d + 1 for d in digits)
    out = np.empty((n, total), dtype=np.uint8)
    pos = 0
    for j, d in enumerate(digits):
        shifts = np.arange(4 * (d - 1), -1, -4, dtype=np.uint64)
        nib = (rows[:, j:j + 1] >> shifts) & np.uint64(0xF)
        out[:, pos:pos + d] = _HEX[nib]
        out[:, pos + d] = ord(" ")
        pos += d + 1
    out[:, -1] = ord("\n")
    return out.tobytes()


def _run_exe(exe, rows, digits, n_outputs, timeout=600):
    import subprocess

    from ..sim.verilator import VerilatorError
    proc = subprocess.run([str(exe)], input=hex_rows(rows, digits), capture_output=True, timeout=timeout)
    if proc.returncode != 0:
        raise VerilatorError(f"{exe.name} exited with {proc.returncode}: {proc.stderr.decode()[-2000:]}")
    toks = proc.stdout.split()
    if len(toks) != rows.shape[0] * n_outputs:
        raise VerilatorError(f"{exe.name}: expected {rows.shape[0]} output rows, got {len(toks) / n_outputs}")
    out = np.fromiter((int(t, 16) for t in toks), dtype=np.uint64, count=len(toks))
    return out.reshape(rows.shape[0], n_outputs)


PARALLEL_MIN_ROWS = 20000


def default_jobs():
    """Executable runs in parallel for a long stream: ``$RAP_FPU_JOBS``, else min(2, CPUs)."""
    env = os.environ.get("RAP_FPU_JOBS")
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise ValueError(f"RAP_FPU_JOBS must be a positive integer, not {env!r}") from None
    return max(1, min(2, os.cpu_count() or 1))


def run_rows_verilator(unit, fmt_name, rows, jobs=None, chunk=1 << 20):
    """Stream raw rows (op, a, b, rm, ftz) through a unit; return the output array (n, outputs).

    Every row is an independent operation, so a long stream is split into ``jobs`` parts (default
    :func:`default_jobs`; streams below PARALLEL_MIN_ROWS rows use one) run by concurrent
    processes of the same executable, and into pieces of at most ``chunk`` rows."""
    rows = np.asarray(rows, dtype=np.uint64)
    n = rows.shape[0]
    n_out = len(_ports(unit))
    if n == 0:
        return np.zeros((0, n_out), dtype=np.uint64)
    cols = [col for _name, _width, col in _inputs(unit, fmt_name)]
    rows = rows[:, cols]
    digits = [-(-width // 4) for _name, width, _col in _inputs(unit, fmt_name)]
    exe = executable_for(unit, fmt_name)
    jobs = default_jobs() if jobs is None else max(1, int(jobs))
    if n < PARALLEL_MIN_ROWS:
        jobs = 1
    pieces = max(jobs, -(-n // chunk))
    bounds = np.linspace(0, n, pieces + 1).astype(int)
    parts = [rows[bounds[k]:bounds[k + 1]] for k in range(pieces)]
    if jobs == 1:
        return np.concatenate([_run_exe(exe, part, digits, n_out) for part in parts])
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(jobs) as pool:
        outs = list(pool.map(lambda part: _run_exe(exe, part, digits, n_out), parts))
    return np.concatenate(outs)


def run_verilator(function, fmt, rm, ftz, operands):
    info = function_info(function, fmt)
    rows = _rows(info, rm, ftz, operands)
    return _finish(info, run_rows_verilator(info.unit, info.build, rows))


# --------------------------------------------------------------------------------------------
# Amaranth simulator
# --------------------------------------------------------------------------------------------

def run_rows_amaranth(unit, fmt_name, rows):
    """Run raw rows through the Amaranth simulator (pipelined units: one row per cycle, a folded
    unit one every issue interval; divide/sqrt: a new row whenever ``o_busy`` is low).  Returns
    the output array like the verilator engine."""
    from amaranth.sim import Simulator

    dut = _wrapped(unit, fmt_name)
    rows = np.asarray(rows, dtype=np.uint64)
    n = rows.shape[0]
    outs = _ports(unit)
    result = np.zeros((n, len(outs)), dtype=np.uint64)
    busy = unit_spec(unit).busy
    inputs = _inputs(unit, fmt_name)
    state = {"got": 0}
    interval = issue_interval(unit, fmt_name)

    async def bench(ctx):
        nxt = idle = cycle = ready_at = 0
        while state["got"] < n and idle < 1000:
            present = nxt < n and cycle >= ready_at and not (busy and ctx.get(getattr(dut, busy)))
            if present:
                ready_at = cycle + interval
                for name, _width, col in inputs:
                    ctx.set(getattr(dut, name), int(rows[nxt, col]))
                ctx.set(dut.i_valid, 1)
                nxt += 1
            else:
                ctx.set(dut.i_valid, 0)
            if ctx.get(dut.o_valid):
                k = state["got"]
                for j, (name, _) in enumerate(outs):
                    result[k, j] = ctx.get(getattr(dut, name))
                state["got"] += 1
                idle = 0
            elif nxt >= n:
                idle += 1
            await ctx.tick()
            cycle += 1

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    if state["got"] != n:
        raise RuntimeError(f"amaranth simulation of {unit}/{fmt_name}: {state['got']} of {n} results")
    return result


def run_amaranth(function, fmt, rm, ftz, operands):
    info = function_info(function, fmt)
    rows = _rows(info, rm, ftz, operands)
    return _finish(info, run_rows_amaranth(info.unit, info.build, rows))


ENGINES = {"amaranth": run_amaranth, "verilator": run_verilator}
