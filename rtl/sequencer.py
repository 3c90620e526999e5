"""The microsequencer: the four-stage pipeline F (fetch), D (decode), R (operand read), I
(issue), the hardware loop stack, the return-address stack, halting, the cycle counter and the
drain of in-flight results.

Pipeline (no stalls, ever; ``isa.PRE_ISSUE_STAGES`` = 3 stages in front of I):

* **F** presents ``f_pc`` to the microcode memory (synchronous read).  The loop stack lives here:
  when ``f_pc`` is the end address of the innermost active loop and iterations remain, the next
  fetch is the loop's first body instruction (zero overhead); on the last iteration the entry
  is popped.  Each fetched instruction carries its loop index ``li`` down the pipeline.
* **D** holds the fetched word (``d_insn``, straight from the block RAM); the register file
  registers its read addresses from it.  A LOOP instruction in D pushes its entry (start = pc+1,
  end = target, count); the fetch in the same cycle already sees it (bypass), so one-instruction
  bodies work.  The push decodes the opcode only: the bypass's compares are the word's LOOP hints
  (``isa.loop_hints``, set by the assembler).  A LOOP that finds the stack full does not push and
  faults when it reaches I.
* **R** holds the word registered (``r_insn``): the register file reads its banks, the address
  ALU forms the data address.  A taken BR/CALL/RET in I kills the LOOP in R; the entry it pushed
  in D is popped again (``r_pushed``), so the loop stack is as if the LOOP had never been fetched.
* **I** holds the issuing instruction.  Every input of the issue decision is a flip-flop
  (``limit_hit`` and the PC_RANGE test ``i_oor`` are computed a cycle earlier and registered).
  ``i_valid`` without ``issue`` happens only in a cycle in which the sequencer stops (the words in
  R and D are then discarded), which the core's early write-through relies on.  BR/CALL/RET act
  here: a taken one kills R, D and F and redirects the fetch, so the next instruction issues
  ``BRANCH_PENALTY`` (3) cycles later.  The last ``isa.LOOP_TAIL`` (4) instructions of a loop
  body are in F, D, R and I when F commits to the loop-back, hence the checker's loop-end rule.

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
# the stages this sequencer implements in front of I (F, D, R); the ISA's timing derives from it
STAGES_BEFORE_ISSUE = 3
assert isa.PRE_ISSUE_STAGES == STAGES_BEFORE_ISSUE, "rtl.isa.PRE_ISSUE_STAGES must match the sequencer"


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


def _cut(name):
    """A one-bit combinational signal that yosys keeps as a net (``keep``), so ABC maps the logic
    on either side of it separately.  ABC takes every input as arriving at once; without the cuts it
    folds the register-side terms of the loop push (valid, range and full tests, the top entry's
    end compare) into one tree with the word's late block-RAM bits at its leaves."""
    return Signal(name=name, attrs={"keep": 1})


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
            "r_valid": Out(1),
            "r_pc": Out(17),
            "r_li": Out(16),
            "r_insn": Out(LAYOUT),
            "issue": Out(1),
            "i_valid": Out(1),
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
        c = _Values()               # the sequencer's signals, shared by the blocks below
        self._pipeline_signals(m, c)
        self._stacks(c)
        self._i_stage(m, c)
        self._call_stack(m, c)
        self._d_stage(m, c)
        self._f_stage(m, c)
        self._state_machine(m, c)
        self._loop_stack(m, c)
        return m

    def _pipeline_signals(self, m, c):
        """State, the F/D/R/I stage registers, the counters and halt registers, and the outputs."""
        state = Signal(2, name="state")
        running = Signal()
        m.d.comb += [running.eq(state == State.RUN), self.running.eq(running),
                     self.busy.eq(state != State.IDLE)]
        f_pc = Signal(17, name="f_pc")
        d_valid, d_pc, d_li = Signal(name="d_valid"), Signal(17, name="d_pc"), Signal(16, name="d_li")
        r_valid, r_pc, r_li = Signal(name="r_valid"), Signal(17, name="r_pc"), Signal(16, name="r_li")
        r_word = Signal(LAYOUT, name="r_word")
        r_lovf, r_pushed = Signal(name="r_loop_overflow"), Signal(name="r_loop_pushed")
        i_valid, i_pc, i_li = Signal(name="i_valid"), Signal(17, name="i_pc"), Signal(16, name="i_li")
        i_word = Signal(LAYOUT, name="i_word")
        i_lovf = Signal(name="i_loop_overflow")
        # oor = i_valid & (i_pc >= depth), registered: loaded beside i_valid and i_pc from the R
        # stage's values (0 wherever i_valid is cleared), so no compare precedes the issue decision
        i_oor = Signal(name="i_out_of_range")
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
            self.r_insn.eq(r_word), self.r_valid.eq(r_valid), self.r_pc.eq(r_pc), self.r_li.eq(r_li),
            self.i_insn.eq(i_word), self.i_valid.eq(i_valid), self.i_pc.eq(i_pc), self.i_li.eq(i_li),
            self.cycles.eq(cycles), self.done.eq(done), self.halt_reason.eq(halt_reason),
            self.halt_pc.eq(halt_pc),
        ]
        c.__dict__.update(state=state, running=running, f_pc=f_pc, d_valid=d_valid, d_pc=d_pc, d_li=d_li,
                          r_valid=r_valid, r_pc=r_pc, r_li=r_li, r_word=r_word, r_lovf=r_lovf, r_pushed=r_pushed,
                          i_valid=i_valid, i_pc=i_pc, i_li=i_li, i_word=i_word, i_lovf=i_lovf, i_oor=i_oor,
                          cycles=cycles, pending=pending, done=done, halt_reason=halt_reason, halt_pc=halt_pc,
                          abort_req=abort_req, d_insn=d_insn)

    @staticmethod
    def _stacks(c):
        """Shift stacks: entry 0 is the top."""
        c.lstack = [_LoopEntry(f"loop{k}") for k in range(isa.LOOP_DEPTH)]
        c.cstack = [Signal(17, name=f"ret{k}") for k in range(isa.CALL_DEPTH)]
        c.cvalid = [Signal(name=f"ret{k}_valid") for k in range(isa.CALL_DEPTH)]

    def _condition(self, m, cond_field):
        cond = Signal()
        with m.Switch(cond_field):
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
        return cond

    def _i_stage(self, m, c):
        """Issue, the halts without issue, BR/CALL/RET and the stack faults of the word in I."""
        iw, CD = c.i_word, isa.CALL_DEPTH
        # limit_hit = (cycle_limit != 0) & (cycles >= cycle_limit), registered: computed from the
        # next values of both (see the cycle counter below), so the issue signal starts at flip-flops
        limit_hit = Signal(name="limit_hit")
        oor = c.i_oor
        next_pc = Signal(17, name="next_issue_pc")     # the instruction that would issue next
        m.d.comb += next_pc.eq(Mux(c.i_valid, c.i_pc, Mux(c.r_valid, c.r_pc, Mux(c.d_valid, c.d_pc, c.f_pc))))
        stop_noissue = Signal()
        m.d.comb += stop_noissue.eq(c.running & (c.abort_req | limit_hit | oor))
        issue = Signal(name="issue")
        m.d.comb += [issue.eq(c.running & c.i_valid & ~stop_noissue), self.issue.eq(issue)]
        cond = self._condition(m, iw.sq_cond)
        sq = iw.sq_op
        is_br, is_call, is_ret = Signal(), Signal(), Signal()
        m.d.comb += [is_br.eq(issue & (sq == SeqOp.BR) & cond), is_call.eq(issue & (sq == SeqOp.CALL)),
                     is_ret.eq(issue & (sq == SeqOp.RET))]
        call_ovf, ret_unf, loop_ovf, halt_i = Signal(), Signal(), Signal(), Signal()
        m.d.comb += [
            call_ovf.eq(is_call & c.cvalid[CD - 1]),
            ret_unf.eq(is_ret & ~c.cvalid[0]),
            loop_ovf.eq(issue & (sq == SeqOp.LOOP) & c.i_lovf),
            halt_i.eq(issue & (sq == SeqOp.HALT)),
        ]
        fault = Signal()
        m.d.comb += fault.eq(call_ovf | ret_unf | loop_ovf | halt_i)
        do_call, do_ret = Signal(), Signal()
        m.d.comb += [do_call.eq(is_call & ~call_ovf), do_ret.eq(is_ret & ~ret_unf)]
        redirect = Signal(name="redirect")
        m.d.comb += redirect.eq(is_br | do_call | do_ret)
        target = Signal(17, name="target")
        m.d.comb += target.eq(Mux(do_ret, c.cstack[0], iw.sq_target))
        stop = Signal()
        m.d.comb += stop.eq(stop_noissue | fault)
        c.__dict__.update(limit_hit=limit_hit, oor=oor, next_pc=next_pc, stop_noissue=stop_noissue, issue=issue,
                          call_ovf=call_ovf, ret_unf=ret_unf, loop_ovf=loop_ovf, do_call=do_call, do_ret=do_ret,
                          redirect=redirect, target=target, stop=stop)

    @staticmethod
    def _call_stack(m, c):
        cstack, cvalid, CD = c.cstack, c.cvalid, isa.CALL_DEPTH
        with m.If(c.do_call):
            m.d.sync += [cstack[0].eq(c.i_pc + 1), cvalid[0].eq(1)]
            for k in range(1, CD):
                m.d.sync += [cstack[k].eq(cstack[k - 1]), cvalid[k].eq(cvalid[k - 1])]
        with m.Elif(c.do_ret):
            for k in range(CD - 1):
                m.d.sync += [cstack[k].eq(cstack[k + 1]), cvalid[k].eq(cvalid[k + 1])]
            m.d.sync += cvalid[CD - 1].eq(0)

    def _d_stage(self, m, c):
        """Loop push of a LOOP word in D (with bypass into this cycle's fetch).  Of the word fresh
        from the microcode memory only the opcode is decoded here: the end address and the count go
        into the entry as they are, and the LOOP hints the assembler sets (``rtl/isa.py``
        ``loop_hints``) stand in for every compare.  ``sq_body1`` is the bypass's "this cycle's fetch
        is the end": with a LOOP in D, ``f_pc`` is ``d_pc + 1`` (the LOOP was fetched last cycle and
        the fetch moved on, since by the loop-end rule a LOOP is never the end of a body that goes
        round again; a START or redirect clears ``d_valid``), so ``f_pc == sq_target`` is
        ``sq_target == pc + 1``.  ``sq_once`` is ``count <= 1`` (the first iteration is the last),
        ``sq_twice`` ``count <= 2`` (the last flag after a bypassed first iteration)."""
        d_insn = c.d_insn
        d_loop = Signal()
        m.d.comb += d_loop.eq(c.d_valid & (c.d_pc < self.depth) & (d_insn.sq_op == SeqOp.LOOP))
        l_full = c.lstack[isa.LOOP_DEPTH - 1].valid
        # push = the opcode test and one register-side term: a LUT4 behind the microcode memory
        push_ok, push = _cut("loop_push_ok"), _cut("loop_push")
        m.d.comb += [push_ok.eq(c.d_valid & (c.d_pc < self.depth) & ~l_full),
                     push.eq((d_insn.sq_op == SeqOp.LOOP) & push_ok)]
        new = _LoopEntry("loop_new")
        m.d.comb += [new.valid.eq(1), new.start.eq(c.d_pc + 1), new.end.eq(d_insn.sq_target),
                     new.count.eq(d_insn.sq_count), new.idx.eq(0), new.last.eq(d_insn.sq_once)]
        top = _LoopEntry("loop_top")
        m.d.comb += top.eq(new.mux(push, c.lstack[0]))
        c.__dict__.update(d_loop=d_loop, l_full=l_full, push=push, new=new, top=top,
                          new_hit=d_insn.sq_body1, new_twice=d_insn.sq_twice)

    @staticmethod
    def _f_stage(m, c):
        """The loop-back decision of the fetch and the next fetch address: for an entry pushed in
        this cycle from the word's hints, else from the registered top entry (its end compare runs
        beside the microcode memory's read)."""
        top0 = c.lstack[0]
        top_hit, top_back = _cut("loop_top_hit"), _cut("loop_top_back")
        m.d.comb += [top_hit.eq(top0.valid & (c.f_pc == top0.end)), top_back.eq(top_hit & ~top0.last)]
        back = _cut("loop_back")        # this cycle's fetch is a loop's end and the loop goes round again
        m.d.comb += back.eq(Mux(c.push, c.new_hit & ~c.new.last, top_back))
        f_li = Signal(16)
        m.d.comb += f_li.eq(Mux(c.top.valid, c.top.idx, 0))
        next_f = Signal(17)
        m.d.comb += next_f.eq(Mux(back, c.top.start, c.f_pc + 1))
        c.__dict__.update(top_hit=top_hit, f_li=f_li, next_f=next_f)

    def _state_machine(self, m, c):
        pend_dec = Signal(7)
        m.d.comb += pend_dec.eq(Mux(c.pending != 0, c.pending - 1, 0))
        lat_now = Signal(7)
        m.d.comb += lat_now.eq(Mux(c.issue, self.pend_lat, 0))
        c.pending_next = Mux(lat_now > pend_dec, lat_now, pend_dec)
        self._cycle_counter(m, c.state, c.running, c.stop_noissue, c.pending, c.cycles, c.limit_hit)
        with m.Switch(c.state):
            with m.Case(State.IDLE):
                with m.If(self.start):
                    self._start(m, c)
            with m.Case(State.RUN):
                m.d.sync += c.abort_req.eq(self.abort)
                with m.If(c.stop):
                    self._halt(m, c)
                with m.Else():
                    m.d.sync += c.pending.eq(c.pending_next)
                    with m.If(c.redirect):
                        self._redirect(m, c)
                    with m.Else():
                        self._advance(m, c)
            with m.Case(State.DRAIN):
                with m.If(c.pending != 0):
                    m.d.sync += c.pending.eq(c.pending - 1)
                with m.Else():
                    m.d.sync += [c.state.eq(State.IDLE), c.done.eq(1)]

    def _start(self, m, c):
        """START: run from START_PC with empty pipeline and stacks."""
        m.d.sync += [c.state.eq(State.RUN), c.f_pc.eq(self.start_pc), c.d_valid.eq(0), c.r_valid.eq(0),
                     c.i_valid.eq(0), c.i_oor.eq(0),
                     c.pending.eq(0), c.done.eq(0), c.halt_reason.eq(HaltReason.NONE),
                     c.halt_pc.eq(0), c.abort_req.eq(0)]
        for k in range(isa.CALL_DEPTH):
            m.d.sync += c.cvalid[k].eq(0)

    @staticmethod
    def _halt(m, c):
        """Stop issuing: the halt reason and PC, then drain."""
        m.d.sync += [c.state.eq(State.DRAIN), c.d_valid.eq(0), c.r_valid.eq(0), c.i_valid.eq(0),
                     c.i_oor.eq(0), c.abort_req.eq(0)]
        with m.If(c.abort_req):
            m.d.sync += [c.halt_reason.eq(HaltReason.ABORT), c.halt_pc.eq(c.next_pc)]
        with m.Elif(c.limit_hit):
            m.d.sync += [c.halt_reason.eq(HaltReason.CYCLE_LIMIT), c.halt_pc.eq(c.next_pc)]
        with m.Elif(c.oor):
            m.d.sync += [c.halt_reason.eq(HaltReason.PC_RANGE), c.halt_pc.eq(c.i_pc)]
        with m.Else():
            m.d.sync += c.halt_pc.eq(c.i_pc)
            with m.If(c.call_ovf):
                m.d.sync += c.halt_reason.eq(HaltReason.CALL_OVERFLOW)
            with m.Elif(c.ret_unf):
                m.d.sync += c.halt_reason.eq(HaltReason.RET_UNDERFLOW)
            with m.Elif(c.loop_ovf):
                m.d.sync += c.halt_reason.eq(HaltReason.LOOP_OVERFLOW)
            with m.Else():
                m.d.sync += c.halt_reason.eq(HaltReason.HALT)
        with m.If(c.stop_noissue):
            with m.If(c.pending != 0):
                m.d.sync += c.pending.eq(c.pending - 1)
        with m.Else():
            m.d.sync += c.pending.eq(c.pending_next)

    @staticmethod
    def _redirect(m, c):
        """A taken BR/CALL/RET: kill F, D and R, fetch the target (a LOOP killed in R pops its
        entry: ``_loop_stack``)."""
        m.d.sync += [c.f_pc.eq(c.target), c.d_valid.eq(0), c.r_valid.eq(0), c.i_valid.eq(0), c.i_oor.eq(0)]

    def _advance(self, m, c):
        """No redirect: the pipeline moves one stage (the loop stack follows the fetch:
        ``_loop_stack``)."""
        m.d.sync += [c.f_pc.eq(c.next_f), c.d_valid.eq(1), c.d_pc.eq(c.f_pc), c.d_li.eq(c.f_li),
                     c.r_valid.eq(c.d_valid), c.r_pc.eq(c.d_pc), c.r_li.eq(c.d_li), c.r_word.eq(c.d_insn),
                     c.r_lovf.eq(c.d_loop & c.l_full), c.r_pushed.eq(c.push & ~(c.new_hit & c.new.last)),
                     c.i_valid.eq(c.r_valid), c.i_pc.eq(c.r_pc), c.i_li.eq(c.r_li), c.i_word.eq(c.r_word),
                     c.i_lovf.eq(c.r_lovf), c.i_oor.eq(c.r_valid & (c.r_pc >= self.depth))]

    def _loop_stack(self, m, c):
        """The loop stack's update, from four selects that are cut nets (``_cut``), so that behind
        the microcode memory each entry bit is one select and a multiplexer: ``down`` (an advance
        that pushes an entry that stays: all entries shift down, the new one on top, its index 1
        and last flag ``sq_twice`` if this cycle's fetch was already its end), ``up`` (an advance
        whose fetch ends the top loop's last iteration, or a redirect that kills a LOOP in R, whose
        entry the stack has held unmoved since D: the push cycle's fetch saw only that entry, and
        a redirect cycle does not advance), ``step`` (an advance whose fetch goes round the top
        loop again: index + 1) and START (every entry invalid)."""
        lstack, LD, new = c.lstack, isa.LOOP_DEPTH, c.new
        adv, rpop = _cut("loop_advance"), _cut("loop_redirect_pop")
        m.d.comb += [adv.eq(c.running & ~c.stop & ~c.redirect),
                     rpop.eq(c.running & ~c.stop & c.redirect & c.r_valid & c.r_pushed)]
        top0 = lstack[0]
        top_end, top_round = _cut("loop_top_end"), _cut("loop_top_round")     # an advance that ends / goes
        m.d.comb += [top_end.eq(adv & c.top_hit & top0.last),                  # round the top loop if
                     top_round.eq(adv & c.top_hit & ~top0.last)]              # nothing is pushed
        down, up, step = _cut("loop_down"), _cut("loop_up"), _cut("loop_step")
        m.d.comb += [down.eq(adv & c.push & ~(c.new_hit & new.last)),
                     up.eq(rpop | (top_end & ~c.push)), step.eq(top_round & ~c.push)]
        with m.If(down):
            m.d.sync += [top0.eq(new), top0.idx.eq(c.new_hit), top0.last.eq(Mux(c.new_hit, c.new_twice, new.last))]
            for k in range(1, LD):
                m.d.sync += lstack[k].eq(lstack[k - 1])
        with m.Elif(up):
            for k in range(LD - 1):
                m.d.sync += lstack[k].eq(lstack[k + 1])
            m.d.sync += lstack[-1].valid.eq(0)
        with m.Elif(step):
            m.d.sync += [top0.idx.eq(top0.idx + 1), top0.last.eq(top0.idx + 2 >= top0.count)]
        with m.If((c.state == State.IDLE) & self.start):
            for k in range(LD):
                m.d.sync += lstack[k].valid.eq(0)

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
