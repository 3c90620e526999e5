"""FPSign: sign manipulation and move (``AOp.ABS``, ``AOp.NEG``, ``AOp.CPSGN``, ``AOp.MOV``).

Latency ``isa.latency("fsgn", fmt)`` (1): purely combinational from ``i_*`` to ``o_*`` (the
core registers the result when it writes the register file).  Pure bit operations on any
encoding, NaNs included: no flags, no canonicalisation, ``i_rm`` and ``i_ftz`` are ignored.

* ABS: clear the sign bit of ``i_a``;  NEG: flip it;
* CPSGN: magnitude of ``i_a`` with the sign of ``i_b``;
* MOV (and any other opcode): ``i_a`` unchanged.
"""

from amaranth.hdl import Cat, Module
from amaranth.lib import wiring

from .. import isa
from .common import check_format, reject, unit_ports

__all__ = ["FPSign"]


class FPSign(wiring.Component):
    UNIT = "fsgn"

    def __init__(self, fmt):
        self.fmt = check_format("FPSign", fmt, self)
        self.latency = isa.latency(self.UNIT, self.fmt.name)
        if self.latency != 1:
            raise reject(self, ValueError(
                f"FPSign is combinational; isa.latency('fsgn') is {self.latency}"))
        super().__init__(unit_ports(self.fmt, isa.FIELD["a_op"].width))

    def elaborate(self, platform):
        m = Module()
        w = self.fmt.width
        mag = self.i_a[:w - 1]
        sign = self.i_a[w - 1]
        with m.Switch(self.i_op):
            with m.Case(isa.AOp.ABS):
                m.d.comb += self.o_result.eq(mag)
            with m.Case(isa.AOp.NEG):
                m.d.comb += self.o_result.eq(Cat(mag, ~sign))
            with m.Case(isa.AOp.CPSGN):
                m.d.comb += self.o_result.eq(Cat(mag, self.i_b[w - 1]))
            with m.Default():
                m.d.comb += self.o_result.eq(self.i_a)
        m.d.comb += [self.o_valid.eq(self.i_valid), self.o_flags.eq(0)]
        return m
