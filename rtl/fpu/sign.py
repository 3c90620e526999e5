"""FPSign: sign manipulation and move (``AOp.ABS``, ``AOp.NEG``, ``AOp.CPSGN``, ``AOp.MOV``).

Latency ``isa.latency("fsgn", fmt)`` (2): the result is combinational from ``i_*``, then passes
``latency - 1`` registers to ``o_*`` (latency 1: none, the core registers the result when it writes
the register file; 2, the default, puts the result in a register of its own, so that no unit's
result reaches the register file's write-through in the cycle of its issue).  Pure bit operations on any
encoding, NaNs included: no flags, no canonicalisation, ``i_rm`` and ``i_ftz`` are ignored.

* ABS: clear the sign bit of ``i_a``;  NEG: flip it;
* CPSGN: magnitude of ``i_a`` with the sign of ``i_b``;
* MOV (and any other opcode): ``i_a`` unchanged.
"""

from amaranth.hdl import Cat, Module, Signal
from amaranth.lib import wiring

from .. import isa
from .common import check_format, reg, reject, unit_ports

__all__ = ["FPSign"]


class FPSign(wiring.Component):
    UNIT = "fsgn"

    def __init__(self, fmt):
        self.fmt = check_format("FPSign", fmt, self)
        self.latency = isa.latency(self.UNIT, self.fmt.name)
        if self.latency < 1:
            raise reject(self, ValueError(
                f"FPSign needs a latency of at least 1; isa.latency('fsgn') is {self.latency}"))
        super().__init__(unit_ports(self.fmt, isa.FIELD["a_op"].width))

    def elaborate(self, platform):
        m = Module()
        result = Signal(self.fmt.width)
        w = self.fmt.width
        mag = self.i_a[:w - 1]
        sign = self.i_a[w - 1]
        with m.Switch(self.i_op):
            with m.Case(isa.AOp.ABS):
                m.d.comb += result.eq(mag)
            with m.Case(isa.AOp.NEG):
                m.d.comb += result.eq(Cat(mag, ~sign))
            with m.Case(isa.AOp.CPSGN):
                m.d.comb += result.eq(Cat(mag, self.i_b[w - 1]))
            with m.Default():
                m.d.comb += result.eq(self.i_a)
        valid = self.i_valid
        for k in range(1, self.latency):
            valid, result = reg(m, valid, f"v{k}"), reg(m, result, f"res{k}")
        m.d.comb += [self.o_valid.eq(valid), self.o_result.eq(result), self.o_flags.eq(0)]
        return m
