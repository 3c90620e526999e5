"""RAP: the Robot Arithmetic Processor core (top level).

``RAP(fmt="binary32", ucode_depth=4096, dmem_depth=4096)`` is a :class:`wiring.Component` whose only
ports are the host bus of ``docs/architecture.md``::

    bus_addr  In(20)   word address (region in bits 19:18: CSRs, data memory, microcode, debug)
    bus_wdata In(32)
    bus_we    In(1)
    bus_re    In(1)
    bus_rdata Out(32)  valid in the cycle after bus_re
    done      Out(1)   STATUS.done (for an interrupt line; the host may as well poll STATUS)

Structure (one module per function): :class:`rtl.sequencer.Sequencer` (F/D/R/I pipeline, loops,
calls, halt, cycle counter), :class:`rtl.addralu.AddressALU`, :class:`rtl.regfile.RegFile`,
:class:`rtl.memories.MicrocodeMemory` and :class:`rtl.memories.DataMemory`, and the units of
``rtl/fpu`` and ``rtl/cordic.py``.  See ``docs/core.md``.
"""

import importlib

from amaranth.hdl import (
    Array,
    Cat,
    ClockDomain,
    ClockSignal,
    Const,
    DomainRenamer,
    Module,
    Mux,
    ResetSignal,
    Signal,
    Value,
)
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from . import isa
from .addralu import AddressALU
from .isa import CSR, MemOp, XOp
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
# Port-A units, lowest write priority first (``isa.PORT_A_UNITS``): port A takes one write per
# cycle, the highest-priority unit's (the later-issued operation, the shorter latency); as golden/iss.py.
A_UNITS = isa.PORT_A_UNITS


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


def _delay(m, value, n, name):
    """``value`` delayed by ``n`` register stages (``n`` = 0: the value itself)."""
    return _delay_line(m, value, n, name)[-1]


def _delay_line(m, value, n, name):
    """[``value``, and ``value`` delayed by 1 .. ``n`` register stages]."""
    line = [value]
    for k in range(n):
        r = Signal.like(value, name=f"{name}_d{k + 1}")
        m.d.sync += r.eq(line[-1])
        line.append(r)
    return line


def gateable_units(fmt):
    """The units whose clock a simulation build may gate by their activity (``RAP(gated_units=)``):
    those with at least two register stages (latency ``GATE_MIN_LATENCY`` or more) that are fully
    pipelined (issue interval 1) or not pipelined (issue interval = latency: the divider), whose
    every result depends only on its own operation's inputs, so a unit that holds no operation may
    stop.  (A folded CORDIC's stages keep state between operations: not gated.  A unit of one
    register stage, fcmp or fsgn, costs Verilator more in its gate than its idle stage saves:
    14.33 M instructions per PUMA 560 period gated, 14.10 M not, ``benchmarks/bench_verilator_work.py``.)"""
    fmt = check_format(fmt)
    return tuple(name for name, u in isa.UNITS.items()
                 if name in available_units() and u.latency[fmt.name] >= GATE_MIN_LATENCY
                 and u.interval[fmt.name] in (1, u.latency[fmt.name]))


GATE_MIN_LATENCY = 3


def check_gated(fmt, names):
    names = tuple(names)
    ok = gateable_units(fmt)
    bad = [n for n in names if n not in ok]
    if bad:
        raise ValueError(f"RAP: gated_units may name only {', '.join(ok)} in {check_format(fmt).name}, "
                         f"not {', '.join(map(repr, bad))}")
    return names


# Register-file ports: write ports lowest priority first (``isa.WRITE_PRIORITY``: C2, C, D, M, A, L),
# read ports (the f-register fields: addresses from the word in D, read in R)
WRITE_PORTS = tuple(p.name.lower() for p in isa.WRITE_PRIORITY)
READ_PORTS = ("a_s1", "a_s2", "m_s1", "m_s2", "x_s1", "x_s2", "mem_r")

# ---- waveform probes: the one table of what a waveform viewer shows (microasm.waves builds the
# GTKWave view from it).  Rows (group path, signal name in the RAP scope, kind); kind is "float" (a
# floating-point bus), "dec" (a number, address or register index), an ISA enum (shown by member
# name) or None (bits, in hex).
SEQ_PROBES = ("fetch_pc", "d_pc", "r_pc", "i_pc", "issue", "busy", "done", "cycles", "halt_reason", "halt_pc")
_SEQ_KINDS = {"fetch_pc": "dec", "d_pc": "dec", "r_pc": "dec", "i_pc": "dec", "cycles": "dec",
              "halt_reason": isa.HaltReason, "halt_pc": "dec"}
_UNIT_PROBES = {"fcmp": ("o_fcc",), "cordic": ("o_result2",)}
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
        group = ("register writes", f"port {p.upper()}")
        rows += [(group, f"rf_we_{p}", None), (group, f"rf_waddr_{p}", "dec"), (group, f"rf_wdata_{p}", "float")]
    rows += [(("memory port",), n, k) for n, k in (("dmem_load", None), ("dmem_store", None), ("dmem_addr", "dec"),
                                                    ("dmem_wdata", "float"), ("dmem_rdata", "float"))]
    rows += [(("host bus",), n, None) for n in HOST_BUS]
    return rows


class _Unit:
    """What a slot hands to the shared logic: ``issue`` (an operation starts this cycle; the drain
    counter then needs ``pend`` = latency - 1 more cycles) and ``written`` (its result is written
    this cycle: its IEEE flags count)."""

    def __init__(self, name, unit, issue, written, pend):
        self.name, self.unit, self.issue, self.written, self.pend = name, unit, issue, written, pend


class RAP(wiring.Component):
    """The RAP core.  ``gated_units`` (simulation builds only, :func:`gateable_units`): units whose
    clock is gated by their activity, so a simulator skips an idle pipeline (``_gate_clock``)."""

    def __init__(self, fmt="binary32", ucode_depth=isa.DEFAULT_UCODE_DEPTH, dmem_depth=isa.DEFAULT_DMEM_DEPTH,
                 gated_units=(), banks=None):
        self.fmt = check_format(fmt)
        # the register file's banks (isa.REGFILE_BANK_KINDS; default the format's isa.REGFILE_BANKS):
        # both kinds give the same values in the same cycles (rtl/regfile.py)
        if banks is not None and banks not in isa.REGFILE_BANK_KINDS:
            raise ValueError(f"RAP: banks must be one of {', '.join(isa.REGFILE_BANK_KINDS)}, not {banks!r}")
        self.banks = isa.REGFILE_BANKS[self.fmt.name] if banks is None else banks
        self.ucode_depth = check_depth("ucode_depth", ucode_depth)
        self.dmem_depth = check_depth("dmem_depth", dmem_depth)
        self.gated_units = check_gated(self.fmt, gated_units)
        self.units = available_units()
        super().__init__({
            "bus_addr": In(isa.HOST_ADDR_BITS),
            "bus_wdata": In(isa.HOST_DATA_BITS),
            "bus_we": In(1),
            "bus_re": In(1),
            "bus_rdata": Out(isa.HOST_DATA_BITS),
            "done": Out(1),
        })

    # ---- structure -------------------------------------------------------------------------

    def elaborate(self, platform):
        m = Module()
        self._m = m
        self.lat = {u: isa.latency(u, self.fmt.name) for u in isa.UNITS}
        m.submodules.seq = self.seq = seq = Sequencer(self.ucode_depth)
        m.submodules.ucode = self.ucode = MicrocodeMemory(self.ucode_depth)
        m.submodules.dmem = self.dmem = DataMemory(self.fmt.width, self.dmem_depth)
        m.submodules.alu = self.alu = AddressALU()
        self.wport = {name: k for k, name in enumerate(WRITE_PORTS)}
        # port A's early view (``_early``) only for a unit whose result lands in its issue cycle
        early = (self.wport["a"],) if any(self.lat[u] == 1 for u in A_UNITS) else ()
        m.submodules.rf = self.rf = RegFile(self.fmt.width, len(READ_PORTS), len(WRITE_PORTS),
                                            banks=self.banks, early=early)
        self.fcc = Signal(name="fcc_q")
        if self.gated_units:          # the falling edge that takes the gated clocks' enables
            m.domains.gate_n = ClockDomain("gate_n", reset_less=True, local=True)
            m.d.comb += ClockSignal("gate_n").eq(~ClockSignal())
        self.csr = self._csr_registers()
        m.d.comb += [self.ucode.f_addr.eq(seq.fetch_addr), seq.fetch_data.eq(self.ucode.f_data),
                     seq.start_pc.eq(self.csr[CSR.START_PC]), seq.cycle_limit.eq(self.csr[CSR.CYCLE_LIMIT]),
                     seq.cycle_limit_next.eq(self._csr_next(CSR.CYCLE_LIMIT)),
                     seq.z.eq(self.alu.z), seq.n.eq(self.alu.n), seq.fcc.eq(self.fcc), self.done.eq(seq.done),
                     self.rf.dbg_en.eq(~seq.busy)]
        self._decode_stage()
        self._address_alu()
        units = [self._memory_slot(), *self._add_slot(), *self._mul_slot(), *self._x_slot()]
        units = [u for u in units if u is not None]
        self._drain(units)
        self._host_control()
        self._flags(units)
        self._host_memories()
        self._host_reads()
        self._probes(units)
        return m

    def _resolve_rm(self, rm_field):
        """The rounding mode a unit gets: the RM field 1..4 minus one, otherwise MODE.rounding."""
        rm = Signal(2)
        mode = self.csr[CSR.MODE]
        self._m.d.comb += rm.eq(Mux((rm_field >= 1) & (rm_field <= 4), rm_field - 1, mode[:2]))
        return rm

    def _ftz(self):
        f = isa.csr_field(CSR.MODE, "fast")
        return self.csr[CSR.MODE][f.lsb]

    # ---- D and R stages ---------------------------------------------------------------------

    def _decode_stage(self):
        """D: the register file takes the read addresses from the word (and registers them).
        R: operand read (write-through register file) and address generation, registered into I."""
        m, seq, rf, alu = self._m, self.seq, self.rf, self.alu
        d, r = seq.d_insn, seq.r_insn
        for k, name in enumerate(READ_PORTS):
            m.d.comb += rf.rd_addr[k].eq(getattr(d, name))
        m.d.comb += [alu.r_ar.eq(r.mem_ar), alu.r_off.eq(r.mem_off), alu.r_mode.eq(r.mem_mode),
                     alu.r_li.eq(seq.r_li)]
        k = READ_PORTS.index("mem_r")          # the store's operand (the units' own: _unit_operands)
        self.store_val = Signal(self.fmt.width, name="i_mem_r_val")
        m.d.sync += self.store_val.eq(rf.rd_data[k])
        self.i_addr = Signal(16, name="i_addr")
        m.d.sync += self.i_addr.eq(alu.r_addr)

    # ---- I stage: slots ----------------------------------------------------------------------

    def _address_alu(self):
        m, seq, alu = self._m, self.seq, self.alu
        iw = seq.i_insn
        mem_active = Signal()
        m.d.comb += mem_active.eq((iw.mem_op == MemOp.LD) | (iw.mem_op == MemOp.ST))
        m.d.comb += [alu.issue.eq(seq.issue), alu.i_op.eq(iw.al_op), alu.i_d.eq(iw.al_d), alu.i_s.eq(iw.al_s),
                     alu.i_imm.eq(iw.al_imm), alu.i_li.eq(seq.i_li), alu.i_mem.eq(mem_active),
                     alu.i_mode.eq(iw.mem_mode), alu.i_ar.eq(iw.mem_ar)]

    def _write_back(self, port, valid, dest, data):
        rf, k = self.rf, self.wport[port]
        self._m.d.comb += [rf.wr_en[k].eq(valid), rf.wr_addr[k].eq(dest), rf.wr_data[k].eq(data)]

    def _early(self, name, cond):
        """``cond`` for the word in I if it issues: ``i_valid & cond`` instead of ``issue & cond``.
        They differ only in a cycle in which the sequencer stops without issuing, and then the words
        in R and D are discarded, so what the register file's write-through gives them does not
        matter; the issue decision stays off the write-through's path."""
        early = Signal(name=f"{name}_early")
        self._m.d.comb += early.eq(self.seq.i_valid & cond)
        return early

    def _memory_slot(self):
        """Loads and stores (port L); returns the load as a pseudo unit for the drain counter."""
        m, seq, dmem = self._m, self.seq, self.dmem
        iw, issue = seq.i_insn, seq.issue
        is_ld, is_st = Signal(name="i_load"), Signal(name="i_store")
        m.d.comb += [is_ld.eq(issue & (iw.mem_op == MemOp.LD)), is_st.eq(issue & (iw.mem_op == MemOp.ST))]
        m.d.comb += [dmem.c_addr.eq(self.i_addr), dmem.c_re.eq(is_ld), dmem.c_we.eq(is_st),
                     dmem.c_wdata.eq(self.store_val)]
        tag = Signal(data.StructLayout({"valid": 1, "dest": 6}), name="load_tag")
        m.d.comb += [tag.valid.eq(is_ld), tag.dest.eq(iw.mem_r)]
        t = _delay(m, tag, self.lat["load"] - 1, "load_tag")
        self._write_back("l", t.valid, t.dest, dmem.c_rdata)
        return _Unit("load", None, is_ld, None, self.lat["load"] - 1)

    def _unit_ops(self, uname):
        """The operations of unit ``uname`` in this core's format (``isa.OPS``)."""
        return [o for o in isa.OPS if o.unit == uname and (self.fmt.width == 64 or not o.binary64_only)]

    def _selects(self, uname, word):
        """``word`` (a microinstruction view) holds an operation of unit ``uname``."""
        ops = self._unit_ops(uname)
        field = getattr(word, f"{_slot_prefix(ops[0].slot)}_op")
        return Cat(*(field == o.op for o in ops)).any()

    def _i_holds(self, uname):
        """The word in I holds an operation of unit ``uname``: the decode of the word in R,
        registered.  While I is valid its word is the one R held in the cycle before (``_advance``
        of ``rtl/sequencer.py`` loads both), and the flag is used only with ``i_valid`` (in ``issue``
        or ``_early``), so the issue selects and port A's early valids start at a flip-flop."""
        flag = Signal(name=f"i_{uname}_holds")
        self._m.d.sync += flag.eq(self._selects(uname, self.seq.r_insn))
        return flag

    def _unit_operands(self, uname):
        """Unit ``uname``'s own copy of its slot's operation, rounding field and two operands
        (``{"op", "rm", "s1", "s2"}``), loaded in R (the word's fields, the register file's read)
        when the word there holds an operation of the unit: the word in I is always the one R held
        in the cycle before, so an issued operation finds them as the shared registers (``i_insn``,
        the operand registers) held them.  Each unit's first stage reads flip-flops of its own,
        which the placer can put beside it: two units of a slot no longer pull one register
        between them, and the load enables keep yosys from merging the copies."""
        m, rf, r = self._m, self.rf, self.seq.r_insn
        prefix = _slot_prefix(self._unit_ops(uname)[0].slot)
        load = Signal(name=f"{uname}_opnd_load")
        m.d.comb += load.eq(self._selects(uname, r))
        srcs = {"op": getattr(r, f"{prefix}_op"), "rm": getattr(r, f"{prefix}_rm"),
                **{s: rf.rd_data[READ_PORTS.index(f"{prefix}_{s}")] for s in ("s1", "s2")}}
        regs = {}
        for name, src in srcs.items():
            regs[name] = Signal(len(Value.cast(src)), name=f"i_{uname}_{name}")
            with m.If(load):
                m.d.sync += regs[name].eq(src)
        return regs

    def _start_unit(self, uname, sel):
        """Instantiate unit ``uname`` (None if its RTL is absent) and drive its inputs."""
        unit = self._make_unit(uname)
        if unit is None:
            return None
        gated = uname in self.gated_units
        self._m.submodules[uname] = DomainRenamer(f"g_{uname}")(unit) if gated else unit
        own = self._unit_operands(uname)
        self._m.d.comb += [unit.i_valid.eq(sel), unit.i_op.eq(own["op"]), unit.i_a.eq(own["s1"]),
                           unit.i_b.eq(own["s2"])]
        for port, val in (("i_rm", self._resolve_rm(own["rm"])), ("i_ftz", self._ftz())):
            if hasattr(unit, port):
                self._m.d.comb += getattr(unit, port).eq(val)
        return unit

    def _make_unit(self, uname):
        """The unit ``uname`` in this core's format (None if its RTL is absent); the synthesis
        flow's ``core-nounits`` build overrides this with register stand-ins."""
        cls = _unit_class(uname)
        return None if cls is None else cls(self.fmt)

    def _tags(self, uname, tag, n):
        """``tag`` delayed by ``n`` stages (a unit's write tag); a gated unit's clock runs in every
        cycle in which one of the line's stages holds an operation (:meth:`_gate_clock`)."""
        return self._tag_line(uname, tag, n)[-1]

    def _tag_line(self, uname, tag, n):
        """:meth:`_tags`' whole delay line: [``tag``, delayed by 1 .. ``n``]."""
        line = _delay_line(self._m, tag, n, f"{uname}_tag")
        if uname in self.gated_units:
            self._gate_clock(uname, Cat(*(t.valid for t in line)).any())
        return line

    def _gate_clock(self, uname, active):
        """The gated clock of unit ``uname`` (domain ``g_<unit>``): the core's clock in the cycles
        in which ``active`` (an operation issued to the unit or in flight in it, by its write
        tags) or the reset is asserted, taken at the falling edge (domain ``gate_n``, on the inverted
        clock) so the gated clock has no glitch.
        A pipelined unit's registers then hold where they would shift only empty stages; every
        result the core takes is the same (a simulation build only: an FPGA build has no gated
        clocks, docs/core.md)."""
        m = self._m
        en = Signal(init=1, name=f"{uname}_clock_en")
        m.d.gate_n += en.eq(active | ResetSignal())
        cd = ClockDomain(f"g_{uname}", local=True)
        m.domains += cd
        # the reset counts only at a gated edge, where en is 1 (a net of its own: not an alias of rst)
        m.d.comb += [cd.clk.eq(ClockSignal() & en), cd.rst.eq(ResetSignal() & en)]

    def _issue(self, name, cond):
        sel = Signal(name=f"{name}_issue")
        self._m.d.comb += sel.eq(self.seq.issue & cond)
        return sel

    def _add_slot(self):
        """The add-class units behind port A; compares write fcc instead of a register."""
        m, iw = self._m, self.seq.i_insn
        out, writes = [], []
        for uname in A_UNITS:
            ops = self._unit_ops(uname)
            is_op = self._i_holds(uname)
            sel = self._issue(uname, is_op)
            unit = self._start_unit(uname, sel)
            if unit is None:
                continue
            L = self.lat[uname]
            cmp_ops = [o.op for o in ops if o.writes_fcc]
            tag = Signal(data.StructLayout({"valid": 1, "dest": 6, "cmp": 1}), name=f"{uname}_tag")
            m.d.comb += [tag.valid.eq(sel), tag.dest.eq(iw.a_d)]
            if cmp_ops:
                m.d.comb += tag.cmp.eq(Cat(*(iw.a_op == o for o in cmp_ops)).any())
            line = self._tag_line(uname, tag, L - 1)
            t = line[-1]
            # a zero-delay tag's write (L = 1) as the write-through sees it: from i_valid, not issue
            early = self._early(uname, is_op) if L == 1 else t.valid
            # next cycle's write (the last tag register's input), for the registered selector
            nxt = (line[-2].valid & ~line[-2].cmp, line[-2].dest) if L >= 2 else None
            writes.append((t.valid & ~t.cmp, early & ~t.cmp, t.dest, unit.o_result, nxt))
            if cmp_ops:
                with m.If(t.valid & t.cmp):
                    m.d.sync += self.fcc.eq(unit.o_fcc)
            out.append(_Unit(uname, unit, sel, t.valid, L - 1))
        self._port_a(writes)
        return out

    def _port_a(self, writes):
        """Port A: one register write per cycle.  ``writes`` (valid, early valid, dest, data, and
        the next cycle's (valid, dest) or None for a latency-1 unit) lowest priority first; of
        those landing together the last valid one is written, the others are lost (their IEEE
        flags still count: ``_flags``).  Without a latency-1 unit the selector is registered
        (:meth:`_port_a_registered`); with one it is built twice: on the valids for the banks, on
        the early valids (:meth:`_early`) for the register file's write-through."""
        rf, k = self.rf, self.wport["a"]
        if all(w[4] is not None for w in writes):
            return self._port_a_registered(writes)
        views = [(rf.wr_en, rf.wr_addr, rf.wr_data)] + [(rf.wt_en, rf.wt_addr, rf.wt_data)] * bool(rf.early)
        for view, (en, addr, wdata) in enumerate(views):
            valid, dest, data = Const(0, 1), Const(0, 6), Const(0, self.fmt.width)
            for w in writes:
                v, d, x = w[view], w[2], w[3]
                valid, dest, data = valid | v, Mux(v, d, dest), Mux(v, x, data)
            self._m.d.comb += [en[k].eq(valid), addr[k].eq(dest), wdata[k].eq(data)]

    def _port_a_registered(self, writes):
        """Port A when every unit on it has a register stage (latency >= 2): the selector works on
        the next cycle's writes (each tag line's last register input) and is registered, so the
        write comes from flip-flops: a one-hot select per unit and the destination.  The same
        write in the same cycle as the selector on the tags (the last tag registers load their
        inputs in every cycle); the data is an AND-OR of the units' results."""
        m, rf, k = self._m, self.rf, self.wport["a"]
        sel = [Signal(name=f"port_a_sel{j}") for j in range(len(writes))]
        dest = Signal(6, name="port_a_dest")
        nxt_dest = Const(0, 6)
        for j, w in enumerate(writes):           # lowest priority first: a later valid one wins
            v, d = w[4]
            later = [x[4][0] for x in writes[j + 1:]]
            m.d.sync += sel[j].eq(v & ~Cat(*later).any() if later else v)
            nxt_dest = Mux(v, d, nxt_dest)
        m.d.sync += dest.eq(nxt_dest)
        data = Const(0, self.fmt.width)
        for j, w in enumerate(writes):
            data = data | Mux(sel[j], w[3], 0)
        m.d.comb += [rf.wr_en[k].eq(Cat(*sel).any()), rf.wr_addr[k].eq(dest), rf.wr_data[k].eq(data)]

    def _mul_slot(self):
        m, iw = self._m, self.seq.i_insn
        sel = self._issue("fmul", self._i_holds("fmul"))
        unit = self._start_unit("fmul", sel)
        if unit is None:
            return []
        L = self.lat["fmul"]
        tag = Signal(data.StructLayout({"valid": 1, "dest": 6}), name="fmul_tag")
        m.d.comb += [tag.valid.eq(sel), tag.dest.eq(iw.m_d)]
        t = self._tags("fmul", tag, L - 1)
        self._write_back("m", t.valid, t.dest, unit.o_result)
        return [_Unit("fmul", unit, sel, t.valid, L - 1)]

    def _x_slot(self):
        return [u for u in (self._divider(), self._cordic()) if u is not None]

    def _divider(self):
        """Divide/sqrt (port D): not pipelined; a new operation abandons the one in flight."""
        m, iw = self._m, self.seq.i_insn
        sel = self._issue("fdiv", self._i_holds("fdiv"))
        unit = self._start_unit("fdiv", sel)
        if unit is None:
            return None
        dest = Signal(6, name="fdiv_dest")
        with m.If(sel):
            m.d.sync += dest.eq(iw.x_d)
        if "fdiv" in self.gated_units:          # busy from its issue to its result: L cycles
            self._gate_clock("fdiv", Cat(*_delay_line(m, sel, self.lat["fdiv"] - 1, "fdiv_active")).any())
        self._write_back("d", unit.o_valid, dest, unit.o_result)
        return _Unit("fdiv", unit, sel, unit.o_valid, self.lat["fdiv"] - 1)

    def _cordic(self):
        """CORDIC (ports C and C2: SINCOS writes its cosine through C2)."""
        m, iw = self._m, self.seq.i_insn
        sel = self._issue("cordic", self._i_holds("cordic"))
        unit = self._start_unit("cordic", sel)
        if unit is None:
            return None
        L = self.lat["cordic"]
        tag = Signal(data.StructLayout({"valid": 1, "dest": 6, "dest2": 6, "two": 1}), name="cordic_tag")
        m.d.comb += [tag.valid.eq(sel), tag.dest.eq(iw.x_d), tag.dest2.eq(iw.x_d2),
                     tag.two.eq(iw.x_op == XOp.SINCOS)]
        t = self._tags("cordic", tag, L - 1)
        self._write_back("c", t.valid, t.dest, unit.o_result)
        self._write_back("c2", t.valid & t.two, t.dest2, unit.o_result2)
        return _Unit("cordic", unit, sel, t.valid, L - 1)

    def _drain(self, units):
        """The drain counter's input: the largest latency - 1 among this cycle's issued operations."""
        pend_lat = Const(0, 7)
        for u in sorted(units, key=lambda u: u.pend):
            pend_lat = Mux(u.issue, u.pend, pend_lat)
        self._m.d.comb += self.seq.pend_lat.eq(pend_lat)

    def _flags(self, units):
        """FLAGS: the IEEE flags of every result written this cycle, ORed in; cleared by START and CLEAR."""
        m, flags = self._m, self.flags
        new = flags
        for u in units:
            if u.written is not None:
                new = new | Mux(u.written, u.unit.o_flags, 0)
        with m.If(self.ctrl["clear"] | self.start_run):
            m.d.sync += flags.eq(0)
        with m.Else():
            m.d.sync += flags.eq(new)

    # ---- host bus ----------------------------------------------------------------------------

    def _region(self, name):
        base, _ = isa.HOST_REGION[name]
        return self.bus_addr[18:20] == base >> 18

    def _csr_registers(self):
        """The CSR state: RW registers (MODE, START_PC, CYCLE_LIMIT) with their reset values from
        ``isa.CSR_MAP``, the FLAGS accumulator, the sticky STATUS bits and the CTRL strobes."""
        m = self._m
        regs = {}
        for c in isa.CSR_MAP.values():
            if c.access == "RW":
                regs[c.csr] = Signal(c.width, init=c.reset, name=c.csr.name.lower())
        self.flags = Signal(isa.CSR_MAP[CSR.FLAGS].width, name="flags")
        self.sticky = {n: Signal(name=n) for n in ("start_ignored", "ucode_write_ignored")}
        csr_we = Signal(name="csr_we")
        m.d.comb += csr_we.eq(self.bus_we & self._region("csr"))
        self.csr_we = {c: Signal(name=f"csr_we_{c.name.lower()}") for c in CSR}
        for c, we in self.csr_we.items():
            m.d.comb += we.eq(csr_we & (self.bus_addr[:8] == c))
        for c, reg in regs.items():
            with m.If(self.csr_we[c]):
                for f in isa.CSR_MAP[c].fields:
                    m.d.sync += reg[f.lsb:f.lsb + f.width].eq(self.bus_wdata[f.lsb:f.lsb + f.width])
        self.ctrl = {}
        for f in isa.CSR_MAP[CSR.CTRL].fields:
            strobe = Signal(name=f"host_{f.name}")
            m.d.comb += strobe.eq(self.csr_we[CSR.CTRL] & self.bus_wdata[f.lsb])
            self.ctrl[f.name] = strobe
        return regs

    def _csr_next(self, c):
        """The value RW register ``c`` holds in the next cycle (this cycle's host write included)."""
        mask = sum(((1 << f.width) - 1) << f.lsb for f in isa.CSR_MAP[c].fields)
        reg = self.csr[c]
        return Mux(self.csr_we[c], (self.bus_wdata[:len(reg)] & mask) | (reg & ~mask & ((1 << len(reg)) - 1)), reg)

    def _host_control(self):
        """CTRL: START (idle only, else sticky START_IGNORED), ABORT (while running), CLEAR."""
        m, seq, ctrl = self._m, self.seq, self.ctrl
        self.start_run = Signal(name="start_run")
        m.d.comb += [self.start_run.eq(ctrl["start"] & ~seq.busy), seq.start.eq(self.start_run),
                     seq.abort.eq(ctrl["abort"] & seq.running)]
        with m.If(ctrl["clear"]):
            m.d.sync += [s.eq(0) for s in self.sticky.values()]
        with m.If(ctrl["start"] & seq.busy):
            m.d.sync += self.sticky["start_ignored"].eq(1)

    def _host_memories(self):
        """Host ports of the data memory ((address << 1) | lane, wrapping modulo the depth) and the
        microcode memory ((address << 3) | lane; ignored while busy: sticky UCODE_WRITE_IGNORED)."""
        m, addr, seq, dmem, ucode = self._m, self.bus_addr, self.seq, self.dmem, self.ucode
        we, re = self.bus_we, self.bus_re
        self.dm_sel = dm_sel = self._region("dmem")
        m.d.comb += [dmem.h_addr.eq(addr[1:1 + dmem.abits]), dmem.h_lane.eq(addr[0]),
                     dmem.h_we.eq(we & dm_sel), dmem.h_re.eq(re & dm_sel), dmem.h_wdata.eq(self.bus_wdata)]
        uc_sel = we & self._region("ucode")
        uc_addr = addr[3:19]
        m.d.comb += [ucode.h_addr.eq(uc_addr[:ucode.abits]), ucode.h_lane.eq(addr[:3]),
                     ucode.h_wdata.eq(self.bus_wdata),
                     ucode.h_we.eq(uc_sel & ~seq.busy & (uc_addr < self.ucode_depth))]
        with m.If(uc_sel & seq.busy):
            m.d.sync += self.sticky["ucode_write_ignored"].eq(1)

    def _csr_read_values(self):
        """Every readable CSR's field values, by ``isa.CSR_MAP`` field name."""
        seq = self.seq
        values = {
            CSR.ID: {"width": self.fmt.width, "magic": isa.MAGIC >> 8},
            CSR.STATUS: {"busy": seq.busy, "done": seq.done, "halt_reason": seq.halt_reason,
                         **self.sticky},
            CSR.CYCLES: {"cycles": seq.cycles},
            CSR.FLAGS: {"flags": self.flags},
            CSR.HALT_PC: {"pc": seq.halt_pc},
            CSR.CONFIG: {"log2_ucode_depth": self.ucode_depth.bit_length() - 1,
                         "log2_dmem_depth": self.dmem_depth.bit_length() - 1,
                         "word_bytes": (isa.WORD_BITS + 7) // 8},
        }
        for c, reg in self.csr.items():
            values[c] = {f.name: reg[f.lsb:f.lsb + f.width] for f in isa.CSR_MAP[c].fields}
        return values

    def _csr_read(self):
        """The CSR read multiplexer, built from ``isa.CSR_MAP`` (W registers and unused indices read 0)."""
        m = self._m
        word = Signal(32, name="csr_rdata")
        values = self._csr_read_values()
        with m.Switch(self.bus_addr[:8]):
            for c, info in isa.CSR_MAP.items():
                if info.access == "W":
                    continue
                v = values[c]
                with m.Case(c):
                    m.d.comb += word.eq(_pack({f.lsb: (v[f.name], f.width) for f in info.fields}))
        return word

    def _debug_read(self):
        """The debug region (while idle): ar[k], stride[k], Z/N/fcc as a word for this cycle's
        read; the f-register lanes come from the register file one cycle later (it registers the
        address like an operand address), so :meth:`_host_reads` takes them from ``dbg_freg``."""
        m, alu, rf, seq = self._m, self.alu, self.rf, self.seq
        word = Signal(32, name="debug_rdata")
        dbg = self.bus_addr[:8]
        held = Signal(6, name="debug_freg_addr")       # the last read's register: the data holds
        with m.If(self.bus_re):
            m.d.sync += held.eq(dbg[1:7])
        m.d.comb += rf.dbg_addr.eq(Mux(self.bus_re, dbg[1:7], held))
        self.dbg_freg = Signal(name="debug_freg")      # this cycle's read is an f-register lane
        m.d.comb += self.dbg_freg.eq(self._region("debug") & ~seq.busy & (dbg < 0x80))
        with m.If(~seq.busy):
            with m.If((dbg >= 0x80) & (dbg < 0x88)):
                m.d.comb += word.eq(Array(alu.ar)[dbg[:3]])
            with m.Elif((dbg >= 0x88) & (dbg < 0x90)):
                m.d.comb += word.eq(Array(alu.stride)[dbg[:3]])
            with m.Elif(dbg == 0x90):
                m.d.comb += word.eq(Cat(alu.z, alu.n, self.fcc))
        return word

    def _freg_lane(self, hi):
        """The debug read's f-register lane (``hi``: bits 63:32 in binary64; 0 in binary32)."""
        if self.fmt.width == 64:
            return self.rf.dbg_data.word_select(hi, 32)
        return Mux(hi, 0, self.rf.dbg_data)

    def _host_reads(self):
        """bus_rdata: CSR and debug reads registered here; data memory from its synchronous port,
        debug f-register lanes from the register file's registered read; the microcode region
        reads 0."""
        m = self._m
        csr_word, dbg_word = self._csr_read(), self._debug_read()
        rdata = Signal(32, name="host_rdata")
        m.d.comb += rdata.eq(Mux(self._region("csr"), csr_word, Mux(self._region("debug"), dbg_word, 0)))
        rdata_q = Signal(32, name="host_rdata_q")
        dm_q, freg_q, lane_q = Signal(name="host_read_dmem"), Signal(name="host_read_freg"), Signal(name="host_lane")
        with m.If(self.bus_re):
            m.d.sync += [rdata_q.eq(rdata), dm_q.eq(self.dm_sel), freg_q.eq(self.dbg_freg),
                         lane_q.eq(self.bus_addr[0])]
        m.d.comb += self.bus_rdata.eq(Mux(dm_q, self.dmem.h_rdata, Mux(freg_q, self._freg_lane(lane_q), rdata_q)))

    # ---- waveform probes ---------------------------------------------------------------------

    def _probes(self, units):
        """Signals for waveform viewers under readable names (:func:`waveform_probes` lists them;
        ``microasm.waves`` puts them in the GTKWave save file): copies in the RAP scope."""
        m, seq, rf, dmem = self._m, self.seq, self.rf, self.dmem
        present = {u.name: u.unit for u in units if u.unit is not None}
        src = {f"seq_{n}": getattr(seq, "fetch_addr" if n == "fetch_pc" else n) for n in SEQ_PROBES}
        src.update({"csr_mode": self.csr[CSR.MODE], "csr_flags": self.flags, "csr_fcc": self.fcc})
        src.update({f"insn_{f.name}": getattr(seq.i_insn, f.name) for f in isa.FIELDS})
        for name, u in present.items():
            for port in _UNIT_PROBES.get(name, ()) + ("i_valid", "o_valid", "o_result"):
                src[f"{name}_{port}"] = getattr(u, port)
        for k, port in enumerate(WRITE_PORTS):
            src.update({f"rf_we_{port}": rf.wr_en[k], f"rf_waddr_{port}": rf.wr_addr[k],
                        f"rf_wdata_{port}": rf.wr_data[k]})
        src.update({"dmem_load": dmem.c_re, "dmem_store": dmem.c_we, "dmem_addr": dmem.c_addr,
                    "dmem_wdata": dmem.c_wdata, "dmem_rdata": dmem.c_rdata})
        probes = {}
        for _group, name, _kind in waveform_probes(tuple(present)):
            if name in self.signature.members:
                probes[name] = getattr(self, name)
                continue
            value = Value.cast(src[name])
            sig = Signal(len(value), name=name)
            m.d.comb += sig.eq(value)
            probes[name] = sig
        self.probes = probes


def _slot_prefix(slot):
    """The field prefix of ``slot`` (``isa.FIELDS``: "add" -> "a", the slot of ``a_op``)."""
    return next(f.name[:-len("_op")] for f in isa.FIELDS if f.slot == slot and f.name.endswith("_op"))


def _pack(fields):
    """A 32-bit value from ``{lsb: (value, width)}`` (values are signals or ints)."""
    parts, pos = [], 0
    for lsb in sorted(fields):
        value, width = fields[lsb]
        if lsb > pos:
            parts.append(Const(0, lsb - pos))
        parts.append(value[:width] if not isinstance(value, int) else Const(value, width))
        pos = lsb + width
    return Cat(*parts)
