"""Hardware engines for ``microasm run``: run an assembled image on the RAP RTL and return the same
:class:`golden.iss.RunResult` as the instruction-set simulator.

``run(image, engine="amaranth" | "verilator", *, rounding, ftz, cycle_limit, start_pc, vcd=None)``

Both engines drive only the host bus of ``docs/architecture.md``: they write the microcode and
the initial data memory, MODE, START_PC and CYCLE_LIMIT, write CTRL.START, wait for STATUS.done
and read everything back (CSRs, the debug region for the registers, the whole data memory).

* ``amaranth`` — the Amaranth Python simulator (about a thousand cycles per second);
  ``vcd=PATH`` writes a waveform and a GTKWave save file ``PATH`` with suffix ``.gtkw`` beside
  it.  :func:`run_batch_amaranth` runs many images in one simulation.
* ``verilator`` — Verilog from Amaranth compiled with a C++ harness (``rtl/sim/verilator.py``,
  built once per design and cached by content) that reads a batch of programs from stdin and runs
  each to halt with no per-cycle Python; ``vcd=PATH`` uses a separately cached tracing build.
  :func:`run_batch` runs many images in one process launch (the differential tests use it).
"""

import os
from pathlib import Path

from . import isa
from .isa import CSR, HaltReason, RoundingMode

__all__ = ["run", "run_batch", "run_batch_amaranth", "ENGINES", "EngineError", "HarnessJob",
           "verilator_executable", "verilog_text", "sim_top", "DEFAULT_MAX_CYCLES"]

ENGINES = ("amaranth", "verilator")
DEFAULT_MAX_CYCLES = 10_000_000
CFLAGS = ("-O2",)
UCODE_LANES = (isa.WORD_BITS + 31) // 32
CSR_BASE = isa.HOST_REGION["csr"][0]
DMEM_BASE = isa.HOST_REGION["dmem"][0]
UCODE_BASE = isa.HOST_REGION["ucode"][0]
DEBUG_BASE = isa.HOST_REGION["debug"][0]


class EngineError(RuntimeError):
    pass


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
    mode = int(rounding) | (4 if ftz else 0)
    return mode, pc, int(cycle_limit)


def _result(cycles, status, halt_pc, flags, fregs, aregs, strides, zn, dmem):
    from golden.iss import RunResult
    return RunResult(cycles=cycles, halt_reason=HaltReason((status >> 4) & 0xF), halt_pc=halt_pc, flags=flags,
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

def gtkw_traces(dut):
    """Signals for the GTKWave save file: pcs, the issuing instruction's fields, unit valid and
    result, register-file writes (``RAP.probes``, filled in when the design is elaborated)."""
    return list(getattr(dut, "probes", {}).values())


def _run_amaranth(image, *, rounding, ftz, cycle_limit, start_pc, vcd, max_cycles):
    job = HarnessJob(image, rounding=rounding, ftz=ftz, cycle_limit=cycle_limit, start_pc=start_pc)
    return run_batch_amaranth([job], vcd=vcd, max_cycles=max_cycles)[0]


def run_batch_amaranth(jobs, vcd=None, max_cycles=DEFAULT_MAX_CYCLES, stats=None):
    """Run ``jobs`` on the Amaranth simulator, one simulation per configuration; the core is
    reset between programs and only memory lanes that differ from what the memories hold are
    written (a fresh simulation starts with zeroed memories)."""
    import time

    from amaranth.hdl import ClockDomain, Module
    from amaranth.sim import Simulator

    from .core import RAP
    jobs = [j if isinstance(j, HarnessJob) else HarnessJob(j) for j in jobs]
    if vcd is not None and len(jobs) != 1:
        raise ValueError("run_batch_amaranth: vcd needs exactly one job")
    results = [None] * len(jobs)
    for (fname, ud, dd), idx in _groups(jobs).items():
        fmt = isa.FORMATS[fname]
        lanes = fmt.width // 32
        dut = RAP(fmt, ucode_depth=ud, dmem_depth=dd)
        top = Module()
        top.domains.sync = cd = ClockDomain("sync")
        top.submodules.rap = dut
        outs = {}
        counters = {"run": 0, "total": 0}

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
                await write(CSR_BASE | CSR.CTRL, 1)
                n = 0
                while not ctx.get(dut.done):
                    await tick()
                    n += 1
                    if n > max_cycles:
                        outs[k] = None
                        break
                counters["run"] += n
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
        sim.add_clock(1e-8, domain="sync")
        sim.add_testbench(tb)
        t0 = time.perf_counter()
        if vcd is not None:
            vcd = Path(vcd)
            vcd.parent.mkdir(parents=True, exist_ok=True)
            with sim.write_vcd(str(vcd), str(vcd.with_suffix(".gtkw")), traces=gtkw_traces(dut)):
                sim.run()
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
                raise EngineError(f"amaranth engine: no halt within {max_cycles} cycles")
            csr, regs, misc, mem = outs[k]
            cycles, status, halt_pc, flags = csr
            results[k] = _result(cycles, status, halt_pc, flags, join(regs), misc[:8], misc[8:16], misc[16],
                                 join(mem))
    return results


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


HARNESS = r"""// RAP batch harness (generated by rtl/engines.py): runs programs read from stdin through the host bus.
#include <chrono>
#include <ctime>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>
#include "verilated.h"
#include "Vrap.h"
#if TRACE
#include "verilated_vcd_c.h"
#endif

static Vrap* top;
static uint64_t sim_time = 0, total_cycles = 0;
#if TRACE
static VerilatedVcdC* tfp = nullptr;
#endif

static void tick() {
    top->raw_clk = 1; top->eval();
#if TRACE
    if (tfp) tfp->dump(sim_time * 10 + 5);
#endif
    top->raw_clk = 0; top->eval();
#if TRACE
    if (tfp) tfp->dump(sim_time * 10 + 10);
#endif
    sim_time++;
}

static void bus_write(uint32_t addr, uint32_t value) {
    top->bus_addr = addr; top->bus_wdata = value; top->bus_we = 1; top->bus_re = 0;
    tick();
    top->bus_we = 0;
}

static uint32_t bus_read(uint32_t addr) {
    top->bus_addr = addr; top->bus_re = 1; top->bus_we = 0;
    tick();
    top->bus_re = 0;
    return top->bus_rdata;
}

static char* p;
static std::string token() {
    while (*p == ' ' || *p == '\n' || *p == '\r' || *p == '\t') p++;
    char* s = p;
    while (*p && *p != ' ' && *p != '\n' && *p != '\r' && *p != '\t') p++;
    return std::string(s, p - s);
}

// hex string -> 32-bit lanes, least significant first
static void hex_lanes(const std::string& h, uint32_t* out, int n) {
    for (int k = 0; k < n; k++) out[k] = 0;
    int len = (int)h.size();
    for (int i = 0; i < len; i++) {
        char c = h[len - 1 - i];
        uint32_t v = (c >= '0' && c <= '9') ? c - '0' : (c >= 'a' && c <= 'f') ? c - 'a' + 10 : c - 'A' + 10;
        if (i / 8 < n) out[i / 8] |= v << (4 * (i % 8));
    }
}

int main(int argc, char** argv) {
    VerilatedContext* ctx = new VerilatedContext;
    const char* vcd = nullptr;
    unsigned long long max_cycles = 10000000ULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--vcd") && i + 1 < argc) vcd = argv[++i];
        else if (!strcmp(argv[i], "--max-cycles") && i + 1 < argc) max_cycles = strtoull(argv[++i], nullptr, 10);
    }
    top = new Vrap{ctx};
#if TRACE
    if (vcd) {
        Verilated::traceEverOn(true);
        tfp = new VerilatedVcdC;
        top->trace(tfp, 99);
        tfp->open(vcd);
    }
#else
    if (vcd) { fprintf(stderr, "this build has no tracing\n"); return 2; }
#endif
    std::vector<char> buf;
    {
        char chunk[1 << 16];
        size_t n;
        while ((n = fread(chunk, 1, sizeof chunk, stdin)) > 0) buf.insert(buf.end(), chunk, chunk + n);
        buf.push_back(0);
    }
    p = buf.data();
    const int ULANES = UCODE_LANES, DLANES = DMEM_LANES;
    const uint32_t UDEPTH = UCODE_DEPTH, DDEPTH = DMEM_DEPTH;
    std::vector<uint32_t> ushadow(UDEPTH * ULANES, 0), dshadow(DDEPTH * DLANES, 0);
    top->raw_clk = 0; top->rst_req = 1; top->eval(); tick(); tick(); top->rst_req = 0;
    auto t0 = std::chrono::steady_clock::now();
    std::clock_t c0 = std::clock(), run_cpu = 0;
    unsigned long long run_cycles = 0;
    for (;;) {
        std::string tag = token();
        if (tag != "J") break;
        uint32_t mode = strtoul(token().c_str(), nullptr, 16);
        uint32_t pc = strtoul(token().c_str(), nullptr, 16);
        uint32_t limit = strtoul(token().c_str(), nullptr, 16);
        uint32_t nu = strtoul(token().c_str(), nullptr, 16);
        uint32_t nd = strtoul(token().c_str(), nullptr, 16);
        std::vector<uint32_t> uimg(UDEPTH * ULANES, 0), dimg(DDEPTH * DLANES, 0);
        for (uint32_t a = 0; a < nu; a++) hex_lanes(token(), &uimg[a * ULANES], ULANES);
        for (uint32_t a = 0; a < nd; a++) hex_lanes(token(), &dimg[a * DLANES], DLANES);
        // reset the core (registers, stacks, flags); the memories keep their contents, so write
        // only the lanes that differ from what they hold
        top->rst_req = 1; tick(); tick(); top->rst_req = 0;
        for (uint32_t i = 0; i < UDEPTH * ULANES; i++)
            if (uimg[i] != ushadow[i]) {
                bus_write(UCODE_BASE | ((i / ULANES) << 3) | (i % ULANES), uimg[i]);
                ushadow[i] = uimg[i];
            }
        for (uint32_t i = 0; i < DDEPTH * DLANES; i++)
            if (dimg[i] != dshadow[i]) bus_write(DMEM_BASE | ((i / DLANES) << 1) | (i % DLANES), dimg[i]);
        bus_write(CSR_BASE | CSR_MODE, mode);
        bus_write(CSR_BASE | CSR_START_PC, pc);
        bus_write(CSR_BASE | CSR_CYCLE_LIMIT, limit);
        bus_write(CSR_BASE | CSR_CTRL, 1);
        unsigned long long n = 0;
        bool timeout = false;
        std::clock_t r0 = std::clock();
        while (!top->done) {
            tick();
            if (++n > max_cycles) { timeout = true; break; }
        }
        run_cpu += std::clock() - r0;
        run_cycles += n;
        if (timeout) { printf("T\n"); fflush(stdout); continue; }
        uint32_t cycles = bus_read(CSR_BASE | CSR_CYCLES);
        uint32_t status = bus_read(CSR_BASE | CSR_STATUS);
        uint32_t halt_pc = bus_read(CSR_BASE | CSR_HALT_PC);
        uint32_t flags = bus_read(CSR_BASE | CSR_FLAGS);
        printf("R %x %x %x %x\nF", cycles, status, halt_pc, flags);
        for (int r = 0; r < NUM_FREGS; r++) {
            unsigned long long v = 0;
            for (int l = 0; l < DLANES; l++) v |= (unsigned long long)bus_read(DEBUG_BASE | (r << 1) | l) << (32 * l);
            printf(" %llx", v);
        }
        printf("\nA");
        for (int k = 0; k < 17; k++) printf(" %x", bus_read(DEBUG_BASE | (0x80 + k)));
        printf("\nM");
        for (uint32_t i = 0; i < DDEPTH * DLANES; i++) {
            uint32_t v = bus_read(DMEM_BASE | ((i / DLANES) << 1) | (i % DLANES));
            dshadow[i] = v;
            if (v) printf(" %x:%x", i, v);
        }
        printf("\n");
    }
    double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    double cpu = double(std::clock() - c0) / CLOCKS_PER_SEC, rcpu = double(run_cpu) / CLOCKS_PER_SEC;
    fprintf(stderr, "run_cycles=%llu total_cycles=%llu seconds=%.6f cpu_seconds=%.6f run_cpu_seconds=%.6f\n",
            run_cycles, (unsigned long long)sim_time, secs, cpu, rcpu);
    fflush(stdout);
#if TRACE
    if (tfp) { tfp->close(); }
#endif
    top->final();
    delete top;
    delete ctx;
    return 0;
}
"""


def _harness(fmt, ucode_depth, dmem_depth, trace):
    defs = {
        "TRACE": int(bool(trace)), "UCODE_LANES": UCODE_LANES, "DMEM_LANES": fmt.width // 32,
        "UCODE_DEPTH": f"{ucode_depth}u", "DMEM_DEPTH": f"{dmem_depth}u", "NUM_FREGS": isa.NUM_FREGS,
        "CSR_BASE": f"0x{CSR_BASE:x}u", "DMEM_BASE": f"0x{DMEM_BASE:x}u", "UCODE_BASE": f"0x{UCODE_BASE:x}u",
        "DEBUG_BASE": f"0x{DEBUG_BASE:x}u",
    }
    defs.update({f"CSR_{c.name}": f"{int(c)}u" for c in CSR})
    head = "".join(f"#define {k} {v}\n" for k, v in defs.items())
    return head + HARNESS


_VERILOG_CACHE = {}


def sim_top(fmt, ucode_depth, dmem_depth):
    """The RAP wrapped for the C++ harness: the same ports, but the reset input ``rst_req`` goes
    through a flip-flop first.  Amaranth folds a domain's reset into every next-state expression,
    so a reset that is a primary input would make Verilator re-evaluate all next-state logic on
    every ``eval()`` (its input-combinational phase); through a register it runs once per edge."""
    from amaranth.hdl import ClockDomain, ClockSignal, Elaboratable, Module, Signal

    from .core import RAP

    class SimTop(Elaboratable):
        def __init__(self):
            self.rap = RAP(fmt, ucode_depth=ucode_depth, dmem_depth=dmem_depth)
            self.rst_req = Signal()
            self.raw = ClockDomain("raw", reset_less=True)

        def elaborate(self, platform):
            m = Module()
            m.domains.raw = self.raw
            m.domains.sync = sync = ClockDomain("sync")
            rst_q = Signal(init=1)
            m.d.raw += rst_q.eq(self.rst_req)
            m.d.comb += [sync.clk.eq(ClockSignal("raw")), sync.rst.eq(rst_q)]
            m.submodules.rap = self.rap
            return m

    top = SimTop()
    r = top.rap
    ports = [top.raw.clk, top.rst_req, r.bus_addr, r.bus_wdata, r.bus_we, r.bus_re, r.bus_rdata, r.done]
    return top, ports


def _rtl_hash():
    """SHA-256 of every RTL source file (and the Amaranth version): the key of converted Verilog."""
    import hashlib

    import amaranth
    h = hashlib.sha256(amaranth.__version__.encode())
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:24]


def verilog_text(fmt, ucode_depth=isa.DEFAULT_UCODE_DEPTH, dmem_depth=isa.DEFAULT_DMEM_DEPTH, sim=False):
    """Verilog of the RAP top level (module ``rap``; ``sim=True``: the harness wrapper of
    :func:`sim_top`, ports ``raw_clk``, ``rst_req`` and the bus).  Converting the whole core takes
    tens of seconds, so the text is memoised per process and cached on disk next to the Verilator
    builds, keyed by the hash of the RTL sources."""
    from amaranth.back import verilog

    from .core import RAP
    from .sim.verilator import cache_dir, to_verilog
    fmt = isa.FORMATS[fmt] if isinstance(fmt, str) else fmt
    key = (fmt.name, ucode_depth, dmem_depth, sim)
    if key in _VERILOG_CACHE:
        return _VERILOG_CACHE[key]
    kind = "sim" if sim else "top"
    path = cache_dir() / "verilog" / f"rap-{fmt.short}-u{ucode_depth}-d{dmem_depth}-{kind}-{_rtl_hash()}.v"
    if path.exists():
        text = path.read_text()
    else:
        if sim:
            top, ports = sim_top(fmt, ucode_depth, dmem_depth)
            text = verilog.convert(top, name="rap", ports=ports, emit_src=False)
        else:
            text = to_verilog(RAP(fmt, ucode_depth=ucode_depth, dmem_depth=dmem_depth), name="rap")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    _VERILOG_CACHE[key] = text
    return text


def verilator_executable(fmt, ucode_depth=isa.DEFAULT_UCODE_DEPTH, dmem_depth=isa.DEFAULT_DMEM_DEPTH,
                         trace=False):
    """The compiled batch harness for one RAP configuration (built once, cached by content)."""
    from .sim.verilator import build_executable
    fmt = isa.FORMATS[fmt] if isinstance(fmt, str) else fmt
    text = verilog_text(fmt, ucode_depth, dmem_depth, sim=True)
    flags = ("--trace",) if trace else ()
    name = f"rap-{fmt.short}-u{ucode_depth}-d{dmem_depth}{'-trace' if trace else ''}"
    return build_executable(name, {"rap.v": text}, "rap", _harness(fmt, ucode_depth, dmem_depth, trace),
                            cflags=CFLAGS, verilator_flags=flags)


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
    import subprocess
    jobs = [j if isinstance(j, HarnessJob) else HarnessJob(j) for j in jobs]
    if vcd is not None and len(jobs) != 1:
        raise ValueError("run_batch: vcd needs exactly one job")
    results = [None] * len(jobs)
    for (fname, ud, dd), idx in _groups(jobs).items():
        exe = verilator_executable(fname, ud, dd, trace=vcd is not None)
        args = [str(exe), "--max-cycles", str(max_cycles)]
        if vcd is not None:
            Path(vcd).parent.mkdir(parents=True, exist_ok=True)
            args += ["--vcd", str(vcd)]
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
                raise EngineError(f"verilator engine: no halt within {max_cycles} cycles")
            results[k] = _parse(lines[pos:pos + 4], jobs[k].image)
            pos += 4
        if stats is not None:
            for item in proc.stderr.decode().split():
                if "=" in item:
                    key, val = item.split("=", 1)
                    stats[key] = stats.get(key, 0) + float(val)
    return results


