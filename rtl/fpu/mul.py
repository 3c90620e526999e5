"""FPMul: IEEE-754 multiplication (``MOp.MUL``), fully pipelined.

Latency L = ``isa.latency("fmul", fmt)``, one operation per cycle.  The datapath, with its cut
points (:class:`rtl.fpu.common.Pipeline`; the first L-2 of :attr:`FPMul.CUTS` get a register, the
outputs are always registered):

1. unpack and classify, product sign and exponent, special results     -- cut ``unpack``
2. significand product ``a_sig * b_sig`` (a plain ``*`` so that yosys maps it to DSP blocks; with
   cut ``pp`` two partial products, registered, then their sum)        -- cut ``mul``
3. leading-zero count (subnormal operands) -- cut ``lz`` -- normalising left shift -- cut ``norm``
4. round and pack (cuts ``round``, ``pack``), result multiplexer        -> output registers
"""

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import wiring

from .. import isa
from .common import FLAG_NV, Pipeline, check_format, exp_shape, normalise, reject, round_pack, unit_ports, unpack

__all__ = ["FPMul"]


class FPMul(wiring.Component):
    """Multiplier for one format.  ``i_op`` is an :class:`rtl.isa.MOp` value (ignored: every
    valid operation multiplies)."""

    UNIT = "fmul"
    # cut points, in the order they get a register as the latency grows
    CUTS = ("unpack", "mul", "norm", "round", "lz", "pp", "pack")

    def __init__(self, fmt):
        self.fmt = check_format("FPMul", fmt, self)
        self.latency = isa.latency(self.UNIT, self.fmt.name)
        if self.latency < 2:
            raise reject(self, ValueError(f"FPMul needs a latency of at least 2, not {self.latency}"))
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

        pipe = Pipeline(m, "FPMul", self.latency, self.CUTS)
        live = pipe.carry("unpack", {"v": self.i_valid, "rm": self.i_rm, "ftz": self.i_ftz, "sp": special,
                                     "spb": sp_bits, "spf": sp_flags, "e": e, "sgn": sign,
                                     "as": a.sig, "bs": b.sig})

        # ---- significand product: one ``*``, or with cut ``pp`` two partial products (a x the low
        # and the high half of b) registered before their sum
        prod = Signal(2 * p)
        sa, sb = live.pop("as"), live.pop("bs")
        if pipe.has("pp"):
            h = p // 2
            live = pipe.carry("pp", {**live, "plo": sa * sb[:h], "phi": sa * sb[h:]})
            m.d.comb += prod.eq((live.pop("phi") << h) + live.pop("plo"))
        else:
            m.d.comb += prod.eq(sa * sb)
        live = pipe.carry("mul", {**live, "prod": prod})

        # ---- normalise (the product's top bit has weight 2**(e+1) before the shift), round,
        # select; the outputs are registered
        st = pipe.stage
        norm, lz = normalise(m, live.pop("prod"), "norm", pipe)
        live = {k: pipe.delay(v, st, k) for k, v in live.items()}
        st = pipe.stage
        bits, flags = round_pack(m, fmt, live["sgn"], (live["e"], lz), norm, Const(0, 1), live["rm"], live["ftz"],
                                 "rnd", pipe)
        v, sp, spb, spf = (pipe.delay(live[k], st, k) for k in ("v", "sp", "spb", "spf"))
        v, res, flg = pipe.finish(v=v, res=Mux(sp, spb, bits), flg=Mux(sp, spf, flags))
        m.d.sync += [self.o_valid.eq(v), self.o_result.eq(res), self.o_flags.eq(flg)]
        return m
