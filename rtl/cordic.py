"""The RAP CORDIC unit: sin, cos, sincos and atan2, fully pipelined (one operation per cycle).

``Cordic(fmt)`` is bit-exact with the golden model ``golden.cordic`` (the algorithm, error bounds
and flags are described there and in ``docs/cordic.md``).  Pipeline (one register after each):

====  =========================================================================================
A     unpack and classify both operands, 2/pi window offset
B     2/pi window (a shifted constant), normalise atan2 operands (subnormals), IEEE/C99 special
      results (from A's registered classes)
C     significand x window (partial products of at most PP_BITS window bits: 6 in binary32, 11 in
      binary64); atan2 exponent difference and tiny test
D     sum of the partial products = |x| 2/pi mod 4 (rows of non-overlapping products, carry-save
      compressed to two, one add); align atan2 operands (split in two -- compression and the low
      bits' carry, then the high bits' add -- when the latency leaves a second cycle for it)
E     quadrant and reduced argument t; tiny-r test and leading-zero count of |t|
F     normalise t; choose the datapath mode and x0, y0, z0
C1..  N/IPC CORDIC stages, IPC iterations each (constant shifts, per-mode angle table; IPC = 1
      when the latency holds the N stages and the P1 split, else 2: :func:`iterations_per_stage`)
P1    select magnitudes per quadrant/op, exponent constants (subnormal test bound, subnormal shift,
      exponent field base: from the exponent alone), leading-zero count, subnormal test
      (split in two -- magnitudes and constants, then the bit length -- when the latency leaves a
      cycle for it)
P2    normalise, sticky, tininess; beside it the subnormal shift; exponent fields
P3    round to nearest even, pack, flush (fast mode), special-case override
====  =========================================================================================

followed by plain delay registers up to ``rtl.isa.latency("cordic", fmt.name)`` (i_valid in cycle
t gives o_valid in cycle t+L-1).  Ports: ``i_op`` takes ``rtl.isa.XOp`` values SIN, COS, SINCOS,
ATAN2 (any other value behaves as SIN); ``i_a`` is the angle, or y for ATAN2; ``i_b`` is x for
ATAN2; ``o_result`` is sin / cos / atan2; ``o_result2`` is the cosine (meaningful for SINCOS;
for SIN it is also cos(i_a), for ATAN2 undefined); ``o_flags`` as ``rtl.isa.Flag``.  The rounding
mode is ignored (results are faithfully rounded).
"""

import operator
from functools import reduce

from amaranth.hdl import Array, Cat, Const, Module, Mux, Signal, signed
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

from rtl import cordic_params as g
from rtl import isa

__all__ = ["Cordic", "IPC_CHOICES", "core_registers", "iterations_per_stage", "min_latency"]

# CORDIC iterations per pipeline stage of the fully pipelined unit, fewest first: a build takes the
# first whose minimum latency (:func:`min_latency`) it reaches (one 55-bit iteration per stage in
# binary32 from latency 54: 111.6 MHz whole unit; two chained iterations per stage held it to
# 96.9-98.3 MHz, docs/fpga.md)
IPC_CHOICES = (1, 2)
# window bits per partial product of stage C, one MULT18X18D wide: alone on an LFE5U-85F-8 a
# 24 x 18 product meets 141 MHz, 24 x 26 111 MHz, 24 x 52 87 MHz (docs/fpga.md, CORDIC)
PP_BITS = 18
ESC = signed(16)   # the exponents inside the unit
# the operation's metadata that rides along every stage
_KEEP = ("valid", "is_at", "is_cos", "is_sc2", "ftz", "special", "sp_r1", "sp_r2", "sp_f1", "sa", "sx")


def _bitlen(m, v, name="bl"):
    """Bit length of the unsigned value v (0 for 0): a log-depth tree of muxes."""
    n = len(v)
    out = Signal(range(n + 1), name=name)
    if n == 1:
        m.d.comb += out.eq(v[0])
        return out
    half = 1 << ((n - 1).bit_length() - 1)       # largest power of two < n
    lo, hi = v[:half], v[half:]
    blo = _bitlen(m, lo, name + "l")
    bhi = _bitlen(m, hi, name + "h")
    m.d.comb += out.eq(Mux(hi != 0, bhi + half, blo))
    return out


def _sra(v, k):
    """``v >> k`` (arithmetic) for a constant ``k``, written as a logical shift and a mask of sign
    bits: the same wires after synthesis, and a shift and a select in Verilator (Amaranth writes a
    signed shift as a concatenation of sign-bit copies, which Verilator evaluates bit by bit)."""
    w = len(v)
    if k == 0:
        return v
    if k >= w:
        return Mux(v[w - 1], Const(-1, signed(w)), Const(0, signed(w)))
    top = ((1 << k) - 1) << (w - k)
    return ((v.as_unsigned() >> k) | Mux(v[w - 1], top, 0)).as_signed()


def core_registers(n, step):
    """The datapath minimum's registers (L - 1): A-F, ``n / step`` iteration stages, P1, P2."""
    return 6 + n // step + 2


def min_latency(n, ipc):
    """The smallest latency of the plan of ``ipc`` iterations per stage (of ``n``): its
    :func:`core_registers` + 1, and below the most iterations per stage the P1 split too (P1
    unsplit is the slower path: 80.6 MHz in the one-group probe at latency 53, 106.3 MHz split at
    54, against 96.9-98.3 MHz for the whole unit at two iterations per stage; docs/fpga.md)."""
    return core_registers(n, ipc) + 1 + (ipc != IPC_CHOICES[-1])


def iterations_per_stage(fmt, latency, interval=1):
    """Iterations per cycle of each CORDIC stage at ``latency`` and issue ``interval``: folded
    (``interval`` > 1), ``fold_step``; fully pipelined, the first of :data:`IPC_CHOICES` that
    divides N and whose :func:`min_latency` ``latency`` reaches (the last if none: the latency is
    then below every minimum, which :class:`Cordic` refuses)."""
    P = g.params(fmt)
    if interval > 1:
        return P.fold_step
    fits = [k for k in IPC_CHOICES if P.N % k == 0 and latency >= min_latency(P.N, k)]
    return fits[0] if fits else IPC_CHOICES[-1]


class Cordic(wiring.Component):
    def __init__(self, fmt=isa.BINARY32):
        if isinstance(fmt, str):
            fmt = isa.FORMATS[fmt]
        self.fmt = fmt
        self.P = g.params(fmt)
        self.latency = isa.latency("cordic", fmt.name)
        # folding: each physical CORDIC stage runs ``interval`` groups of ``step`` iterations of
        # one operation, a group per cycle
        self.interval = isa.issue_interval("cordic", fmt.name)
        self.step = iterations_per_stage(fmt, self.latency, self.interval)
        groups = self.P.N // self.step
        self.core_regs = core_registers(self.P.N, self.step)
        if groups % self.interval:
            self._MustUse__silence = True
            raise ValueError(f"cordic issue interval {self.interval} must divide the {groups} iteration "
                             f"groups of {fmt.name}")
        self.stages = groups // self.interval
        # a latency beyond the minimum first splits P1 (magnitudes | bit length), its critical path
        # ... then stage D (the reduction's compression | its final add)
        self.split_p1 = self.latency - 1 > self.core_regs
        self.split_d = self.latency - 1 > self.core_regs + 1
        if self.P.N % self.step or self.latency - 1 < self.core_regs:
            self._MustUse__silence = True      # never elaborated: no "unused elaboratable" warning
        if self.P.N % self.step:
            raise ValueError("CORDIC iteration count must be a multiple of IPC")
        if self.latency - 1 < self.core_regs:
            raise ValueError(f"cordic latency {self.latency} below the minimum {self.core_regs + 1} "
                             f"for {fmt.name}")
        w = fmt.width
        super().__init__({
            "i_valid": In(1),
            "i_op": In(3),
            "i_a": In(w),
            "i_b": In(w),
            "i_ftz": In(1),
            "o_valid": Out(1),
            "o_result": Out(w),
            "o_result2": Out(w),
            "o_flags": Out(5),
        })

    # ----------------------------------------------------------------------------------------
    def _angle(self, md, k):
        """Iteration ``k``'s angle constant in mode ``md``."""
        P, W = self.P, self.P.W
        return Mux(md[1], Const(P.ATAN_L[k], signed(W)),
                   Mux(md[0], Const(P.ATAN_R[k], signed(W)), Const(P.ATAN_Q[k], signed(W))))

    def _rotate(self, m, cur, md, ks, ph, ang=None):
        """One CORDIC iteration on ``cur`` = (x, y, z) in mode ``md``.  Unfolded (``ph`` None) it
        is iteration ``ks[0]``; in a folded stage it is iteration ``ks[c]`` in phase ``c``, its
        shifted operands an AND-OR of the phases' constant ones (``ph``: copies of the stage's
        registered one-hot phase, for the shifts of x and y, each driving half the fan-out) and its
        angle ``ang``, registered by :meth:`_folded`.  The shifts are arithmetic (``_sra``)."""
        W = self.P.W
        vec, circ = md[0], ~md[1]

        def pick(terms, n):
            if ph is None:
                return terms[0]
            out = Mux(ph[n][0], terms[0], 0)
            for c in range(1, len(terms)):
                out = out | Mux(ph[n][c], terms[c], 0)
            return out

        x, y, z = cur
        neg = Signal(name=f"cd{self._ngroup}_neg")
        self._ngroup += 1
        m.d.comb += neg.eq(Mux(vec, ~y[W - 1], z[W - 1]))
        xs = pick([_sra(x, k) for k in ks], 0)
        ys = Mux(circ, pick([_sra(y, k) for k in ks], 1), 0)
        if ang is None:
            ang = self._angle(md, ks[0])
        # both candidates, then the select: neg arrives while the adders run (one adder per
        # coordinate, the subtrahend inverted by neg, is half the area, but puts neg and its
        # fan-out before the carry chains: 90.3 MHz in the one-group probe, docs/fpga.md)
        return (Mux(neg, x + ys, x - ys)[:W].as_signed(), Mux(neg, y - xs, y + xs)[:W].as_signed(),
                Mux(neg, z + ang, z - ang)[:W].as_signed())

    def _named(self, m, i, **values):
        """A folded stage's iteration results as signals: an expression with a multiplexed shift
        in it would otherwise be copied into every shift of the next iteration (the binary64
        CORDIC's RTLIL grew to 23 MB); the same logic, named once."""
        out = []
        for k, v in values.items():
            sig = Signal(signed(self.P.W), name=f"cd{self._ngroup}_{k}{i}")
            m.d.comb += sig.eq(v)
            out.append(sig)
        return out

    def _iterations(self, m, d, meta):
        """Stage F's register ``d`` (unregistered values) and the N CORDIC iterations.  Fully
        pipelined (``interval`` = 1): ``self.step`` (IPC) per cycle, one stage per IPC.  Folded: ``self.stages``
        physical stages that each run ``interval`` cycles of ``self.step`` iterations of one
        operation (``rtl.cordic_params``: ``fold_step``), so an operation spends N / step cycles in
        them and a new one may enter every ``interval`` cycles."""
        if self.interval == 1:
            s = self._stage(d)
            st = self.step
            for g0 in range(self.P.N // st):
                cur = (s["x"], s["y"], s["z"])
                for i in range(st):
                    cur = self._rotate(m, cur, s["mode"], [g0 * st + i], None)
                s = self._stage(dict({k: s[k] for k in meta}, x=cur[0], y=cur[1], z=cur[2]))
            return s
        return self._folded(m, d, meta)

    def _folded(self, m, d, meta):
        """The folded stages.  Stage j's registers (``f<j>_...``; stage 0's are stage F's) hold the
        operand of its current phase: they load the previous stage's last result (stage F's values
        for stage 0) with the token, and their own result in the phases before the last, so an
        iteration reads its own registers only (no select before the shifts).  The last stage's
        result goes to the registers ``f<stages>_...`` that P1 reads."""
        R, st = self.interval, self.step
        self._nreg += 1 + self.P.N // st           # stage F, then N/step cycles in the stages
        load, src, sh = d["valid"], d, (*meta, "x", "y", "z")
        for j in range(self.stages + 1):
            regs = {k: Signal(d[k].shape(), name=f"f{j}_{k}", reset_less=True) for k in sh if k != "valid"}
            # the phases: a one-hot token, in three copies (the shifts of x and y in _rotate, the
            # next angle below)
            ph = [[Signal(name=f"f{j}_ph{n}_{c}") for c in range(R)] for n in range(3)]
            m.d.sync += [p[0].eq(load) for p in ph]
            with m.If(load):
                m.d.sync += [regs[k].eq(src[k]) for k in regs]
            if j == self.stages:
                return dict(regs, valid=ph[0][0])
            m.d.sync += [p[c].eq(p[c - 1]) for p in ph for c in range(1, R)]
            ph = tuple(ph)
            cur = tuple(regs[k] for k in "xyz")
            for i in range(st):
                ks = [(j * R + c) * st + i for c in range(R)]
                ang = self._next_angle(m, f"f{j}_ang{i}", load, src["mode"], regs["mode"], ks, ph[2])
                cur = self._named(m, i, **dict(zip("xyz", self._rotate(m, cur, regs["mode"], ks, ph, ang))))
            with m.If(~load & ~ph[0][R - 1]):
                m.d.sync += [regs[k].eq(v) for k, v in zip("xyz", cur)]
            load, src = ph[0][R - 1], dict(regs, x=cur[0], y=cur[1], z=cur[2])

    def _next_angle(self, m, name, load, src_mode, mode, ks, ph):
        """A folded stage's angle register: the constant of the phase after this cycle's (phase 0
        in the loaded mode with ``load``, else phase c + 1 after phase c), so no phase select
        stands before z's carry chain (the select of 11 constants by the phase was binary64's
        critical path, 78.77 MHz: docs/fpga.md)."""
        ang = Signal(signed(self.P.W), name=name, reset_less=True)
        nxt = Mux(ph[0], self._angle(mode, ks[1]), 0) if len(ks) > 1 else 0
        for c in range(1, len(ks) - 1):
            nxt = nxt | Mux(ph[c], self._angle(mode, ks[c + 1]), 0)
        m.d.sync += ang.eq(Mux(load, self._angle(src_mode, ks[0]), nxt))
        return ang

    # ---- pipeline helpers ----------------------------------------------------------------------
    def _stage(self, d):
        """Register every entry of the dict d (one pipeline register, ``p<k>_<name>``).  Only
        ``valid`` is reset: the data registers need no reset (nothing reads them without
        ``valid``), which spares their reset logic in the FPGA and in the Verilator model."""
        self._nreg += 1
        out = {}
        for k, v in d.items():
            s = Signal(v.shape(), name=f"p{self._nreg}_{k}", reset_less=k != "valid")
            self._m.d.sync += s.eq(v)
            out[k] = s
        return out

    @staticmethod
    def _keep(s):
        """The operation's metadata that rides along every stage (op, specials, signs)."""
        return {k: s[k] for k in _KEEP}

    def _unpack(self, v):
        fmt = self.fmt
        w, eb, fb = fmt.width, fmt.exp_bits, fmt.frac_bits
        s, e, f = v[w - 1], v[fb:fb + eb], v[:fb]
        is_max = e == (1 << eb) - 1
        nan = is_max & (f != 0)
        snan = nan & ~f[fb - 1]
        inf = is_max & (f == 0)
        sub = (e == 0) & (f != 0) & ~self.i_ftz
        zero = (e == 0) & ~sub
        return s, e, f, nan, snan, inf, zero, sub

    # ---- A: unpack, classify, specials, 2/pi window offset ---------------------------------------
    def _sincos_specials(self, m, ua):
        """IEEE/C99 results of sin and cos for NaN, infinity, zero and tiny x."""
        P, w, NX, UF, NV = self.P, self.fmt.width, g.NX, g.UF, g.NV
        sa, ea, fa, a_nan, a_snan, a_inf, a_zero, a_sub = ua
        qnan, one = self.fmt.default_nan, P.ONE
        tiny_x = ea < (P.bias - P.T)
        sc_sp = Signal(name="sc_special")
        s_bits, s_fl, c_bits, c_fl = (Signal(w, name="sp_sin"), Signal(5, name="sp_sinf"),
                                      Signal(w, name="sp_cos"), Signal(5, name="sp_cosf"))
        with m.If(a_nan):
            m.d.comb += [sc_sp.eq(1), s_bits.eq(qnan), c_bits.eq(qnan),
                         s_fl.eq(Mux(a_snan, NV, 0)), c_fl.eq(Mux(a_snan, NV, 0))]
        with m.Elif(a_inf):
            m.d.comb += [sc_sp.eq(1), s_bits.eq(qnan), c_bits.eq(qnan), s_fl.eq(NV), c_fl.eq(NV)]
        with m.Elif(a_zero):
            m.d.comb += [sc_sp.eq(1), s_bits.eq(Cat(Const(0, w - 1), sa)), c_bits.eq(one)]
        with m.Elif(tiny_x):
            m.d.comb += [sc_sp.eq(1), s_bits.eq(Cat(fa, ea, sa)), c_bits.eq(one),
                         s_fl.eq(Mux(a_sub, NX | UF, NX)), c_fl.eq(NX)]
        return sc_sp, s_bits, s_fl, c_bits, c_fl

    def _atan2_specials(self, m, ua, ub):
        """IEEE/C99 results of atan2 for NaN, zero and infinite operands."""
        P, w, NX, NV = self.P, self.fmt.width, g.NX, g.NV
        sy, _, _, a_nan, a_snan, a_inf, a_zero, _ = ua
        sx, _, _, b_nan, b_snan, b_inf, b_zero, _ = ub
        qnan = self.fmt.default_nan
        at_sp = Signal(name="at_special")
        at_bits, at_fl = Signal(w, name="sp_at"), Signal(5, name="sp_atf")
        ysign = Cat(Const(0, w - 1), sy)
        with m.If(a_nan | b_nan):
            m.d.comb += [at_sp.eq(1), at_bits.eq(qnan), at_fl.eq(Mux(a_snan | b_snan, NV, 0))]
        with m.Elif(a_zero):
            m.d.comb += [at_sp.eq(1), at_bits.eq(Mux(sx, ysign | P.K_PI, ysign)), at_fl.eq(Mux(sx, NX, 0))]
        with m.Elif(a_inf):
            m.d.comb += [at_sp.eq(1), at_fl.eq(NX),
                         at_bits.eq(ysign | Mux(b_inf, Mux(sx, P.K_3PIO4, P.K_PIO4), P.K_PIO2))]
        with m.Elif(b_zero):
            m.d.comb += [at_sp.eq(1), at_bits.eq(ysign | P.K_PIO2), at_fl.eq(NX)]
        with m.Elif(b_inf):
            m.d.comb += [at_sp.eq(1), at_bits.eq(Mux(sx, ysign | P.K_PI, ysign)), at_fl.eq(Mux(sx, NX, 0))]
        return at_sp, at_bits, at_fl

    _CLASS = ("nan", "snan", "inf", "zero")      # the operand classes stage A registers for B

    def _stage_a(self, m):
        fmt, P = self.fmt, self.P
        fb, p = fmt.frac_bits, fmt.precision
        ua, ub = self._unpack(self.i_a), self._unpack(self.i_b)
        sa, ea, fa, *_, a_sub = ua
        sb_, eb_, fb_, *_, b_sub = ub
        op = self.i_op
        is_at, is_cos, is_sc2 = op == isa.XOp.ATAN2, op == isa.XOp.COS, op == isa.XOp.SINCOS
        cls = {f"{t}_{c}": u[3 + i] for t, u in (("a", ua), ("b", ub)) for i, c in enumerate(self._CLASS)}
        # Payne-Hanek window offset lo = N2P - E - Ft - p - g, E = ea - bias - fb
        LOC = P.N2P + P.bias + fb - P.Ft - p - P.g
        lo = Signal((LOC + 1).bit_length(), name="lo")
        m.d.comb += lo.eq(LOC - ea)
        return self._stage(dict(valid=self.i_valid, is_at=is_at, is_cos=is_cos, is_sc2=is_sc2, ftz=self.i_ftz,
                                sa=sa, sx=sb_, lo=lo, M=Cat(fa, Const(1, 1)), **cls,
                                ea=ea, fa=fa, a_sub=a_sub, eb=eb_, fb=fb_, b_sub=b_sub))

    def _specials(self, m, s):
        """The special-case results (from stage A's registered operand classes): special, sp_r1,
        sp_r2, sp_f1."""
        ua, ub = ((s[sg], s[f"e{t}"], s[f"f{t}"], *(s[f"{t}_{c}"] for c in self._CLASS), s[f"{t}_sub"])
                  for t, sg in (("a", "sa"), ("b", "sx")))
        is_at, is_cos, is_sc2 = s["is_at"], s["is_cos"], s["is_sc2"]
        sc_sp, s_bits, s_fl, c_bits, c_fl = self._sincos_specials(m, ua)
        at_sp, at_bits, at_fl = self._atan2_specials(m, ua, ub)
        return dict(special=Mux(is_at, at_sp, sc_sp), sp_r1=Mux(is_at, at_bits, Mux(is_cos, c_bits, s_bits)),
                    sp_r2=c_bits, sp_f1=Mux(is_at, at_fl, Mux(is_cos, c_fl, Mux(is_sc2, s_fl | c_fl, s_fl))))

    # ---- B: 2/pi window, normalise atan2 operands ----------------------------------------------
    def _normalise_operand(self, m, e, f, sub):
        P, p = self.P, self.fmt.precision
        bl = _bitlen(m, f)
        sh = Signal(range(p + 1), name="nsh")
        m.d.comb += sh.eq(p - bl)
        mant = Signal(p, name="nm")
        eu = Signal(ESC, name="neu")
        with m.If(sub):
            m.d.comb += [mant.eq(f << sh), eu.eq(P.emin - sh)]
        with m.Else():
            m.d.comb += [mant.eq(Cat(f, Const(1, 1))), eu.eq(e - P.bias)]
        return eu, mant

    def _stage_b(self, m, s):
        P = self.P
        C2P = Const(P.C2P, P.N2P + P.Lw + 1)
        win = Signal(P.Lw, name="win")
        m.d.comb += win.eq((C2P >> s["lo"])[:P.Lw])
        ey, my = self._normalise_operand(m, s["ea"], s["fa"], s["a_sub"])
        ex, mx = self._normalise_operand(m, s["eb"], s["fb"], s["b_sub"])
        return self._stage(dict(self._keep(dict(s, **self._specials(m, s))), M=s["M"], win=win, ey=ey, my=my,
                                ex=ex, mx=mx))

    # ---- C: partial products of the reduction; atan2 exponent difference ----------------------
    def _window_parts(self):
        """(low bit, high bit) of each slice of the 2/pi window that stage C multiplies by the
        significand: the fewest slices of at most :data:`PP_BITS` bits, of equal size."""
        lw = self.P.Lw
        n = -(-lw // PP_BITS)
        size = -(-lw // n)
        return [(lo, min(lo + size, lw)) for lo in range(0, lw, size)]

    def _stage_c(self, m, s):
        P, W = self.P, self.P.W
        pps = {f"pp{k}": s["M"] * s["win"][lo:hi] for k, (lo, hi) in enumerate(self._window_parts())}
        d = Signal(ESC, name="d")
        m.d.comb += d.eq(s["ey"] - s["ex"])
        tiny_at = ~s["sx"] & (d <= -(P.T + 1))
        emax = Mux(s["ey"] > s["ex"], s["ey"], s["ex"])

        def clamp_sh(diff):
            r = Signal(range(W + 1), name="ash")
            m.d.comb += r.eq(Mux(diff > W, W, diff))
            return r

        shx = clamp_sh(emax - s["ex"])
        shy = clamp_sh(emax - s["ey"])
        return self._stage(dict(self._keep(s), **pps, d=d, tiny_at=tiny_at, shx=shx, shy=shy,
                                mx=s["mx"], my=s["my"]))

    # ---- D: reduction sum |x| 2/pi mod 4; align atan2 operands --------------------------------
    def _rows(self, s):
        """Stage C's partial products as the fewest rows of products that do not overlap (a row is
        their concatenation, no logic): product k (p + slice bits at bit ``lo``) ends below
        product k + r's start when r slices cover p + slice bits -- 4 rows in binary64, 3 in
        binary32.  Each row is taken mod 2**Lw (the sum's bits above are the discarded multiples
        of 4)."""
        parts, lw = self._window_parts(), self.P.Lw
        size = parts[0][1] - parts[0][0]
        n = -(-(self.fmt.precision + size) // size)
        return [reduce(operator.or_, (s[f"pp{k}"] << parts[k][0] for k in range(r, len(parts), n)))[:lw]
                for r in range(n)]

    def _compress(self, m, rows):
        """Carry-save 3:2 compressors (one LUT level each) from the rows down to two vectors of Lw
        bits with the same sum mod 2**Lw."""
        lw = self.P.Lw
        while len(rows) > 2:
            a, b, c, *rest = rows
            sv, cv = Signal(lw, name=f"csa{len(rows)}_s"), Signal(lw, name=f"csa{len(rows)}_c")
            m.d.comb += [sv.eq(a ^ b ^ c), cv.eq(((a & b) | (a & c) | (b & c)) << 1)]
            rows = [*rest, sv, cv]
        return rows

    def _stage_d(self, m, s):
        """D1: the rows compressed to two vectors, the carry out of their low p+g bits (one
        (p+g)-bit adder); D2: X = their high Ft+2 bits summed with that carry (one adder).  With a
        cycle to spare (``split_d``) the two halves are registered apart."""
        P, W, p = self.P, self.P.W, self.fmt.precision
        lo = p + P.g
        a, b = self._compress(m, self._rows(s))
        cin = Signal(name="red_cin")
        m.d.comb += cin.eq((a[:lo] + b[:lo])[lo])
        sh_in = P.F - p + 1
        ax0 = Signal(W, name="ax0")
        ay0 = Signal(W, name="ay0")
        with m.If(s["tiny_at"]):
            m.d.comb += [ax0.eq(s["mx"] << sh_in), ay0.eq(s["my"] << sh_in)]
        with m.Else():
            m.d.comb += [ax0.eq((s["mx"] << (sh_in - 1)) >> s["shx"]),
                         ay0.eq((s["my"] << (sh_in - 1)) >> s["shy"])]
        s = dict(self._keep(s), xa=a[lo:], xb=b[lo:], cin=cin, d=s["d"], tiny_at=s["tiny_at"], ax0=ax0, ay0=ay0)
        if self.split_d:
            s = self._stage(s)
        # the carry in as the carry out of a low bit: (1 + cin) carries exactly when cin is set,
        # so the sum is one adder
        X = Signal(P.Ft + 2, name="X")
        m.d.comb += X.eq((Cat(Const(1, 1), s["xa"]) + Cat(s["cin"], s["xb"]))[1:])
        return self._stage(dict(self._keep(s), X=X, d=s["d"], tiny_at=s["tiny_at"], ax0=s["ax0"], ay0=s["ay0"]))

    # ---- E: quadrant, reduced argument t, tiny-r test, leading zeros of |t| --------------------
    def _stage_e(self, m, s):
        P, Ft = self.P, self.P.Ft
        L = s["X"][:Ft]
        qi = s["X"][Ft:Ft + 2]
        neg_t = L[Ft - 1]
        tmag = Signal(Ft, name="tmag")
        q = Signal(2, name="q")
        m.d.comb += [tmag.eq(Mux(neg_t, (1 << Ft) - L, L)), q.eq(Mux(neg_t, qi + 1, qi))]
        tiny_r = tmag < (1 << (Ft - P.T - 1))
        # the shift is used only when tiny_r (F), where |t| has Ft-T-1 bits: their bit length, of
        # the low bits' own (shorter) negation, keeps the count off the full-width negation
        lw = Ft - P.T - 1
        tlow = Signal(lw, name="tlow")
        m.d.comb += tlow.eq(Mux(neg_t, -L[:lw], L[:lw]))
        tsh = Signal(range(Ft + 2), name="tsh")
        m.d.comb += tsh.eq(Ft + 1 - _bitlen(m, tlow))
        return self._stage(dict(self._keep(s), q=q, neg_t=neg_t, tmag=tmag, tiny_r=tiny_r, tsh=tsh, d=s["d"],
                                tiny_at=s["tiny_at"], ax0=s["ax0"], ay0=s["ay0"]))

    # ---- F: datapath mode and initial vector (x0, y0, z0) --------------------------------------
    def _stage_f(self, m, s):
        """Returns the stage and the names of the metadata the CORDIC stages carry along."""
        P, W, F, Ft = self.P, self.P.W, self.P.F, self.P.Ft
        tnorm = Signal(Ft + 1, name="tnorm")
        m.d.comb += tnorm.eq(s["tmag"] << s["tsh"])
        mode = Signal(2, name="mode")
        x0 = Signal(signed(W), name="x0")
        y0 = Signal(signed(W), name="y0")
        z0 = Signal(signed(W), name="z0")
        with m.If(s["is_at"]):
            m.d.comb += [mode.eq(Mux(s["tiny_at"], g.MODE_AT_TINY, g.MODE_AT)),
                         x0.eq(s["ax0"]), y0.eq(s["ay0"]), z0.eq(0)]
        with m.Elif(s["tiny_r"]):
            m.d.comb += [mode.eq(g.MODE_SC_TINY), x0.eq(P.PIO2F), y0.eq(0), z0.eq(tnorm >> (Ft - F))]
        with m.Else():
            m.d.comb += [mode.eq(g.MODE_SC), x0.eq(P.KF), y0.eq(0), z0.eq(s["tmag"] >> (Ft - F))]
        meta = dict(self._keep(s), q=s["q"], neg_t=s["neg_t"], tsh=Mux(s["tiny_r"], s["tsh"], 0), d=s["d"],
                    mode=mode)
        return dict(meta, x=x0, y=y0, z=z0), list(meta)     # registered by _iterations

    # ---- P1: magnitudes, exponents and signs per quadrant and op; bit lengths ------------------
    def _absw(self, m, v):
        r = Signal(self.P.W, name="absv")
        m.d.comb += r.eq(Mux(v[self.P.W - 1], -v, v))
        return r

    def _sincos_results(self, m, s):
        """(magnitude, exponent, sign) of sin and of cos from the final vector and the quadrant."""
        F = self.P.F
        sc_tiny = s["mode"] == g.MODE_SC_TINY
        smag = self._absw(m, s["y"])
        cmag = Signal(self.P.W, name="cmag")
        m.d.comb += cmag.eq(Mux(sc_tiny, 1 << F, self._absw(m, s["x"])))
        s_esc = Signal(ESC, name="s_esc")
        m.d.comb += s_esc.eq(-F - s["tsh"])
        c_esc = -F
        q, nt = s["q"], s["neg_t"]
        odd = q[0]
        sin_sign = s["sa"] ^ Mux(q == 0, nt, Mux(q == 1, 0, Mux(q == 2, ~nt, 1)))
        cos_sign = Mux(q == 0, 0, Mux(q == 1, ~nt, Mux(q == 2, 1, nt)))
        return ((Mux(odd, cmag, smag), Mux(odd, c_esc, s_esc), sin_sign),
                (Mux(odd, smag, cmag), Mux(odd, s_esc, c_esc), cos_sign))

    def _atan2_result(self, m, s):
        P, W, F = self.P, self.P.W, self.P.F
        at_tiny = s["mode"] == g.MODE_AT_TINY
        atv = Signal(signed(W + 1), name="atv")
        m.d.comb += atv.eq(Mux(~at_tiny & s["sx"], P.PIF - s["z"], s["z"]))
        at_mag = Signal(W, name="at_mag")
        m.d.comb += at_mag.eq(Mux(atv[W], -atv, atv))
        at_e = Signal(ESC, name="at_e")
        m.d.comb += at_e.eq(Mux(at_tiny, -F + s["d"], -F))
        return at_mag, at_e

    def _exp_consts(self, esc):
        """From the magnitude's exponent ``esc`` alone (before the bit length ``bl``; the result's
        exponent is ``e = esc + bl - 1``): ``k`` = ``emin + 1 - esc`` clamped to the 0..W+1 that
        ``bl`` can reach (``e < emin`` is ``bl < k``); ``dc`` = ``emin - 1 - esc`` clamped to
        0..W+p, the right shift of ``mag << p`` that puts the round bit of every subnormal result
        (weight 2**(emin-p), whatever ``bl``) at bit 1; ``eb`` = ``(esc + bias - 2 + W) mod
        2**exp_bits``, the exponent field less ``lz`` (P2's :meth:`_exponent_fields`)."""
        P, p, W = self.P, self.fmt.precision, self.P.W

        def clamp(v, hi):
            return Mux(v < 0, 0, Mux(v > hi, hi, v))[:hi.bit_length()]

        return (clamp(P.emin + 1 - esc, W + 1), clamp(P.emin - 1 - esc, W + p),
                (esc + (P.bias - 2 + W))[:self.fmt.exp_bits])

    def _stage_p1(self, m, s):
        W = self.P.W
        (sin_mag, sin_e, sin_sign), (cos_mag, cos_e, cos_sign) = self._sincos_results(m, s)
        at_mag, at_e = self._atan2_result(m, s)
        r1_mag = Mux(s["is_at"], at_mag, Mux(s["is_cos"], cos_mag, sin_mag))
        r1_e = Signal(ESC, name="r1_esc")
        m.d.comb += r1_e.eq(Mux(s["is_at"], at_e, Mux(s["is_cos"], cos_e, sin_e)))
        r1_s = Mux(s["is_at"], s["sa"], Mux(s["is_cos"], cos_sign, sin_sign))
        keep = self._keep(s)
        sel = (("r1", r1_mag, r1_s, *self._exp_consts(r1_e)),
               ("r2", cos_mag, cos_sign, *self._exp_consts(cos_e)))
        names = ("mag", "s", "k", "dc", "eb")
        if self.split_p1:
            s = self._stage(dict(keep, **{f"{t}_{k}": v for t, *vals in sel for k, v in zip(names, vals)}))
            keep = self._keep(s)
            sel = tuple((t, *(s[f"{t}_{k}"] for k in names)) for t in ("r1", "r2"))
        post = {}
        for tag, mag, sg, k, dc, eb in sel:
            # after the bit length only a subtraction from W and a comparison with a 7-bit k
            bl = _bitlen(m, mag)
            lz = Signal(range(W + 1), name=f"{tag}_lz")
            m.d.comb += lz.eq(W - bl)
            post.update({f"{tag}_mag": mag, f"{tag}_lz": lz, f"{tag}_sub": bl < k, f"{tag}_dc": dc,
                         f"{tag}_eb": eb, f"{tag}_s": sg, f"{tag}_z": mag == 0})
        return self._stage(dict(keep, **post))

    # ---- P2: normalise, sticky, tininess, subnormal shift --------------------------------------
    def _subnormal(self, m, mag, dc, tag):
        """A subnormal result's significand and round bit (p + 1 bits), sticky and tininess:
        ``mag << p`` shifted right by ``dc`` (bit 0 then is the bit below the round bit), the bits
        below by a thermometer mask.  Tiny unless e = emin - 1 and it rounds up to 2**emin: the
        p bits above bit 0 all ones and bit 0 set."""
        p, W = self.fmt.precision, self.P.W
        wide = Cat(Const(0, p), mag)
        v = Signal(p + 2, name=f"{tag}_sv")
        m.d.comb += v.eq(wide >> dc)
        lost = Signal(W + p, name=f"{tag}_lost")
        m.d.comb += lost.eq(wide & Cat(*(dc > i for i in range(W + p))))
        return v[1:], v[0] | (lost != 0), ~(v[1:p + 1].all() & v[0]), v[2:p + 1].all()

    def _stage_p2(self, m, s):
        W, p = self.P.W, self.fmt.precision
        post = {}
        for tag in ("r1", "r2"):
            norm = Signal(W, name=f"{tag}_norm")
            m.d.comb += norm.eq(s[f"{tag}_mag"] << s[f"{tag}_lz"])
            sub = s[f"{tag}_sub"]                        # from P1: e < emin
            sm, sst, stiny, sfo = self._subnormal(m, s[f"{tag}_mag"], s[f"{tag}_dc"], tag)
            m2 = Signal(p + 1, name=f"{tag}_m2")
            m.d.comb += m2.eq(Mux(sub, sm, norm[W - 1 - p:W]))
            # the fraction all ones: P3 learns the rounding's carry into the exponent field
            # from it and the round-up, beside the rounding add instead of after it
            fo = Mux(sub, sfo, norm[W - p:W - 1].all())
            fields, zeros = self._exponent_fields(m, s[f"{tag}_eb"], s[f"{tag}_lz"], tag)
            post.update({f"{tag}_m": m2, f"{tag}_st": Mux(sub, sst, norm[:W - 1 - p] != 0), f"{tag}_sub": sub,
                         f"{tag}_tiny": sub & stiny, f"{tag}_fo": fo, f"{tag}_ef": fields, f"{tag}_efz": zeros,
                         f"{tag}_s": s[f"{tag}_s"], f"{tag}_z": s[f"{tag}_z"]})
        return self._stage(dict(self._keep(s), **post))

    def _exponent_fields(self, m, eb, lz, tag):
        """The packed result's exponent field for each carry k = 0..3 the rounded significand
        (p+1 bits) brings above its fraction: (e + bias - 1 + k) mod 2**exp_bits = eb - lz + k
        (``eb`` from :meth:`_exp_consts`), and which of them are zero, so that P3 selects one
        instead of adding after the rounding."""
        fmt = self.fmt
        base = Signal(fmt.exp_bits, name=f"{tag}_efb")
        m.d.comb += base.eq(eb - lz)
        fields = [Signal(fmt.exp_bits, name=f"{tag}_ef{k}") for k in range(4)]
        m.d.comb += [f.eq(base + k) for k, f in enumerate(fields)]
        return Cat(*fields), Cat(*(f == 0 for f in fields))

    # ---- P3: round to nearest even, pack, flush (fast mode), special-case override -------------
    def _round_pack(self, m, s, tag):
        fmt, NX, UF = self.fmt, g.NX, g.UF
        w, fb, p, eb = fmt.width, fmt.frac_bits, fmt.precision, fmt.exp_bits
        m2 = s[f"{tag}_m"]
        mant = m2[1:]
        up = m2[0] & (s[f"{tag}_st"] | mant[0])
        mr = Signal(p + 1, name=f"{tag}_mr")
        m.d.comb += mr.eq(mant + up)
        # what the significand adds to the exponent field (mr[fb:]), from P2's fraction-all-ones
        carry = Signal(2, name=f"{tag}_cy")
        m.d.comb += carry.eq(mant[fb] + (up & s[f"{tag}_fo"]))
        field = Array(s[f"{tag}_ef"][eb * k:eb * (k + 1)] for k in range(4))[carry]
        bits = Signal(w - 1, name=f"{tag}_bits")       # the packed magnitude
        efield_zero = Signal(name=f"{tag}_ez")
        with m.If(s[f"{tag}_sub"]):
            m.d.comb += [bits.eq(Cat(mr[:fb], carry)), efield_zero.eq(carry == 0)]
        with m.Else():
            m.d.comb += [bits.eq(Cat(mr[:fb], field)), efield_zero.eq(s[f"{tag}_efz"].bit_select(carry, 1))]
        sbit = Cat(Const(0, w - 1), s[f"{tag}_s"])
        out = Signal(w, name=f"{tag}_out")
        fl = Signal(5, name=f"{tag}_fl")
        flush = s[f"{tag}_z"] | (s["ftz"] & efield_zero)
        with m.If(flush):
            m.d.comb += [out.eq(sbit), fl.eq(NX | UF)]
        with m.Else():
            m.d.comb += [out.eq(sbit | bits[:w - 1]), fl.eq(Mux(s[f"{tag}_tiny"], NX | UF, NX))]
        return out, fl

    def _stage_p3(self, m, s):
        """The results (not registered here): valid, r1, r2, flags."""
        res = {tag: self._round_pack(m, s, tag) for tag in ("r1", "r2")}
        o1 = Mux(s["special"], s["sp_r1"], res["r1"][0])
        o2 = Mux(s["special"], s["sp_r2"], res["r2"][0])
        of = Mux(s["special"], s["sp_f1"], Mux(s["is_sc2"], res["r1"][1] | res["r2"][1], res["r1"][1]))
        return dict(valid=s["valid"], r1=o1, r2=o2, fl=of)

    def elaborate(self, platform):
        m = Module()
        self._m, self._nreg, self._ngroup = m, 0, 0
        s = self._stage_a(m)
        for block in (self._stage_b, self._stage_c, self._stage_d, self._stage_e):
            s = block(m, s)
        s, meta = self._stage_f(m, s)
        s = self._iterations(m, s, meta)
        for block in (self._stage_p1, self._stage_p2, self._stage_p3):
            s = block(m, s)
        assert self._nreg == self.core_regs + self.split_p1 + self.split_d, (self._nreg, self.core_regs)
        for _ in range(self.latency - 1 - self._nreg):
            s = self._stage(s)
        m.d.comb += [self.o_valid.eq(s["valid"]), self.o_result.eq(s["r1"]), self.o_result2.eq(s["r2"]),
                     self.o_flags.eq(s["fl"])]
        return m
