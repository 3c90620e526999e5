"""Shared pieces of the IEEE-754 units: format checks, unpack/classify, leading-zero count,
shifters with sticky collection, and the rounding/packing stage parameterised by format.

Everything here builds combinational logic into a caller's ``Module``; the units decide where
the pipeline registers go (:func:`reg`).

Conventions used by all units:

* a *significand* ``sig`` of W bits is normalised when its top bit (bit W-1) is set; its value
  is ``sig / 2**(W-1) * 2**exp`` where ``exp`` is the unbiased exponent (a signed signal);
* ``sticky`` collects every bit of the exact result that lies below ``sig``.

:func:`round_pack` turns (sign, exp, sig, sticky) into the encoded result and the IEEE flags:
all four rounding modes, overflow to infinity or the largest finite number, gradual underflow
with tininess detected *after* rounding, and the fast (flush-to-zero) mode.
"""

from amaranth.hdl import Cat, Const, Mux, Signal, signed

from .. import isa

__all__ = ["check_format", "reg", "Unpacked", "unpack", "lzc", "shift_right_sticky", "normalise",
           "round_increment", "round_pack", "exp_shape", "FLAG_NX", "FLAG_UF", "FLAG_OF", "FLAG_DZ",
           "FLAG_NV", "RNE", "RTZ", "RDN", "RUP", "unit_ports", "op_width", "reject", "Pipeline"]

FLAG_NX = int(isa.Flag.NX)
FLAG_UF = int(isa.Flag.UF)
FLAG_OF = int(isa.Flag.OF)
FLAG_DZ = int(isa.Flag.DZ)
FLAG_NV = int(isa.Flag.NV)
RNE = int(isa.RoundingMode.RNE)
RTZ = int(isa.RoundingMode.RTZ)
RDN = int(isa.RoundingMode.RDN)
RUP = int(isa.RoundingMode.RUP)


def check_format(unit_name, fmt, unit=None):
    """Return the :class:`rtl.isa.Format` for ``fmt`` (a Format or a format name) or raise
    ``TypeError("<Unit>: fmt must be rtl.isa.BINARY32 or rtl.isa.BINARY64 (or 'binary32'/'binary64'),
    not ...")``.  ``unit`` (the component being constructed) is marked used when raising, so that
    the failed construction does not also warn about an unused elaboratable."""
    if isinstance(fmt, isa.Format) and fmt in isa.FORMATS.values():
        return isa.FORMATS[fmt.name]
    if isinstance(fmt, str) and fmt in isa.FORMATS:
        return isa.FORMATS[fmt]
    if unit is not None:
        unit._MustUse__silence = True
    raise TypeError(f"{unit_name}: fmt must be rtl.isa.BINARY32 or rtl.isa.BINARY64 "
                    f"(or 'binary32'/'binary64'), not {fmt!r}")


def reject(unit, exc):
    """Mark a component whose constructor fails as used (no extra "created but never used"
    warning) and return ``exc`` for raising."""
    unit._MustUse__silence = True
    return exc


def exp_shape(fmt):
    """Signed shape wide enough for every intermediate unbiased exponent of the units
    (products and quotients of subnormals included)."""
    return signed(fmt.exp_bits + 4)


def reg(m, value, name, domain="sync"):
    """A pipeline register: a new signal of ``value``'s shape, loaded every cycle."""
    if isinstance(value, int):
        raise TypeError("reg() needs an Amaranth value")
    r = Signal(value.shape(), name=name)
    m.d[domain] += r.eq(value)
    return r


class Pipeline:
    """Where a unit's pipeline registers go, from its latency in :mod:`rtl.isa`.

    A unit lists its *cut points* (places in its datapath where a register may sit) in
    ``priority`` order: the first ``latency - 2`` of them get a register (the output register is the
    other one; a latency beyond the cuts adds plain delay registers before the output).  The unit
    then calls :meth:`cut` at each cut point, in datapath order, with every value live there; an
    enabled cut returns registered copies (named ``s<k>_<name>``, k = the register stage), a
    disabled one returns the values unchanged.  ``stage`` counts the registers passed so far, and
    :meth:`delay` brings a value computed earlier to the current stage.
    """

    def __init__(self, m, unit_name, latency, priority):
        self.m = m
        extra = latency - 2
        if extra < 0:
            raise ValueError(f"{unit_name}: latency {latency} is below the minimum 2 (an output register)")
        self.enabled = frozenset(priority[:extra])
        self.tail = max(0, extra - len(priority))   # delay registers before the output register
        self.names = tuple(priority)
        self.stage = 0
        self._seen = set()

    def cut(self, name, **values):
        """Register ``values`` (keyword name -> Amaranth value) if cut ``name`` is enabled; return
        them in the given order (one value alone, not in a tuple)."""
        if name not in self.names:
            raise KeyError(f"unknown cut {name!r}")
        self._seen.add(name)
        if name in self.enabled:
            self.stage += 1
            out = tuple(reg(self.m, v, f"s{self.stage}_{k}") for k, v in values.items())
        else:
            out = tuple(values.values())
        return out[0] if len(out) == 1 else out

    def has(self, name):
        """Whether cut ``name`` gets a register (for a unit whose datapath differs with it); the
        unit must then place it with :meth:`cut` or not at all."""
        if name not in self.names:
            raise KeyError(f"unknown cut {name!r}")
        self._seen.add(name)
        return name in self.enabled

    def carry(self, name, live):
        """:meth:`cut` for a dict of live values: returns a dict with the same keys."""
        if len(live) == 1:
            return {k: self.cut(name, **live) for k in live}
        return dict(zip(live, self.cut(name, **live)))

    def fork(self):
        """A copy at the same stage for a parallel branch of the datapath (it passes the same cuts;
        the caller continues with either)."""
        other = Pipeline.__new__(Pipeline)
        other.__dict__.update(self.__dict__)     # the cut bookkeeping (``_seen``) is shared
        return other

    def delay(self, value, since, name):
        """``value``, computed at stage ``since``, delayed to the current stage."""
        for k in range(since + 1, self.stage + 1):
            value = reg(self.m, value, f"s{k}_{name}")
        return value

    def finish(self, **values):
        """The ``tail`` delay registers (when the latency exceeds the cuts) for the unit's outputs."""
        out = tuple(values.values())
        if not out:
            assert not self.tail
        for _ in range(self.tail):
            self.stage += 1
            out = tuple(reg(self.m, v, f"s{self.stage}_{k}") for k, v in zip(values, out))
        missing = set(self.names) - self._seen
        assert not missing, f"cuts never placed: {sorted(missing)}"
        return out[0] if len(out) == 1 else (out or None)


class Unpacked:
    """Fields and class of one operand (plain attributes holding Amaranth signals)."""

    def __init__(self, fmt, name):
        p = fmt.precision
        self.fmt = fmt
        self.sign = Signal(name=f"{name}_sign")
        self.efield = Signal(fmt.exp_bits, name=f"{name}_efield")
        self.frac = Signal(fmt.frac_bits, name=f"{name}_frac")
        self.zero = Signal(name=f"{name}_zero")       # +-0, or a subnormal flushed by ftz
        self.sub = Signal(name=f"{name}_sub")         # subnormal (and not flushed)
        self.inf = Signal(name=f"{name}_inf")
        self.nan = Signal(name=f"{name}_nan")
        self.snan = Signal(name=f"{name}_snan")
        self.sig = Signal(p, name=f"{name}_sig")      # significand with hidden bit; 0 when zero
        self.exp = Signal(exp_shape(fmt), name=f"{name}_exp")  # unbiased; emin for subnormals

    def signals(self):
        return (self.sign, self.efield, self.frac, self.zero, self.sub, self.inf, self.nan, self.snan,
                self.sig, self.exp)

    def registered(self, m, name):
        """A copy of this operand delayed by one pipeline register."""
        out = Unpacked(self.fmt, name)
        for a, b in zip(out.signals(), self.signals()):
            m.d.sync += a.eq(b)
        return out


def unpack(m, fmt, x, ftz, name):
    """Classify the ``fmt.width``-bit value ``x``.  With ``ftz`` high a subnormal is treated as a
    zero of the same sign (no flag)."""
    u = Unpacked(fmt, name)
    fb, eb = fmt.frac_bits, fmt.exp_bits
    emin = 1 - fmt.bias
    m.d.comb += [
        u.sign.eq(x[fmt.width - 1]),
        u.efield.eq(x[fb:fb + eb]),
        u.frac.eq(x[:fb]),
    ]
    e_zero = u.efield == 0
    e_ones = u.efield == (1 << eb) - 1
    f_zero = u.frac == 0
    sub = e_zero & ~f_zero
    m.d.comb += [
        u.zero.eq(e_zero & (f_zero | ftz)),
        u.sub.eq(sub & ~ftz),
        u.inf.eq(e_ones & f_zero),
        u.nan.eq(e_ones & ~f_zero),
        u.snan.eq(e_ones & ~f_zero & ~u.frac[fb - 1]),
        u.sig.eq(Mux(e_zero, Mux(ftz, 0, u.frac), Cat(u.frac, Const(1, 1)))),
        u.exp.eq(Mux(e_zero, emin, u.efield - fmt.bias)),
    ]
    return u


def _pow2(n):
    w = 1
    while w < n:
        w <<= 1
    return w


def lzc(m, value, name):
    """Leading-zero count of ``value`` (a balanced tree of 2:1 muxes).  The result is
    unspecified when ``value`` is zero."""
    w = len(value)
    pw = max(2, _pow2(w))
    padded = Cat(Const(0, pw - w), value) if pw > w else value

    def tree(v):
        # returns (all_zero, count) for a power-of-two width slice
        if len(v) == 2:
            return ~(v[0] | v[1]), ~v[1]
        h = len(v) // 2
        zl, cl = tree(v[:h])
        zh, ch = tree(v[h:])
        return zl & zh, Cat(Mux(zh, cl, ch), zh)

    _, count = tree(padded)
    out = Signal(range(pw), name=name)
    m.d.comb += out.eq(count)
    return out


def shift_right_sticky(m, value, amount, name):
    """``value >> amount`` (amount saturating at the width) and the OR of the bits shifted out."""
    w = len(value)
    amt = Signal(range(w + 2), name=f"{name}_amt")
    m.d.comb += amt.eq(Mux(amount > w + 1, w + 1, amount))
    ext = Signal(2 * w + 1, name=f"{name}_ext")
    m.d.comb += ext.eq(Cat(Const(0, w + 1), value) >> amt)
    out = Signal(w, name=name)
    sticky = Signal(name=f"{name}_sticky")
    m.d.comb += [out.eq(ext[w + 1:]), sticky.eq(ext[:w + 1].any())]
    return out, sticky


def normalise(m, sig, name, pipe=None):
    """Shift ``sig`` left so that its top bit is set; return (normalised sig, shift count).  With a
    :class:`Pipeline`, cut ``"lz"`` may sit between the count and the shift."""
    count = lzc(m, sig, f"{name}_lz")
    if pipe is not None:
        sig, count = pipe.cut("lz", sig=sig, count=count)
    out = Signal(len(sig), name=name)
    m.d.comb += out.eq((sig << count)[:len(sig)])
    return out, count


def round_increment(rm, sign, lsb, rnd, sticky):
    """Whether to add one unit in the last place, per IEEE rounding direction ``rm``."""
    return Mux(rm == RNE, rnd & (sticky | lsb),
               Mux(rm == RTZ, 0,
                   Mux(rm == RDN, sign & (rnd | sticky),
                       ~sign & (rnd | sticky))))


def round_pack(m, fmt, sign, exp, sig, sticky, rm, ftz, name, pipe=None):
    """Round the nonzero value ``(-1)**sign * sig/2**(W-1) * 2**exp`` (``sig`` normalised, W >= p+2,
    ``sticky`` = OR of all lower bits) to ``fmt`` under rounding direction ``rm``.

    Returns ``(bits, flags)`` signals: the encoded result and NX/UF/OF.  Tininess is detected after
    rounding (result rounded to p bits with an unbounded exponent below 2**emin).  In fast mode
    (``ftz``) a result that IEEE rounding delivers as a (nonzero) subnormal becomes a zero of the
    same sign with UF|NX; a tiny result that rounds to zero or up to the smallest normal is kept
    (as in :mod:`golden.softfloat`).

    With a :class:`Pipeline` three cuts may sit inside: ``"norm"`` after the exponent terms (the
    subnormal shift distance, the biased exponent, the overflow and tininess tests of ``exp``; a
    caller normalising ``sig`` just before passes the unregistered shift result), ``"round"`` after
    the subnormal (right) shift with sticky, ``"pack"`` after the rounding increment and the packing
    add.
    """
    p, eb = fmt.precision, fmt.exp_bits
    w = len(sig)
    assert w >= p + 2, (w, p)
    emin = 1 - fmt.bias
    emax = fmt.bias
    es = exp_shape(fmt)

    # exponent terms (they depend on ``exp`` alone, so they sit before the "norm" cut, beside the
    # normalising shift that produces ``sig``).  ``exp`` may be a pair (hi, lz) meaning hi - lz, the
    # exponent after a normalising shift by lz: then every term is one adder after lz (emin - hi and
    # hi - emin are formed beside the leading-zero count) and a comparison with a constant.
    hi, lz = exp if isinstance(exp, tuple) else (exp, Const(0, 1))
    dist = Signal(es, name=f"{name}_dist")         # emin - exp: the subnormal shift distance
    nb = Signal(es, name=f"{name}_nb")
    m.d.comb += [nb.eq(emin - hi), dist.eq(nb + lz)]
    braw = Signal(es, name=f"{name}_braw")          # exp - emin
    pb = Signal(es, name=f"{name}_pb")
    m.d.comb += [pb.eq(hi - emin), braw.eq(pb - lz)]
    amount = Signal(range(w + 2), name=f"{name}_damt")
    m.d.comb += amount.eq(Mux(dist <= 0, 0, Mux(dist > w + 1, w + 1, dist[:len(amount)])))
    base = Signal(eb, name=f"{name}_base")       # biased exponent - 1 for normals, 0 for subnormals
    m.d.comb += base.eq(Mux(dist <= 0, braw[:eb], 0))
    big = Signal(name=f"{name}_big")
    m.d.comb += big.eq(dist < emin - emax)       # exp > emax
    below = Signal(name=f"{name}_below")         # exp < emin - 1: tiny whatever the rounding
    m.d.comb += below.eq(dist > 1)
    edge = Signal(name=f"{name}_edge")           # exp == emin - 1: tiny unless rounding carries to emin
    m.d.comb += edge.eq(dist == 1)
    if pipe is not None:
        sig, sticky, amount, base, big, below, edge, sign, rm, ftz = pipe.cut(
            "norm", sig=sig, sticky=sticky, amount=amount, base=base, big=big, below=below, edge=edge,
            sign=sign, rm=rm, ftz=ftz)

    # only p+2 bits and a sticky bit matter from here on: the subnormal shift works on those
    keep = p + 2
    if w > keep:
        sticky = sig[:w - keep].any() | sticky
        sig = sig[w - keep:]
        w = keep

    # rounding at the normal position, for the tininess test only
    r_n = sig[w - p - 1]
    s_n = sig[:w - p - 1].any() | sticky
    inc_n = round_increment(rm, sign, sig[w - p], r_n, s_n)
    carry_n = sig[w - p:].all() & inc_n

    # denormalise (only when exp < emin)
    sig_d, lost = shift_right_sticky(m, sig, amount, f"{name}_den")
    tiny = Signal(name=f"{name}_tiny")
    m.d.comb += tiny.eq(below | (edge & ~carry_n))
    low = Signal(name=f"{name}_low")
    m.d.comb += low.eq(sig_d[:w - p - 1].any() | lost | sticky)
    if pipe is not None:
        sig_d, low, base, big, tiny, sign, rm, ftz = pipe.cut(
            "round", sig_d=sig_d, low=low, base=base, big=big, tiny=tiny, sign=sign, rm=rm, ftz=ftz)

    kept = sig_d[w - p:]
    rnd = sig_d[w - p - 1]
    inc = Signal(name=f"{name}_inc")
    m.d.comb += inc.eq(round_increment(rm, sign, kept[0], rnd, low))
    inexact = Signal(name=f"{name}_inexact")
    m.d.comb += inexact.eq(rnd | low)
    enc = Signal(eb + p - 1, name=f"{name}_enc")  # exponent field and fraction, after rounding
    m.d.comb += enc.eq(Cat(Const(0, p - 1), base) + kept + inc)
    if pipe is not None:
        enc, inexact, big, tiny, sign, rm, ftz = pipe.cut(
            "pack", enc=enc, inexact=inexact, big=big, tiny=tiny, sign=sign, rm=rm, ftz=ftz)

    overflow = Signal(name=f"{name}_ovf")
    m.d.comb += overflow.eq(big | (enc[p - 1:] == (1 << eb) - 1))
    to_inf = (rm == RNE) | ((rm == RUP) & ~sign) | ((rm == RDN) & sign)
    inf_bits = ((1 << eb) - 1) << (p - 1)
    max_bits = inf_bits - 1

    bits = Signal(fmt.width, name=f"{name}_bits")
    flags = Signal(5, name=f"{name}_flags")
    with m.If(overflow):
        m.d.comb += [bits.eq(Cat(Mux(to_inf, inf_bits, max_bits)[:fmt.width - 1], sign)),
                     flags.eq(FLAG_OF | FLAG_NX)]
    with m.Elif(ftz & (enc[p - 1:] == 0) & (enc != 0)):   # IEEE result subnormal: flush
        m.d.comb += [bits.eq(Cat(Const(0, fmt.width - 1), sign)), flags.eq(FLAG_UF | FLAG_NX)]
    with m.Else():
        m.d.comb += [bits.eq(Cat(enc, sign)),
                     flags.eq(Mux(inexact, FLAG_NX, 0) | Mux(inexact & tiny, FLAG_UF, 0))]
    return bits, flags


def unit_ports(fmt, op_width, *, fcc=False, busy=False):
    """The port signature shared by the units (see docs/fpu.md)."""
    from amaranth.lib.wiring import In, Out
    ports = {
        "i_valid": In(1),
        "i_op": In(op_width),
        "i_a": In(fmt.width),
        "i_b": In(fmt.width),
        "i_rm": In(2),
        "i_ftz": In(1),
        "o_valid": Out(1),
        "o_result": Out(fmt.width),
        "o_flags": Out(5),
    }
    if fcc:
        ports["o_fcc"] = Out(1)
    if busy:
        ports["o_busy"] = Out(1)
    return ports


def op_width(slot_field):
    """Width of an opcode field of the microinstruction (``"a_op"``, ``"m_op"``, ``"x_op"``)."""
    return isa.FIELD[slot_field].width
