"""Straight-line runs of the ISS compiled to Python: the instruction-set simulator's fast path.

A run that starts with an empty pipeline (every START does) and meets no branch, call, return,
hardware loop, address-ALU operation or post-increment before its HALT has a timing that does not
depend on the data: which value every operand read sees, which division a later one abandons,
when the last write lands and the cycle count are all known before the run.  :func:`compile_trace`
works them out once, by running :class:`golden.iss.ISS`'s pipeline model on symbols instead of
values, and writes one Python function that does only the arithmetic, in issue order, with every
register read resolved to a local variable.  The control programs of the loop
(``microasm.kernels.programs``) are such code from each entry point to its HALT.

Values are carried as Python floats where that is exact (every binary32 and binary64 value but
the NaNs) and as bit patterns otherwise; conversions are bit-exact (a ``memoryview`` cast).  For
the rounding operations in round-to-nearest-even with IEEE subnormals (``ftz`` off):

* binary32 ``add sub mul div sqrt`` are computed in binary64 and rounded once more to binary32.
  That is the correctly rounded binary32 result: the double rounding is innocuous for these five
  operations since binary64 has p' = 53 >= 2p + 2 = 50 bits (Figueroa, "When is double rounding
  innocuous?", 1995).  binary64 operations are Python's own float arithmetic (IEEE binary64, RNE).
* only a result that is normal and finite (magnitude above the smallest normal, strictly, and at
  most the largest finite) or an exact zero takes the fast path; then no flag but NX can arise.
  Everything else (zero divisors, infinities, NaNs, overflow, results at or below the smallest
  normal, where tininess and underflow need the bit-level rules) calls the exact model
  (:mod:`golden.softfloat`) on the bit patterns instead.
* NX: binary32 mul is exact in binary64, so the result is inexact iff the binary32 rounding
  changed it; add/sub check the binary64 sum as well (one of ``s - x == y``, ``s - y == x`` is
  Dekker's exact error term); div and sqrt check ``q * y == x`` / ``r * r == x`` (exact products
  of two binary32 values).  binary64 uses the same add/sub test and asks the exact model for the
  others.  NX is sticky, so once it is set no later operation is checked.
* every other operation (compares, min/max, conversions, CORDIC, other rounding directions) calls
  the exact model on the bit patterns, as the interpreter does.

A value that has to become a float but is a NaN (a loaded NaN, a NaN result) raises :class:`Bail`
at run time, and the ISS reruns the call in its interpreter; so does any run the trace cannot
describe (a cycle limit within the run).  ``tests/test_iss_trace.py`` compares the two on random
straight-line programs, on special operands and in every rounding mode.
"""

import math
import sys
from dataclasses import dataclass

from rtl import isa
from rtl.isa import AddrMode, Flag, MemOp, RoundingMode, SeqOp

__all__ = ["Bail", "Trace", "compile_trace", "op_function", "port_a_losers"]

NX = int(Flag.NX)
_FCC = -1
_SEQ_NEXT, _SEQ_HALT = int(SeqOp.NEXT), int(SeqOp.HALT)
_RNE = RoundingMode.RNE
_BINARY32_LIMITS = (2.0 ** -126, (2.0 - 2.0 ** -23) * 2.0 ** 127)
_BINARY64_LIMITS = (sys.float_info.min, sys.float_info.max)

# Fast paths: {v} result, {x} {y} operands, {fn} the exact model.  The first line computes the
# result, the second sends what is not a normal finite result (or an exact zero) to the exact
# model, the third sets NX.
_SLOW = "{v}, f = S({fn}, {x}, {y}, 0); fl |= f"
_NORMAL = "{T} < {v} <= {M} or {nM} <= {v} < {nT}"          # normal and finite ({nT} = -{T})
_FAST32 = {
    "mul": ("p = {x} * {y}; F[0] = p; {v} = F[0]", _NORMAL + " or p == 0.0", "{v} != p"),
    "add": ("p = {x} + {y}; F[0] = p; {v} = F[0]", _NORMAL + " or p == 0.0",
            "not nx and ({v} != p or p - {x} != {y} or p - {y} != {x})"),
    "sub": ("p = {x} - {y}; F[0] = p; {v} = F[0]", _NORMAL + " or p == 0.0",
            "not nx and ({v} != p or {x} - p != {y} or p + {y} != {x})"),
    "div": ("p = {x} / {y} if {y} else NAN; F[0] = p; {v} = F[0]", _NORMAL, "not nx and {v} * {y} != {x}"),
    "sqrt": ("p = sqrt({x}) if {x} > 0.0 else NAN; F[0] = p; {v} = F[0]", "{T} < {v} <= {M}",
             "not nx and {v} * {v} != {x}"),
}
_FAST64 = {
    "mul": ("{v} = {x} * {y}", _NORMAL + " or ({v} == 0.0 and ({x} == 0.0 or {y} == 0.0))",
            "not nx and X({fn}, {x}, {y})"),
    "add": ("{v} = {x} + {y}", _NORMAL + " or {v} == 0.0", "not nx and ({v} - {x} != {y} or {v} - {y} != {x})"),
    "sub": ("{v} = {x} - {y}", _NORMAL + " or {v} == 0.0", "not nx and ({x} - {v} != {y} or {v} + {y} != {x})"),
    "div": ("{v} = {x} / {y} if {y} else NAN", _NORMAL, "not nx and X({fn}, {x}, {y})"),
    "sqrt": ("{v} = sqrt({x}) if {x} > 0.0 else NAN", "{T} < {v} <= {M}", "not nx and X({fn}, {x}, 0.0)"),
}


def port_a_losers(ws, a_orders):
    """Indices of the register writes that port A drops among ``ws``, one landing cycle's entries
    ``(order, reg, ...)`` sorted lowest priority first (``a_orders``: the orders of port A's
    units): port A takes one write per cycle, the last (rule 4 of docs/architecture.md)."""
    idx = [i for i, w in enumerate(ws) if w[0] in a_orders and w[1] != _FCC]
    return idx[:-1]


class Bail(Exception):
    """A compiled trace met a value it cannot carry as a float (a NaN): rerun in the interpreter."""


@dataclass
class Trace:
    """A compiled straight-line run: ``fn(regs, fcc, mem) -> (fregs, fcc, flags)`` (``mem`` is
    updated in place, ``regs`` is not), and the run's timing."""
    fn: object
    halt_pc: int
    halt_t: int          # the cycle the HALT issues in
    cycles: int
    issued: int
    source: str


class NotStraight(Exception):
    """The run from this entry point is not straight-line code (the interpreter runs it)."""


class _Val:
    """A value of the trace: the names holding its bit pattern and its float (either may be None)."""
    __slots__ = ("bits", "flt")

    def __init__(self, bits=None, flt=None):
        self.bits, self.flt = bits, flt


def _helpers(fmt):
    """Bit-pattern <-> float views and the calls to the exact model for one format."""
    buf = memoryview(bytearray(8))
    ints, floats = (buf.cast("I"), buf.cast("f")) if fmt.width == 32 else (buf.cast("Q"), buf.cast("d"))

    def slow(fn, x, y, rm):
        floats[0] = x
        a = ints[0]
        floats[0] = y
        r, f = fn(a, ints[0], rm, False)
        ints[0] = r
        v = floats[0]
        if v != v:
            raise Bail
        return v, f

    def inexact(fn, x, y):
        floats[0] = x
        a = ints[0]
        floats[0] = y
        return fn(a, ints[0], 0, False)[1] & NX

    return {"_I": ints, "_F": floats, "S": slow, "X": inexact, "NAN": math.nan, "sqrt": math.sqrt,
            "copysign": math.copysign, "Bail": Bail}


class _Builder:
    """Runs the pipeline on symbols and writes the trace's code (one chunk per operation, so an
    abandoned division's chunk can be dropped)."""

    def __init__(self, fmt, rounding):
        self.fmt = fmt
        self.rms = [rounding] + [RoundingMode(i) for i in range(4)] + [rounding] * 3
        self.fast = _FAST32 if self.fmt.width == 32 else _FAST64
        tiny, big = _BINARY32_LIMITS if self.fmt.width == 32 else _BINARY64_LIMITS
        self.limits = {"T": repr(tiny), "M": repr(big), "nT": repr(-tiny), "nM": repr(-big)}
        self.chunks = []
        self.names = {}              # id(fn) -> name in the namespace
        self.ns = _helpers(self.fmt)
        self.n = 0
        self.regs = {r: _Val(bits=f"regs[{r}]") for r in range(isa.NUM_FREGS)}
        self.regs[_FCC] = "fcc"
        self.incoming = dict(self.regs)
        self.pending = {}            # land cycle -> [order, reg, value, chunk index]
        self.last_land = 0

    # ---- names and conversions
    def var(self, prefix="v"):
        self.n += 1
        return f"{prefix}{self.n}"

    def fname(self, fn):
        name = self.names.get(id(fn))
        if name is None:
            name = self.names[id(fn)] = f"op{len(self.names)}"
            self.ns[name] = fn
        return name

    def emit(self, *lines):
        self.chunks.append(list(lines))
        return len(self.chunks) - 1

    def flt(self, v):
        if v.flt is None:
            v.flt = self.var("x")
            self.emit(f"I[0] = {v.bits}; {v.flt} = F[0]", f"if {v.flt} != {v.flt}: raise Bail")
        return v.flt

    def bits(self, v):
        if v.bits is None:
            v.bits = self.var("b")
            self.emit(f"F[0] = {v.flt}; {v.bits} = I[0]")
        return v.bits

    # ---- the pipeline
    def schedule(self, land, entries):
        self.pending.setdefault(land, []).extend(entries)
        self.last_land = max(self.last_land, land)

    def apply(self, upto):
        for land in sorted(k for k in self.pending if k <= upto):
            ws = sorted(self.pending.pop(land), key=lambda e: e[0])
            lost = port_a_losers(ws, self.iss.a_orders)
            for i, (_, reg, val, _) in enumerate(ws):
                if i not in lost:
                    self.regs[reg] = val

    def fp_slot(self, t, slot):
        kind, fn, lat, port, d, d2, s1, s2, rmf, is_cmp, name, unary = slot
        a, b = self.regs[s1], None if unary else self.regs[s2]
        rm = self.rms[rmf]
        if is_cmp:
            out = self.var("c")
            idx = self.emit(f"{out}, f = {self.fname(fn)}({self.bits(a)}, {self.bits(b)}, {int(rm)}, False); "
                            f"{out} = bool({out}); fl |= f")
            return [[port, _FCC, out, idx]]
        if d2 is not None:
            v1, v2 = _Val(bits=self.var("b")), _Val(bits=self.var("b"))
            idx = self.emit(f"{v1.bits}, {v2.bits}, f = {self.fname(fn)}({self.bits(a)}, 0, {int(rm)}, False); "
                            f"fl |= f")
            return [[port, d, v1, idx], [self.iss.order_c2, d2, v2, idx]]
        v, idx = self.operation(fn, name, a, b, rm)
        return [[port, d, v, idx]]

    def operation(self, fn, name, a, b, rm):
        if name == "mov":
            return a, None
        if name in ("abs", "neg", "cpsgn"):
            return self.sign_op(name, a, b)
        if name in self.fast and rm == _RNE:
            x, y = self.flt(a), ("0.0" if b is None else self.flt(b))
            v = _Val(flt=self.var())
            first, ok, inexact = self.fast[name]
            f = {"v": v.flt, "x": x, "y": y, "fn": self.fname(fn), **self.limits}
            return v, self.emit(first.format(**f), f"if not ({ok.format(**f)}): {_SLOW.format(**f)}",
                                f"elif {inexact.format(**f)}: nx = {NX}")
        v = _Val(bits=self.var("b"))
        y = "0" if b is None else self.bits(b)
        return v, self.emit(f"{v.bits}, f = {self.fname(fn)}({self.bits(a)}, {y}, {int(rm)}, False); fl |= f")

    def sign_op(self, name, a, b):
        """abs, neg, cpsgn: on the floats when both are floats (exact: no NaN is ever a float),
        else on the bit patterns."""
        if a.flt is not None and (b is None or b.flt is not None):
            v = _Val(flt=self.var())
            x = a.flt
            expr = f"abs({x})" if name == "abs" else f"-{x}" if name == "neg" else f"copysign({x}, {b.flt})"
        else:
            v = _Val(bits=self.var("b"))
            x, sign = self.bits(a), self.fmt.sign_bit
            expr = f"{x} & {sign - 1}" if name == "abs" else f"{x} ^ {sign}" if name == "neg" else \
                f"({x} & {sign - 1}) | ({self.bits(b)} & {sign})"
        return v, self.emit(f"{v.flt or v.bits} = {expr}")

    def divider(self, t, entry, land):
        """The divider abandons the operation in flight when a new one issues while it is busy,
        unless the old result is written in this very cycle (as ``ISS.run``)."""
        old = self.div_pending
        if old is not None and t < self.div_free and t < old[0] - 1:
            self.pending[old[0]].remove(old[1])
            self.chunks[old[1][3]] = []
        self.div_pending = (land, entry)
        self.div_free = t + self.iss.rules["fdiv"]

    def memory(self, t, memop):
        mop, r, a, mode, off = memop
        if mode == AddrMode.POSTINC and a != 0:
            raise NotStraight("post-increment")
        addr = (self.ars[a] + off) & 0xFFFF & (self.iss.dmem_depth - 1)
        if mop == MemOp.LD:
            v = _Val(bits=self.var("m"))
            idx = self.emit(f"{v.bits} = mem[{addr}]")
            self.schedule(t + self.iss.lat_load, [[self.iss.order_l, r, v, idx]])
        else:
            self.emit(f"mem[{addr}] = {self.bits(self.regs[r])}")

    def run(self, iss, start_pc, ars):
        self.iss, self.ars = iss, ars
        t, pc = isa.PIPELINE_FILL, start_pc
        self.div_pending, self.div_free = None, 0
        unit_free = {}            # a folded unit (an issue interval above 1): its next free cycle
        issued = 0
        while True:
            self.apply(t)
            if not 0 <= pc < min(iss.depth, len(iss.prog)):
                raise NotStraight("leaves the program")
            slots, memop, alu, seq = iss.prog[pc]
            if alu is not None or seq[0] not in (_SEQ_NEXT, _SEQ_HALT):
                raise NotStraight("control flow or address arithmetic")
            issued += 1
            for slot in slots:
                if slot[0] not in (None, "fdiv"):
                    # a folded unit (isa.issue_rules): straight-line timing is static, so the spacing
                    # is proven here once; an early issue is left to the interpreter (IssueFault)
                    if t < unit_free.get(slot[0], 0):
                        raise NotStraight(f"issue interval of {slot[0]}")
                    unit_free[slot[0]] = t + iss.rules[slot[0]]
                entries = self.fp_slot(t, slot)
                land = t + slot[2]
                if slot[0] == "fdiv":
                    self.divider(t, entries[0], land)
                self.schedule(land, entries)
            if memop is not None:
                self.memory(t, memop)
            if seq[0] == _SEQ_HALT:
                return pc, t, issued
            pc += 1
            t += 1

    def finish(self):
        """Drain the writes still in flight, then write the registers back."""
        self.apply(float("inf"))
        lines = []
        for r in range(isa.NUM_FREGS):
            v = self.regs[r]
            if v is not self.incoming[r]:
                lines.append(f"out[{r}] = {self.bits(v)}")
        self.emit(*lines)
        return self.regs[_FCC]

    def source(self, fcc):
        body = [line for chunk in self.chunks for line in chunk]
        head = ["def trace(regs, fcc, mem):", "    I, F = _I, _F", "    out = list(regs)", "    fl = nx = 0"]
        return "\n".join(head + ["    " + line for line in body] + [f"    return out, {fcc}, fl | nx", ""])


def compile_trace(iss, start_pc, rounding, ars):
    """The :class:`Trace` of the run of ``iss`` (a :class:`golden.iss.ISS`) from ``start_pc`` with
    the address registers ``ars`` in rounding mode ``rounding`` (``ftz`` off), or None when that
    run is not straight-line code."""
    b = _Builder(iss.fmt, RoundingMode(rounding))
    try:
        halt_pc, halt_t, issued = b.run(iss, start_pc, ars)
    except NotStraight:
        return None
    fcc = b.finish()
    src = b.source(fcc)
    exec(compile(src, f"<ISS trace from pc {start_pc}>", "exec"), b.ns)
    cycles = max(halt_t + 1, b.last_land)
    return Trace(b.ns["trace"], halt_pc, halt_t, cycles, issued, src)


def op_function(fmt, name, fn, rm=RoundingMode.RNE):
    """One operation as a trace computes it, for tests: ``f(a, b) -> (bits, flags)`` on bit
    patterns (raises :class:`Bail` for a NaN operand or result).  ``name`` is the mnemonic,
    ``fn(a, b, rm, ftz)`` the exact model the trace falls back to."""
    bld = _Builder(fmt, RoundingMode.RNE)
    unary = isa.MNEMONICS[name].srcs == 1
    a, b = _Val(bits="a"), None if unary else _Val(bits="b")
    v, _ = bld.operation(fn, name, a, b, RoundingMode(rm))
    out = bld.bits(v)
    body = [line for chunk in bld.chunks for line in chunk]
    src = "\n".join(["def op(a, b):", "    I, F = _I, _F", "    fl = nx = 0"] + ["    " + line for line in body]
                    + [f"    return {out}, fl | nx", ""])
    exec(compile(src, f"<ISS trace operation {name}>", "exec"), bld.ns)
    return bld.ns["op"]
