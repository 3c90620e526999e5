"""FPCompare: comparisons (``AOp.CEQ``, ``CLT``, ``CLE``, ``CEQS``, ``CLTQ``, ``CLEQ`` -> ``o_fcc``)
and IEEE 754-2019 minimumNumber/maximumNumber (``AOp.MIN``, ``AOp.MAX`` -> ``o_result``), fully
pipelined.

Latency ``isa.latency("fcmp", fmt)`` (2): one register stage, one operation per cycle.

1. unpack both operands, order them (sign and magnitude; +0 == -0, with -0 below +0 for min/max
   only), NaN handling and flags, result selection                    -> register
2. outputs.

Comparisons: an unordered pair (a NaN operand) compares false.  CEQ, CLTQ, CLEQ are quiet (NV
only for a signalling NaN operand); CLT, CLE, CEQS are signalling (NV for any NaN operand).
``o_result`` is 0 for comparisons and ``o_fcc`` is 0 for MIN/MAX.

MIN/MAX: a quiet or signalling NaN loses to a number (a signalling NaN raises NV); two NaNs give
the canonical NaN; -0 < +0.  In fast mode a subnormal operand is a zero of the same sign, both for
the ordering and as the selected result.
"""

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import wiring

from .. import isa
from .common import FLAG_NV, check_format, reg, reject, unit_ports, unpack

__all__ = ["FPCompare"]


class FPCompare(wiring.Component):
    """Comparator / min / max for one format.  ``i_op`` is an :class:`rtl.isa.AOp` value."""

    UNIT = "fcmp"

    def __init__(self, fmt):
        self.fmt = check_format("FPCompare", fmt, self)
        self.latency = isa.latency(self.UNIT, self.fmt.name)
        if self.latency != 2:
            raise reject(self, ValueError(
                f"FPCompare is built with 1 register stage; isa.latency('fcmp') is {self.latency}"))
        super().__init__(unit_ports(self.fmt, isa.FIELD["a_op"].width, fcc=True))

    def elaborate(self, platform):
        m = Module()
        fmt = self.fmt
        wm = fmt.width - 1
        op = self.i_op
        a = unpack(m, fmt, self.i_a, self.i_ftz, "a")
        b = unpack(m, fmt, self.i_b, self.i_ftz, "b")

        mag_a = Signal(wm)
        mag_b = Signal(wm)
        m.d.comb += [mag_a.eq(Mux(a.zero, 0, self.i_a[:wm])), mag_b.eq(Mux(b.zero, 0, self.i_b[:wm]))]
        both_zero = a.zero & b.zero
        eq = Signal()
        lt = Signal()
        m.d.comb += [
            eq.eq(both_zero | ((a.sign == b.sign) & (mag_a == mag_b))),
            lt.eq(~both_zero & Mux(a.sign != b.sign, a.sign,
                                   Mux(a.sign, mag_a > mag_b, mag_a < mag_b))),
        ]
        unordered = a.nan | b.nan
        any_snan = a.snan | b.snan
        signalling = (op == isa.AOp.CLT) | (op == isa.AOp.CLE) | (op == isa.AOp.CEQS)

        fcc = Signal()
        result = Signal(fmt.width)
        flags = Signal(5)
        is_minmax = (op == isa.AOp.MIN) | (op == isa.AOp.MAX)
        with m.If(is_minmax):
            a_val = Mux(a.zero, Cat(Const(0, wm), a.sign), self.i_a)
            b_val = Mux(b.zero, Cat(Const(0, wm), b.sign), self.i_b)
            a_below = lt | (both_zero & a.sign & ~b.sign)
            pick_a = Mux(op == isa.AOp.MIN, a_below, ~a_below)
            with m.If(a.nan & b.nan):
                m.d.comb += result.eq(fmt.default_nan)
            with m.Elif(a.nan):
                m.d.comb += result.eq(b_val)
            with m.Elif(b.nan):
                m.d.comb += result.eq(a_val)
            with m.Else():
                m.d.comb += result.eq(Mux(pick_a, a_val, b_val))
            m.d.comb += flags.eq(Mux(any_snan, FLAG_NV, 0))
        with m.Else():
            with m.If(op == isa.AOp.CEQ):
                m.d.comb += fcc.eq(eq)
            with m.Elif((op == isa.AOp.CLT) | (op == isa.AOp.CLTQ)):
                m.d.comb += fcc.eq(lt)
            with m.Elif((op == isa.AOp.CLE) | (op == isa.AOp.CLEQ)):
                m.d.comb += fcc.eq(lt | eq)
            with m.Else():    # CEQS
                m.d.comb += fcc.eq(eq)
            with m.If(unordered):
                m.d.comb += fcc.eq(0)
            m.d.comb += flags.eq(Mux(any_snan | (unordered & signalling), FLAG_NV, 0))

        m.d.comb += [
            self.o_valid.eq(reg(m, self.i_valid, "v1")),
            self.o_fcc.eq(reg(m, fcc, "fcc1")),
            self.o_result.eq(reg(m, result, "res1")),
            self.o_flags.eq(reg(m, flags, "flg1")),
        ]
        return m
