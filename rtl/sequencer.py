"""The microsequencer: the three-stage pipeline F (fetch), D (decode), I (issue), the hardware
loop stack, the return-address stack, halting, the cycle counter and the drain of in-flight
results.

Pipeline (no stalls, ever):

* **F** presents ``f_pc`` to the microcode memory (synchronous read).  The loop stack lives here:
  when ``f_pc`` is the end address of the innermost active loop and iterations remain, the next
  fetch is the loop's first body instruction (zero overhead); on the last iteration the entry
  is popped.  Each fetched instruction carries its loop index ``li`` down the pipeline.
* **D** holds the fetched word.  A LOOP instruction in D pushes its entry (start = pc+1, end =
  target, count); the fetch in the same cycle already sees it (bypass), so one-instruction bodies
  work.  A LOOP that finds the stack full does not push and faults when it reaches I.
* **I** holds the issuing instruction.  BR/CALL/RET act here: a taken one kills D and F and
  redirects the fetch, so the next instruction issues ``BRANCH_PENALTY`` (2) cycles later.

Halting follows ``docs/architecture.md`` (and ``golden/iss.py``): HALT and the stack faults stop
issue after their instruction (whose other slots act); ABORT (the cycle after the host's write),
CYCLE_LIMIT (the counter reaches the limit, in any cycle, bubbles included) and PC_RANGE (the
instruction that would issue is outside microcode memory) halt without issuing; HALT_PC is then
the address of the instruction that would have issued next.  Then the sequencer drains:
``pending`` counts the cycles in which results of issued operations are still to be written,
and ``cycles`` keeps counting until it reaches 0, so ``cycles`` ends as
``max(h + 1, max(t + L))``.
"""

import enum

from amaranth.hdl import Module, Mux, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from . import isa
from .isa import Cond, HaltReason, SeqOp

__all__ = ["Sequencer"]

LAYOUT = isa.amaranth_layout()


class State(enum.IntEnum):
    IDLE = 0
    RUN = 1
    DRAIN = 2


class _LoopEntry:
    """One loop-stack entry as separate narrow signals (a wide struct simulates slower).
    ``last`` is ``idx + 1 >= count`` (this iteration is the last), kept beside ``idx`` so that the
    fetch stage's loop-back decision needs no adder or comparator."""
    FIELDS = (("valid", 1), ("start", 17), ("end", 16), ("count", 16), ("idx", 16), ("last", 1))

    def __init__(self, name):
        for f, w in self.FIELDS:
            setattr(self, f, Signal(w, name=f"{name}_{f}"))

    def eq(self, other):
        return [getattr(self, f).eq(getattr(other, f)) for f, _ in self.FIELDS]

    def mux(self, sel, other):
        """An entry-shaped value: ``self`` when ``sel`` else ``other``."""
        out = _Values()
        for f, _ in self.FIELDS:
            setattr(out, f, Mux(sel, getattr(self, f), getattr(other, f)))
        return out


class _Values:
    pass


class Sequencer(wiring.Component):
    def __init__(self, ucode_depth):
        self.depth = ucode_depth
        self.abits = (ucode_depth - 1).bit_length()
        super().__init__({
            "start": In(1),
            "start_pc": In(16),
            "abort": In(1),
            "cycle_limit": In(32),
            "cycle_limit_next": In(32),     # the value cycle_limit holds in the next cycle
            "fetch_addr": Out(self.abits),
            "fetch_data": In(isa.WORD_BITS),
            "z": In(1),
            "n": In(1),
            "fcc": In(1),
            "pend_lat": In(7),          # max(L - 1) over the operations issued this cycle
            "d_valid": Out(1),
            "d_pc": Out(17),
            "d_li": Out(16),
            "d_insn": Out(LAYOUT),
            "issue": Out(1),
            "i_pc": Out(17),
            "i_li": Out(16),
            "i_insn": Out(LAYOUT),
            "busy": Out(1),
            "running": Out(1),
            "done": Out(1),
            "cycles": Out(32),
            "halt_reason": Out(4),
            "halt_pc": Out(17),
        })

    def elaborate(self, platform):
        m = Module()
        depth = self.depth
        state = Signal(2, name="state")
        running = Signal()
        m.d.comb += [running.eq(state == State.RUN), self.running.eq(running),
                     self.busy.eq(state != State.IDLE)]

        f_pc = Signal(17, name="f_pc")
        d_valid, d_pc, d_li = Signal(name="d_valid"), Signal(17, name="d_pc"), Signal(16, name="d_li")
        i_valid, i_pc, i_li = Signal(name="i_valid"), Signal(17, name="i_pc"), Signal(16, name="i_li")
        i_word = Signal(LAYOUT, name="i_word")
        i_lovf = Signal(name="i_loop_overflow")
        cycles = Signal(32, name="cycles")
        pending = Signal(7, name="pending")
        done = Signal(name="done")
        halt_reason = Signal(4, name="halt_reason")
        halt_pc = Signal(17, name="halt_pc")
        abort_req = Signal(name="abort_req")

        d_insn = Signal(LAYOUT, name="d_insn")
        m.d.comb += [
            self.fetch_addr.eq(f_pc[:self.abits]),
            d_insn.eq(self.fetch_data),
            self.d_insn.eq(d_insn), self.d_valid.eq(d_valid), self.d_pc.eq(d_pc), self.d_li.eq(d_li),
            self.i_insn.eq(i_word), self.i_pc.eq(i_pc), self.i_li.eq(i_li),
            self.cycles.eq(cycles), self.done.eq(done), self.halt_reason.eq(halt_reason),
            self.halt_pc.eq(halt_pc),
        ]

        # ---- stacks (shift stacks: entry 0 is the top)
        LD, CD = isa.LOOP_DEPTH, isa.CALL_DEPTH
        lstack = [_LoopEntry(f"loop{k}") for k in range(LD)]
        cstack = [Signal(17, name=f"ret{k}") for k in range(CD)]
        cvalid = [Signal(name=f"ret{k}_valid") for k in range(CD)]

        # ---- I stage
        iw = i_word
        # limit_hit = (cycle_limit != 0) & (cycles >= cycle_limit), registered: computed from the
        # next values of both (see the cycle counter below), so the issue signal starts at flip-flops
        limit_hit = Signal(name="limit_hit")
        oor = Signal()
        m.d.comb += oor.eq(i_valid & (i_pc >= depth))
        next_pc = Signal(17, name="next_issue_pc")     # the instruction that would issue next
        m.d.comb += next_pc.eq(Mux(i_valid, i_pc, Mux(d_valid, d_pc, f_pc)))
        stop_noissue = Signal()
        m.d.comb += stop_noissue.eq(running & (abort_req | limit_hit | oor))
        issue = Signal(name="issue")
        m.d.comb += [issue.eq(running & i_valid & ~stop_noissue), self.issue.eq(issue)]
        cond = Signal()
        with m.Switch(iw.sq_cond):
            with m.Case(Cond.ALWAYS):
                m.d.comb += cond.eq(1)
            with m.Case(Cond.Z):
                m.d.comb += cond.eq(self.z)
            with m.Case(Cond.NZ):
                m.d.comb += cond.eq(~self.z)
            with m.Case(Cond.N):
                m.d.comb += cond.eq(self.n)
            with m.Case(Cond.NN):
                m.d.comb += cond.eq(~self.n)
            with m.Case(Cond.FT):
                m.d.comb += cond.eq(self.fcc)
            with m.Case(Cond.FF):
                m.d.comb += cond.eq(~self.fcc)
        sq = iw.sq_op
        is_br, is_call, is_ret = Signal(), Signal(), Signal()
        m.d.comb += [is_br.eq(issue & (sq == SeqOp.BR) & cond), is_call.eq(issue & (sq == SeqOp.CALL)),
                     is_ret.eq(issue & (sq == SeqOp.RET))]
        call_ovf, ret_unf, loop_ovf, halt_i = Signal(), Signal(), Signal(), Signal()
        m.d.comb += [
            call_ovf.eq(is_call & cvalid[CD - 1]),
            ret_unf.eq(is_ret & ~cvalid[0]),
            loop_ovf.eq(issue & (sq == SeqOp.LOOP) & i_lovf),
            halt_i.eq(issue & (sq == SeqOp.HALT)),
        ]
        fault = Signal()
        m.d.comb += fault.eq(call_ovf | ret_unf | loop_ovf | halt_i)
        do_call, do_ret = Signal(), Signal()
        m.d.comb += [do_call.eq(is_call & ~call_ovf), do_ret.eq(is_ret & ~ret_unf)]
        redirect = Signal(name="redirect")
        m.d.comb += redirect.eq(is_br | do_call | do_ret)
        target = Signal(17, name="target")
        m.d.comb += target.eq(Mux(do_ret, cstack[0], iw.sq_target))
        stop = Signal()
        m.d.comb += stop.eq(stop_noissue | fault)

        with m.If(do_call):
            m.d.sync += [cstack[0].eq(i_pc + 1), cvalid[0].eq(1)]
            for k in range(1, CD):
                m.d.sync += [cstack[k].eq(cstack[k - 1]), cvalid[k].eq(cvalid[k - 1])]
        with m.Elif(do_ret):
            for k in range(CD - 1):
                m.d.sync += [cstack[k].eq(cstack[k + 1]), cvalid[k].eq(cvalid[k + 1])]
            m.d.sync += cvalid[CD - 1].eq(0)

        # ---- D stage: loop push (with bypass into this cycle's fetch)
        d_loop = Signal()
        m.d.comb += d_loop.eq(d_valid & (d_pc < depth) & (d_insn.sq_op == SeqOp.LOOP))
        l_full = lstack[LD - 1].valid
        push = Signal(name="loop_push")
        m.d.comb += push.eq(d_loop & ~l_full)
        new = _LoopEntry("loop_new")
        m.d.comb += [new.valid.eq(1), new.start.eq(d_pc + 1), new.end.eq(d_insn.sq_target),
                     new.count.eq(d_insn.sq_count), new.idx.eq(0), new.last.eq(d_insn.sq_count <= 1)]
        top = _LoopEntry("loop_top")
        m.d.comb += top.eq(new.mux(push, lstack[0]))

        # ---- F stage
        hit = Signal(name="loop_hit")
        last = Signal(name="loop_last")
        # the two compares side by side, so the one with the registered top entry is off the path
        # from the microcode memory (the pushed entry's end comes from the word in D)
        m.d.comb += [hit.eq(Mux(push, f_pc == new.end, lstack[0].valid & (f_pc == lstack[0].end))),
                     last.eq(top.last)]
        f_li = Signal(16)
        m.d.comb += f_li.eq(Mux(top.valid, top.idx, 0))
        next_f = Signal(17)
        m.d.comb += next_f.eq(Mux(hit & ~last, top.start, f_pc + 1))

        # ---- state machine
        pend_dec = Signal(7)
        m.d.comb += pend_dec.eq(Mux(pending != 0, pending - 1, 0))
        lat_now = Signal(7)
        m.d.comb += lat_now.eq(Mux(issue, self.pend_lat, 0))
        self._cycle_counter(m, state, running, stop_noissue, pending, cycles, limit_hit)

        with m.Switch(state):
            with m.Case(State.IDLE):
                with m.If(self.start):
                    m.d.sync += [state.eq(State.RUN), f_pc.eq(self.start_pc), d_valid.eq(0), i_valid.eq(0),
                                 pending.eq(0), done.eq(0), halt_reason.eq(HaltReason.NONE),
                                 halt_pc.eq(0), abort_req.eq(0)]
                    for k in range(LD):
                        m.d.sync += lstack[k].valid.eq(0)
                    for k in range(CD):
                        m.d.sync += cvalid[k].eq(0)
            with m.Case(State.RUN):
                m.d.sync += abort_req.eq(self.abort)
                with m.If(stop):
                    m.d.sync += [state.eq(State.DRAIN), d_valid.eq(0), i_valid.eq(0), abort_req.eq(0)]
                    with m.If(abort_req):
                        m.d.sync += [halt_reason.eq(HaltReason.ABORT), halt_pc.eq(next_pc)]
                    with m.Elif(limit_hit):
                        m.d.sync += [halt_reason.eq(HaltReason.CYCLE_LIMIT), halt_pc.eq(next_pc)]
                    with m.Elif(oor):
                        m.d.sync += [halt_reason.eq(HaltReason.PC_RANGE), halt_pc.eq(i_pc)]
                    with m.Else():
                        m.d.sync += halt_pc.eq(i_pc)
                        with m.If(call_ovf):
                            m.d.sync += halt_reason.eq(HaltReason.CALL_OVERFLOW)
                        with m.Elif(ret_unf):
                            m.d.sync += halt_reason.eq(HaltReason.RET_UNDERFLOW)
                        with m.Elif(loop_ovf):
                            m.d.sync += halt_reason.eq(HaltReason.LOOP_OVERFLOW)
                        with m.Else():
                            m.d.sync += halt_reason.eq(HaltReason.HALT)
                    with m.If(stop_noissue):
                        with m.If(pending != 0):
                            m.d.sync += pending.eq(pending - 1)
                    with m.Else():
                        m.d.sync += pending.eq(Mux(lat_now > pend_dec, lat_now, pend_dec))
                with m.Else():
                    m.d.sync += pending.eq(Mux(lat_now > pend_dec, lat_now, pend_dec))
                    with m.If(redirect):
                        m.d.sync += [f_pc.eq(target), d_valid.eq(0), i_valid.eq(0)]
                    with m.Else():
                        m.d.sync += [f_pc.eq(next_f), d_valid.eq(1), d_pc.eq(f_pc), d_li.eq(f_li),
                                     i_valid.eq(d_valid), i_pc.eq(d_pc), i_li.eq(d_li), i_word.eq(d_insn),
                                     i_lovf.eq(d_loop & l_full)]
                        # loop stack update
                        with m.If(push):
                            with m.If(~(hit & last)):
                                m.d.sync += lstack[0].eq(new)
                                m.d.sync += [lstack[0].idx.eq(Mux(hit, 1, 0)),
                                             lstack[0].last.eq(Mux(hit, new.count <= 2, new.count <= 1))]
                                for k in range(1, LD):
                                    m.d.sync += lstack[k].eq(lstack[k - 1])
                        with m.Elif(hit & last):
                            for k in range(LD - 1):
                                m.d.sync += lstack[k].eq(lstack[k + 1])
                            m.d.sync += lstack[LD - 1].valid.eq(0)
                        with m.Elif(hit):
                            # no push in this cycle: the top is lstack[0]
                            m.d.sync += [lstack[0].idx.eq(lstack[0].idx + 1),
                                         lstack[0].last.eq(lstack[0].idx + 2 >= lstack[0].count)]
            with m.Case(State.DRAIN):
                with m.If(pending != 0):
                    m.d.sync += pending.eq(pending - 1)
                with m.Else():
                    m.d.sync += [state.eq(State.IDLE), done.eq(1)]
        return m

    def _cycle_counter(self, m, state, running, stop_noissue, pending, cycles, limit_hit):
        """``cycles``: cleared by START, +1 in every RUN cycle (except the halt without issue when
        nothing is pending) and in every DRAIN cycle with results pending.  ``limit_hit`` is the
        CYCLE_LIMIT test registered: the compares of both possible next counts against the next
        limit run beside the increment decision, which only selects one of them."""
        clear, inc = Signal(name="cycles_clear"), Signal(name="cycles_inc")
        m.d.comb += [clear.eq((state == State.IDLE) & self.start),
                     inc.eq((running & ~(stop_noissue & (pending == 0))) | ((state == State.DRAIN) & (pending != 0)))]
        plus1 = Signal(32, name="cycles_plus1")
        m.d.comb += plus1.eq(cycles + 1)
        limit = self.cycle_limit_next
        ge_inc, ge_same = Signal(name="limit_ge_inc"), Signal(name="limit_ge_same")
        m.d.comb += [ge_inc.eq(plus1 >= limit), ge_same.eq(cycles >= limit)]
        m.d.sync += [cycles.eq(Mux(clear, 0, Mux(inc, plus1, cycles))),
                     limit_hit.eq((limit != 0) & ~clear & Mux(inc, ge_inc, ge_same))]
