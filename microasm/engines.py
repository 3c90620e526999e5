"""Hardware engines for ``microasm run``: run an assembled image on the RAP RTL and return the same
:class:`golden.iss.RunResult` as the instruction-set simulator.

``run(image, engine="amaranth" | "verilator", *, rounding, ftz, cycle_limit, start_pc, vcd=None)``

``vcd=PATH`` (both engines, one job) writes a waveform and a GTKWave save file ``PATH`` with
suffix ``.gtkw`` beside it that opens on the program's run (:mod:`microasm.waves`); a path that
cannot be written is a :class:`~microasm.errors.UsageError` before anything runs, and nothing is
left under ``PATH`` unless the run halted.

Both engines drive only the host bus of ``docs/architecture.md``: they write the microcode and
the initial data memory, MODE, START_PC and CYCLE_LIMIT, write CTRL.START, wait for STATUS.done
and read everything back (CSRs, the debug region for the registers, the whole data memory).

* ``amaranth`` — the Amaranth Python simulator (about a thousand cycles per second).
  :func:`run_batch_amaranth` runs many images in one simulation.
* ``verilator`` — Verilog from Amaranth compiled with the C++ harness ``rtl/sim/rap_harness.cpp``
  (by ``rtl/sim/verilator.py``, built once per design and cached by content) that reads a batch
  of programs from stdin and runs each to halt with no per-cycle Python; the model is built with
  ``--trace`` and ``vcd=PATH`` switches the waveform on at run time.
  :func:`run_batch` runs many images in one process launch (the differential tests use it).
"""

import os
import time
from pathlib import Path

from rtl import isa
from rtl.isa import CSR, HaltReason, RoundingMode

__all__ = ["run", "run_batch", "run_batch_amaranth", "ENGINES", "EngineError", "HarnessJob",
           "NoHaltError", "verilator_executable", "verilog_text", "sim_top", "DEFAULT_MAX_CYCLES"]

ENGINES = ("amaranth", "verilator")
DEFAULT_MAX_CYCLES = 10_000_000
AMARANTH_PERIOD_FS = 10_000_000    # the Amaranth simulation's clock period (10 ns; its VCD counts fs)
CFLAGS = ("-O2",)
# Verilator options of the RAP model: traced (the harness opens a waveform only when asked; names
# that start with "_", the unnamed wires, are not traced) with a 1 ns time unit, so the waveform's
# 10-unit cycle reads as 10 ns, as in the Amaranth engine's.
VERILATOR_FLAGS = ("--trace", "--timescale", "1ns/1ns")
UCODE_LANES = (isa.WORD_BITS + 31) // 32
CSR_BASE = isa.HOST_REGION["csr"][0]
DMEM_BASE = isa.HOST_REGION["dmem"][0]
UCODE_BASE = isa.HOST_REGION["ucode"][0]
DEBUG_BASE = isa.HOST_REGION["debug"][0]


class EngineError(RuntimeError):
    pass


class NoHaltError(EngineError):
    """The program did not halt within ``max_cycles`` (a simulator guard, not the CYCLE_LIMIT CSR)."""


def _check_image(image):
    from microasm.image import Image
    if not isinstance(image, Image):
        raise TypeError(f"run: image must be a microasm.image.Image, not {type(image).__name__}")
    if image.format not in isa.FORMATS:
        raise ValueError(f"run: unknown format {image.format!r}")
    if len(image.ucode) > image.ucode_depth:
        raise ValueError(f"run: {len(image.ucode)} microinstructions do not fit in ucode_depth "
                         f"{image.ucode_depth}")
    if len(image.data) > image.dmem_depth:
        raise ValueError(f"run: {len(image.data)} data words do not fit in dmem_depth {image.dmem_depth}")


def _settings(image, rounding, ftz, cycle_limit, start_pc):
    rounding = RoundingMode(rounding)
    pc = image.entry if start_pc is None else start_pc
    if not 0 <= pc < 1 << 16:
        raise ValueError(f"run: start_pc {pc} does not fit in 16 bits")
    if not 0 <= cycle_limit < 1 << 32:
        raise ValueError(f"run: cycle_limit {cycle_limit} does not fit in 32 bits")
    mode = isa.csr_field(CSR.MODE, "rounding").put(int(rounding)) | isa.csr_field(CSR.MODE, "fast").put(int(ftz))
    return mode, pc, int(cycle_limit)


def _result(cycles, status, halt_pc, flags, fregs, aregs, strides, zn, dmem):
    from golden.iss import RunResult
    reason = HaltReason(isa.csr_field(CSR.STATUS, "halt_reason").get(status))
    return RunResult(cycles=cycles, halt_reason=reason, halt_pc=halt_pc, flags=flags,
                     fregs=fregs, aregs=aregs, strides=strides, zflag=bool(zn & 1), nflag=bool(zn & 2),
                     fcc=bool(zn & 4), dmem=dmem)


def run(image, engine="amaranth", *, rounding=RoundingMode.RNE, ftz=False, cycle_limit=0, start_pc=None,
        vcd=None, max_cycles=DEFAULT_MAX_CYCLES):
    """Run ``image`` on the RTL; return a :class:`golden.iss.RunResult` (``issued`` is 0: the
    hardware does not count issued instructions)."""
    if engine not in ENGINES:
        raise ValueError(f"run: unknown engine {engine!r} (choose from {', '.join(ENGINES)})")
    _check_image(image)
    if engine == "amaranth":
        return _run_amaranth(image, rounding=rounding, ftz=ftz, cycle_limit=cycle_limit, start_pc=start_pc,
                             vcd=vcd, max_cycles=max_cycles)
    job = HarnessJob(image, rounding=rounding, ftz=ftz, cycle_limit=cycle_limit, start_pc=start_pc)
    return run_batch([job], vcd=vcd, max_cycles=max_cycles)[0]


# --------------------------------------------------------------------------------------------
# Amaranth simulator
# --------------------------------------------------------------------------------------------

def run_image(image, engine, *, rounding, ftz, cycle_limit, vcd=None, max_cycles=DEFAULT_MAX_CYCLES):
    """Run ``image`` on any engine: ``iss`` (:func:`golden.iss.run`) or one of :data:`ENGINES`.
    A cycle limit that does not fit the 32-bit CSR, or a program that runs past ``max_cycles``,
    is a :class:`UsageError` with the same message on every engine."""
    from .errors import UsageError
    if not 0 <= cycle_limit < 1 << 32:
        raise UsageError(f"the cycle limit {cycle_limit} does not fit in the 32-bit CYCLE_LIMIT CSR")
    try:
        if engine == "iss":
            from golden.iss import IssueFault
            from golden.iss import run as run_iss
            try:
                return run_iss(image, rounding=rounding, ftz=ftz, cycle_limit=cycle_limit, max_cycles=max_cycles)
            except IssueFault as exc:
                # a folded unit issued again too early (a program the assembler's checker rejects):
                # what the hardware computes then is not defined, so the ISS refuses to predict it
                raise UsageError(f"{str(exc).removeprefix('ISS: ')}; the result is undefined on the "
                                 "hardware (the assembler's checker rejects such a program)") from None
            except RuntimeError as exc:
                if "no halt" not in str(exc):
                    raise
                raise NoHaltError(str(exc)) from None
        return run(image, engine=engine, rounding=rounding, ftz=ftz, cycle_limit=cycle_limit, vcd=vcd,
                   max_cycles=max_cycles)
    except NoHaltError:
        raise UsageError(f"the program did not halt within {max_cycles} cycles on the {engine} engine "
                         "(use --cycle-limit N to stop it earlier)") from None


def _run_amaranth(image, *, rounding, ftz, cycle_limit, start_pc, vcd, max_cycles):
    job = HarnessJob(image, rounding=rounding, ftz=ftz, cycle_limit=cycle_limit, start_pc=start_pc)
    return run_batch_amaranth([job], vcd=vcd, max_cycles=max_cycles)[0]


def run_batch_amaranth(jobs, vcd=None, max_cycles=DEFAULT_MAX_CYCLES, stats=None, gated=False):
    """Run ``jobs`` on the Amaranth simulator, one simulation per configuration; the core is
    reset between programs and only memory lanes that differ from what the memories hold are
    written (a fresh simulation starts with zeroed memories).  ``gated``: the core with the gated
    unit clocks of the Verilator model (``rtl.core.gateable_units``), to test them here."""
    import time

    from amaranth.hdl import ClockDomain, Module
    from amaranth.sim import Simulator

    from rtl.core import RAP, gateable_units
    jobs = [j if isinstance(j, HarnessJob) else HarnessJob(j) for j in jobs]
    if vcd is not None and len(jobs) != 1:
        raise ValueError("run_batch_amaranth: vcd needs exactly one job")
    if vcd is not None:
        from . import waves
        waves.check_path(vcd)            # before the design is elaborated
    results = [None] * len(jobs)
    for (fname, ud, dd), idx in _groups(jobs).items():
        fmt = isa.FORMATS[fname]
        lanes = fmt.width // 32
        dut = RAP(fmt, ucode_depth=ud, dmem_depth=dd, gated_units=gateable_units(fmt) if gated else ())
        top = Module()
        top.domains.sync = cd = ClockDomain("sync")
        top.submodules.rap = dut
        outs = {}
        counters = {"run": 0, "total": 0, "start": 0, "end": 0}

        async def tb(ctx, idx=idx, dut=dut, cd=cd, lanes=lanes, outs=outs, ud=ud, dd=dd, counters=counters):
            ushadow = {}
            dshadow = {}

            async def tick():
                await ctx.tick()
                counters["total"] += 1

            async def write(addr, value):
                ctx.set(dut.bus_addr, addr)
                ctx.set(dut.bus_wdata, value)
                ctx.set(dut.bus_we, 1)
                await tick()
                ctx.set(dut.bus_we, 0)

            async def read_many(addrs):
                vals = []
                ctx.set(dut.bus_re, 1)
                for a in addrs:
                    ctx.set(dut.bus_addr, a)
                    await tick()
                    vals.append(ctx.get(dut.bus_rdata))
                ctx.set(dut.bus_re, 0)
                return vals

            for k in idx:
                job = jobs[k]
                img = job.image
                ctx.set(cd.rst, 1)
                await tick()
                ctx.set(cd.rst, 0)
                want = {}
                for a, word in enumerate(img.ucode):
                    for lane in range(UCODE_LANES):
                        want[(a << 3) | lane] = (word >> (32 * lane)) & 0xFFFFFFFF
                for key in set(want) | set(ushadow):
                    v = want.get(key, 0)
                    if ushadow.get(key, 0) != v:
                        await write(UCODE_BASE | key, v)
                ushadow = {key: v for key, v in want.items() if v}
                want = {}
                for a, word in enumerate(img.data):
                    for lane in range(lanes):
                        want[(a << 1) | lane] = (word >> (32 * lane)) & 0xFFFFFFFF
                for key in set(want) | set(dshadow):
                    v = want.get(key, 0)
                    if dshadow.get(key, 0) != v:
                        await write(DMEM_BASE | key, v)
                await write(CSR_BASE | CSR.MODE, job.mode)
                await write(CSR_BASE | CSR.START_PC, job.pc)
                await write(CSR_BASE | CSR.CYCLE_LIMIT, job.limit)
                counters["start"] = counters["total"]
                await write(CSR_BASE | CSR.CTRL, isa.csr_field(CSR.CTRL, "start").put())
                n = 0
                while not ctx.get(dut.done):
                    await tick()
                    n += 1
                    if n > max_cycles:
                        outs[k] = None
                        break
                counters["run"] += n
                counters["end"] = counters["total"]
                if outs.get(k, 0) is None:
                    continue
                csr = await read_many([CSR_BASE | CSR.CYCLES, CSR_BASE | CSR.STATUS, CSR_BASE | CSR.HALT_PC,
                                       CSR_BASE | CSR.FLAGS])
                regs = await read_many([DEBUG_BASE | (r << 1) | lane for r in range(isa.NUM_FREGS)
                                        for lane in range(lanes)])
                misc = await read_many([DEBUG_BASE | 0x80 + j for j in range(16)] + [DEBUG_BASE | 0x90])
                keys = [(a << 1) | lane for a in range(dd) for lane in range(lanes)]
                mem = await read_many([DMEM_BASE | key for key in keys])
                dshadow = {key: v for key, v in zip(keys, mem) if v}
                outs[k] = (csr, regs, misc, mem)

        sim = Simulator(top)
        sim.add_clock(AMARANTH_PERIOD_FS * 1e-15, domain="sync")
        sim.add_testbench(tb)
        t0 = time.perf_counter()
        if vcd is not None:
            _amaranth_waveform(sim, vcd, counters, outs)
        else:
            sim.run()
        if stats is not None:
            stats["seconds"] = stats.get("seconds", 0) + time.perf_counter() - t0
            stats["run_cycles"] = stats.get("run_cycles", 0) + counters["run"]
            stats["total_cycles"] = stats.get("total_cycles", 0) + counters["total"]

        def join(vals, lanes=lanes):
            return [sum(vals[i + j] << (32 * j) for j in range(lanes)) for i in range(0, len(vals), lanes)]

        for k in idx:
            if outs.get(k) is None:
                raise NoHaltError(f"amaranth engine: no halt within {max_cycles} cycles")
            csr, regs, misc, mem = outs[k]
            cycles, status, halt_pc, flags = csr
            results[k] = _result(cycles, status, halt_pc, flags, join(regs), misc[:8], misc[8:16], misc[16],
                                 join(mem))
    return results


def _amaranth_waveform(sim, vcd, counters, outs):
    """Run ``sim`` writing the waveform ``vcd`` (with readable names) and its ``.gtkw``; nothing
    is left under ``vcd`` unless the program halted."""
    from . import waves
    with waves.Output(vcd) as out:
        raw = out.tmp_vcd.with_name(out.tmp_vcd.name + ".raw")
        try:
            with sim.write_vcd(str(raw)):
                sim.run()
            if None in outs.values():
                out.discard()
                return
            waves.clean_vcd(raw, out.tmp_vcd)
        finally:
            raw.unlink(missing_ok=True)
        # the clock rises half a period into each tick: the window runs from the START write's
        # cycle to the end of the cycle where done was seen
        window = (counters["start"] * AMARANTH_PERIOD_FS, counters["end"] * AMARANTH_PERIOD_FS)
        waves.write_gtkw(out.tmp_gtkw, out.tmp_vcd, window, shown=out)
        out.commit()


def _groups(jobs):
    groups = {}
    for k, job in enumerate(jobs):
        img = job.image
        groups.setdefault((img.format, img.ucode_depth, img.dmem_depth), []).append(k)
    return groups


# --------------------------------------------------------------------------------------------
# Verilator
# --------------------------------------------------------------------------------------------

class HarnessJob:
    """One program run for :func:`run_batch`."""

    def __init__(self, image, *, rounding=RoundingMode.RNE, ftz=False, cycle_limit=0, start_pc=None):
        _check_image(image)
        self.image = image
        self.mode, self.pc, self.limit = _settings(image, rounding, ftz, cycle_limit, start_pc)


def _rtl_root():
    import rtl
    return Path(rtl.__file__).resolve().parent


def _harness_source(fname="rap_harness.cpp"):
    """A C++ source of the harness (``rtl/sim/``); the batch harness gets the defines of
    :func:`_harness` first."""
    return (_rtl_root() / "sim" / fname).read_text()


def _harness(fmt, ucode_depth, dmem_depth):
    defs = {
        "UCODE_LANES": UCODE_LANES, "DMEM_LANES": fmt.width // 32,
        "UCODE_DEPTH": f"{ucode_depth}u", "DMEM_DEPTH": f"{dmem_depth}u", "NUM_FREGS": isa.NUM_FREGS,
        "CSR_BASE": f"0x{CSR_BASE:x}u", "DMEM_BASE": f"0x{DMEM_BASE:x}u", "UCODE_BASE": f"0x{UCODE_BASE:x}u",
        "DEBUG_BASE": f"0x{DEBUG_BASE:x}u",
    }
    defs.update({f"CSR_{c.name}": f"{int(c)}u" for c in CSR})
    head = "".join(f"#define {k} {v}\n" for k, v in defs.items())
    return head + _harness_source()


def _harness_files(fmt, ucode_depth, dmem_depth):
    """The C++ of a RAP model's one executable: the batch harness (:func:`_harness`), the
    interactive one (``rtl/sim/rap_host.cpp``, ``--host``), their bus helpers and the dispatcher."""
    return {"rap_main.cpp": _harness_source("rap_main.cpp"), "rap_bus.h": _harness_source("rap_bus.h"),
            "rap_harness.cpp": _harness(fmt, ucode_depth, dmem_depth), "rap_host.cpp": _harness_source("rap_host.cpp")}


_VERILOG_CACHE = {}
# the Verilator model's register-file banks where they differ from the FPGA build's
# (isa.REGFILE_BANKS; :func:`sim_top`)
SIM_BANKS = {"binary32": "lutram"}


def sim_top(fmt, ucode_depth, dmem_depth):
    """The RAP wrapped for the C++ harness: the same ports, but the reset input ``rst_req`` and
    the bus inputs go through a flip-flop first (``rtl/sim/rap_bus.h`` drives them a cycle ahead).
    Logic that depends combinationally on a primary input (Amaranth folds a domain's reset into
    every next-state expression; the sequencer takes START and the CSR writes from the bus) is
    evaluated again by Verilator at every ``eval()``, both clock edges (its input-combinational
    phase); behind a register it runs once per edge.  The units whose clock may be gated
    (:func:`rtl.core.gateable_units`) are gated: an idle pipeline is not evaluated.  The register
    file's banks are ``SIM_BANKS`` whatever the FPGA build takes (the same values in the same
    cycles, ``rtl/regfile.py``): distributed-RAM banks read at the registered address cost the
    model less than block-RAM ones (binary32: 14.10 M against 15.22 M instructions per PUMA 560
    period, ``benchmarks/bench_verilator_work.py``)."""
    from amaranth.hdl import ClockDomain, ClockSignal, Elaboratable, Module, Signal

    from rtl.core import RAP, gateable_units

    class SimTop(Elaboratable):
        def __init__(self):
            self.rap = RAP(fmt, ucode_depth=ucode_depth, dmem_depth=dmem_depth, gated_units=gateable_units(fmt),
                           banks=SIM_BANKS.get(fmt.name))
            self.rst_req = Signal()
            self.raw = ClockDomain("raw", reset_less=True)
            # the primary bus inputs, registered into the RAP's own
            self.bus_in = {n: Signal.like(getattr(self.rap, n), name=n)
                           for n in ("bus_addr", "bus_wdata", "bus_we", "bus_re")}

        def elaborate(self, platform):
            m = Module()
            m.domains.raw = self.raw
            m.domains.sync = sync = ClockDomain("sync")
            rst_q = Signal(init=1)
            m.d.raw += rst_q.eq(self.rst_req)
            m.d.comb += [sync.clk.eq(ClockSignal("raw")), sync.rst.eq(rst_q)]
            m.d.raw += [getattr(self.rap, n).eq(p) for n, p in self.bus_in.items()]
            m.submodules.rap = self.rap
            return m

    top = SimTop()
    r = top.rap
    ports = [top.raw.clk, top.rst_req, *top.bus_in.values(), r.bus_rdata, r.done]
    return top, ports


def _rtl_hash():
    """SHA-256 of every RTL source file, of :func:`sim_top` (the harness wrapper lives here) and
    the Amaranth version: the key of converted Verilog."""
    import hashlib
    import inspect

    import amaranth
    h = hashlib.sha256(amaranth.__version__.encode())
    root = _rtl_root()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    h.update(inspect.getsource(sim_top).encode())
    return h.hexdigest()[:24]


def verilog_text(fmt, ucode_depth=isa.DEFAULT_UCODE_DEPTH, dmem_depth=isa.DEFAULT_DMEM_DEPTH, sim=False):
    """Verilog of the RAP top level (module ``rap``; ``sim=True``: the harness wrapper of
    :func:`sim_top`, ports ``raw_clk``, ``rst_req`` and the bus).  Converting the whole core takes
    tens of seconds, so the text is memoised per process and cached on disk next to the Verilator
    builds, keyed by the hash of the RTL sources."""
    from amaranth.back import verilog

    from rtl.core import RAP
    from rtl.sim.verilator import cache_dir, progress, readable_names, to_verilog
    fmt = isa.FORMATS[fmt] if isinstance(fmt, str) else fmt
    key = (fmt.name, ucode_depth, dmem_depth, sim)
    if key in _VERILOG_CACHE:
        return _VERILOG_CACHE[key]
    kind = "sim" if sim else "top"
    path = cache_dir() / "verilog" / f"rap-{fmt.short}-u{ucode_depth}-d{dmem_depth}-{kind}-{_rtl_hash()}.v"
    if path.exists():
        text = path.read_text()
    else:
        t0 = time.monotonic()
        progress(f"converting the {fmt.name} RAP (ucode {ucode_depth}, data {dmem_depth}) to Verilog ...")
        if sim:
            top, ports = sim_top(fmt, ucode_depth, dmem_depth)
            text = readable_names(verilog.convert(top, name="rap", ports=ports, emit_src=False))
        else:
            text = to_verilog(RAP(fmt, ucode_depth=ucode_depth, dmem_depth=dmem_depth), name="rap")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
        progress(f"converted to Verilog in {time.monotonic() - t0:.0f} s")
    _VERILOG_CACHE[key] = text
    return text


def verilator_executable(fmt, ucode_depth=isa.DEFAULT_UCODE_DEPTH, dmem_depth=isa.DEFAULT_DMEM_DEPTH):
    """The compiled harness of one RAP configuration (built once, cached by content): the batch
    harness, or with ``--host`` first the interactive one of ``microasm.host`` (one Verilator build
    serves both).  It is built with ``--trace`` (:data:`VERILATOR_FLAGS`) and writes a waveform
    only when run with ``--vcd PATH``, so traced and untraced runs share one model."""
    from rtl.sim.verilator import build_executable
    fmt = isa.FORMATS[fmt] if isinstance(fmt, str) else fmt
    text = verilog_text(fmt, ucode_depth, dmem_depth, sim=True)
    name = f"rap-{fmt.short}-u{ucode_depth}-d{dmem_depth}"
    return build_executable(name, {"rap.v": text}, "rap", _harness_files(fmt, ucode_depth, dmem_depth),
                            cflags=CFLAGS, verilator_flags=tuple(VERILATOR_FLAGS))


def _job_text(job):
    img = job.image
    digits = img.fmt.width // 4
    parts = [f"J {job.mode:x} {job.pc:x} {job.limit:x} {len(img.ucode):x} {len(img.data):x}"]
    parts += [format(w, "x") for w in img.ucode]
    parts += [format(w, f"0{digits}x") for w in img.data]
    return "\n".join(parts)


def _parse(lines, image):
    lanes = image.fmt.width // 32
    r = lines[0].split()
    cycles, status, halt_pc, flags = (int(x, 16) for x in r[1:5])
    fregs = [int(x, 16) for x in lines[1].split()[1:]]
    misc = [int(x, 16) for x in lines[2].split()[1:]]
    mem32 = [0] * (image.dmem_depth * lanes)
    for item in lines[3].split()[1:]:
        a, v = item.split(":")
        mem32[int(a, 16)] = int(v, 16)
    dmem = [sum(mem32[i + k] << (32 * k) for k in range(lanes)) for i in range(0, len(mem32), lanes)]
    return _result(cycles, status, halt_pc, flags, fregs, misc[:8], misc[8:16], misc[16], dmem)


def run_batch(jobs, vcd=None, max_cycles=DEFAULT_MAX_CYCLES, stats=None):
    """Run ``jobs`` (:class:`HarnessJob` or images) on Verilator, batched per configuration (one
    process launch each); return the results in order.  ``vcd`` (only with a single job) writes a
    waveform from the tracing build.  ``stats``, a dict, receives ``run_cycles`` (cycles spent
    running programs), ``total_cycles`` (with the bus transfers), ``seconds`` (wall clock of the
    harness), ``cpu_seconds`` and ``run_cpu_seconds`` (CPU time, all / in the run phases)."""
    jobs = [j if isinstance(j, HarnessJob) else HarnessJob(j) for j in jobs]
    if vcd is not None and len(jobs) != 1:
        raise ValueError("run_batch: vcd needs exactly one job")
    if vcd is not None:
        from . import waves
        with waves.Output(vcd) as out:       # the path is checked before a model is built
            results, info = _run_groups(jobs, max_cycles, stats, out.tmp_vcd)
            waves.write_gtkw(out.tmp_gtkw, out.tmp_vcd, (info["wave_start"], info["wave_end"]),
                             shown=out)
            out.commit()
        return results
    return _run_groups(jobs, max_cycles, stats)[0]


WINDOW_KEYS = ("wave_start", "wave_end")     # the harness's waveform times of the run (not stats)


def _run_groups(jobs, max_cycles, stats, vcd=None):
    import subprocess
    results = [None] * len(jobs)
    info = {}
    for (fname, ud, dd), idx in _groups(jobs).items():
        exe = verilator_executable(fname, ud, dd)
        args = [str(exe), "--max-cycles", str(max_cycles)] + (["--vcd", str(vcd)] if vcd is not None else [])
        text = "\n".join(_job_text(jobs[k]) for k in idx) + "\nE\n"
        proc = subprocess.run(args, input=text.encode(), capture_output=True)
        if proc.returncode != 0:
            raise EngineError(f"verilator harness exited with {proc.returncode}: {proc.stderr.decode()[-2000:]}")
        lines = proc.stdout.decode().splitlines()
        pos = 0
        for k in idx:
            if pos >= len(lines):
                raise EngineError("verilator harness: output ended early")
            if lines[pos] == "T":
                raise NoHaltError(f"verilator engine: no halt within {max_cycles} cycles")
            results[k] = _parse(lines[pos:pos + 4], jobs[k].image)
            pos += 4
        for item in proc.stderr.decode().split():
            if "=" in item:
                key, val = item.split("=", 1)
                if key in WINDOW_KEYS:
                    info[key] = int(val)
                elif stats is not None:
                    stats[key] = stats.get(key, 0) + float(val)
    return results, info


