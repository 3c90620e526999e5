"""FPConvert: conversions (``AOp.FTOI``, ``AOp.ITOF``, and in the binary64 build ``AOp.FTOD``,
``AOp.DTOF``), fully pipelined.

Latency L = ``isa.latency("fcvt", fmt)``, one operation per cycle; the first L-2 cut points of
:attr:`FPConvert.CUTS` get a register (:class:`rtl.fpu.common.Pipeline`), the outputs are always
registered.

* FTOI: float (the build format) -> int32 under ``i_rm``; the result sits in the low 32 bits
  (upper bits zero).  NaN, infinities and out-of-range values give 0x80000000 with NV (the x86
  "integer indefinite", as in the TestFloat vectors); an inexact in-range result raises NX.
* ITOF: int32 (low 32 bits of ``i_a``, two's complement) -> float under ``i_rm``.
* FTOD: binary32 (low 32 bits) -> binary64, exact.  DTOF: binary64 -> binary32 (low 32 bits,
  upper bits zero) under ``i_rm``, with overflow/underflow.  Only in the binary64 build: in the
  binary32 build these opcodes return the canonical NaN with NV.

Datapath:

1. unpack the source (float of the build format, binary32 for FTOD, or int32 magnitude), place
   its significand at the top of a common field with the exponent of that top bit, special
   results                                                            -- cut ``unpack``
2. normalise (leading-zero count -- cut ``lz`` -- left shift); FTOI: align to the binary point
   (right shift with sticky)                     -- cut ``norm`` (inside round_pack, and beside it)
3. round and pack to the target format (:func:`rtl.fpu.common.round_pack`, cuts ``round``,
   ``pack``); FTOI: increment (beside ``round``), negate and range check; result multiplexer
                                                                      -> output registers
"""

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import wiring

from .. import isa
from .common import (
    FLAG_NV,
    FLAG_NX,
    Pipeline,
    check_format,
    exp_shape,
    normalise,
    reject,
    round_increment,
    round_pack,
    shift_right_sticky,
    unit_ports,
    unpack,
)

__all__ = ["FPConvert"]

_INDEFINITE = 0x80000000


class FPConvert(wiring.Component):
    """Converter for one build format.  ``i_op`` is an :class:`rtl.isa.AOp` value."""

    UNIT = "fcvt"
    # cut points, in the order they get a register as the latency grows
    CUTS = ("norm", "round", "unpack", "pack", "lz")

    def __init__(self, fmt):
        self.fmt = check_format("FPConvert", fmt, self)
        self.latency = isa.latency(self.UNIT, self.fmt.name)
        if self.latency < 2:
            raise reject(self, ValueError(f"FPConvert needs a latency of at least 2, not {self.latency}"))
        super().__init__(unit_ports(self.fmt, isa.FIELD["a_op"].width))

    def elaborate(self, platform):
        m = Module()
        fmt = self.fmt
        wide = fmt is isa.BINARY64
        p = fmt.precision
        sw = max(32, p)                  # common significand field
        es = exp_shape(fmt)
        op = self.i_op

        # ---- stage 1: unpack the source
        a = unpack(m, fmt, self.i_a, self.i_ftz, "a")
        s32 = unpack(m, isa.BINARY32, self.i_a[:32], self.i_ftz, "s32") if wide else None
        is_itof = op == isa.AOp.ITOF
        is_ftod, is_dtof = op == isa.AOp.FTOD, op == isa.AOp.DTOF

        ival = self.i_a[:32]
        isign = ival[31]
        imag = Signal(32)
        m.d.comb += imag.eq(Mux(isign, -ival, ival))

        sig1 = Signal(sw)
        exp1 = Signal(es)
        sign1 = Signal()
        special = Signal()
        sp_bits = Signal(fmt.width)
        sp_flags = Signal(5)
        nan1 = Signal()                  # FTOI: NaN or infinity operand
        nan64, nan32 = isa.BINARY64.default_nan, isa.BINARY32.default_nan
        inf64 = ((1 << 11) - 1) << 52
        inf32 = ((1 << 8) - 1) << 23

        def float_source(u, target_nan, target_inf, target_width):
            m.d.comb += [sig1.eq(Cat(Const(0, sw - u.fmt.precision), u.sig) if sw > u.fmt.precision else u.sig),
                         exp1.eq(u.exp), sign1.eq(u.sign)]
            with m.If(u.nan):
                m.d.comb += [special.eq(1), sp_bits.eq(target_nan), sp_flags.eq(Mux(u.snan, FLAG_NV, 0))]
            with m.Elif(u.inf):
                m.d.comb += [special.eq(1), sp_bits.eq(target_inf | (u.sign << (target_width - 1)))]
            with m.Elif(u.zero):
                m.d.comb += [special.eq(1), sp_bits.eq(u.sign << (target_width - 1))]

        with m.If(is_itof):
            m.d.comb += [sig1.eq(Cat(Const(0, sw - 32), imag) if sw > 32 else imag), exp1.eq(31),
                         sign1.eq(isign)]
            with m.If(ival == 0):
                m.d.comb += [special.eq(1), sp_bits.eq(0)]
        with m.Elif(is_ftod | is_dtof):
            if wide:
                with m.If(is_ftod):
                    float_source(s32, nan64, inf64, 64)
                with m.Else():
                    float_source(a, nan32, inf32, 32)
            else:
                m.d.comb += [special.eq(1), sp_bits.eq(fmt.default_nan), sp_flags.eq(FLAG_NV)]
        with m.Else():   # FTOI (and any other opcode)
            m.d.comb += [sig1.eq(Cat(Const(0, sw - p), a.sig) if sw > p else a.sig), exp1.eq(a.exp),
                         sign1.eq(a.sign), nan1.eq(a.nan | a.inf)]

        # FTOI: distance to the binary point (before the cut: the alignment shift follows it)
        amount = Signal(range(sw + 34))
        dist = Signal(es)
        m.d.comb += dist.eq(31 - exp1)
        m.d.comb += amount.eq(Mux(dist < 0, 0, Mux(dist > sw + 32, sw + 32, dist[:len(amount)])))

        pipe = Pipeline(m, "FPConvert", self.latency, self.CUTS)
        live = pipe.carry("unpack", {"v": self.i_valid, "rm": self.i_rm, "ftz": self.i_ftz, "op": op,
                                     "sp": special, "spb": sp_bits, "spf": sp_flags, "sig": sig1, "exp": exp1,
                                     "sg": sign1, "inv": nan1 | (exp1 > 31), "amount": amount})

        # ---- normalise; FTOI alignment (fixed point, sw fraction bits)
        sig1, exp1 = live.pop("sig"), live.pop("exp")
        st = pipe.stage
        nsig, lz = normalise(m, sig1, "norm", pipe)
        live = {k: pipe.delay(v, st, k) for k, v in live.items()}
        exp1 = pipe.delay(exp1, st, "exp")
        sig1 = pipe.delay(sig1, st, "sig")
        nexp = (exp1, lz)        # exponent after the normalising shift: exp1 - lz
        fixed, lost = shift_right_sticky(m, Cat(Const(0, 32), sig1), live.pop("amount"), "fix")

        # ---- FTOI: increment (its own branch through cut "norm")
        st = pipe.stage
        ftoi = pipe.fork()
        fx2, lost2, sg_i, rm_i = ftoi.cut("norm", fx=fixed, lost=lost, sg=live["sg"], rm=live["rm"])
        ipart = fx2[sw:sw + 32]
        rnd = fx2[sw - 1]
        stk = fx2[:sw - 1].any() | lost2
        inc = round_increment(rm_i, sg_i, ipart[0], rnd, stk)
        mag = Signal(33)
        m.d.comb += mag.eq(ipart + inc)

        # ---- round and pack to the target format (cut "norm" inside round_pack)
        pad = max(0, p + 2 - sw)
        tsig = Cat(Const(0, pad), nsig) if pad else nsig
        sg, rm, ftz = live["sg"], live["rm"], live["ftz"]
        if wide:
            b64, f64 = round_pack(m, isa.BINARY64, sg, nexp, tsig, Const(0, 1), rm, ftz, "r64", pipe.fork())
            b32, f32 = round_pack(m, isa.BINARY32, sg, nexp, nsig, Const(0, 1), rm, ftz, "r32", pipe)
        else:
            b32, f32 = round_pack(m, isa.BINARY32, sg, nexp, tsig, Const(0, 1), rm, ftz, "r32", pipe)
        live = {k: pipe.delay(live[k], st, k) for k in ("v", "op", "sp", "spb", "spf", "sg", "inv")}
        mag, inexact = pipe.delay(mag, ftoi.stage, "mag"), pipe.delay(rnd | stk, ftoi.stage, "inexact")
        sg2, op2 = live["sg"], live["op"]
        i_over = Mux(sg2, mag > (1 << 31), mag > (1 << 31) - 1)
        i_res = Signal(32)
        m.d.comb += i_res.eq(Mux(sg2, -mag, mag))

        res = Signal(fmt.width)
        flg = Signal(5)
        with m.If(live["sp"]):
            m.d.comb += [res.eq(live["spb"]), flg.eq(live["spf"])]
        with m.Elif(op2 == isa.AOp.ITOF):
            if wide:
                m.d.comb += [res.eq(b64), flg.eq(f64)]
            else:
                m.d.comb += [res.eq(b32), flg.eq(f32)]
        with m.Elif(op2 == isa.AOp.FTOD):
            if wide:
                m.d.comb += [res.eq(b64), flg.eq(f64)]
        with m.Elif(op2 == isa.AOp.DTOF):
            m.d.comb += [res.eq(b32), flg.eq(f32)]
        with m.Else():
            with m.If(live["inv"] | i_over):
                m.d.comb += [res.eq(_INDEFINITE), flg.eq(FLAG_NV)]
            with m.Else():
                m.d.comb += [res.eq(i_res), flg.eq(Mux(inexact, FLAG_NX, 0))]
        v, res, flg = pipe.finish(v=live["v"], res=res, flg=flg)
        m.d.sync += [self.o_valid.eq(v), self.o_result.eq(res), self.o_flags.eq(flg)]
        return m
