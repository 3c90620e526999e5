"""The RAP instruction-set simulator: runs a microcode image cycle by cycle with the exposed-
pipeline timing of ``docs/architecture.md`` and predicts every result bit and the exact cycle
count.  The floating-point results come from the bit-exact golden models (``golden.softfloat``,
``golden.cordic``); everything else (timing, ports, sequencing) is derived from ``rtl.isa``.

Use :func:`run` for one run, or :class:`ISS` to predecode an image once and run it many times
with different data.
"""

import operator
from dataclasses import dataclass, field

from rtl import isa
from rtl.isa import AddrMode, AluOp, AOp, Cond, HaltReason, MemOp, MOp, RoundingMode, SeqOp, WritePort, XOp

from .iss_trace import Bail, compile_trace, port_a_losers

__all__ = ["RunResult", "ISS", "IssueFault", "LoopHintFault", "run"]

# Writes landing in one cycle are applied lowest priority first (isa.WRITE_PRIORITY), so the highest
# priority wins; port A's units have one order each (isa.PORT_A_UNITS), and port A writes only the
# last of its register writes in a cycle (port_a_losers).
_A_BASE = isa.WRITE_PRIORITY.index(WritePort.A)
_PORT_ORDER = {p: i + (len(isa.PORT_A_UNITS) - 1 if i > _A_BASE else 0) for i, p in enumerate(isa.WRITE_PRIORITY)}
_A_ORDER = {u: _A_BASE + k for k, u in enumerate(isa.PORT_A_UNITS)}
_A_ORDERS = frozenset(_A_ORDER.values())
_FCC = -1      # pseudo-register number of the FP condition
_LOST = -2     # pseudo-register of a port-A write that port A dropped (its flags still count)
_ORDER_C2 = _PORT_ORDER[WritePort.C2]
_ORDER_L = _PORT_ORDER[WritePort.L]
_BP = isa.BRANCH_PENALTY
_CALL_DEPTH = isa.CALL_DEPTH
_LOOP_DEPTH = isa.LOOP_DEPTH
_first = operator.itemgetter(0)
_SEQOP_BR = int(SeqOp.BR)
_SEQOP_CALL = int(SeqOp.CALL)
_SEQOP_RET = int(SeqOp.RET)
_SEQOP_LOOP = int(SeqOp.LOOP)
_SEQOP_HALT = int(SeqOp.HALT)
_ALUOP_LDI = int(AluOp.LDI)
_ALUOP_ADDI = int(AluOp.ADDI)
_ALUOP_ADD = int(AluOp.ADD)
_ALUOP_SUB = int(AluOp.SUB)
_ALUOP_CMPI = int(AluOp.CMPI)
_ALUOP_STRIDE = int(AluOp.STRIDE)
_ALUOP_LDLI = int(AluOp.LDLI)
_MEMOP_LD = int(MemOp.LD)
_MEMOP_ST = int(MemOp.ST)
_ADDRMODE_INDEXED = int(AddrMode.INDEXED)
_ADDRMODE_POSTINC = int(AddrMode.POSTINC)
_COND_ALWAYS = int(Cond.ALWAYS)
_COND_Z = int(Cond.Z)
_COND_NZ = int(Cond.NZ)
_COND_N = int(Cond.N)
_COND_NN = int(Cond.NN)
_COND_FT = int(Cond.FT)
_COND_FF = int(Cond.FF)


@dataclass
class RunResult:
    cycles: int
    halt_reason: HaltReason
    halt_pc: int
    flags: int
    fregs: list
    aregs: list
    strides: list
    zflag: bool
    nflag: bool
    fcc: bool
    dmem: list = field(repr=False)
    issued: int = 0            # microinstructions issued (not part of the architectural state)

    def state(self):
        """The architectural state compared between engines (everything but ``issued``)."""
        return (self.cycles, int(self.halt_reason), self.halt_pc, self.flags, list(self.fregs), list(self.aregs),
                list(self.strides), bool(self.zflag), bool(self.nflag), bool(self.fcc), list(self.dmem))


def _fp_tables(fmt):
    from golden import cordic
    from golden import softfloat as sf
    F = fmt
    o = sf.ops(fmt)          # per-format functions: the hot ones are called directly
    b64 = fmt.width == 64

    def cmp(fn, signaling):
        return lambda a, b, rm, ftz: fn(F, a, b, signaling=signaling, ftz=ftz)

    aops = {
        AOp.ADD: ("fadd", o.add),
        AOp.SUB: ("fadd", o.sub),
        AOp.MIN: ("fcmp", lambda a, b, rm, ftz: sf.minimum_number(F, a, b, ftz)),
        AOp.MAX: ("fcmp", lambda a, b, rm, ftz: sf.maximum_number(F, a, b, ftz)),
        AOp.ABS: ("fsgn", lambda a, b, rm, ftz: sf.abs_(F, a)),
        AOp.NEG: ("fsgn", lambda a, b, rm, ftz: sf.neg(F, a)),
        AOp.CPSGN: ("fsgn", lambda a, b, rm, ftz: sf.copysign(F, a, b)),
        AOp.MOV: ("fsgn", lambda a, b, rm, ftz: (a, 0)),
        AOp.CEQ: ("fcmp", cmp(sf.eq, False)),
        AOp.CLT: ("fcmp", cmp(sf.lt, True)),
        AOp.CLE: ("fcmp", cmp(sf.le, True)),
        AOp.CEQS: ("fcmp", cmp(sf.eq, True)),
        AOp.CLTQ: ("fcmp", cmp(sf.lt, False)),
        AOp.CLEQ: ("fcmp", cmp(sf.le, False)),
        AOp.FTOI: ("fcvt", lambda a, b, rm, ftz: sf.to_i32(F, a, rm, ftz)),
        AOp.ITOF: ("fcvt", lambda a, b, rm, ftz: sf.from_i32(F, a & 0xFFFFFFFF, rm)),
    }
    if b64:
        aops[AOp.FTOD] = ("fcvt", lambda a, b, rm, ftz: sf.f32_to_f64(a & 0xFFFFFFFF, ftz))
        aops[AOp.DTOF] = ("fcvt", lambda a, b, rm, ftz: sf.f64_to_f32(a, rm, ftz))
    xops = {
        XOp.DIV: ("fdiv", o.div),
        XOp.SQRT: ("fdiv", lambda a, b, rm, ftz: sf.sqrt(F, a, rm, ftz)),
        XOp.SIN: ("cordic", lambda a, b, rm, ftz: cordic.sin(F, a, ftz)),
        XOp.COS: ("cordic", lambda a, b, rm, ftz: cordic.cos(F, a, ftz)),
        XOp.SINCOS: ("cordic", lambda a, b, rm, ftz: cordic.sincos(F, a, ftz)),
        XOp.ATAN2: ("cordic", lambda a, b, rm, ftz: cordic.atan2(F, a, b, ftz)),
    }
    mul = ("fmul", o.mul)
    return aops, xops, mul


_COMPARES = {AOp.CEQ, AOp.CLT, AOp.CLE, AOp.CEQS, AOp.CLTQ, AOp.CLEQ}


class IssueFault(RuntimeError):
    """An operation issued to a folded pipelined unit before its issue interval had passed
    (``rtl.isa.issue_rules``): the RTL would corrupt the operation in flight, so the ISS stops.
    The assembler's checker rejects such a program; only an unchecked image reaches this."""


class LoopHintFault(IssueFault):
    """A LOOP pushed with hint fields that disagree with its end address and count
    (``rtl.isa.loop_hints``): the sequencer's loop push follows the hints, so what the RTL does then
    is not the LOOP the fields describe, and the ISS stops.  The assembler sets the hints and its
    checker rejects a ``.raw`` word with wrong ones; only an unchecked image reaches this."""


def _op_info(slot, op):
    """(mnemonic, whether it reads one source only) of a slot's operation."""
    info = isa.OP_BY_SLOT[(slot, op)]
    return info.mnemonic, info.srcs == 1


_SHARED_TRACES = {}            # (format, depths, microcode, (pc, rounding, ars)) -> Trace or None
_SHARED_TRACES_MAX = 64


class ISS:
    """A predecoded image.  ``run()`` may be called many times; each run starts from the image's
    initial data memory unless ``dmem`` is given."""

    def __init__(self, image, trace_after=2):
        self.image = image
        self.trace_after = trace_after
        self._runs = {}         # (start pc, rounding, address registers) -> runs seen
        self._traces = {}       # the same key -> compiled Trace, or None (not straight-line)
        self.traced_runs = 0    # runs done by a compiled trace
        self._ucode = tuple(image.ucode)     # the program as predecoded (the shared traces' key)
        self.fmt = image.fmt
        fname = self.fmt.name
        self.depth = image.ucode_depth
        self.dmem_depth = image.dmem_depth
        aops, xops, mul = _fp_tables(self.fmt)
        lat = {u: isa.latency(u, fname) for u in isa.UNITS}
        self.rules = isa.issue_rules(fname)
        self.max_latency = max(lat.values())
        prog = []
        for word in image.ucode:
            f = isa.decode(word)
            slots = []
            # FP slots: (kind, fn, lat, port, d, d2, s1, s2, rm, is_compare, mnemonic, unary); kind: the unit when it
            # has an issue interval above 1 (issue_rules), else None
            a_op = f["a_op"]
            if a_op in aops.keys():
                unit, fn = aops[AOp(a_op)]
                slots.append((self._kind(unit), fn, lat[unit], _A_ORDER[unit], f["a_d"], None,
                              f["a_s1"], f["a_s2"], f["a_rm"], AOp(a_op) in _COMPARES, *_op_info("add", AOp(a_op))))
            if f["m_op"] == MOp.MUL:
                slots.append((self._kind("fmul"), mul[1], lat["fmul"], _PORT_ORDER[WritePort.M], f["m_d"], None,
                              f["m_s1"], f["m_s2"], f["m_rm"], False, *_op_info("mul", MOp.MUL)))
            x_op = f["x_op"]
            if x_op in xops.keys():
                unit, fn = xops[XOp(x_op)]
                port = WritePort.D if unit == "fdiv" else WritePort.C
                d2 = f["x_d2"] if x_op == XOp.SINCOS else None
                slots.append((self._kind(unit), fn, lat[unit], _PORT_ORDER[port], f["x_d"], d2,
                              f["x_s1"], f["x_s2"], f["x_rm"], False, *_op_info("xfn", XOp(x_op))))
            mem = None
            if f["mem_op"] in (MemOp.LD, MemOp.ST):
                mem = (f["mem_op"], f["mem_r"], f["mem_ar"], f["mem_mode"], f["mem_off"])
            alu = None
            if 0 < f["al_op"] < len(AluOp):
                alu = (f["al_op"], f["al_d"], f["al_s"], f["al_imm"])
            seq = (f["sq_op"], f["sq_cond"], f["sq_target"], f["sq_count"])
            prog.append((tuple(slots), mem, alu, seq))
        self.prog = prog
        # LOOP words whose hints disagree with them: pc -> [(field, value, required)]
        self.hint_errors = {pc: errs for pc, w in enumerate(image.ucode)
                            if isa.decode(w)["sq_op"] == _SEQOP_LOOP and (errs := isa.loop_hint_errors(w, pc))}
        self.lat_load = lat["load"]
        self.order_c2, self.order_l, self.a_orders = _ORDER_C2, _ORDER_L, _A_ORDERS

    def _kind(self, unit):
        return unit if unit in self.rules else None

    def run(self, *, rounding=RoundingMode.RNE, ftz=False, cycle_limit=0, start_pc=None, dmem=None,
            max_cycles=None, resume=None) -> RunResult:
        """Run to halt.  ``max_cycles`` (a simulator guard, default 10 million) raises
        RuntimeError; ``cycle_limit`` is the architectural CYCLE_LIMIT CSR.  ``resume`` (the
        :class:`RunResult` of an earlier run) starts from its registers (f-registers, address
        and stride registers, Z/N, fcc) as the hardware does: START clears only the flags,
        the cycle counter and the stacks.  Without it the registers start at zero (after reset).

        A run from the same entry point, rounding mode and address registers that has been seen
        ``trace_after`` times (None: never) and is straight-line code runs as a compiled trace
        (:mod:`golden.iss_trace`) instead of in the interpreter, with the same results."""
        rounding = RoundingMode(rounding)
        pc = self.image.entry if start_pc is None else start_pc
        if resume is None:
            regs = [0] * isa.NUM_FREGS
            ar = [0] * isa.NUM_AREGS
            st = [0] * isa.NUM_AREGS
            zf = nf = fcc = False
        else:
            regs, ar, st = list(resume.fregs), list(resume.aregs), list(resume.strides)
            zf, nf, fcc = bool(resume.zflag), bool(resume.nflag), bool(resume.fcc)
        limit = max_cycles if max_cycles is not None else 10_000_000
        tr = None if ftz else self._trace(pc, rounding, ar)
        if tr is not None and (not cycle_limit or tr.halt_t < cycle_limit) and tr.halt_t <= limit:
            mem = self._memory(dmem)
            try:
                fregs, fcc_out, flags = tr.fn(regs, fcc, mem)
            except Bail:
                pass
            else:
                self.traced_runs += 1
                return RunResult(cycles=tr.cycles, halt_reason=HaltReason.HALT, halt_pc=tr.halt_pc, flags=flags,
                                 fregs=fregs, aregs=ar, strides=st, zflag=zf, nflag=nf, fcc=fcc_out, dmem=mem,
                                 issued=tr.issued)
        return self._interpret(pc, self._memory(dmem), regs, ar, st, zf, nf, fcc, rounding, ftz, cycle_limit, limit)

    def _memory(self, dmem):
        mem = list(self.image.data if dmem is None else dmem)
        if len(mem) < self.dmem_depth:
            mem += [0] * (self.dmem_depth - len(mem))
        return mem

    def _trace(self, pc, rounding, ar):
        """The compiled trace for this run once it is hot, or None.  Traces are shared between ISS
        instances of the same program (a loop opens one session per run)."""
        if self.trace_after is None:
            return None
        key = (pc, rounding, tuple(ar))
        if key in self._traces:
            return self._traces[key]
        seen = self._runs[key] = self._runs.get(key, 0) + 1
        if seen < self.trace_after:
            return None
        shared = (self.fmt.name, self.depth, self.dmem_depth, self._ucode, key)
        if shared not in _SHARED_TRACES:
            if len(_SHARED_TRACES) >= _SHARED_TRACES_MAX:
                del _SHARED_TRACES[next(iter(_SHARED_TRACES))]
            _SHARED_TRACES[shared] = compile_trace(self, pc, rounding, tuple(ar))
        tr = self._traces[key] = _SHARED_TRACES[shared]
        return tr

    def _interpret(self, pc, mem, regs, ar, st, zf, nf, fcc, rounding, ftz, cycle_limit, limit) -> RunResult:
        """The cycle-by-cycle pipeline model."""
        prog = self.prog
        nprog = len(prog)
        depth = self.depth
        dmask = self.dmem_depth - 1
        rms = [rounding] + [RoundingMode(i) for i in range(4)] + [rounding] * 3   # RM field -> mode
        flags = 0
        pending = {}            # land cycle -> list of (order, reg, value, flags)
        last_land = 0
        div_pending = None      # (land cycle, entry) of the divider's operation in flight
        unit_free = {}          # unit -> first cycle it accepts a new operation (issue_rules units)
        loops = []              # [start, end, count, idx]
        calls = []
        t = isa.PIPELINE_FILL
        applied = t - 1         # pending writes for cycles <= applied are in the state
        issued = 0
        halt = None
        while True:
            # make writes that land by cycle t visible
            while applied < t:
                applied += 1
                ws = pending.pop(applied, None)
                if ws:
                    if len(ws) > 1:
                        ws = _landing(ws)
                    for _, reg, value, fl in ws:
                        if reg >= 0:
                            regs[reg] = value
                        elif reg == _FCC:
                            fcc = value
                        flags |= fl
            if cycle_limit and t >= cycle_limit:      # the counter reached the limit (maybe in a bubble)
                halt = (HaltReason.CYCLE_LIMIT, pc, cycle_limit)
                break
            if not 0 <= pc < depth:
                halt = (HaltReason.PC_RANGE, pc, t)
                break
            if t > limit:
                raise RuntimeError(f"ISS: no halt within {limit} cycles (pc={pc})")
            slots, memop, alu, seq = prog[pc] if pc < nprog else ((), None, None, (0, 0, 0, 0))
            issued += 1
            li = loops[-1][3] if loops else 0
            # --- floating-point slots: read operands now, write at t + L - 1 (visible at t + L)
            for kind, fn, L, port, d, d2, s1, s2, rmf, is_cmp, _, _ in slots:
                rm = rms[rmf]
                res = fn(regs[s1], regs[s2], rm, ftz)
                land = t + L
                lst = pending.setdefault(land, [])
                order = port
                if is_cmp:
                    entries = [(order, _FCC, bool(res[0]), res[1])]
                elif d2 is not None:
                    entries = [(order, d, res[0], res[2]), (_ORDER_C2, d2, res[1], 0)]
                else:
                    entries = [(order, d, res[0], res[1])]
                if kind == "fdiv":
                    # issuing while busy abandons the operation in flight, unless its result is
                    # being written in this very cycle (its last, t_old + L - 1)
                    if div_pending is not None and t < unit_free[kind] and t < div_pending[0] - 1:
                        old_land, old_entry = div_pending
                        pending[old_land].remove(old_entry)
                    div_pending = (land, entries[0])
                elif kind is not None and t < unit_free.get(kind, 0):
                    raise IssueFault(f"ISS: {kind} issued at pc={pc} in cycle {t}, {unit_free[kind] - t} "
                                     f"cycle(s) before its issue interval {self.rules[kind]} has passed")
                if kind is not None:
                    unit_free[kind] = t + self.rules[kind]
                lst.extend(entries)
                if land > last_land:
                    last_land = land
            # --- memory slot (address from the ARs as they are at the start of the cycle)
            new_ar = None
            if memop is not None:
                mop, r, a, mode, off = memop
                base = ar[a]
                addr = (base + off + (li if mode == _ADDRMODE_INDEXED else 0)) & 0xFFFF
                addr &= dmask
                if mop == _MEMOP_LD:
                    land = t + self.lat_load
                    pending.setdefault(land, []).append((_ORDER_L, r, mem[addr], 0))
                    if land > last_land:
                        last_land = land
                else:
                    mem[addr] = regs[r]
                if mode == _ADDRMODE_POSTINC and a != 0:
                    new_ar = (a, (base + st[a]) & 0xFFFF)
            # --- address ALU
            alu_write = None
            if alu is not None:
                op, d, s, imm = alu
                res = None
                if op == _ALUOP_LDI:
                    res = imm
                elif op == _ALUOP_ADDI:
                    res = (ar[s] + imm) & 0xFFFF
                elif op == _ALUOP_ADD:
                    res = (ar[s] + ar[imm & 7]) & 0xFFFF
                elif op == _ALUOP_SUB:
                    res = (ar[s] - ar[imm & 7]) & 0xFFFF
                elif op == _ALUOP_CMPI:
                    res = (ar[s] - imm) & 0xFFFF
                    d = None
                elif op == _ALUOP_STRIDE:
                    if d != 0:
                        st[d] = imm
                elif op == _ALUOP_LDLI:
                    res = li & 0xFFFF
                if res is not None:
                    if d:
                        alu_write = (d, res)
                    nz = (res == 0, bool(res & 0x8000))
                else:
                    nz = None
            else:
                nz = None
            # --- sequencer (uses the flags as they are at the start of the cycle)
            sop, cond, target, count = seq
            npc = pc + 1
            taken = False
            fault = None
            if sop == _SEQOP_BR:
                taken = (cond == _COND_ALWAYS or (cond == _COND_Z and zf) or (cond == _COND_NZ and not zf)
                         or (cond == _COND_N and nf) or (cond == _COND_NN and not nf)
                         or (cond == _COND_FT and fcc) or (cond == _COND_FF and not fcc))
                if taken:
                    npc = target
            elif sop == _SEQOP_CALL:
                if len(calls) >= _CALL_DEPTH:
                    fault = HaltReason.CALL_OVERFLOW
                else:
                    calls.append(pc + 1)
                    npc = target
                    taken = True
            elif sop == _SEQOP_RET:
                if not calls:
                    fault = HaltReason.RET_UNDERFLOW
                else:
                    npc = calls.pop()
                    taken = True
            elif sop == _SEQOP_LOOP:
                if len(loops) >= _LOOP_DEPTH:
                    fault = HaltReason.LOOP_OVERFLOW
                elif pc in self.hint_errors:
                    raise LoopHintFault(f"ISS: the LOOP at pc={pc} carries hints that disagree with its end address "
                                        f"and count ({_hint_text(self.hint_errors[pc])})")
                else:
                    loops.append([pc + 1, target, count, 0])
            elif sop == _SEQOP_HALT:
                fault = HaltReason.HALT
            if not taken and fault is None and loops and pc == loops[-1][1]:
                top = loops[-1]
                if top[3] + 1 < top[2]:
                    top[3] += 1
                    npc = top[0]
                else:
                    loops.pop()
            # --- commit the cycle's register writes (address ALU wins over post-increment)
            if new_ar is not None:
                ar[new_ar[0]] = new_ar[1]
            if alu_write is not None:
                ar[alu_write[0]] = alu_write[1]
            if nz is not None:
                zf, nf = nz
            if fault is not None:
                halt = (fault, pc, t + 1)
                break
            pc = npc
            t += 1 + (_BP if taken else 0)
        reason, halt_pc, end = halt
        cycles = max(end, last_land)
        # drain: apply every write still in flight
        for land in sorted(pending):
            for _, reg, value, fl in _landing(pending[land]):
                if reg >= 0:
                    regs[reg] = value
                elif reg == _FCC:
                    fcc = value
                flags |= fl
        return RunResult(cycles=cycles, halt_reason=reason, halt_pc=halt_pc, flags=flags, fregs=regs,
                         aregs=ar, strides=st, zflag=zf, nflag=nf, fcc=fcc, dmem=mem, issued=issued)


def _hint_text(errors):
    return ", ".join(f"{name} is {have}, not {want}" for name, have, want in errors)


def _landing(ws):
    """The writes landing in one cycle in the order they apply (lowest priority first), with the
    port-A register writes that port A drops turned into flag-only entries."""
    ws = sorted(ws, key=_first)
    for i in port_a_losers(ws, _A_ORDERS):
        ws[i] = (ws[i][0], _LOST, None, ws[i][3])
    return ws


def run(image, **kwargs) -> RunResult:
    """Run ``image`` (a :class:`microasm.image.Image`) to halt; see :meth:`ISS.run`."""
    return ISS(image, trace_after=None).run(**kwargs)
