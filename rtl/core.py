"""RAP: the Robot Arithmetic Processor core (top level).

``RAP(fmt="binary32", ucode_depth=4096, dmem_depth=4096)`` is a :class:`wiring.Component` whose only
ports are the host bus of ``docs/architecture.md``::

    bus_addr  In(20)   word address (region in bits 19:18: CSRs, data memory, microcode, debug)
    bus_wdata In(32)
    bus_we    In(1)
    bus_re    In(1)
    bus_rdata Out(32)  valid in the cycle after bus_re
    done      Out(1)   STATUS.done (for an interrupt line; the host may as well poll STATUS)

Structure (one module per function): :class:`rtl.sequencer.Sequencer` (F/D/I pipeline, loops,
calls, halt, cycle counter), :class:`rtl.addralu.AddressALU`, :class:`rtl.regfile.RegFile`,
:class:`rtl.memories.MicrocodeMemory` and :class:`rtl.memories.DataMemory`, and the units of
``rtl/fpu`` and ``rtl/cordic.py``.  See ``docs/core.md``.
"""

import importlib

from amaranth.hdl import Array, Cat, Const, Module, Mux, Signal, Value
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from . import isa
from .addralu import AddressALU
from .isa import CSR, MemOp, MOp, XOp
from .memories import DataMemory, MicrocodeMemory
from .regfile import RegFile
from .sequencer import Sequencer

__all__ = ["RAP", "UNIT_CLASSES", "check_format", "check_depth", "waveform_probes"]

# unit name -> (module, class)
UNIT_CLASSES = {
    "fsgn": ("rtl.fpu.sign", "FPSign"),
    "fcmp": ("rtl.fpu.compare", "FPCompare"),
    "fcvt": ("rtl.fpu.convert", "FPConvert"),
    "fadd": ("rtl.fpu.add", "FPAdd"),
    "fmul": ("rtl.fpu.mul", "FPMul"),
    "fdiv": ("rtl.fpu.divsqrt", "FPDivSqrt"),
    "cordic": ("rtl.cordic", "Cordic"),
}
# Port-A units, lowest write priority first: when two of them land in one cycle the later-issued
# operation (the shorter latency) wins, as in golden/iss.py.
A_UNITS = ("fadd", "fcvt", "fcmp", "fsgn")


def check_format(fmt):
    if isinstance(fmt, isa.Format) and fmt in isa.FORMATS.values():
        return fmt
    if isinstance(fmt, str) and fmt in isa.FORMATS:
        return isa.FORMATS[fmt]
    raise TypeError(f"RAP: fmt must be rtl.isa.BINARY32 or rtl.isa.BINARY64 (or 'binary32'/'binary64'), "
                    f"not {fmt!r}")


def check_depth(name, value):
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"RAP: {name} must be an int, not {value!r}")
    if not 2 <= value <= 65536 or value & (value - 1):
        raise ValueError(f"RAP: {name} must be a power of two from 2 to 65536, not {value}")
    return value


def _unit_class(name):
    mod, cls = UNIT_CLASSES[name]
    try:
        module = importlib.import_module(mod)
    except ModuleNotFoundError as exc:
        if exc.name == mod:
            return None
        raise
    return getattr(module, cls, None)


def available_units():
    """Names of the units whose RTL is present (all of them in a complete tree)."""
    return tuple(u for u in UNIT_CLASSES if _unit_class(u) is not None)


# ---- waveform probes: the one table of what a waveform viewer shows (microasm.waves builds the
# GTKWave view from it).  Rows (group path, signal name in the RAP scope, kind); kind is "float" (a
# floating-point bus), "dec" (a number, address or register index), an ISA enum (shown by member
# name) or None (bits, in hex).
SEQ_PROBES = ("fetch_pc", "d_pc", "i_pc", "issue", "busy", "done", "cycles", "halt_reason", "halt_pc")
_SEQ_KINDS = {"fetch_pc": "dec", "d_pc": "dec", "i_pc": "dec", "cycles": "dec", "halt_reason": isa.HaltReason,
              "halt_pc": "dec"}
_UNIT_PROBES = {"fcmp": ("o_fcc",), "cordic": ("o_result2",)}
WRITE_PORTS = ("c2", "c", "d", "m", *A_UNITS, "l")   # register-file write ports, lowest priority first
SLOT_NAMES = {"add": "add slot", "mul": "multiply slot", "xfn": "divide/sqrt/CORDIC slot", "mem": "memory slot",
              "alu": "address-ALU slot", "seq": "sequencer slot"}
HOST_BUS = ("bus_addr", "bus_we", "bus_re", "bus_wdata", "bus_rdata", "done")


def waveform_probes(units=None):
    """``[(group, name, kind)]`` for a RAP with ``units`` (default: the units present)."""
    units = available_units() if units is None else units
    rows = [(("sequencer",), f"seq_{n}", _SEQ_KINDS.get(n)) for n in SEQ_PROBES]
    rows += [(("sequencer",), "csr_mode", None), (("sequencer",), "csr_flags", isa.Flag),
             (("sequencer",), "csr_fcc", None)]
    for f in isa.FIELDS:
        rows.append((("instruction", SLOT_NAMES[f.slot]), f"insn_{f.name}", f.enum or "dec"))
    for u in units:
        rows += [(("units", u), f"{u}_{p}", None) for p in ("i_valid", "o_valid")]
        rows += [(("units", u), f"{u}_{p}", "float" if p.startswith("o_result") else None)
                 for p in ("o_result",) + _UNIT_PROBES.get(u, ())]
    for p in WRITE_PORTS:
        if p not in A_UNITS or p in units:
            rows += [(("register writes", p), f"rf_we_{p}", None), (("register writes", p), f"rf_waddr_{p}", "dec"),
                     (("register writes", p), f"rf_wdata_{p}", "float")]
    rows += [(("memory port",), n, k) for n, k in (("dmem_load", None), ("dmem_store", None), ("dmem_addr", "dec"),
                                                    ("dmem_wdata", "float"), ("dmem_rdata", "float"))]
    rows += [(("host bus",), n, None) for n in HOST_BUS]
    return rows


def _delay(m, value, n, name):
    """``value`` delayed by ``n`` register stages (``n`` = 0: the value itself)."""
    for k in range(n):
        r = Signal.like(value, name=f"{name}_d{k + 1}")
        m.d.sync += r.eq(value)
        value = r
    return value


class RAP(wiring.Component):
    def __init__(self, fmt="binary32", ucode_depth=isa.DEFAULT_UCODE_DEPTH, dmem_depth=isa.DEFAULT_DMEM_DEPTH):
        self.fmt = check_format(fmt)
        self.ucode_depth = check_depth("ucode_depth", ucode_depth)
        self.dmem_depth = check_depth("dmem_depth", dmem_depth)
        self.units = available_units()
        super().__init__({
            "bus_addr": In(isa.HOST_ADDR_BITS),
            "bus_wdata": In(isa.HOST_DATA_BITS),
            "bus_we": In(1),
            "bus_re": In(1),
            "bus_rdata": Out(isa.HOST_DATA_BITS),
            "done": Out(1),
        })

    def elaborate(self, platform):
        m = Module()
        fmt = self.fmt
        W = fmt.width
        fname = fmt.name
        lat = {u: isa.latency(u, fname) for u in isa.UNITS}

        m.submodules.seq = seq = Sequencer(self.ucode_depth)
        m.submodules.ucode = ucode = MicrocodeMemory(self.ucode_depth)
        m.submodules.dmem = dmem = DataMemory(W, self.dmem_depth)
        m.submodules.alu = alu = AddressALU()
        # write ports, lowest priority first: C2, C, D, M, A (fadd, fcvt, fcmp, fsgn), L
        wports = list(WRITE_PORTS)
        rports = ["a_s1", "a_s2", "m_s1", "m_s2", "x_s1", "x_s2", "mem_r"]
        m.submodules.rf = rf = RegFile(W, len(rports), len(wports))
        wp = {name: k for k, name in enumerate(wports)}

        m.d.comb += [ucode.f_addr.eq(seq.fetch_addr), seq.fetch_data.eq(ucode.f_data)]

        # ---- CSRs
        mode = Signal(3, name="mode")            # bits 1:0 rounding, bit 2 fast mode
        start_pc = Signal(16, name="start_pc")
        cycle_limit = Signal(32, name="cycle_limit")
        flags = Signal(5, name="flags")
        fcc = Signal(name="fcc_q")
        start_ignored = Signal(name="start_ignored")
        ucode_ignored = Signal(name="ucode_write_ignored")
        m.d.comb += [seq.start_pc.eq(start_pc), seq.cycle_limit.eq(cycle_limit),
                     seq.z.eq(alu.z), seq.n.eq(alu.n), seq.fcc.eq(fcc), self.done.eq(seq.done)]

        # ---- D stage: operand read (write-through register file) and address generation
        d = seq.d_insn
        for k, name in enumerate(rports):
            m.d.comb += rf.rd_addr[k].eq(getattr(d, name))
        m.d.comb += [alu.d_ar.eq(d.mem_ar), alu.d_off.eq(d.mem_off), alu.d_mode.eq(d.mem_mode),
                     alu.d_li.eq(seq.d_li)]
        opnd = {}
        for k, name in enumerate(rports):
            r = Signal(W, name=f"i_{name}_val")
            m.d.sync += r.eq(rf.rd_data[k])
            opnd[name] = r
        i_addr = Signal(16, name="i_addr")
        m.d.sync += i_addr.eq(alu.d_addr)

        # ---- I stage
        iw = seq.i_insn
        issue = seq.issue
        ftz = mode[2]

        def resolve(rm_field):
            rm = Signal(2)
            m.d.comb += rm.eq(Mux((rm_field >= 1) & (rm_field <= 4), rm_field - 1, mode[:2]))
            return rm

        # address ALU and post-increment
        mem_active = Signal()
        m.d.comb += mem_active.eq((iw.mem_op == MemOp.LD) | (iw.mem_op == MemOp.ST))
        m.d.comb += [alu.issue.eq(issue), alu.i_op.eq(iw.al_op), alu.i_d.eq(iw.al_d), alu.i_s.eq(iw.al_s),
                     alu.i_imm.eq(iw.al_imm), alu.i_li.eq(seq.i_li), alu.i_mem.eq(mem_active),
                     alu.i_mode.eq(iw.mem_mode), alu.i_ar.eq(iw.mem_ar)]

        # memory slot
        is_ld, is_st = Signal(name="i_load"), Signal(name="i_store")
        m.d.comb += [is_ld.eq(issue & (iw.mem_op == MemOp.LD)), is_st.eq(issue & (iw.mem_op == MemOp.ST))]
        m.d.comb += [dmem.c_addr.eq(i_addr), dmem.c_re.eq(is_ld), dmem.c_we.eq(is_st),
                     dmem.c_wdata.eq(opnd["mem_r"])]
        ld_tag = Signal(data.StructLayout({"valid": 1, "dest": 6}), name="load_tag")
        m.d.comb += [ld_tag.valid.eq(is_ld), ld_tag.dest.eq(iw.mem_r)]
        ld_w = _delay(m, ld_tag, lat["load"] - 1, "load_tag")
        m.d.comb += [rf.wr_en[wp["l"]].eq(ld_w.valid), rf.wr_addr[wp["l"]].eq(ld_w.dest),
                     rf.wr_data[wp["l"]].eq(dmem.c_rdata)]

        units = {}
        pend = []                 # (select signal, latency - 1) for the drain counter
        flag_terms = []
        pend.append((is_ld, lat["load"] - 1))

        # add-class units (port A)
        a_ops_by_unit = {}
        for op in isa.OPS:
            if op.slot == "add" and (W == 64 or not op.binary64_only):
                a_ops_by_unit.setdefault(op.unit, []).append(op)
        for uname in A_UNITS:
            cls = _unit_class(uname)
            if cls is None:
                continue
            unit = cls(fmt)
            m.submodules[uname] = units[uname] = unit
            ops = a_ops_by_unit[uname]
            sel = Signal(name=f"{uname}_issue")
            m.d.comb += sel.eq(issue & Cat(*(iw.a_op == o.op for o in ops)).any())
            m.d.comb += [unit.i_valid.eq(sel), unit.i_op.eq(iw.a_op), unit.i_a.eq(opnd["a_s1"]),
                         unit.i_b.eq(opnd["a_s2"]), unit.i_rm.eq(resolve(iw.a_rm)), unit.i_ftz.eq(ftz)]
            L = lat[uname]
            pend.append((sel, L - 1))
            cmp_ops = [o.op for o in ops if o.writes_fcc]
            tag = Signal(data.StructLayout({"valid": 1, "dest": 6, "cmp": 1}), name=f"{uname}_tag")
            m.d.comb += [tag.valid.eq(sel), tag.dest.eq(iw.a_d)]
            if cmp_ops:
                m.d.comb += tag.cmp.eq(Cat(*(iw.a_op == o for o in cmp_ops)).any())
            t = _delay(m, tag, L - 1, f"{uname}_tag")
            k = wp[uname]
            m.d.comb += [rf.wr_en[k].eq(t.valid & ~t.cmp), rf.wr_addr[k].eq(t.dest), rf.wr_data[k].eq(unit.o_result)]
            flag_terms.append(Mux(t.valid, unit.o_flags, 0))
            if cmp_ops:
                with m.If(t.valid & t.cmp):
                    m.d.sync += fcc.eq(unit.o_fcc)

        # multiplier (port M)
        cls = _unit_class("fmul")
        if cls is not None:
            m.submodules.fmul = units["fmul"] = unit = cls(fmt)
            sel = Signal(name="fmul_issue")
            m.d.comb += sel.eq(issue & (iw.m_op == MOp.MUL))
            m.d.comb += [unit.i_valid.eq(sel), unit.i_op.eq(iw.m_op), unit.i_a.eq(opnd["m_s1"]),
                         unit.i_b.eq(opnd["m_s2"]), unit.i_rm.eq(resolve(iw.m_rm)), unit.i_ftz.eq(ftz)]
            L = lat["fmul"]
            pend.append((sel, L - 1))
            tag = Signal(data.StructLayout({"valid": 1, "dest": 6}), name="fmul_tag")
            m.d.comb += [tag.valid.eq(sel), tag.dest.eq(iw.m_d)]
            t = _delay(m, tag, L - 1, "fmul_tag")
            k = wp["m"]
            m.d.comb += [rf.wr_en[k].eq(t.valid), rf.wr_addr[k].eq(t.dest), rf.wr_data[k].eq(unit.o_result)]
            flag_terms.append(Mux(t.valid, unit.o_flags, 0))

        # divide / square root (port D): not pipelined; a new operation abandons the one in flight
        cls = _unit_class("fdiv")
        if cls is not None:
            m.submodules.fdiv = units["fdiv"] = unit = cls(fmt)
            sel = Signal(name="fdiv_issue")
            m.d.comb += sel.eq(issue & ((iw.x_op == XOp.DIV) | (iw.x_op == XOp.SQRT)))
            m.d.comb += [unit.i_valid.eq(sel), unit.i_op.eq(iw.x_op), unit.i_a.eq(opnd["x_s1"]),
                         unit.i_b.eq(opnd["x_s2"]), unit.i_rm.eq(resolve(iw.x_rm)), unit.i_ftz.eq(ftz)]
            pend.append((sel, lat["fdiv"] - 1))
            dest = Signal(6, name="fdiv_dest")
            with m.If(sel):
                m.d.sync += dest.eq(iw.x_d)
            k = wp["d"]
            m.d.comb += [rf.wr_en[k].eq(unit.o_valid), rf.wr_addr[k].eq(dest), rf.wr_data[k].eq(unit.o_result)]
            flag_terms.append(Mux(unit.o_valid, unit.o_flags, 0))

        # CORDIC (ports C and C2)
        cls = _unit_class("cordic")
        if cls is not None:
            m.submodules.cordic = units["cordic"] = unit = cls(fmt)
            sel = Signal(name="cordic_issue")
            m.d.comb += sel.eq(issue & (iw.x_op >= XOp.SIN) & (iw.x_op <= XOp.ATAN2))
            m.d.comb += [unit.i_valid.eq(sel), unit.i_op.eq(iw.x_op), unit.i_a.eq(opnd["x_s1"]),
                         unit.i_b.eq(opnd["x_s2"])]
            for port, val in (("i_rm", resolve(iw.x_rm)), ("i_ftz", ftz)):
                if hasattr(unit, port):
                    m.d.comb += getattr(unit, port).eq(val)
            L = lat["cordic"]
            pend.append((sel, L - 1))
            tag = Signal(data.StructLayout({"valid": 1, "dest": 6, "dest2": 6, "two": 1}), name="cordic_tag")
            m.d.comb += [tag.valid.eq(sel), tag.dest.eq(iw.x_d), tag.dest2.eq(iw.x_d2),
                         tag.two.eq(iw.x_op == XOp.SINCOS)]
            t = _delay(m, tag, L - 1, "cordic_tag")
            k, k2 = wp["c"], wp["c2"]
            m.d.comb += [rf.wr_en[k].eq(t.valid), rf.wr_addr[k].eq(t.dest), rf.wr_data[k].eq(unit.o_result),
                         rf.wr_en[k2].eq(t.valid & t.two), rf.wr_addr[k2].eq(t.dest2),
                         rf.wr_data[k2].eq(unit.o_result2)]
            flag_terms.append(Mux(t.valid, unit.o_flags, 0))

        # drain counter: the largest latency - 1 among this cycle's issued operations
        pend_lat = Const(0, 7)
        for sel, v in sorted(pend, key=lambda p: p[1]):
            pend_lat = Mux(sel, v, pend_lat)
        m.d.comb += seq.pend_lat.eq(pend_lat)

        # ---- host bus
        addr = self.bus_addr
        region = addr[18:20]
        we, re = self.bus_we, self.bus_re
        csr_we = Signal()
        m.d.comb += csr_we.eq(we & (region == 0))
        start = Signal(name="host_start")
        clear = Signal(name="host_clear")
        m.d.comb += [
            start.eq(csr_we & (addr[:8] == CSR.CTRL) & self.bus_wdata[0]),
            clear.eq(csr_we & (addr[:8] == CSR.CTRL) & self.bus_wdata[2]),
            seq.start.eq(start & ~seq.busy),
            seq.abort.eq(csr_we & (addr[:8] == CSR.CTRL) & self.bus_wdata[1] & seq.running),
        ]
        with m.If(csr_we):
            with m.Switch(addr[:8]):
                with m.Case(CSR.MODE):
                    m.d.sync += mode.eq(self.bus_wdata[:3])
                with m.Case(CSR.START_PC):
                    m.d.sync += start_pc.eq(self.bus_wdata[:16])
                with m.Case(CSR.CYCLE_LIMIT):
                    m.d.sync += cycle_limit.eq(self.bus_wdata)
        new_flags = flags
        for term in flag_terms:
            new_flags = new_flags | term
        with m.If(clear | (start & ~seq.busy)):
            m.d.sync += flags.eq(0)
        with m.Else():
            m.d.sync += flags.eq(new_flags)
        with m.If(clear):
            m.d.sync += [start_ignored.eq(0), ucode_ignored.eq(0)]
        with m.If(start & seq.busy):
            m.d.sync += start_ignored.eq(1)

        # data memory host port: word address (data address << 1) | lane, wrapping modulo the depth
        dm_sel = region == 1
        m.d.comb += [dmem.h_addr.eq(addr[1:1 + dmem.abits]), dmem.h_lane.eq(addr[0]),
                     dmem.h_we.eq(we & dm_sel), dmem.h_re.eq(re & dm_sel), dmem.h_wdata.eq(self.bus_wdata)]
        # microcode host port: (address << 3) | lane; ignored while busy (sticky UCODE_WRITE_IGNORED)
        uc_sel = we & (region == 2)
        uc_addr = addr[3:19]
        m.d.comb += [ucode.h_addr.eq(uc_addr[:ucode.abits]), ucode.h_lane.eq(addr[:3]),
                     ucode.h_wdata.eq(self.bus_wdata),
                     ucode.h_we.eq(uc_sel & ~seq.busy & (uc_addr < self.ucode_depth))]
        with m.If(uc_sel & seq.busy):
            m.d.sync += ucode_ignored.eq(1)

        # reads: CSRs and debug are registered here; data memory comes from its read port
        rdata = Signal(32, name="host_rdata")
        with m.Switch(region):
            with m.Case(0):
                with m.Switch(addr[:8]):
                    with m.Case(CSR.ID):
                        m.d.comb += rdata.eq(isa.MAGIC | W)
                    with m.Case(CSR.STATUS):
                        m.d.comb += rdata.eq(Cat(seq.busy, seq.done, Const(0, 2), seq.halt_reason,
                                                 start_ignored, ucode_ignored))
                    with m.Case(CSR.CYCLES):
                        m.d.comb += rdata.eq(seq.cycles)
                    with m.Case(CSR.FLAGS):
                        m.d.comb += rdata.eq(flags)
                    with m.Case(CSR.MODE):
                        m.d.comb += rdata.eq(mode)
                    with m.Case(CSR.START_PC):
                        m.d.comb += rdata.eq(start_pc)
                    with m.Case(CSR.CYCLE_LIMIT):
                        m.d.comb += rdata.eq(cycle_limit)
                    with m.Case(CSR.HALT_PC):
                        m.d.comb += rdata.eq(seq.halt_pc)
                    with m.Case(CSR.CONFIG):
                        m.d.comb += rdata.eq((self.ucode_depth.bit_length() - 1)
                                             | ((self.dmem_depth.bit_length() - 1) << 8)
                                             | (((isa.WORD_BITS + 7) // 8) << 16))
            with m.Case(3):
                dbg = addr[:8]
                m.d.comb += rf.dbg_addr.eq(dbg[1:7])
                with m.If(~seq.busy):
                    with m.If(dbg < 0x80):
                        if W == 64:
                            m.d.comb += rdata.eq(rf.dbg_data.word_select(dbg[0], 32))
                        else:
                            m.d.comb += rdata.eq(Mux(dbg[0], 0, rf.dbg_data))
                    with m.Elif(dbg < 0x88):
                        m.d.comb += rdata.eq(Array(alu.ar)[dbg[:3]])
                    with m.Elif(dbg < 0x90):
                        m.d.comb += rdata.eq(Array(alu.stride)[dbg[:3]])
                    with m.Elif(dbg == 0x90):
                        m.d.comb += rdata.eq(Cat(alu.z, alu.n, fcc))
        rdata_q = Signal(32, name="host_rdata_q")
        dm_q = Signal(name="host_read_dmem")
        with m.If(re):
            m.d.sync += [rdata_q.eq(rdata), dm_q.eq(dm_sel)]
        m.d.comb += self.bus_rdata.eq(Mux(dm_q, dmem.h_rdata, rdata_q))

        self.probes = self._probes(m, seq, mode, flags, fcc, units, rf, dmem)
        return m

    def _probes(self, m, seq, mode, flags, fcc, units, rf, dmem):
        """Signals for waveform viewers under readable names (:func:`waveform_probes` lists them;
        ``microasm.waves`` puts them in the GTKWave save file): copies in the RAP scope."""
        src = {f"seq_{n}": getattr(seq, "fetch_addr" if n == "fetch_pc" else n) for n in SEQ_PROBES}
        src.update({"csr_mode": mode, "csr_flags": flags, "csr_fcc": fcc})
        src.update({f"insn_{f.name}": getattr(seq.i_insn, f.name) for f in isa.FIELDS})
        for name, u in units.items():
            for port in _UNIT_PROBES.get(name, ()) + ("i_valid", "o_valid", "o_result"):
                src[f"{name}_{port}"] = getattr(u, port)
        for k, port in enumerate(WRITE_PORTS):
            src.update({f"rf_we_{port}": rf.wr_en[k], f"rf_waddr_{port}": rf.wr_addr[k],
                        f"rf_wdata_{port}": rf.wr_data[k]})
        src.update({"dmem_load": dmem.c_re, "dmem_store": dmem.c_we, "dmem_addr": dmem.c_addr,
                    "dmem_wdata": dmem.c_wdata, "dmem_rdata": dmem.c_rdata})
        probes = {}
        for _group, name, _kind in waveform_probes(tuple(units)):
            if name in self.signature.members:
                probes[name] = getattr(self, name)
                continue
            value = Value.cast(src[name])
            sig = Signal(len(value), name=name)
            m.d.comb += sig.eq(value)
            probes[name] = sig
        return probes
