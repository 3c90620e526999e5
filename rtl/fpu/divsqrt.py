"""FPDivSqrt: IEEE-754 division and square root (``XOp.DIV``, ``XOp.SQRT``) on one radix-4
digit-recurrence datapath, iterative, correctly rounded.

Latency L = ``isa.latency("fdiv", fmt)`` and issue interval
``isa.issue_interval("fdiv", fmt)`` (= L): an operation issued with ``i_valid`` in cycle t gives
``o_valid``/``o_result``/``o_flags`` in cycle t+L-1; ``o_busy`` is high in cycles t+1 .. t+L-1.
An operation presented while ``o_busy`` is high *abandons* the one in flight (its result never
appears, unless the new operation arrives in the old one's result cycle t+L-1, where that result
is still delivered) and starts over: the core must wait for ``o_busy`` low.

Datapath (cycle = count since issue):

* cycle 0 (issue): unpack, leading-zero counts of the significands, special results (NaN,
  infinities, zeros, division by zero, negative sqrt); the normalising shifts and the load of the
  recurrence registers follow in the same cycle, or, with cut ``lz`` (:data:`CUTS`, the one after
  the rounding's), in cycle 1 from registered counts and significands (S = 1, else S = 0).  The
  operand exponents and counts are registered as they are and cycle 1 forms the result exponent
  from them (it is first needed by the rounding), so no exponent adder follows a count;
* cycles S+1 .. S+C: ``steps_for(fmt, L)`` radix-4 digits per cycle, the fewest that fit
  C <= L-3 (1 at the ISA's latencies, i.e. radix 4; 2 for binary64 at L = 30, i.e. radix 16), digit set
  {0, 1, 2, 3}, non-redundant residual: three subtractors compare the shifted residual with the
  three digit multiples and keep the largest non-negative difference.  The subtrahends are the
  only difference between the two operations:

  - divide:  ``R' = 4R - q*D`` with D = 2*b_sig (so that R < D), multiples D, 2D, 3D;
  - sqrt:    ``R' = 16R + next 4 radicand bits - (8Qq + q*q)``, multiples 8Q+1, 16Q+4, 24Q+9
    (``Q`` is the partial root; ``R = radicand prefix - Q**2``);

  after ``N`` digits (13 binary32, 28 binary64) the quotient/root Q has 2N >= p+2 bits and the
  final residual is exact: sticky = (R != 0);
* cycles S+C+1 .. S+C+1+K: normalise Q (one position), round and pack
  (:func:`rtl.fpu.common.round_pack`) over K+1 cycles, register the result.  K = ``round_cuts_for``
  is the number of the round/pack cut points (:data:`ROUND_CUTS`) that fit once the recurrence has
  its C cycles: L - 3 - C, at most 3 (``cuts_for``: K + S = L - 3 - C, at most 4);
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
    lzc,
    reg,
    reject,
    round_pack,
    unit_ports,
    unpack,
)

__all__ = ["FPDivSqrt", "DIGITS", "ROUND_CUTS", "CUTS", "steps_for", "cuts_for", "round_cuts_for"]

DIGITS = {"binary32": 13, "binary64": 28}   # radix-4 digits at least: 2*DIGITS >= precision + 2
MAX_STEPS = 4                               # radix-4 digits per cycle at most (radix 256)
ROUND_CUTS = ("round", "pack", "norm")      # registers inside the rounding, in the order they are added
# every cut point in priority order: the rounding's, then "lz", a register in the issue cycle
# between the operands' leading-zero counts and their normalising shifts (the recurrence then
# starts a cycle later)
CUTS = ROUND_CUTS + ("lz",)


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


def cuts_for(fmt_name, latency):
    """The cut points of :data:`CUTS` that get a register: as many as the cycles the latency leaves
    after the recurrence of ``steps_for`` digits per cycle, in priority order."""
    cycles = -(-DIGITS[fmt_name] // steps_for(fmt_name, latency))
    return CUTS[:max(0, latency - 3 - cycles)]


def round_cuts_for(fmt_name, latency):
    """Registers inside the final round/pack (0 .. len(ROUND_CUTS))."""
    return sum(1 for cut in cuts_for(fmt_name, latency) if cut in ROUND_CUTS)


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
        self.lz_cut = "lz" in cuts_for(self.fmt.name, self.latency)
        if self.interval < self.latency:
            raise reject(self, ValueError(
                "FPDivSqrt is not pipelined: its issue interval must be >= its latency"))
        super().__init__(unit_ports(self.fmt, isa.FIELD["x_op"].width, busy=True))

    @staticmethod
    def _result_exp(m, sqrt, ea, eb, es):
        """The result exponent from the normalised operand exponents: (ea - ea mod 2) / 2 for the
        square root, ea - eb for the quotient (formed in cycle 1, off the issue cycle's path)."""
        e_sqrt = Signal(es)
        m.d.comb += e_sqrt.eq((ea - ea[0]) >> 1)
        return Mux(sqrt, e_sqrt, ea - eb)

    def _specials(self, m, a, b, is_sqrt, qsign):
        """Special results of the issue cycle: (special, bits, flags) for NaNs, infinities, zeros,
        division by zero and the square root of a negative number."""
        fmt = self.fmt
        inf_mag = ((1 << fmt.exp_bits) - 1) << fmt.frac_bits
        special, sp_bits, sp_flags = Signal(), Signal(fmt.width), Signal(5)
        zero_s = lambda s: Cat(Const(0, fmt.width - 1), s)
        inf_s = lambda s: Cat(Const(inf_mag, fmt.width - 1), s)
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
        return special, sp_bits, sp_flags

    def _operands(self, m, a, b, is_sqrt):
        """The issue cycle up to the normalising shifts: significands, their leading-zero counts,
        6 * b_sig (the adder of 3D sits beside the count instead of after the shift), the
        exponents.  With cut ``lz`` all of it is registered (free running: the cycle after the
        issue reads the issued operation's values)."""
        p = self.fmt.precision
        b6 = Signal(p + 3)
        m.d.comb += b6.eq(Cat(Const(0, 1), b.sig) + Cat(Const(0, 2), b.sig))
        ops = dict(asig=a.sig, bsig=b.sig, b6=b6, lza=lzc(m, a.sig, "na_lz"), lzb=lzc(m, b.sig, "nb_lz"),
                   aexp=a.exp, bexp=b.exp, sqrt=is_sqrt)
        if self.lz_cut:
            ops = {k: reg(m, v, f"s1_{k}") for k, v in ops.items()}
        return ops

    def _initial(self, m, ops):
        """Normalising shifts and the recurrence's initial registers (R, X, D, 3D)."""
        p, n = self.fmt.precision, self.digits
        xw = 4 * n
        ma, mb, mb3 = Signal(p), Signal(p), Signal(p + 3)
        m.d.comb += [ma.eq((ops["asig"] << ops["lza"])[:p]), mb.eq((ops["bsig"] << ops["lzb"])[:p]),
                     mb3.eq((ops["b6"] << ops["lzb"])[:p + 3])]
        # sqrt: make the exponent even; radicand X = M2 * 2**(2*(2n-1) - (p-1)).  The parity of
        # a.exp - lza is that of a.exp ^ lza: no adder after the count
        e_odd = ops["aexp"][0] ^ ops["lza"][0]
        m2, x_init = Signal(p + 1), Signal(xw)
        m.d.comb += [m2.eq(Mux(e_odd, Cat(Const(0, 1), ma), ma)),
                     x_init.eq(m2 << (2 * (2 * n - 1) - (p - 1)))]
        return {"R": Mux(ops["sqrt"], 0, ma), "X": x_init, "D": Cat(Const(0, 1), mb), "D3": mb3}

    def _digit(self, m, k, r_sqrt, r_cur, q_cur, x_cur, D, D3):
        """One radix-4 digit of the recurrence: the next (residual, quotient/root, radicand)."""
        qw, xw = 2 * self.digits, 4 * self.digits
        tw = qw + 6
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
        return r_next, q_next, x_next

    def elaborate(self, platform):
        m = Module()
        fmt = self.fmt
        p = fmt.precision
        n = self.digits
        qw = 2 * n                      # quotient / root bits
        tw = qw + 6                     # residual arithmetic width (sign bit included)
        xw = 4 * n                      # radicand shift register
        es = exp_shape(fmt)
        L = self.latency
        s = int(self.lz_cut)            # the recurrence starts s cycles after cycle 1

        # ---- cycle 0: unpack and set up (cut lz: the shifts in cycle 1)
        is_sqrt = self.i_op == isa.XOp.SQRT
        a = unpack(m, fmt, self.i_a, self.i_ftz, "a")
        b = unpack(m, fmt, self.i_b, self.i_ftz, "b")
        qsign = a.sign ^ b.sign
        special, sp_bits, sp_flags = self._specials(m, a, b, is_sqrt, qsign)
        ops = self._operands(m, a, b, is_sqrt)
        init = self._initial(m, ops)
        # the exponent terms as registered in cycle 0 (the cut's registers, else their own)
        ex = {k: ops[k] if s else reg(m, ops[k], f"r_{k}") for k in ("aexp", "bexp", "lza", "lzb")}

        # ---- state
        active = Signal()
        cnt = Signal(range(L + 1))
        r_sqrt, r_rm, r_ftz, r_sign = Signal(), Signal(2), Signal(), Signal()
        r_special, r_spb, r_spf = Signal(), Signal(fmt.width), Signal(5)
        r_exp = Signal(es)      # result exponent, formed in cycle 1 from the issue cycle's terms
        R = Signal(tw)          # residual (non-negative)
        Q = Signal(qw)          # quotient / root digits so far
        X = Signal(xw)          # remaining radicand bits (sqrt)
        D = Signal(p + 1)       # 2 * divisor significand
        D3 = Signal(p + 3)      # 3 * D
        res_bits, res_flags = Signal(fmt.width), Signal(5)
        load = [R.eq(init["R"]), Q.eq(0), X.eq(init["X"]), D.eq(init["D"]), D3.eq(init["D3"])]

        with m.If(self.i_valid):
            m.d.sync += [
                active.eq(1), cnt.eq(1),
                r_sqrt.eq(is_sqrt), r_rm.eq(self.i_rm), r_ftz.eq(self.i_ftz),
                r_sign.eq(Mux(is_sqrt, 0, qsign)),
                r_special.eq(special), r_spb.eq(sp_bits), r_spf.eq(sp_flags),
            ]
            if not s:
                m.d.sync += load
        with m.Elif(active):
            m.d.sync += cnt.eq(cnt + 1)
            with m.If(cnt == 1):
                m.d.sync += r_exp.eq(self._result_exp(m, r_sqrt, ex["aexp"] - ex["lza"],
                                                      ex["bexp"] - ex["lzb"], es))
                if s:
                    m.d.sync += load
            with m.If(cnt == L - 1):
                m.d.sync += active.eq(0)

        # ---- cycles 1+s .. C+s: the recurrence, self.steps digits per cycle
        r_cur, q_cur, x_cur = R, Q, X
        for k in range(self.steps):
            r_cur, q_cur, x_cur = self._digit(m, k, r_sqrt, r_cur, q_cur, x_cur, D, D3)
        with m.If(~self.i_valid & active & (cnt >= 1 + s) & (cnt <= self.cycles + s)):
            m.d.sync += [R.eq(r_cur), Q.eq(q_cur), X.eq(x_cur)]

        # ---- cycles C+s+1 .. C+s+1+K: normalise, round (free-running registers: the recurrence
        # registers hold still once it is done), register the result
        top = Q[qw - 1]
        sig = Signal(qw)
        exp = Signal(es)
        m.d.comb += [sig.eq(Mux(top, Q, Q << 1)), exp.eq(Mux(top, r_exp, r_exp - 1))]
        pipe = Pipeline(m, "FPDivSqrt", self.round_cuts + 2, ROUND_CUTS)
        bits, flags = round_pack(m, fmt, r_sign, exp, sig, R != 0, r_rm, r_ftz, "rnd", pipe)
        pipe.finish()
        with m.If(~self.i_valid & active & (cnt == self.cycles + s + 1 + self.round_cuts)):
            m.d.sync += [res_bits.eq(Mux(r_special, r_spb, bits)), res_flags.eq(Mux(r_special, r_spf, flags))]

        m.d.comb += [
            self.o_busy.eq(active),
            self.o_valid.eq(active & (cnt == L - 1)),
            self.o_result.eq(res_bits),
            self.o_flags.eq(res_flags),
        ]
        return m
