"""The 16-bit address ALU: address registers ar0..ar7 (ar0 reads as zero), strides, Z/N flags,
post-increment, and the read-stage address generator of the memory slot.

Issue stage (cycle t, when ``issue`` is high): the ALU operation of ``docs/architecture.md``
reads ``ar``/``stride`` as they are at the start of the cycle and writes ar, stride and Z/N at
the end of it; a LD/ST with POSTINC adds ``stride[ar]`` to ``ar`` (the ALU wins when it writes the
same register).

Read stage R (cycle t-1 for an instruction issuing in t): ``r_addr`` is the data address of the
memory slot computed from the address registers *as they will be at the start of cycle t*
(``ar_next``: this cycle's ALU and post-increment writes forwarded), so address generation in R
sees the same values as the ISA's "read at issue".
"""

from amaranth.hdl import Array, Const, Module, Mux, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from . import isa
from .isa import AddrMode, AluOp

__all__ = ["AddressALU"]


class AddressALU(wiring.Component):
    def __init__(self):
        n = isa.NUM_AREGS
        super().__init__({
            "issue": In(1),
            "i_op": In(3),
            "i_d": In(3),
            "i_s": In(3),
            "i_imm": In(16),
            "i_li": In(16),
            "i_mem": In(1),          # the issuing instruction has a LD or ST
            "i_mode": In(2),
            "i_ar": In(3),
            "r_ar": In(3),
            "r_off": In(16),
            "r_mode": In(2),
            "r_li": In(16),
            "r_addr": Out(16),
            "z": Out(1),
            "n": Out(1),
            **{f"ar_{k}": Out(16) for k in range(n)},
            **{f"stride_{k}": Out(16) for k in range(n)},
        })
        self.ar = [getattr(self, f"ar_{k}") for k in range(n)]
        self.stride = [getattr(self, f"stride_{k}") for k in range(n)]

    def elaborate(self, platform):
        m = Module()
        n = isa.NUM_AREGS
        ar = [Const(0, 16)] + [Signal(16, name=f"ar{k}") for k in range(1, n)]
        st = [Const(0, 16)] + [Signal(16, name=f"stride{k}") for k in range(1, n)]
        ar_a, st_a = Array(ar), Array(st)
        for k in range(n):
            m.d.comb += [self.ar[k].eq(ar[k]), self.stride[k].eq(st[k])]
        z, nf = Signal(name="z"), Signal(name="n")
        m.d.comb += [self.z.eq(z), self.n.eq(nf)]

        # ---- issue stage: ALU operation
        a = Signal(16)
        b = Signal(16)
        m.d.comb += [a.eq(ar_a[self.i_s]), b.eq(ar_a[self.i_imm[:3]])]
        res = Signal(16)
        writes = Signal()       # writes ar[d] (if d != 0)
        sets_flags = Signal()
        with m.Switch(self.i_op):
            with m.Case(AluOp.LDI):
                m.d.comb += [res.eq(self.i_imm), writes.eq(1), sets_flags.eq(1)]
            with m.Case(AluOp.ADDI):
                m.d.comb += [res.eq(a + self.i_imm), writes.eq(1), sets_flags.eq(1)]
            with m.Case(AluOp.ADD):
                m.d.comb += [res.eq(a + b), writes.eq(1), sets_flags.eq(1)]
            with m.Case(AluOp.SUB):
                m.d.comb += [res.eq(a - b), writes.eq(1), sets_flags.eq(1)]
            with m.Case(AluOp.CMPI):
                m.d.comb += [res.eq(a - self.i_imm), sets_flags.eq(1)]
            with m.Case(AluOp.LDLI):
                m.d.comb += [res.eq(self.i_li), writes.eq(1), sets_flags.eq(1)]
        alu_we = Signal()
        m.d.comb += alu_we.eq(self.issue & writes & (self.i_d != 0))
        stride_we = Signal()
        m.d.comb += stride_we.eq(self.issue & (self.i_op == AluOp.STRIDE) & (self.i_d != 0))
        with m.If(self.issue & sets_flags):
            m.d.sync += [z.eq(res == 0), nf.eq(res[15])]

        # ---- issue stage: post-increment
        pinc_we = Signal()
        pinc_val = Signal(16)
        m.d.comb += [
            pinc_we.eq(self.issue & self.i_mem & (self.i_mode == AddrMode.POSTINC) & (self.i_ar != 0)),
            pinc_val.eq(ar_a[self.i_ar] + st_a[self.i_ar]),
        ]

        # ---- next values (registered, and forwarded to the read-stage address generator)
        ar_next = [Const(0, 16)]
        for k in range(1, n):
            nxt = Signal(16, name=f"ar{k}_next")
            m.d.comb += nxt.eq(Mux(alu_we & (self.i_d == k), res,
                                   Mux(pinc_we & (self.i_ar == k), pinc_val, ar[k])))
            m.d.sync += ar[k].eq(nxt)
            ar_next.append(nxt)
            with m.If(stride_we & (self.i_d == k)):
                m.d.sync += st[k].eq(self.i_imm)

        # ---- read stage: address generation.  The base is ar_next[r_ar], selected as "this
        # cycle's ALU result, else its post-increment, else the register" after one 8:1 multiplexer
        # of the registers, so the ALU adder feeds a 3:1 multiplexer and not the 8:1 one; the
        # offset sum is formed beside it, so one adder follows the base.
        hit_alu, hit_pinc = Signal(name="r_base_alu"), Signal(name="r_base_pinc")
        m.d.comb += [hit_alu.eq(alu_we & (self.i_d == self.r_ar)),
                     hit_pinc.eq(pinc_we & (self.i_ar == self.r_ar))]
        base, offset = Signal(16, name="r_base"), Signal(16, name="r_offset")
        m.d.comb += [base.eq(Mux(hit_alu, res, Mux(hit_pinc, pinc_val, ar_a[self.r_ar]))),
                     offset.eq(self.r_off + Mux(self.r_mode == AddrMode.INDEXED, self.r_li, 0))]
        m.d.comb += self.r_addr.eq(base + offset)
        return m
