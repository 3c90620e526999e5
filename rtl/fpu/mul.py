"""FPMul: IEEE-754 multiplication (``MOp.MUL``), fully pipelined.

Latency ``isa.latency("fmul", fmt)`` (4): three register stages, one operation per cycle.

1. unpack and classify, product sign and exponent, special results     -> register
2. significand product ``a_sig * b_sig`` (a plain ``*`` so that yosys maps it to DSP blocks;
   registered on both sides)                                            -> register
3. leading-zero count (subnormal operands), normalising left shift, round and pack,
   result multiplexer                                                   -> output registers
"""

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import wiring

from .. import isa
from .common import FLAG_NV, check_format, exp_shape, normalise, reg, reject, round_pack, unit_ports, unpack

__all__ = ["FPMul"]


class FPMul(wiring.Component):
    """Multiplier for one format.  ``i_op`` is an :class:`rtl.isa.MOp` value (ignored: every
    valid operation multiplies)."""

    UNIT = "fmul"

    def __init__(self, fmt):
        self.fmt = check_format("FPMul", fmt, self)
        self.latency = isa.latency(self.UNIT, self.fmt.name)
        if self.latency != 4:
            raise reject(self, ValueError(
                f"FPMul is built with 3 register stages; isa.latency('fmul') is {self.latency}"))
        super().__init__(unit_ports(self.fmt, isa.FIELD["m_op"].width))

    def elaborate(self, platform):
        m = Module()
        fmt = self.fmt
        p = fmt.precision
        es = exp_shape(fmt)
        inf_mag = ((1 << fmt.exp_bits) - 1) << fmt.frac_bits

        # ---- stage 1
        a = unpack(m, fmt, self.i_a, self.i_ftz, "a")
        b = unpack(m, fmt, self.i_b, self.i_ftz, "b")
        sign = a.sign ^ b.sign
        special = Signal()
        sp_bits = Signal(fmt.width)
        sp_flags = Signal(5)
        invalid_op = (a.inf & b.zero) | (a.zero & b.inf)
        with m.If(a.nan | b.nan | invalid_op):
            m.d.comb += [special.eq(1), sp_bits.eq(fmt.default_nan),
                         sp_flags.eq(Mux(a.snan | b.snan | invalid_op, FLAG_NV, 0))]
        with m.Elif(a.inf | b.inf):
            m.d.comb += [special.eq(1), sp_bits.eq(Cat(Const(inf_mag, fmt.width - 1), sign))]
        with m.Elif(a.zero | b.zero):
            m.d.comb += [special.eq(1), sp_bits.eq(Cat(Const(0, fmt.width - 1), sign))]
        e = Signal(es)
        m.d.comb += e.eq(a.exp + b.exp + 1)

        v1, rm1, ftz1 = reg(m, self.i_valid, "v1"), reg(m, self.i_rm, "rm1"), reg(m, self.i_ftz, "ftz1")
        sp1, spb1, spf1 = reg(m, special, "sp1"), reg(m, sp_bits, "spb1"), reg(m, sp_flags, "spf1")
        as1, bs1, e1, sgn1 = reg(m, a.sig, "as1"), reg(m, b.sig, "bs1"), reg(m, e, "e1"), reg(m, sign, "sgn1")

        # ---- stage 2: product
        prod = Signal(2 * p)
        m.d.comb += prod.eq(as1 * bs1)
        v2, rm2, ftz2 = reg(m, v1, "v2"), reg(m, rm1, "rm2"), reg(m, ftz1, "ftz2")
        sp2, spb2, spf2 = reg(m, sp1, "sp2"), reg(m, spb1, "spb2"), reg(m, spf1, "spf2")
        pr2, e2, sgn2 = reg(m, prod, "pr2"), reg(m, e1, "e2"), reg(m, sgn1, "sgn2")

        # ---- stage 3: normalise (the product's top bit has weight 2**(e+1) before the shift),
        # round, select; the outputs are registered
        norm, lz = normalise(m, pr2, "norm")
        e3 = Signal(es)
        m.d.comb += e3.eq(e2 - lz)
        bits, flags = round_pack(m, fmt, sgn2, e3, norm, Const(0, 1), rm2, ftz2, "rnd")
        m.d.sync += [self.o_valid.eq(v2), self.o_result.eq(Mux(sp2, spb2, bits)),
                     self.o_flags.eq(Mux(sp2, spf2, flags))]
        return m
