"""Host sessions: load one RAP program image once, then call its entry points again and again, the
way a robot controller's host uses RAP every sampling period.

```python
from microasm.host import Session, SessionFault
with Session(image, engine="verilator", rounding="rne", ftz=False, cycle_limit=0) as s:
    s.write("gain", [2.0, 3.0])                      # floats, encoded in the image's format
    r = s.call("period", inputs={"q": q}, outputs=["tau"])
    r.outputs["tau"], r.bits["tau"], r.cycles, r.halt_reason, r.flags
    s.read("state")                                  # data memory persists across calls
```

``image`` is a :class:`microasm.image.Image`; entry points are its text (code) labels, inputs and
outputs its data symbols (a symbol is read and written whole, ``symbol.size`` words).  ``call``
writes the inputs, starts RAP at the entry, waits for ``done`` and reads the outputs; a halt
reason other than HALT (a CYCLE_LIMIT, a stack fault, ...) raises :class:`SessionFault` naming
the entry and the reason, and the session stays usable.  A run that is not done within
``max_cycles`` (the host's budget, not the CYCLE_LIMIT CSR) is aborted through CTRL.ABORT and
raises :class:`SessionFault` with halt reason ABORT.

Engines
-------
* ``iss`` — one :class:`golden.iss.ISS` (the image predecoded once) with its data memory and its
  registers kept across calls; cycles and results exactly as ``microasm run``.  The host budget
  stops the run at ``max_cycles`` as an abort would (reported as ABORT).
* ``amaranth`` — one Amaranth simulation kept alive across calls: its testbench serves a queue of
  bus-operation batches, and ``call`` advances the simulation until its batch is answered.
* ``verilator`` — one process of the interactive harness ``rtl/sim/rap_host.cpp`` (Verilog of
  :func:`microasm.engines.sim_top`, built once and cached by content) alive across calls; one
  ``call`` is one pipe round trip.  ``vcd=PATH`` switches its tracing on (one executable, built
  with ``--trace``, serves traced and untraced sessions).  A crashed or silent harness raises
  :class:`microasm.engines.EngineError` with the tail of its stderr, never hangs (``timeout``).

On the bus engines the session does only what a host can do over the bus of ``docs/core.md``:
writes of the microcode and data windows, CSR writes (MODE, START_PC, CYCLE_LIMIT, CTRL.START /
ABORT / CLEAR) and reads (STATUS, CYCLES, FLAGS, HALT_PC), data-window reads; every address comes
from ``rtl.isa`` (``HOST_REGION``, ``CSR``).  The hardware keeps its registers across STARTs, so
the ISS session does too (``golden.iss.ISS.run(resume=...)``): the engines agree bit for bit and
cycle for cycle call after call, even for programs that read a register before writing it.

Transports (the ``serial`` hook)
--------------------------------
The bus engines share all of the session logic and differ only in a :class:`BusTransport`:
an object with ``execute(ops) -> answers`` for a batch of bus operations

* ``("w", addr, value)`` write one word; ``("W", addr, stride, values)`` burst write
  (``values[i]`` at ``addr + i*stride``);
* ``("r", addr)`` read one word -> int; ``("R", addr, stride, n)`` burst read -> list of ints;
* ``("g", n)`` clock until ``done`` or ``n`` cycles -> ``(done, cycles_clocked)``;

answers in order, one per reading op (``r``, ``R``, ``g``); ``zeroed`` says whether the memories
are known to hold zeros (a fresh simulator: the loader then skips zero lanes).  A UART bridge to
an FPGA is one more class: encode the batch as frames, send them in one write, decode the
answers (``g`` on hardware is "poll STATUS.done at most n times").  Pass it as
``Session(image, engine=my_transport)``.  :class:`LineTransport` speaks the text protocol of
``rtl/sim/rap_host.cpp`` (documented there) over any pair of file descriptors, so a bridge whose
far end speaks it needs no new class (``LineTransport(fd, fd)`` on an opened serial port);
:class:`PipeTransport` is it over the Verilator harness's stdin/stdout, with crash detection.
"""

import functools
import os
import select
import signal
import subprocess
import tempfile
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rtl import isa
from rtl.isa import CSR, HaltReason, RoundingMode

from .engines import DEFAULT_MAX_CYCLES, EngineError, verilator_executable

__all__ = ["Session", "SessionFault", "CallResult", "BusTransport", "LineTransport", "PipeTransport",
           "AmaranthTransport",
           "ENGINES", "host_command"]

ENGINES = ("iss", "amaranth", "verilator")
DEFAULT_TIMEOUT = 120.0          # seconds without an answer from a harness process
UCODE_LANES = (isa.WORD_BITS + 31) // 32
CSR_BASE = isa.HOST_REGION["csr"][0]
DMEM_BASE = isa.HOST_REGION["dmem"][0]
UCODE_BASE = isa.HOST_REGION["ucode"][0]
# CTRL and STATUS bits (docs/core.md, the CSR table of rtl/isa.py)
CTRL_START, CTRL_ABORT, CTRL_CLEAR = 1, 2, 4
STATUS_DONE, STATUS_REASON_SHIFT, STATUS_START_IGNORED = 2, 4, 0x100
ABORT_DRAIN = 1000               # cycles allowed for the drain after CTRL.ABORT


class SessionFault(RuntimeError):
    """A call that did not end in HALT: ``entry``, ``halt_reason``, ``halt_pc``, ``cycles``,
    ``flags``.  The session stays usable (data memory holds what the run stored)."""

    def __init__(self, entry, halt_reason, halt_pc, cycles, flags, detail=""):
        self.entry, self.halt_reason, self.halt_pc = entry, HaltReason(halt_reason), halt_pc
        self.cycles, self.flags = cycles, flags
        super().__init__(f"call '{entry}': {detail}halted with {self.halt_reason.name} at pc {halt_pc} "
                         f"after {cycles} cycles")


@dataclass
class CallResult:
    outputs: dict                # name -> float64 ndarray (decoded)
    bits: dict                   # name -> uint64 ndarray (raw bit patterns)
    cycles: int
    halt_reason: HaltReason
    halt_pc: int
    flags: int


@dataclass
class _Halt:
    cycles: int
    reason: HaltReason
    halt_pc: int
    flags: int
    budget_hit: bool = False


# --------------------------------------------------------------------------------------------
# Encoding
# --------------------------------------------------------------------------------------------

# binary64 magnitudes below this round to a finite binary32 (2**128 - 2**103 rounds to infinity)
_F32_NO_OVERFLOW = 2.0 ** 128 - 2.0 ** 103


def encode(values, fmt, what="value"):
    """Floats -> uint64 bit patterns of ``fmt`` (binary32: round to nearest even)."""
    return np.array(_encode_words(values, fmt, what), dtype=np.uint64)


def _encode_words(values, fmt, what):
    """Floats -> bit patterns of ``fmt`` as a list of ints."""
    a = np.asarray(values, dtype=np.float64).ravel()
    if fmt.width == 64:
        return a.view(np.uint64).tolist()
    if not (np.abs(a) < _F32_NO_OVERFLOW).all():          # infinities, NaNs, overflow: check each
        with np.errstate(over="ignore"):
            f = a.astype(np.float32)
        bad = np.isfinite(a) & ~np.isfinite(f)
        if bad.any():
            raise ValueError(f"{what}: {a[bad][0]!r} overflows {fmt.name}")
        return f.view(np.uint32).tolist()
    return a.astype(np.float32).view(np.uint32).tolist()


def decode(bits, fmt):
    """uint64 bit patterns of ``fmt`` -> float64."""
    b = np.asarray(bits, dtype=np.uint64)
    if fmt.width == 64:
        return b.view(np.float64).copy()
    return (b & np.uint64(0xFFFFFFFF)).astype(np.uint32).view(np.float32).astype(np.float64)


def _rounding(rounding):
    if isinstance(rounding, str):
        try:
            return RoundingMode[rounding.upper()]
        except KeyError:
            raise ValueError(f"Session: unknown rounding mode {rounding!r} "
                             f"(choose from {', '.join(m.name.lower() for m in RoundingMode)})") from None
    return RoundingMode(rounding)


# --------------------------------------------------------------------------------------------
# Bus transports
# --------------------------------------------------------------------------------------------

class BusTransport:
    """Bus operations on one RAP (see the module docstring).  Subclasses implement
    :meth:`execute` and :meth:`close`; the rest are conveniences."""

    zeroed = False           # memories known to hold zeros (a fresh simulator)
    name = "bus"

    def execute(self, ops):
        raise NotImplementedError

    def close(self):
        pass

    def stats(self):
        """Counters: ``total_cycles`` (every clocked cycle), ``run_cycles`` (cycles clocked by g),
        ``engine_cpu_seconds`` (CPU time of a simulator process), as far as the transport knows."""
        return {}

    def write(self, addr, value):
        self.execute([("w", addr, value)])

    def read(self, addr):
        return self.execute([("r", addr)])[0]

    def write_burst(self, addr, stride, values):
        self.execute([("W", addr, stride, list(values))])

    def read_burst(self, addr, stride, n):
        return self.execute([("R", addr, stride, n)])[0]

    def run(self, n):
        """Clock until ``done`` or ``n`` cycles: (done, cycles clocked)."""
        return self.execute([("g", n)])[0]


def _answers(op):
    return op[0] in "rRg"


def _encode_op(op):
    kind = op[0]
    if kind == "w":
        return f"w {op[1]:x} {op[2]:x}"
    if kind == "W":
        vals = op[3]
        return f"W {op[1]:x} {op[2]:x} {len(vals):x}" + (" %x" * len(vals)) % tuple(vals)
    if kind == "r":
        return f"r {op[1]:x}"
    if kind == "R":
        return f"R {op[1]:x} {op[2]:x} {op[3]:x}"
    if kind == "g":
        return f"g {op[1]:x}"
    raise ValueError(f"unknown bus operation {kind!r}")


def _is_error(line: str) -> bool:
    """An error answer is "e MESSAGE"; a read's answer may start with the hex digit e too ("e0b",
    or a burst "e 1f"), but consists of hex numbers only."""
    words = line.split()
    if not words or words[0] != "e" or len(words) == 1:
        return False
    try:
        for w in words[1:]:
            int(w, 16)
    except ValueError:
        return True
    return False


class LineTransport(BusTransport):
    """The line protocol of ``rtl/sim/rap_host.cpp`` over a pair of file descriptors (``rfd`` to
    read the answers from, ``wfd`` to write the commands to): a pipe, a socket, or a serial port
    whose far end speaks the same protocol.  A batch is one write and one read of its answers;
    every wait is bounded by ``timeout`` seconds without progress."""

    name = "line"

    def __init__(self, rfd, wfd, timeout=DEFAULT_TIMEOUT):
        self.rfd, self.wfd, self.timeout = rfd, wfd, timeout
        self._buf = b""
        self._dead = None

    def execute(self, ops):
        text = "\n".join(_encode_op(op) for op in ops) + "\n"
        asked = [op for op in ops if _answers(op)]
        out = []
        for op, line in zip(asked, self._exchange(text.encode(), len(asked))):
            if _is_error(line):
                self._fail(f"rejected a command: {line[1:].strip()}")
            if op[0] == "r":
                out.append(int(line, 16))
            elif op[0] == "R":
                vals = [int(t, 16) for t in line.split()]
                if len(vals) != op[3]:
                    self._fail(f"answered {len(vals)} words to a burst read of {op[3]}")
                out.append(vals)
            else:
                tag, k = line.split()
                out.append((tag == "d", int(k, 16)))
        return out

    def _exchange(self, data, want):
        if self._dead:
            raise EngineError(self._dead)
        lines = []
        last = time.monotonic()
        while data or len(lines) < want:
            r, w, _ = select.select([self.rfd], [self.wfd] if data else [], [], 0.5)
            if w:
                try:
                    n = os.write(self.wfd, data[:1 << 16])
                except (BrokenPipeError, ConnectionResetError):
                    self._fail("closed its input")
                data = data[n:]
                last = time.monotonic()
            if r:
                chunk = os.read(self.rfd, 1 << 20)
                if not chunk:
                    self._fail("closed its output")
                self._buf += chunk
                *done, self._buf = self._buf.split(b"\n")
                lines += [x.decode() for x in done]
                last = time.monotonic()
            if not r and not w:
                self._check_alive()
                if time.monotonic() - last > self.timeout:
                    if not self._busy():
                        self._fail(f"gave no answer within {self.timeout:g} s")
                    last = time.monotonic()          # still computing: a long run
        if len(lines) > want:
            self._fail(f"answered {len(lines)} lines, {want} expected")
        return lines

    def _check_alive(self):
        """Raise (through :meth:`_fail`) when the far end is known to be gone."""

    def _busy(self):
        """Whether the far end made progress since the last look, without answering."""
        return False

    def _fail(self, what):
        self._dead = f"{self.name} {what}"
        raise EngineError(self._dead)

    def stats(self):
        line = self._exchange(b"s\n", 1)[0].split()
        return {"total_cycles": int(line[1], 16), "run_cycles": int(line[2], 16),
                "engine_cpu_seconds": int(line[3], 16) / 1e6}


def _current_cpu():
    """The CPU this thread runs on (Linux ``/proc``), or None where that is not known."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    try:
        with open("/proc/thread-self/stat", "rb") as f:
            stat = f.read()
        return int(stat[stat.rfind(b")") + 2:].split()[36])
    except (OSError, IndexError, ValueError):
        return None


class PipeTransport(LineTransport):
    """:class:`LineTransport` to a child process (the Verilator harness) through its stdin and
    stdout.  A long run is not a hang: CPU time used by the child (Linux ``/proc``) counts as
    progress.  A child that exits, crashes or goes silent raises :class:`EngineError` with the
    tail of its stderr (the child is killed)."""

    zeroed = True
    name = "verilator"

    def __init__(self, argv, timeout=DEFAULT_TIMEOUT):
        self._err = tempfile.TemporaryFile()
        self.proc = subprocess.Popen([str(a) for a in argv], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self._err, bufsize=0)
        super().__init__(self.proc.stdout.fileno(), self.proc.stdin.fileno(), timeout)
        self._last_cpu = None
        self._pinned = None

    def _exchange(self, data, want):
        """One round trip, with this thread and the harness on one CPU for its duration: the two
        strictly take turns, so they lose no parallelism there, and a wake-up on another core (an
        idle virtual CPU on a VM) cost more than the model's work (``docs/loop.md``: 341 against
        610 controller periods per second).  This thread's own CPU set is restored after."""
        cpu = _current_cpu()
        if cpu is None:
            return super()._exchange(data, want)
        mine = os.sched_getaffinity(0)
        try:
            if self._pinned != cpu:
                os.sched_setaffinity(self.proc.pid, {cpu})
                self._pinned = cpu
            os.sched_setaffinity(0, {cpu})
        except OSError:               # a CPU set this process may not take: no pinning
            return super()._exchange(data, want)
        try:
            return super()._exchange(data, want)
        finally:
            os.sched_setaffinity(0, mine)

    def _check_alive(self):
        if self.proc.poll() is not None:
            self._fail("exited")

    def _busy(self):
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            cpu = int(fields[11]) + int(fields[12])          # utime + stime, clock ticks
        except (OSError, IndexError, ValueError):
            return False
        busy = cpu != self._last_cpu
        self._last_cpu = cpu
        return busy

    def _fail(self, what):
        if self.proc.poll() is None:
            self.proc.kill()
        code = self.proc.wait()
        status = f"signal {signal.Signals(-code).name}" if code < 0 else f"status {code}"
        self._err.seek(0)
        tail = self._err.read()[-2000:].decode(errors="replace").strip()
        self._dead = f"{self.name} harness {what} (exit {status})" + (f"; stderr: {tail}" if tail else "")
        raise EngineError(self._dead)

    def close(self):
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write(b"q\n")
                self.proc.stdin.close()
                self.proc.wait(timeout=self.timeout)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()
        self.proc.stdout.close()
        self._err.close()


def host_command(fmt, ucode_depth=isa.DEFAULT_UCODE_DEPTH, dmem_depth=isa.DEFAULT_DMEM_DEPTH):
    """The argv of the interactive harness for one RAP configuration: the configuration's Verilator
    executable (``microasm.engines.verilator_executable``, built with tracing support, switched on
    at run time by ``--vcd``; cached by content on disk, and per process) with ``--host``."""
    fmt = isa.FORMATS[fmt] if isinstance(fmt, str) else fmt
    return [str(_host_executable(fmt.name, ucode_depth, dmem_depth)), "--host"]


@functools.cache
def _host_executable(fname, ucode_depth, dmem_depth):
    return verilator_executable(fname, ucode_depth, dmem_depth)


class AmaranthTransport(BusTransport):
    """One Amaranth simulation of the RAP, alive across calls: an async testbench serves batches
    of bus operations from a queue, and :meth:`execute` advances the simulation until its batch
    is answered (between batches the bus idles for one cycle)."""

    zeroed = True
    name = "amaranth"

    def __init__(self, fmt, ucode_depth, dmem_depth, vcd=None):
        from contextlib import ExitStack

        from amaranth.hdl import ClockDomain, Module
        from amaranth.sim import Simulator

        from rtl.core import RAP

        self.dut = dut = RAP(fmt, ucode_depth=ucode_depth, dmem_depth=dmem_depth)
        top = Module()
        top.domains.sync = ClockDomain("sync")
        top.submodules.rap = dut
        self._queue = deque()
        self._counts = {"total_cycles": 0, "run_cycles": 0}
        self.sim = Simulator(top)
        self.sim.add_clock(1e-8, domain="sync")
        self.sim.add_testbench(self._serve)
        self._stack = ExitStack()
        self._wave = None
        if vcd is not None:          # written raw, given readable names and a .gtkw on close
            from . import waves
            Path(vcd).parent.mkdir(parents=True, exist_ok=True)     # as the Verilator session does
            self._wave = waves.Output(vcd)
            self._raw = self._wave.tmp_vcd.with_name(self._wave.tmp_vcd.name + ".raw")
            self._stack.enter_context(self.sim.write_vcd(str(self._raw)))

    async def _serve(self, ctx):
        dut, counts = self.dut, self._counts

        async def tick():
            await ctx.tick()
            counts["total_cycles"] += 1

        while True:
            if not self._queue:
                await tick()
                continue
            job = self._queue.popleft()
            for op in job["ops"]:
                kind = op[0]
                if kind in "wW":
                    addr, stride, vals = (op[1], 0, [op[2]]) if kind == "w" else op[1:]
                    ctx.set(dut.bus_we, 1)
                    for i, v in enumerate(vals):
                        ctx.set(dut.bus_addr, addr + i * stride)
                        ctx.set(dut.bus_wdata, int(v))
                        await tick()
                    ctx.set(dut.bus_we, 0)
                elif kind in "rR":
                    addr, stride, n = (op[1], 0, 1) if kind == "r" else op[1:]
                    vals = []
                    ctx.set(dut.bus_re, 1)
                    for i in range(n):
                        ctx.set(dut.bus_addr, addr + i * stride)
                        await tick()
                        vals.append(ctx.get(dut.bus_rdata))
                    ctx.set(dut.bus_re, 0)
                    job["answers"].append(vals[0] if kind == "r" else vals)
                elif kind == "g":
                    k = 0
                    while not ctx.get(dut.done) and k < op[1]:
                        await tick()
                        k += 1
                    counts["run_cycles"] += k
                    job["answers"].append((bool(ctx.get(dut.done)), k))
                else:
                    job["error"] = f"unknown bus operation {kind!r}"
                    break
            job["done"] = True

    def execute(self, ops):
        job = {"ops": list(ops), "answers": [], "done": False}
        self._queue.append(job)
        while not job["done"]:
            self.sim.advance()
        if "error" in job:
            raise ValueError(f"AmaranthTransport: {job['error']}")
        return job["answers"]

    def stats(self):
        return dict(self._counts)

    def close(self):
        self._stack.close()
        if self._wave is None:
            return
        from . import waves
        from .engines import AMARANTH_PERIOD_FS
        wave, self._wave = self._wave, None
        try:
            with wave:
                waves.clean_vcd(self._raw, wave.tmp_vcd)
                window = (0, self._counts["total_cycles"] * AMARANTH_PERIOD_FS)
                waves.write_gtkw(wave.tmp_gtkw, wave.tmp_vcd, window, shown=wave)
                wave.commit()
        finally:
            self._raw.unlink(missing_ok=True)


# --------------------------------------------------------------------------------------------
# Back ends: the ISS, and any bus transport
# --------------------------------------------------------------------------------------------

class _IssBackend:
    name = "iss"

    def __init__(self, image, rounding, ftz):
        from golden.iss import ISS
        self.iss = ISS(image)
        self.rounding, self.ftz = rounding, ftz
        self.dmem = list(image.data) + [0] * (image.dmem_depth - len(image.data))
        self.state = None          # registers after the last run (None: after reset, zeros)
        self.cycles_run = 0

    def write(self, addr, words):
        self.dmem[addr:addr + len(words)] = words          # ints (the session converted them)

    def read(self, addr, n):
        return self.dmem[addr:addr + n]

    def call(self, writes, pc, limit, max_cycles, reads):
        dmem = self.dmem
        for addr, words in writes:
            dmem[addr:addr + len(words)] = words
        # the host budget stops the run as CTRL.ABORT would: nothing issues from that cycle on
        budget = max_cycles < (1 << 32) and (not limit or max_cycles < limit)
        res = self.iss.run(rounding=self.rounding, ftz=self.ftz, cycle_limit=max_cycles if budget else limit,
                           start_pc=pc, dmem=self.dmem, max_cycles=max_cycles + 1, resume=self.state)
        self.dmem, self.state = res.dmem, res
        self.cycles_run += res.cycles
        reason = res.halt_reason
        hit = budget and reason == HaltReason.CYCLE_LIMIT
        halt = _Halt(res.cycles, HaltReason.ABORT if hit else reason, res.halt_pc, res.flags, hit)
        return halt, [self.read(a, n) for a, n in reads]

    def stats(self):
        return {"run_cycles": self.cycles_run}

    def close(self):
        pass


class _BusBackend:
    """Session operations as host-bus transfers (data words are split into 32-bit lanes)."""

    def __init__(self, transport, image, mode, limit):
        self.t = transport
        self.name = transport.name
        self.lanes = image.fmt.width // 32
        self.limit = None
        self._load(image, mode, limit)

    def _load(self, image, mode, limit):
        zeroed = self.t.zeroed
        ops = []
        for a, word in enumerate(image.ucode):
            lanes = [(word >> (32 * k)) & 0xFFFFFFFF for k in range(UCODE_LANES)]
            if any(lanes) or not zeroed:
                ops.append(("W", UCODE_BASE | (a << 3), 1, lanes))
        for a, word in enumerate(image.data):
            if word or not zeroed:
                ops.append(self._dwrite(a, [word]))
        ops += [("w", CSR_BASE | CSR.CTRL, CTRL_CLEAR), ("w", CSR_BASE | CSR.MODE, mode)]
        self.t.execute(ops + self._limit_ops(limit))

    def _limit_ops(self, limit):
        if limit == self.limit:
            return []
        self.limit = limit
        return [("w", CSR_BASE | CSR.CYCLE_LIMIT, limit)]

    def _dwrite(self, addr, words):
        if self.lanes == 1:                      # binary32: a word is one lane
            vals = [w & 0xFFFFFFFF for w in words]
        else:
            vals = [(int(w) >> (32 * k)) & 0xFFFFFFFF for w in words for k in range(self.lanes)]
        return ("W", DMEM_BASE | (addr << 1), 2 // self.lanes, vals)

    def _dread(self, addr, n):
        return ("R", DMEM_BASE | (addr << 1), 2 // self.lanes, n * self.lanes)

    def _join(self, vals):
        L = self.lanes
        if L == 1:
            return vals
        return [sum(vals[i + k] << (32 * k) for k in range(L)) for i in range(0, len(vals), L)]

    def write(self, addr, words):
        self.t.execute([self._dwrite(addr, words)])

    def read(self, addr, n):
        return self._join(self.t.execute([self._dread(addr, n)])[0])

    _STATUS_READS = (CSR.STATUS, CSR.CYCLES, CSR.HALT_PC, CSR.FLAGS)

    def _status_ops(self):
        return [("r", CSR_BASE | c) for c in self._STATUS_READS]

    def _halt(self, vals, budget_hit=False):
        status, cycles, halt_pc, flags = vals
        if status & STATUS_START_IGNORED:
            raise EngineError(f"{self.name}: START was ignored (the core was busy)")
        return _Halt(cycles, HaltReason((status >> STATUS_REASON_SHIFT) & 0xF), halt_pc, flags, budget_hit)

    def call(self, writes, pc, limit, max_cycles, reads):
        ops = self._limit_ops(limit) + [self._dwrite(a, w) for a, w in writes]
        ops += [("w", CSR_BASE | CSR.START_PC, pc), ("w", CSR_BASE | CSR.CTRL, CTRL_START), ("g", max_cycles)]
        ops += self._status_ops() + [self._dread(a, n) for a, n in reads]
        ans = self.t.execute(ops)
        done, _ = ans[0]
        if not done:
            return self._abort(), []
        return self._halt(ans[1:5]), [self._join(v) for v in ans[5:]]

    def _abort(self):
        ans = self.t.execute([("w", CSR_BASE | CSR.CTRL, CTRL_ABORT), ("g", ABORT_DRAIN)] + self._status_ops())
        if not ans[0][0]:
            raise EngineError(f"{self.name}: the core did not stop within {ABORT_DRAIN} cycles of CTRL.ABORT")
        return self._halt(ans[1:], budget_hit=True)

    def stats(self):
        return self.t.stats()

    def close(self):
        self.t.close()


# --------------------------------------------------------------------------------------------
# The session
# --------------------------------------------------------------------------------------------

@dataclass
class _Counters:
    calls: int = 0
    seconds: float = 0.0


class Session:
    """One loaded program on one engine; see the module docstring."""

    def __init__(self, image, engine="iss", *, rounding="rne", ftz=False, cycle_limit=0,
                 max_cycles=DEFAULT_MAX_CYCLES, vcd=None, timeout=DEFAULT_TIMEOUT):
        from .engines import _check_image
        _check_image(image)
        self.image, self.fmt = image, image.fmt
        self.rounding, self.ftz = _rounding(rounding), bool(ftz)
        self.cycle_limit = self._check_limit(cycle_limit, "cycle_limit")
        if not isinstance(max_cycles, int) or not 0 < max_cycles < 1 << 63:
            raise ValueError(f"Session: max_cycles must be a positive int, not {max_cycles!r}")
        self.max_cycles = max_cycles
        self.counters = _Counters()
        mode = int(self.rounding) | (4 if self.ftz else 0)
        self.engine = engine.name if isinstance(engine, BusTransport) else engine
        self._b = self._backend(engine, mode, vcd, timeout)
        self._closed = False

    def _backend(self, engine, mode, vcd, timeout):
        image = self.image
        if engine == "iss":
            if vcd is not None:
                raise ValueError("Session: vcd needs the amaranth or verilator engine")
            return _IssBackend(image, self.rounding, self.ftz)
        if isinstance(engine, BusTransport):
            if vcd is not None:
                raise ValueError("Session: vcd is an option of the amaranth and verilator engines, "
                                 "not of a given transport")
            t = engine
        elif engine == "amaranth":
            t = AmaranthTransport(self.fmt, image.ucode_depth, image.dmem_depth, vcd=vcd)
        elif engine == "verilator":
            argv = host_command(self.fmt, image.ucode_depth, image.dmem_depth)
            if vcd is not None:
                Path(vcd).parent.mkdir(parents=True, exist_ok=True)
                argv += ["--vcd", vcd]
            t = PipeTransport(argv, timeout=timeout)
        else:
            raise ValueError(f"Session: unknown engine {engine!r} (choose from {', '.join(ENGINES)})")
        try:
            return _BusBackend(t, image, mode, self.cycle_limit)
        except BaseException:
            t.close()
            raise

    @staticmethod
    def _check_limit(limit, what):
        if not isinstance(limit, int) or not 0 <= limit < 1 << 32:
            raise ValueError(f"Session: {what} must be an int from 0 to 2**32-1, not {limit!r}")
        return limit

    # -- context manager
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if not self._closed:
            self._closed = True
            self._b.close()

    # -- symbols
    def _symbol(self, name, section):
        sym = self.image.symbols.get(name)
        if sym is None or sym.section != section:
            kind = "data symbol" if section == "data" else "entry point (text label)"
            known = sorted(n for n, s in self.image.symbols.items() if s.section == section)
            raise ValueError(f"unknown {kind} {name!r} (known: {', '.join(known) or 'none'})")
        return sym

    def _bits_for(self, name, bits):
        sym = self._symbol(name, "data")
        b = np.asarray(bits).ravel()
        if b.size != sym.size:
            raise ValueError(f"symbol {name!r} holds {sym.size} words, got {b.size} values")
        if b.dtype.kind not in "ui" and b.size:
            raise ValueError(f"symbol {name!r}: bit patterns must be integers, not {b.dtype}")
        words = [int(x) for x in b.tolist()]
        if any(w < 0 or w >> self.fmt.width for w in words):
            raise ValueError(f"symbol {name!r}: bit patterns must fit in {self.fmt.width} bits")
        return sym.address, words

    def _live(self):
        if self._closed:
            raise RuntimeError("Session is closed")

    def write_bits(self, name, bits):
        self._live()
        self._b.write(*self._bits_for(name, bits))

    def write(self, name, values):
        self.write_bits(name, encode(values, self.fmt, f"symbol {name!r}"))

    def read_bits(self, name):
        self._live()
        sym = self._symbol(name, "data")
        return np.array(self._b.read(sym.address, sym.size), dtype=np.uint64)

    def read(self, name):
        return decode(self.read_bits(name), self.fmt)

    # -- calls
    def call(self, entry, inputs=None, outputs=(), *, input_bits=None, cycle_limit=None):
        """Write ``inputs`` (name -> floats) and ``input_bits`` (name -> bit patterns), run from
        the text label ``entry`` to done, read ``outputs`` (symbol names).  ``cycle_limit``
        overrides the session's CYCLE_LIMIT for this call."""
        self._live()
        pc = self._symbol(entry, "text").address
        limit = self.cycle_limit if cycle_limit is None else self._check_limit(cycle_limit, "cycle_limit")
        writes = [self._encoded(n, v) for n, v in (inputs or {}).items()]
        writes += [self._bits_for(n, b) for n, b in (input_bits or {}).items()]
        outputs = [outputs] if isinstance(outputs, str) else list(outputs)
        syms = [self._symbol(n, "data") for n in outputs]
        t0 = time.perf_counter()
        halt, words = self._b.call(writes, pc, limit, self.max_cycles, [(s.address, s.size) for s in syms])
        self.counters.calls += 1
        self.counters.seconds += time.perf_counter() - t0
        if halt.reason != HaltReason.HALT:
            detail = f"no done within {self.max_cycles} cycles, aborted; " if halt.budget_hit else ""
            raise SessionFault(entry, halt.reason, halt.halt_pc, halt.cycles, halt.flags, detail)
        bits = {n: np.array(w, dtype=np.uint64) for n, w in zip(outputs, words)}
        return CallResult(outputs={n: self._decode(w) for n, w in zip(outputs, words)}, bits=bits,
                          cycles=halt.cycles, halt_reason=halt.reason, halt_pc=halt.halt_pc, flags=halt.flags)

    def _encoded(self, name, values):
        """(address, words) of an input given as floats (bit patterns of the format: no range check)."""
        sym = self._symbol(name, "data")
        words = _encode_words(values, self.fmt, f"input {name!r}")
        if len(words) != sym.size:
            raise ValueError(f"symbol {name!r} holds {sym.size} words, got {len(words)} values")
        return sym.address, words

    def _decode(self, words):
        if self.fmt.width == 64:
            return np.array(words, dtype=np.uint64).view(np.float64)
        return np.array(words, dtype=np.uint32).view(np.float32).astype(np.float64)

    def stats(self):
        """``calls``, ``seconds`` (wall time inside :meth:`call`) and the engine's cycle counters."""
        return {"calls": self.counters.calls, "seconds": self.counters.seconds, **self._b.stats()}
