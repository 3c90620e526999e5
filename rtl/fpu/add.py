"""FPAdd: IEEE-754 addition and subtraction (``AOp.ADD``, ``AOp.SUB``), fully pipelined.

Latency ``isa.latency("fadd", fmt)`` (4): three register stages, one operation per cycle.

1. unpack and classify both operands, effective sign of b, order by magnitude (big/small),
   exponent difference, special results (NaN, infinities)  -> register
2. align the small significand (right shift with sticky) and add or subtract   -> register
3. leading-zero count, normalising left shift, round and pack
   (:func:`rtl.fpu.common.round_pack`), result multiplexer          -> output registers
"""

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import wiring

from .. import isa
from .common import (
    FLAG_NV,
    RDN,
    check_format,
    exp_shape,
    normalise,
    reg,
    reject,
    round_pack,
    shift_right_sticky,
    unit_ports,
    unpack,
)

__all__ = ["FPAdd"]


class FPAdd(wiring.Component):
    """Adder/subtracter for one format.  ``i_op`` is an :class:`rtl.isa.AOp` value (ADD or SUB;
    any other value adds)."""

    UNIT = "fadd"

    def __init__(self, fmt):
        self.fmt = check_format("FPAdd", fmt, self)
        self.latency = isa.latency(self.UNIT, self.fmt.name)
        if self.latency != 4:
            raise reject(self, ValueError(
                f"FPAdd is built with 3 register stages; isa.latency('fadd') is {self.latency}"))
        super().__init__(unit_ports(self.fmt, isa.FIELD["a_op"].width))

    def elaborate(self, platform):
        m = Module()
        fmt = self.fmt
        p = fmt.precision
        w = p + 4                        # carry, p significand bits, guard, round, sticky
        es = exp_shape(fmt)

        # ---- stage 1: unpack, order, specials
        a = unpack(m, fmt, self.i_a, self.i_ftz, "a")
        b = unpack(m, fmt, self.i_b, self.i_ftz, "b")
        b_sign = Signal()
        m.d.comb += b_sign.eq(b.sign ^ (self.i_op == isa.AOp.SUB))

        swap = Signal()
        m.d.comb += swap.eq(Cat(b.frac, b.efield) > Cat(a.frac, a.efield))
        big_sig, small_sig = Signal(p), Signal(p)
        big_exp, small_exp = Signal(es), Signal(es)
        big_sign, small_sign = Signal(), Signal()
        m.d.comb += [
            big_sig.eq(Mux(swap, b.sig, a.sig)), small_sig.eq(Mux(swap, a.sig, b.sig)),
            big_exp.eq(Mux(swap, b.exp, a.exp)), small_exp.eq(Mux(swap, a.exp, b.exp)),
            big_sign.eq(Mux(swap, b_sign, a.sign)), small_sign.eq(Mux(swap, a.sign, b_sign)),
        ]
        diff = Signal(es)
        m.d.comb += diff.eq(big_exp - small_exp)
        dsat = Signal(range(w + 2))
        m.d.comb += dsat.eq(Mux(diff > w + 1, w + 1, diff[:len(dsat)]))

        special = Signal()
        sp_bits = Signal(fmt.width)
        sp_flags = Signal(5)
        invalid = (a.snan | b.snan) | (a.inf & b.inf & (a.sign != b_sign))
        with m.If(a.nan | b.nan | (a.inf & b.inf & (a.sign != b_sign))):
            m.d.comb += [special.eq(1), sp_bits.eq(fmt.default_nan), sp_flags.eq(Mux(invalid, FLAG_NV, 0))]
        with m.Elif(a.inf):
            m.d.comb += [special.eq(1), sp_bits.eq(Cat(Const(fmt.mask >> 1 & ~((1 << fmt.frac_bits) - 1),
                                                             fmt.width - 1), a.sign))]
        with m.Elif(b.inf):
            m.d.comb += [special.eq(1), sp_bits.eq(Cat(Const(fmt.mask >> 1 & ~((1 << fmt.frac_bits) - 1),
                                                             fmt.width - 1), b_sign))]

        v1 = reg(m, self.i_valid, "v1")
        rm1, ftz1 = reg(m, self.i_rm, "rm1"), reg(m, self.i_ftz, "ftz1")
        sp1, spb1, spf1 = reg(m, special, "sp1"), reg(m, sp_bits, "spb1"), reg(m, sp_flags, "spf1")
        bsig1, ssig1, bexp1 = reg(m, big_sig, "bsig1"), reg(m, small_sig, "ssig1"), reg(m, big_exp, "bexp1")
        bsgn1, ssgn1, d1 = reg(m, big_sign, "bsgn1"), reg(m, small_sign, "ssgn1"), reg(m, dsat, "d1")

        # ---- stage 2: align and add
        small_al, st = shift_right_sticky(m, Cat(Const(0, 3), ssig1), d1, "align")
        small_full = Signal(p + 3)
        m.d.comb += small_full.eq(small_al | st)
        big_full = Cat(Const(0, 3), bsig1)
        sub = bsgn1 != ssgn1
        total = Signal(w)
        m.d.comb += total.eq(Mux(sub, big_full - small_full, big_full + small_full))

        v2, rm2, ftz2 = reg(m, v1, "v2"), reg(m, rm1, "rm2"), reg(m, ftz1, "ftz2")
        sp2, spb2, spf2 = reg(m, sp1, "sp2"), reg(m, spb1, "spb2"), reg(m, spf1, "spf2")
        sum2, bexp2, bsgn2 = reg(m, total, "sum2"), reg(m, bexp1, "bexp2"), reg(m, bsgn1, "bsgn2")
        zsign = Signal()
        m.d.comb += zsign.eq(Mux(sub, rm1 == RDN, bsgn1))
        zsgn2 = reg(m, zsign, "zsgn2")

        # ---- stage 3: normalise, round, select; the outputs are registered
        norm, lz = normalise(m, sum2, "norm")
        e3 = Signal(es)
        m.d.comb += e3.eq(bexp2 + 1 - lz)
        bits, flags = round_pack(m, fmt, bsgn2, e3, norm, Const(0, 1), rm2, ftz2, "rnd")
        res = Signal(fmt.width)
        flg = Signal(5)
        with m.If(sp2):
            m.d.comb += [res.eq(spb2), flg.eq(spf2)]
        with m.Elif(sum2 == 0):
            m.d.comb += [res.eq(Cat(Const(0, fmt.width - 1), zsgn2)), flg.eq(0)]
        with m.Else():
            m.d.comb += [res.eq(bits), flg.eq(flags)]
        m.d.sync += [self.o_valid.eq(v2), self.o_result.eq(res), self.o_flags.eq(flg)]
        return m
