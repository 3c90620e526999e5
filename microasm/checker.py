"""Static checker for the exposed-pipeline rules of ``docs/architecture.md``.

It works on encoded microinstruction words (so ``.raw`` words are checked like any other) and
follows every control-flow path from the entry point with a dataflow analysis over *pending
writes*: for each microinstruction, the set of (register, write port, cycles until visible,
producer) that can be in flight when it issues, merged over all paths (taken branches cost
``BRANCH_PENALTY`` extra cycles, loop-backs none, returns go back to the sites that call the
subroutine).  Against that set it reports:

* a register (or fcc) read before its producer's latency has elapsed;
* two writes landing on one write port, or on one register, in the same cycle;
* issue to a unit before its issue interval has passed (``rtl.isa.issue_rules``: the divide/sqrt
  unit, and any other unit whose interval is above 1, e.g. a folded CORDIC);
* the loop-body rules, branches into or out of loop bodies, loop nesting depth;
* reserved opcode values, LOOP hint fields that disagree with the word (``rtl.isa.loop_hints``), the
  address ALU and a post-increment writing one register;
* (warning) writes to one register landing out of program order.
"""

from rtl import isa
from rtl.isa import AddrMode, AluOp, AOp, Cond, MemOp, MOp, SeqOp, WritePort, XOp

from .errors import Diagnostic

__all__ = ["check_program", "decode_effects"]

_FCC = "fcc"


class Effects:
    """What one microinstruction reads and writes, derived from its fields and rtl.isa."""
    __slots__ = ("reads", "writes", "fcc_write", "fcc_read", "busy", "seq", "cond", "target", "count",
                 "alu_ar", "post_ar", "reserved")

    def __init__(self):
        self.reads = []       # (reg, field)
        self.writes = []      # (reg, port, latency, field, mnemonic)
        self.fcc_write = None  # (latency, mnemonic)
        self.fcc_read = False
        self.busy = []        # (unit, interval, op field) per unit issued whose issue interval is > 1
        self.reserved = []    # (field, value)
        self.alu_ar = None
        self.post_ar = None


def decode_effects(word, fmt):
    f = isa.decode(word)
    e = Effects()
    fname = fmt.name
    rules = isa.issue_rules(fname)
    for slot, enum in (("add", AOp), ("mul", MOp), ("xfn", XOp)):
        p = isa.SLOT_PREFIX[slot]
        opfield = isa.SLOT_OP_FIELD[slot]
        v = f[opfield]
        if v == 0:
            continue
        if v >= len(enum):
            e.reserved.append((opfield, v))
            continue
        info = isa.OP_BY_SLOT[(slot, enum(v))]
        if info.binary64_only and fmt.width != 64:
            e.reserved.append((opfield, v))
            continue
        if f[f"{p}_rm"] > max(isa.RM):
            e.reserved.append((f"{p}_rm", f[f"{p}_rm"]))
        for fld in [f"{p}_s1", f"{p}_s2"][:info.srcs]:
            e.reads.append((f[fld], fld))
        unit = isa.UNITS[info.unit]
        L = unit.latency[fname]
        if info.writes_fcc:
            e.fcc_write = (L, info.mnemonic)
        if info.dests >= 1:
            e.writes.append((f[f"{p}_d"], unit.port, L, f"{p}_d", info.mnemonic))
        if info.dests == 2:
            e.writes.append((f[f"{p}_d2"], WritePort.C2, L, f"{p}_d2", info.mnemonic))
        if info.unit in rules:
            e.busy.append((info.unit, rules[info.unit], opfield))
    mop = f["mem_op"]
    if mop == MemOp.LD:
        e.writes.append((f["mem_r"], WritePort.L, isa.latency("load", fname), "mem_r", "ld"))
    elif mop == MemOp.ST:
        e.reads.append((f["mem_r"], "mem_r"))
    elif mop:
        e.reserved.append(("mem_op", mop))
    if mop and f["mem_mode"] >= len(AddrMode):
        e.reserved.append(("mem_mode", f["mem_mode"]))
    if mop and f["mem_mode"] == AddrMode.POSTINC and f["mem_ar"]:
        e.post_ar = f["mem_ar"]
    aop = f["al_op"]
    if aop >= len(AluOp):
        e.reserved.append(("al_op", aop))
    elif aop in (AluOp.LDI, AluOp.ADDI, AluOp.ADD, AluOp.SUB, AluOp.LDLI) and f["al_d"]:
        e.alu_ar = f["al_d"]
    sop = f["sq_op"]
    if sop >= len(SeqOp):
        e.reserved.append(("sq_op", sop))
        sop = SeqOp.NEXT
    e.seq = SeqOp(sop)
    e.cond = f["sq_cond"]
    if e.seq == SeqOp.BR:
        if e.cond >= len(Cond):
            e.reserved.append(("sq_cond", e.cond))
        elif e.cond in (Cond.FT, Cond.FF):
            e.fcc_read = True
    e.target = f["sq_target"]
    e.count = f["sq_count"]
    return e


def _busy_state(busy):
    return frozenset((u, rem, prod) for u, (rem, prod) in busy.items())


def _busy_text(unit, interval, rem, where):
    what = "the divide/sqrt unit" if unit == "fdiv" else f"the {unit} unit"
    return (f"{what} is busy for {rem} more cycle{'s' if rem != 1 else ''} with the operation issued at "
            f"{where} (issue interval {interval})")


def _loc(infos, addr):
    i = infos.get(addr)
    return f"{i.line.file}:{i.line.lineno}" if i else f"address {addr}"


def _stack_depth_errors(eff, entry, loop_end, lexical_ok, infos):
    """Loop- and return-stack overflows on some path from the entry, following calls: the deepest
    (loops active, calls active) at each microinstruction, merged over paths.  A call's
    continuation keeps the caller's depths (a subroutine leaves its loops before it returns: a
    ``ret`` inside a loop body is an error).  Loops whose lexical nesting alone is too deep are
    reported by the caller; here only the ones a call makes too deep (``lexical_ok``).  Returns
    {address: (field, message)}."""
    n = len(eff)
    depth = {}                      # addr -> (loops active, calls active, the last call on the way)
    work = []

    def reach(b, ld, cd, via):
        old = depth.get(b, (-1, -1, None))
        ld, cd = min(ld, isa.LOOP_DEPTH + 1), min(cd, isa.CALL_DEPTH + 1)     # recursion: stop there
        if 0 <= b < n and (ld > old[0] or cd > old[1]):
            depth[b] = (max(ld, old[0]), max(cd, old[1]), via if ld >= old[0] else old[2])
            work.append(b)

    reach(entry, 0, 0, None)
    errors = {}                     # addr -> (field, text): the first overflow found at each
    while work:
        a = work.pop()
        ld, cd, via = depth[a]
        e = eff[a]
        if e.seq == SeqOp.LOOP:
            if ld >= isa.LOOP_DEPTH and a in lexical_ok and via is not None:
                errors.setdefault(a, (None, f"loop stack overflow: {ld} loops are active when this loop starts "
                                  f"(through the call at {_loc(infos, via)}); the loop stack holds {isa.LOOP_DEPTH}"))
            reach(a + 1, ld + 1, cd, via)
        elif e.seq == SeqOp.CALL:
            if cd >= isa.CALL_DEPTH:
                errors.setdefault(a, ("sq_op", f"return stack overflow: {cd} calls can be active when this call "
                                      f"issues; the return stack holds {isa.CALL_DEPTH}"))
            reach(e.target, ld, cd + 1, a)
            reach(a + 1, ld, cd, via)
        elif e.seq == SeqOp.BR:
            reach(e.target, ld, cd, via)
            if e.cond != Cond.ALWAYS:
                reach(a + 1, ld, cd, via)
        elif e.seq == SeqOp.NEXT:
            if a in loop_end:                          # loop back, or leave the loop after its last pass
                for s in loop_end[a]:
                    reach(s, ld, cd, via)
                reach(a + 1, max(ld - 1, 0), cd, via)
            else:
                reach(a + 1, ld, cd, via)
    return errors


def check_program(ucode, infos, fmt, entry, ucode_depth):
    """Return a list of Diagnostics (errors and warnings) for the program."""
    diags = []
    seen = set()
    n = len(ucode)
    eff = [decode_effects(w, fmt) for w in ucode]
    bp = isa.BRANCH_PENALTY

    def report(addr, fld, severity, text):
        key = (addr, fld, text)
        if key in seen:
            return
        seen.add(key)
        info = infos.get(addr)
        if info is None:
            diags.append(Diagnostic("<image>", 0, 0, severity, f"microinstruction {addr}: {text}"))
            return
        col = info.cols.get(fld, info.col) if fld else info.col
        diags.append(Diagnostic(info.line.file, info.line.lineno, col, severity, text, info.line.text))

    for a, e in enumerate(eff):
        for fld, v in e.reserved:
            report(a, fld, "error", f"reserved value {v} in field {fld}")
        if e.alu_ar is not None and e.alu_ar == e.post_ar:
            report(a, "al_d", "error", f"ar{e.alu_ar} is written by the address ALU and post-incremented "
                   "in the same microinstruction")
        for name, have, want in isa.loop_hint_errors(ucode[a], a):
            why = ("from this LOOP's end address and count at this address" if e.seq == SeqOp.LOOP
                   else "in a word that is not a LOOP")
            report(a, name, "error", f"LOOP hint {name} is {have}, {want} is required {why} (rtl/isa.py loop_hints)")

    # loop regions
    loops = []   # (loop_addr, start, end)
    for a, e in enumerate(eff):
        if e.seq == SeqOp.LOOP:
            if e.target <= a:
                report(a, "sq_target", "error", "a loop's end must come after its loop instruction")
                continue
            if e.target >= n:
                report(a, "sq_target", "error", "loop end is beyond the program")
                continue
            if e.count == 0:
                report(a, "sq_count", "error", "loop count 0 is not allowed (1..65535)")
            loops.append((a, a + 1, e.target))
    for la, s, end in loops:
        for b in range(max(s, end - isa.LOOP_TAIL + 1), end + 1):
            if eff[b].seq != SeqOp.NEXT:
                report(b, "sq_op", "error",
                       f"no sequencer operation is allowed in the last {isa.LOOP_TAIL} microinstructions of a "
                       f"loop body "
                       f"(the loop at {_loc(infos, la)} ends at {_loc(infos, end)})")
        depth = sum(1 for _, s2, e2 in loops if s2 <= s and end <= e2)
        if depth > isa.LOOP_DEPTH:
            report(la, None, "error", f"loops nested {depth} deep; the loop stack holds {isa.LOOP_DEPTH}")
        for lb, s2, e2 in loops:
            if lb == la:
                continue
            if s < s2 <= end < e2:
                report(lb, None, "error", f"loop overlaps the loop at {_loc(infos, la)} without nesting in it")
            if s2 <= s and e2 == end and lb < la:
                report(la, "sq_target", "error", f"an inner loop may not end on the same microinstruction as "
                       f"the loop at {_loc(infos, lb)}")
    for a, e in enumerate(eff):
        if e.seq in (SeqOp.BR, SeqOp.CALL):
            if e.target >= n:
                report(a, "sq_target", "error", f"target {e.target} holds no microinstruction")
                continue
            for la, s, end in loops:
                inside_a = s <= a <= end
                inside_t = s <= e.target <= end
                if e.seq == SeqOp.BR and inside_a != inside_t:
                    what = "into" if inside_t else "out of"
                    report(a, "sq_target", "error", f"branch {what} the body of the loop at {_loc(infos, la)}")
                elif e.seq == SeqOp.CALL and inside_t and not inside_a:
                    report(a, "sq_target", "error", f"call into the body of the loop at {_loc(infos, la)}")
        if e.seq == SeqOp.RET:
            for la, s, end in loops:
                if s <= a <= end:
                    report(a, None, "error", f"ret inside the body of the loop at {_loc(infos, la)}")
    if any(d.severity == "error" for d in diags):
        return diags

    loop_end = {}
    for _la, s, end in loops:
        loop_end.setdefault(end, []).append(s)
    lexical_ok = {la for la, s, end in loops
                  if sum(1 for _, s2, e2 in loops if s2 <= s and end <= e2) <= isa.LOOP_DEPTH}
    for a, (fld, text) in _stack_depth_errors(eff, entry, loop_end, lexical_ok, infos).items():
        report(a, fld, "error", text)

    def intra_succ(a):
        """Successors within a subroutine (a CALL continues after its return)."""
        e = eff[a]
        out = []
        if e.seq == SeqOp.HALT or e.seq == SeqOp.RET:
            return out
        if e.seq == SeqOp.BR:
            out.append(e.target)
            if e.cond != Cond.ALWAYS:
                out.append(a + 1)
        elif e.seq == SeqOp.CALL:
            out.append(a + 1)
        else:
            out.append(a + 1)
            out += loop_end.get(a, [])
        return out

    # which RETs return to which call sites
    ret_sites = {}
    for a, e in enumerate(eff):
        if e.seq == SeqOp.CALL and e.target < n:
            stack, vis = [e.target], set()
            while stack:
                b = stack.pop()
                if b in vis or not 0 <= b < n:
                    continue
                vis.add(b)
                if eff[b].seq == SeqOp.RET:
                    ret_sites.setdefault(b, []).append(a + 1)
                stack += intra_succ(b)

    def succ(a):
        e = eff[a]
        if e.seq == SeqOp.HALT:
            return []
        if e.seq == SeqOp.BR:
            out = [(e.target, 1 + bp)]
            if e.cond != Cond.ALWAYS:
                out.append((a + 1, 1))
            return out
        if e.seq == SeqOp.CALL:
            return [(e.target, 1 + bp)]
        if e.seq == SeqOp.RET:
            return [(r, 1 + bp) for r in ret_sites.get(a, [])]
        out = [(a + 1, 1)]
        out += [(s, 1) for s in loop_end.get(a, [])]
        return out

    def mnem(addr, fld):
        for _reg, _port, _L, f, m in eff[addr].writes:
            if f == fld:
                return m
        return "?"

    # dataflow: state = (frozenset of (reg, port, rem, producer_addr, field),
    #                    frozenset of (unit, cycles until it accepts an operation, producer_addr))
    states = {}
    work = []
    if 0 <= entry < n:
        states[entry] = (frozenset(), frozenset())
        work.append(entry)
    while work:
        a = work.pop()
        pend, busy = states[a]
        e = eff[a]
        # hazards at issue (report each distinct problem once)
        for reg, fld in e.reads:
            for (r, _port, rem, prod, pf) in pend:
                if r == reg:
                    report(a, fld, "error", f"f{reg} is read {rem} cycle{'s' if rem != 1 else ''} before the "
                           f"result of '{mnem(prod, pf)}' at {_loc(infos, prod)} is available")
        if e.fcc_read:
            for (r, _port, rem, prod, _pf) in pend:
                if r == _FCC:
                    report(a, "sq_cond", "error", f"fcc is read {rem} cycle{'s' if rem != 1 else ''} before the "
                           f"compare at {_loc(infos, prod)} writes it")
        for unit, interval, opfield in e.busy:
            for u, rem, prod in busy:
                if u == unit:
                    report(a, opfield, "error", _busy_text(unit, interval, rem, _loc(infos, prod)))
        new = []
        for reg, port, L, fld, _m in e.writes:
            for (r, p2, rem, prod, pf) in pend:
                if p2 == port and rem == L:
                    report(a, fld, "error", f"write port {port.name} already takes the result of "
                           f"'{mnem(prod, pf)}' at {_loc(infos, prod)} in that cycle")
                elif r == reg and rem == L:
                    report(a, fld, "error", f"f{reg} is written twice in one cycle (also by "
                           f"'{mnem(prod, pf)}' at {_loc(infos, prod)})")
                elif r == reg and rem > L:
                    report(a, fld, "warning", f"f{reg} is written out of order: the earlier "
                           f"'{mnem(prod, pf)}' at {_loc(infos, prod)} lands {rem - L} cycle(s) later")
            for (r2, p2, L2, _f2) in new:
                if r2 == reg and L2 == L:
                    report(a, fld, "error", f"f{reg} is written twice in one cycle by this microinstruction")
                elif p2 == port and L2 == L:
                    report(a, fld, "error", f"write port {port.name} takes two results in one cycle")
            new.append((reg, port, L, fld))
        fcc_new = e.fcc_write
        if fcc_new is not None:
            for (r, _p2, rem, prod, _pf) in pend:
                if r == _FCC and rem > fcc_new[0]:
                    report(a, None, "warning", f"fcc is written out of order (the compare at "
                           f"{_loc(infos, prod)} lands later)")
        busy_out = {u: (rem, prod) for u, rem, prod in busy}
        for unit, interval, _opfield in e.busy:
            busy_out[unit] = (interval, a)
        for b, adv in succ(a):
            if not 0 <= b < n:
                continue
            p_out = {(r, p, rem - adv, prod, pf) for (r, p, rem, prod, pf) in pend if rem - adv > 0}
            for reg, port, L, fld in new:
                if L - adv > 0:
                    p_out.add((reg, port, L - adv, a, fld))
            if fcc_new is not None and fcc_new[0] - adv > 0:
                p_out.add((_FCC, None, fcc_new[0] - adv, a, "fcc"))
            b_out = {u: (rem - adv, prod) for u, (rem, prod) in busy_out.items() if rem - adv > 0}
            old = states.get(b)
            if old is None:
                merged = (frozenset(p_out), _busy_state(b_out))
            else:
                for u, rem, prod in old[1]:            # keep the longest wait per unit over the paths
                    if rem >= b_out.get(u, (0, None))[0]:
                        b_out[u] = (rem, prod)
                merged = (old[0] | p_out, _busy_state(b_out))
            if merged != old:
                states[b] = merged
                work.append(b)
    return diags
