"""FPDivSqrt: IEEE-754 division and square root (``XOp.DIV``, ``XOp.SQRT``) on one radix-4
digit-recurrence datapath, iterative, correctly rounded.

Latency L = ``isa.latency("fdiv", fmt)`` (16 binary32, 30 binary64) and issue interval
``isa.issue_interval("fdiv", fmt)`` (= L): an operation issued with ``i_valid`` in cycle t gives
``o_valid``/``o_result``/``o_flags`` in cycle t+L-1; ``o_busy`` is high in cycles t+1 .. t+L-1.
An operation presented while ``o_busy`` is high *abandons* the one in flight (its result never
appears, unless the new operation arrives in the old one's result cycle t+L-1, where that result
is still delivered) and starts over: the core must wait for ``o_busy`` low.

Datapath (cycle = count since issue):

* cycle 0 (issue): unpack, normalise subnormal significands (leading-zero count and shift),
  result exponent, special results (NaN, infinities, zeros, division by zero, negative sqrt),
  and load the recurrence registers;
* cycles 1 .. C: ``steps_for(fmt, L)`` radix-4 digits per cycle, the fewest that fit C <= L-3
  (1 for binary32 at L = 16, i.e. radix 4; 2 for binary64 at L = 30, i.e. radix 16), digit set
  {0, 1, 2, 3}, non-redundant residual: three subtractors compare the shifted residual with the
  three digit multiples and keep the largest non-negative difference.  The subtrahends are the
  only difference between the two operations:

  - divide:  ``R' = 4R - q*D`` with D = 2*b_sig (so that R < D), multiples D, 2D, 3D;
  - sqrt:    ``R' = 16R + next 4 radicand bits - (8Qq + q*q)``, multiples 8Q+1, 16Q+4, 24Q+9
    (``Q`` is the partial root; ``R = radicand prefix - Q**2``);

  after ``N`` digits (13 binary32, 28 binary64) the quotient/root Q has 2N >= p+2 bits and the
  final residual is exact: sticky = (R != 0);
* cycles C+1 .. C+1+K: normalise Q (one position), round and pack
  (:func:`rtl.fpu.common.round_pack`) over K+1 cycles, register the result.  K = ``round_cuts_for``
  is the number of the round/pack cut points (:data:`ROUND_CUTS`) that fit once the recurrence has
  its C cycles: L - 3 - C, at most 3;
* cycle L-1: ``o_valid`` with the held result.
"""

from amaranth.hdl import Cat, Const, Module, Mux, Signal
from amaranth.lib import wiring

from .. import isa
from .common import (
    FLAG_DZ,
    FLAG_NV,
    Pipeline,
    check_format,
    exp_shape,
    normalise,
    reject,
    round_pack,
    unit_ports,
    unpack,
)

__all__ = ["FPDivSqrt", "DIGITS", "ROUND_CUTS", "steps_for", "round_cuts_for"]

DIGITS = {"binary32": 13, "binary64": 28}   # radix-4 digits at least: 2*DIGITS >= precision + 2
MAX_STEPS = 4                               # radix-4 digits per cycle at most (radix 256)
ROUND_CUTS = ("round", "pack", "norm")      # registers inside the rounding, in the order they are added


def steps_for(fmt_name, latency):
    """Radix-4 digits retired per cycle so that the whole operation takes ``latency`` cycles:
    1 with the default binary32 latency 16, 2 with the binary64 latency 30 (or 17)."""
    if latency < 4:
        raise ValueError(f"FPDivSqrt needs a latency of at least 4 cycles, not {latency}")
    steps = -(-DIGITS[fmt_name] // (latency - 3))
    if steps > MAX_STEPS:
        raise ValueError(f"FPDivSqrt({fmt_name}) cannot meet latency {latency}: it would need {steps} "
                         f"radix-4 digits per cycle (at most {MAX_STEPS})")
    return steps


def round_cuts_for(fmt_name, latency):
    """Registers inside the final round/pack (0 .. len(ROUND_CUTS)): the cycles the latency leaves
    after the recurrence of ``steps_for`` digits per cycle."""
    cycles = -(-DIGITS[fmt_name] // steps_for(fmt_name, latency))
    return min(len(ROUND_CUTS), latency - 3 - cycles)


class FPDivSqrt(wiring.Component):
    """Divider / square root for one format.  ``i_op`` is an :class:`rtl.isa.XOp` value: SQRT takes
    the square root of ``i_a``, anything else divides ``i_a / i_b``."""

    UNIT = "fdiv"

    def __init__(self, fmt):
        self.fmt = check_format("FPDivSqrt", fmt, self)
        self.latency = isa.latency(self.UNIT, self.fmt.name)
        self.interval = isa.issue_interval(self.UNIT, self.fmt.name)
        self.digits = DIGITS[self.fmt.name]
        # digits per cycle: the fewest that fit the recurrence into L-3 cycles (setup, round and
        # output take the other three)
        try:
            self.steps = steps_for(self.fmt.name, self.latency)
        except ValueError as exc:
            raise reject(self, exc) from None
        self.cycles = -(-self.digits // self.steps)
        self.digits = self.cycles * self.steps      # every cycle retires ``steps`` digits
        self.round_cuts = round_cuts_for(self.fmt.name, self.latency)
        if self.interval < self.latency:
            raise reject(self, ValueError(
                "FPDivSqrt is not pipelined: its issue interval must be >= its latency"))
        super().__init__(unit_ports(self.fmt, isa.FIELD["x_op"].width, busy=True))

    def elaborate(self, platform):
        m = Module()
        fmt = self.fmt
        p = fmt.precision
        n = self.digits
        qw = 2 * n                      # quotient / root bits
        tw = qw + 6                     # residual arithmetic width (sign bit included)
        xw = 4 * n                      # radicand shift register
        es = exp_shape(fmt)
        inf_mag = ((1 << fmt.exp_bits) - 1) << fmt.frac_bits
        L = self.latency

        # ---- cycle 0: unpack and set up
        is_sqrt = self.i_op == isa.XOp.SQRT
        a = unpack(m, fmt, self.i_a, self.i_ftz, "a")
        b = unpack(m, fmt, self.i_b, self.i_ftz, "b")
        ma, lza = normalise(m, a.sig, "na")
        mb, lzb = normalise(m, b.sig, "nb")
        # 3D = 6 * normalised b, formed as (6 * b_sig) << lzb: the adder sits beside the
        # leading-zero count instead of after the shift
        b6 = Signal(p + 3)
        m.d.comb += b6.eq(Cat(Const(0, 1), b.sig) + Cat(Const(0, 2), b.sig))
        mb3 = Signal(p + 3)
        m.d.comb += mb3.eq((b6 << lzb)[:p + 3])
        ea = Signal(es)
        eb = Signal(es)
        m.d.comb += [ea.eq(a.exp - lza), eb.eq(b.exp - lzb)]

        special = Signal()
        sp_bits = Signal(fmt.width)
        sp_flags = Signal(5)
        zero_s = lambda s: Cat(Const(0, fmt.width - 1), s)
        inf_s = lambda s: Cat(Const(inf_mag, fmt.width - 1), s)
        qsign = a.sign ^ b.sign
        with m.If(is_sqrt):
            with m.If(a.nan | (a.sign & ~a.zero)):
                m.d.comb += [special.eq(1), sp_bits.eq(fmt.default_nan),
                             sp_flags.eq(Mux(a.snan | ~a.nan, FLAG_NV, 0))]
            with m.Elif(a.zero):
                m.d.comb += [special.eq(1), sp_bits.eq(zero_s(a.sign))]
            with m.Elif(a.inf):
                m.d.comb += [special.eq(1), sp_bits.eq(inf_s(0))]
        with m.Else():
            invalid_op = (a.inf & b.inf) | (a.zero & b.zero)
            with m.If(a.nan | b.nan | invalid_op):
                m.d.comb += [special.eq(1), sp_bits.eq(fmt.default_nan),
                             sp_flags.eq(Mux(a.snan | b.snan | invalid_op, FLAG_NV, 0))]
            with m.Elif(a.inf):
                m.d.comb += [special.eq(1), sp_bits.eq(inf_s(qsign))]
            with m.Elif(b.inf | a.zero):
                m.d.comb += [special.eq(1), sp_bits.eq(zero_s(qsign))]
            with m.Elif(b.zero):
                m.d.comb += [special.eq(1), sp_bits.eq(inf_s(qsign)), sp_flags.eq(FLAG_DZ)]

        # sqrt: make the exponent even; radicand X = M2 * 2**(2*(2n-1) - (p-1))
        e_odd = ea[0]
        m2 = Signal(p + 1)
        m.d.comb += m2.eq(Mux(e_odd, Cat(Const(0, 1), ma), ma))
        e_sqrt = Signal(es)
        m.d.comb += e_sqrt.eq((ea - e_odd) >> 1)
        x_init = Signal(xw)
        m.d.comb += x_init.eq(m2 << (2 * (2 * n - 1) - (p - 1)))

        # ---- state
        active = Signal()
        cnt = Signal(range(L + 1))
        r_sqrt, r_rm, r_ftz, r_sign = Signal(), Signal(2), Signal(), Signal()
        r_special, r_spb, r_spf = Signal(), Signal(fmt.width), Signal(5)
        r_exp = Signal(es)
        R = Signal(tw)          # residual (non-negative)
        Q = Signal(qw)          # quotient / root digits so far
        X = Signal(xw)          # remaining radicand bits (sqrt)
        D = Signal(p + 1)       # 2 * divisor significand
        D3 = Signal(p + 3)      # 3 * D
        res_bits, res_flags = Signal(fmt.width), Signal(5)

        with m.If(self.i_valid):
            m.d.sync += [
                active.eq(1), cnt.eq(1),
                r_sqrt.eq(is_sqrt), r_rm.eq(self.i_rm), r_ftz.eq(self.i_ftz),
                r_sign.eq(Mux(is_sqrt, 0, qsign)),
                r_special.eq(special), r_spb.eq(sp_bits), r_spf.eq(sp_flags),
                r_exp.eq(Mux(is_sqrt, e_sqrt, ea - eb)),
                R.eq(Mux(is_sqrt, 0, ma)),
                Q.eq(0),
                X.eq(x_init),
                D.eq(Cat(Const(0, 1), mb)),
                D3.eq(mb3),
            ]
        with m.Elif(active):
            m.d.sync += cnt.eq(cnt + 1)
            with m.If(cnt == L - 1):
                m.d.sync += active.eq(0)

        # ---- the recurrence: self.steps digits per cycle
        r_cur, q_cur, x_cur = R, Q, X
        for k in range(self.steps):
            t = Signal(tw, name=f"t{k}")
            c1, c2, c3 = (Signal(tw, name=f"c{j}_{k}") for j in (1, 2, 3))
            m.d.comb += [
                t.eq(Mux(r_sqrt, Cat(x_cur[xw - 4:], r_cur), Cat(Const(0, 2), r_cur))),
                c1.eq(Mux(r_sqrt, Cat(Const(1, 3), q_cur), D)),
                c2.eq(Mux(r_sqrt, Cat(Const(4, 4), q_cur), Cat(Const(0, 1), D))),
                c3.eq(Mux(r_sqrt, Cat(Const(1, 3), q_cur) + Cat(Const(0, 4), q_cur) + 8, D3)),
            ]
            d1, d2, d3 = (Signal(tw + 1, name=f"d{j}_{k}") for j in (1, 2, 3))
            m.d.comb += [d1.eq(t - c1), d2.eq(t - c2), d3.eq(t - c3)]
            r_next, q_next, x_next = (Signal(tw, name=f"rn{k}"), Signal(qw, name=f"qn{k}"),
                                      Signal(xw, name=f"xn{k}"))
            with m.If(~d3[tw]):
                m.d.comb += [r_next.eq(d3), q_next.eq(Cat(Const(3, 2), q_cur))]
            with m.Elif(~d2[tw]):
                m.d.comb += [r_next.eq(d2), q_next.eq(Cat(Const(2, 2), q_cur))]
            with m.Elif(~d1[tw]):
                m.d.comb += [r_next.eq(d1), q_next.eq(Cat(Const(1, 2), q_cur))]
            with m.Else():
                m.d.comb += [r_next.eq(t), q_next.eq(Cat(Const(0, 2), q_cur))]
            m.d.comb += x_next.eq(x_cur << 4)
            r_cur, q_cur, x_cur = r_next, q_next, x_next

        with m.If(~self.i_valid & active & (cnt <= self.cycles)):
            m.d.sync += [R.eq(r_cur), Q.eq(q_cur), X.eq(x_cur)]

        # ---- cycles C+1 .. C+1+K: normalise, round (free-running registers: the recurrence
        # registers hold still once it is done), register the result
        top = Q[qw - 1]
        sig = Signal(qw)
        exp = Signal(es)
        m.d.comb += [sig.eq(Mux(top, Q, Q << 1)), exp.eq(Mux(top, r_exp, r_exp - 1))]
        pipe = Pipeline(m, "FPDivSqrt", self.round_cuts + 2, ROUND_CUTS)
        bits, flags = round_pack(m, fmt, r_sign, exp, sig, R != 0, r_rm, r_ftz, "rnd", pipe)
        pipe.finish()
        with m.If(~self.i_valid & active & (cnt == self.cycles + 1 + self.round_cuts)):
            m.d.sync += [res_bits.eq(Mux(r_special, r_spb, bits)), res_flags.eq(Mux(r_special, r_spf, flags))]

        m.d.comb += [
            self.o_busy.eq(active),
            self.o_valid.eq(active & (cnt == L - 1)),
            self.o_result.eq(res_bits),
            self.o_flags.eq(res_flags),
        ]
        return m
