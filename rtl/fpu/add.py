"""FPAdd: IEEE-754 addition and subtraction (``AOp.ADD``, ``AOp.SUB``), fully pipelined.

Latency L = ``isa.latency("fadd", fmt)``, one operation per cycle.  The datapath, with its cut
points (:class:`rtl.fpu.common.Pipeline`; the first L-2 of :attr:`FPAdd.CUTS` get a register, the
outputs are always registered):

1. unpack and classify both operands, effective sign of b, order by magnitude (big/small),
   exponent difference, special results (NaN, infinities)              -- cut ``unpack``
2. align the small significand (right shift with sticky)              -- cut ``align``
3. add or subtract                                                     -- cut ``add``
4. leading-zero count -- cut ``lz`` -- normalising left shift          -- cut ``norm``
5. round and pack (:func:`rtl.fpu.common.round_pack`, cuts ``round``, ``pack``), result
   multiplexer                                                          -> output registers

(cut ``norm`` sits inside ``round_pack``, after its exponent terms, which it computes beside the
normalising shift.)
"""

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import wiring

from .. import isa
from .common import (
    FLAG_NV,
    RDN,
    Pipeline,
    check_format,
    exp_shape,
    normalise,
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
    # cut points, in the order they get a register as the latency grows
    CUTS = ("add", "norm", "unpack", "round", "align", "pack", "lz")

    def __init__(self, fmt):
        self.fmt = check_format("FPAdd", fmt, self)
        self.latency = isa.latency(self.UNIT, self.fmt.name)
        if self.latency < 2:
            raise reject(self, ValueError(f"FPAdd needs a latency of at least 2, not {self.latency}"))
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

        pipe = Pipeline(m, "FPAdd", self.latency, self.CUTS)
        live = dict(v=self.i_valid, rm=self.i_rm, ftz=self.i_ftz, sp=special, spb=sp_bits, spf=sp_flags,
                    bexp=big_exp, bsgn=big_sign)
        live = pipe.carry("unpack", {**live, "bsig": big_sig, "ssig": small_sig, "ssgn": small_sign, "d": dsat})
        bsig, ssig, ssgn, d = (live.pop(k) for k in ("bsig", "ssig", "ssgn", "d"))

        # ---- align and add
        small_al, st = shift_right_sticky(m, Cat(Const(0, 3), ssig), d, "align")
        small_full = Signal(p + 3)
        m.d.comb += small_full.eq(small_al | st)
        sub = live["bsgn"] != ssgn
        live = pipe.carry("align", {**live, "small": small_full, "bsig": bsig, "sub": sub})
        small_full, bsig, sub = (live.pop(k) for k in ("small", "bsig", "sub"))
        big_full = Cat(Const(0, 3), bsig)
        total = Signal(w)
        m.d.comb += total.eq(Mux(sub, big_full - small_full, big_full + small_full))
        zsign = Signal()
        m.d.comb += zsign.eq(Mux(sub, live["rm"] == RDN, live["bsgn"]))
        live = pipe.carry("add", {**live, "total": total, "zsgn": zsign, "zero": total == 0})

        # ---- normalise, round, select; the outputs are registered
        st = pipe.stage
        norm, lz = normalise(m, live["total"], "norm", pipe)
        live = {k: pipe.delay(v, st, k) for k, v in live.items() if k != "total"}
        st = pipe.stage
        bits, flags = round_pack(m, fmt, live["bsgn"], (live["bexp"] + 1, lz), norm, Const(0, 1), live["rm"],
                                 live["ftz"], "rnd", pipe)
        live = {k: pipe.delay(v, st, k) for k, v in live.items() if k in ("v", "sp", "spb", "spf", "zsgn", "zero")}
        res = Signal(fmt.width)
        flg = Signal(5)
        with m.If(live["sp"]):
            m.d.comb += [res.eq(live["spb"]), flg.eq(live["spf"])]
        with m.Elif(live["zero"]):
            m.d.comb += [res.eq(Cat(Const(0, fmt.width - 1), live["zsgn"])), flg.eq(0)]
        with m.Else():
            m.d.comb += [res.eq(bits), flg.eq(flags)]
        v, res, flg = pipe.finish(v=live["v"], res=res, flg=flg)
        m.d.sync += [self.o_valid.eq(v), self.o_result.eq(res), self.o_flags.eq(flg)]
        return m
