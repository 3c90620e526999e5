"""The traced scalar: kernels written as plain Python arithmetic build a DAG of IEEE operations.

A :class:`Graph` owns the nodes; a :class:`T` is a *signed reference* to a node (node id plus a
negation flag), so negation is free until a value must exist with its sign (a store, or the
operand of sqrt/sin/cos/atan2, where a ``neg`` node is materialised).  Operators ``+ - * /`` and
unary minus are overloaded; :data:`Graph.ops` (``g.ops.sin`` ...) is the ``ops`` namespace of
:mod:`golden.robot_scalar`.  Truth tests and comparisons raise ``TypeError``: kernels may branch on
robot constants only.

Simplification, applied as each node is created (see ``docs/kernels.md`` for the justification):

* constant folding in float64 (the folded value is rounded once to the target format when it is
  placed in data memory); sin/cos of constants use :func:`golden.robots.exact_cos_sin`;
* ``x + 0 -> x``, ``x - 0 -> x``, ``0 - x -> -x``, ``x * 1 -> x``, ``x * -1 -> -x``, ``x * 0 -> 0``,
  ``0 / x -> 0``, ``x / 1 -> x``, ``x - x -> 0``, ``-(-x) -> x``, ``x * 2 -> x + x``, and division by a
  power of two becomes a multiplication (exact).  These are exact in IEEE arithmetic for finite,
  non-zero-divisor operands except for the sign of a zero result; the robot constants are finite
  and the kernels' inputs are finite, so they hold for every input a kernel is meant for;
* signs are pushed into consumers: ``a + (-b) -> a - b``, ``(-a) * b -> -(a * b)``, negative
  constants are stored positive (RNE is symmetric, so these are exact);
* common subexpressions: nodes are hash-consed on (operation, operands) with the operands of
  ``add``/``mul`` sorted (commutative normalisation), so an expression computed twice is one node.

The DAG is evaluated bit for bit by :func:`evaluate_bits` with :mod:`golden.softfloat_vec`
(round to nearest even) and :mod:`golden.cordic`: the expected output of the compiled program.
"""

import math
import struct
from types import SimpleNamespace

import numpy as np

from golden.robots import exact_cos_sin

__all__ = ["Graph", "T", "TraceError", "float_to_bits", "bits_to_float", "evaluate_bits", "op_counts",
           "COUNT_CLASSES"]


class TraceError(TypeError):
    """A kernel did something a traced scalar cannot do (a branch on a traced value)."""


def float_to_bits(x: float, fmt) -> int:
    """Round a Python float (binary64) to the format, nearest-even; the bit pattern."""
    if fmt.width == 64:
        return struct.unpack("<Q", struct.pack("<d", float(x)))[0]
    with np.errstate(over="raise"):
        return int(np.array([x], dtype=np.float64).astype(np.float32).view(np.uint32)[0])


def bits_to_float(b: int, fmt) -> float:
    if fmt.width == 64:
        return struct.unpack("<d", struct.pack("<Q", int(b)))[0]
    return float(np.array([int(b)], dtype=np.uint32).view(np.float32)[0])


def _fkey(v: float) -> bytes:
    return struct.pack("<d", v)


def _is_pow2(c: float) -> bool:
    if c == 0.0 or not math.isfinite(c):
        return False
    m, _ = math.frexp(abs(c))
    return m == 0.5


class T:
    """A signed reference to a node of a :class:`Graph`."""
    __slots__ = ("g", "id", "neg")

    def __init__(self, g, nid, neg=False):
        self.g = g
        self.id = nid
        self.neg = neg

    def __add__(self, o):
        return self.g.add(self, o)

    def __radd__(self, o):
        return self.g.add(o, self)

    def __sub__(self, o):
        return self.g.sub(self, o)

    def __rsub__(self, o):
        return self.g.sub(o, self)

    def __mul__(self, o):
        return self.g.mul(self, o)

    def __rmul__(self, o):
        return self.g.mul(o, self)

    def __truediv__(self, o):
        return self.g.div(self, o)

    def __rtruediv__(self, o):
        return self.g.div(o, self)

    def __neg__(self):
        return self.g.neg(self)

    def __pos__(self):
        return self

    def __bool__(self):
        raise TraceError("a traced value has no truth value: kernels may branch on robot constants only")

    def _cmp(self, o):
        raise TraceError("traced values cannot be compared: kernels may branch on robot constants only")

    __lt__ = __le__ = __gt__ = __ge__ = _cmp

    def __eq__(self, o):
        raise TraceError("traced values cannot be compared: kernels may branch on robot constants only")

    __hash__ = object.__hash__

    def __repr__(self):
        return f"{'-' if self.neg else ''}%{self.id}"


# op classes for counting (Table 1 of the RAP paper counts multiplications, additions incl.
# subtractions, and transcendental functions)
COUNT_CLASSES = {"mul": "mul", "add": "add", "sub": "add", "div": "div", "sqrt": "sqrt", "sin": "sincos",
                 "cos": "sincos", "atan2": "atan2", "neg": "sign"}


class Graph:
    """A DAG of scalar operations.  Node ids are topologically ordered (operands first)."""

    def __init__(self):
        self.op = []       # operation name per node
        self.args = []     # operand node ids
        self.extra = []    # const: float value; input: (name, flat index)
        self._table = {}
        self.inputs = {}   # name -> shape
        self.outputs = {}  # name -> (shape, [node id, ...] row-major)
        self.ops = SimpleNamespace(sin=self.sin, cos=self.cos, sqrt=self.sqrt, atan2=self.atan2)

    # -- nodes -------------------------------------------------------------------------------------
    def _node(self, op, args=(), extra=None):
        key = (op, args, _fkey(extra) if op == "const" else extra)
        nid = self._table.get(key)
        if nid is None:
            nid = len(self.op)
            self.op.append(op)
            self.args.append(args)
            self.extra.append(extra)
            self._table[key] = nid
        return nid

    def const(self, v) -> T:
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"non-finite constant {v}")
        return T(self, self._node("const", (), v))

    def lift(self, x) -> T:
        if isinstance(x, T):
            if x.g is not self:
                raise TraceError("traced values of two graphs mixed")
            return x
        if isinstance(x, (int, float, np.floating, np.integer)):
            return self.const(float(x))
        raise TraceError(f"cannot trace a value of type {type(x).__name__}")

    def cval(self, t: T):
        """The float value of a constant reference, else None."""
        if self.op[t.id] == "const":
            v = self.extra[t.id]
            return -v if t.neg else v
        return None

    def _split(self, t: T):
        """(node id, negated) with constants canonical non-negative."""
        c = self.cval(t)
        if c is not None:
            if math.copysign(1.0, c) < 0:
                return self._node("const", (), -c), True
            return self._node("const", (), c), False
        return t.id, t.neg

    def materialise(self, t: T) -> int:
        """A node holding exactly the value of ``t`` (a ``neg`` node when needed)."""
        c = self.cval(t)
        if c is not None:
            return self._node("const", (), c)
        if t.neg:
            return self._node("neg", (t.id,))
        return t.id

    # -- inputs and outputs ------------------------------------------------------------------------
    def input(self, name, shape=()):
        """Declare an input array; returns nested lists of T (a T for shape ())."""
        shape = tuple(shape)
        if name in self.inputs:
            raise ValueError(f"input {name} declared twice")
        self.inputs[name] = shape
        size = int(np.prod(shape)) if shape else 1
        flat = [T(self, self._node("input", (), (name, k))) for k in range(size)]
        return _nest(flat, shape)

    def output(self, name, value, shape=None):
        """Declare an output: a (nested list of) T or numbers, stored row-major."""
        flat, got_shape = _flatten(value)
        shape = got_shape if shape is None else tuple(shape)
        if int(np.prod(shape)) != len(flat):
            raise ValueError(f"output {name}: {len(flat)} values for shape {shape}")
        self.outputs[name] = (shape, [self.materialise(self.lift(v)) for v in flat])

    # -- arithmetic --------------------------------------------------------------------------------
    def neg(self, a) -> T:
        a = self.lift(a)
        c = self.cval(a)
        if c is not None:
            return self.const(-c)
        return T(self, a.id, not a.neg)

    def add(self, a, b) -> T:
        a, b = self.lift(a), self.lift(b)
        ca, cb = self.cval(a), self.cval(b)
        if ca is not None and cb is not None:
            return self.const(ca + cb)
        if ca == 0.0:
            return b
        if cb == 0.0:
            return a
        ia, na = self._split(a)
        ib, nb = self._split(b)
        if ia == ib and na != nb:
            return self.const(0.0)
        if na == nb:
            return T(self, self._node("add", tuple(sorted((ia, ib)))), na)
        if not na:
            return T(self, self._node("sub", (ia, ib)))
        return T(self, self._node("sub", (ib, ia)))

    def sub(self, a, b) -> T:
        return self.add(a, self.neg(b))

    def mul(self, a, b) -> T:
        a, b = self.lift(a), self.lift(b)
        ca, cb = self.cval(a), self.cval(b)
        if ca is not None and cb is not None:
            return self.const(ca * cb)
        if cb is not None:
            a, b, ca, cb = b, a, cb, ca
        if ca is not None:              # constant * traced
            if ca == 0.0:
                return self.const(0.0)
            if ca == 1.0:
                return b
            if ca == -1.0:
                return self.neg(b)
            if ca == 2.0:
                return self.add(b, b)
            if ca == -2.0:
                return self.neg(self.add(b, b))
        ia, na = self._split(a)
        ib, nb = self._split(b)
        return T(self, self._node("mul", tuple(sorted((ia, ib)))), na != nb)

    def div(self, a, b) -> T:
        a, b = self.lift(a), self.lift(b)
        ca, cb = self.cval(a), self.cval(b)
        if ca is not None and cb is not None:
            return self.const(ca / cb)
        if cb is not None:
            if cb == 0.0:
                raise ValueError("division by the constant zero")
            if _is_pow2(cb):
                return self.mul(a, 1.0 / cb)
        if ca == 0.0:
            return self.const(0.0)
        ia, na = self._split(a)
        ib, nb = self._split(b)
        return T(self, self._node("div", (ia, ib)), na != nb)

    def sqrt(self, a) -> T:
        a = self.lift(a)
        c = self.cval(a)
        if c is not None:
            return self.const(math.sqrt(c))
        return T(self, self._node("sqrt", (self.materialise(a),)))

    def sin(self, a) -> T:
        a = self.lift(a)
        c = self.cval(a)
        if c is not None:
            return self.const(exact_cos_sin(c)[1])
        return T(self, self._node("sin", (self.materialise(a),)))

    def cos(self, a) -> T:
        a = self.lift(a)
        c = self.cval(a)
        if c is not None:
            return self.const(exact_cos_sin(c)[0])
        return T(self, self._node("cos", (self.materialise(a),)))

    def atan2(self, y, x) -> T:
        y, x = self.lift(y), self.lift(x)
        cy, cx = self.cval(y), self.cval(x)
        if cy is not None and cx is not None:
            return self.const(math.atan2(cy, cx))
        return T(self, self._node("atan2", (self.materialise(y), self.materialise(x))))

    # -- forward-mode differentiation ----------------------------------------------------------------
    def derivative(self, t, wrt: T, seed=1.0, memo=None) -> T:
        """d t / d wrt (``wrt`` an input reference) times ``seed``, as a traced value built with the
        same simplifying constructors (zero derivatives vanish)."""
        t = self.lift(t)
        memo = {} if memo is None else memo
        w = wrt.id
        order = []
        stack = [t.id]
        while stack:                       # iterative post-order over the nodes t depends on
            n = stack[-1]
            if (n, w) in memo:
                stack.pop()
                continue
            pending = [a for a in self.args[n] if (a, w) not in memo]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            memo[(n, w)] = self._d_node(n, w, seed, memo)
            order.append(n)
        d = memo[(t.id, w)]
        return self.neg(d) if t.neg else d

    def _d_node(self, n, w, seed, memo):
        op, args = self.op[n], self.args[n]
        zero = self.const(0.0)
        if op == "input":
            return self.const(seed) if n == w else zero
        if op == "const":
            return zero
        d = [memo[(a, w)] for a in args]
        x = [T(self, a) for a in args]
        me = T(self, n)
        if op == "add":
            return d[0] + d[1]
        if op == "sub":
            return d[0] - d[1]
        if op == "mul":
            return d[0] * x[1] + x[0] * d[1]
        if op == "div":
            return (d[0] - me * d[1]) / x[1]
        if op == "neg":
            return -d[0]
        if op == "sqrt":
            return d[0] / (me + me)
        if op == "sin":
            return self.cos(x[0]) * d[0]
        if op == "cos":
            return -(self.sin(x[0]) * d[0])
        if op == "atan2":
            return (x[1] * d[0] - x[0] * d[1]) / (x[0] * x[0] + x[1] * x[1])
        raise AssertionError(op)

    # -- analysis --------------------------------------------------------------------------------------
    def live(self):
        """Sorted ids of the nodes the outputs depend on."""
        seen = set()
        stack = [n for _, ids in self.outputs.values() for n in ids]
        while stack:
            n = stack.pop()
            if n in seen:
                continue
            seen.add(n)
            stack.extend(self.args[n])
        return sorted(seen)


def _nest(flat, shape):
    if not shape:
        return flat[0]
    if len(shape) == 1:
        return list(flat)
    step = int(np.prod(shape[1:]))
    return [_nest(flat[i * step:(i + 1) * step], shape[1:]) for i in range(shape[0])]


def _flatten(v):
    if isinstance(v, (list, tuple)):
        if not v:
            return [], (0,)
        parts = [_flatten(x) for x in v]
        sub = parts[0][1]
        if any(p[1] != sub for p in parts):
            raise ValueError("ragged output array")
        return [x for p in parts for x in p[0]], (len(v),) + sub
    return [v], ()


def op_counts(g: Graph) -> dict:
    """Operation counts over the live nodes, by class (mul, add, div, sqrt, sincos, atan2, sign)."""
    out = {k: 0 for k in ("mul", "add", "div", "sqrt", "sincos", "atan2", "sign")}
    for n in g.live():
        c = COUNT_CLASSES.get(g.op[n])
        if c:
            out[c] += 1
    return out


def evaluate_bits(g: Graph, fmt, inputs: dict) -> dict:
    """Evaluate the live DAG on a batch: ``inputs[name]`` is an integer array of bit patterns of
    shape (S,) + shape or (S, size); returns ``{output: uint64 array (S, size)}``.  Round to nearest
    even, IEEE mode (no flush), the golden models' semantics, the DAG's operation order."""
    from golden import cordic
    from golden import softfloat_vec as sv
    rm = 0
    S = None
    flat_in = {}
    for name, shape in g.inputs.items():
        size = int(np.prod(shape)) if shape else 1
        a = np.asarray(inputs[name], dtype=np.uint64).reshape(-1, size) if name in inputs else None
        if a is not None:
            S = a.shape[0] if S is None else S
            if a.shape[0] != S:
                raise ValueError("inputs with different batch sizes")
        flat_in[name] = a
    S = 1 if S is None else S
    val = {}
    for n in g.live():
        op, args = g.op[n], g.args[n]
        if op == "input":
            name, k = g.extra[n]
            if flat_in.get(name) is None:
                raise ValueError(f"missing input {name}")
            v = flat_in[name][:, k]
        elif op == "const":
            v = np.full(S, float_to_bits(g.extra[n], fmt), dtype=np.uint64)
        elif op in ("add", "sub", "mul", "div"):
            fn = {"add": sv.vadd, "sub": sv.vsub, "mul": sv.vmul, "div": sv.vdiv}[op]
            v = fn(fmt, val[args[0]], val[args[1]], rm)[0]
        elif op == "sqrt":
            v = sv.vsqrt(fmt, val[args[0]], rm)[0]
        elif op == "neg":
            v = sv.vneg(fmt, val[args[0]])[0]
        elif op == "sin":
            v = cordic.vsin(fmt, val[args[0]])[0]
        elif op == "cos":
            v = cordic.vcos(fmt, val[args[0]])[0]
        elif op == "atan2":
            v = cordic.vatan2(fmt, val[args[0]], val[args[1]])[0]
        else:
            raise AssertionError(op)
        val[n] = np.asarray(v, dtype=np.uint64).reshape(S)
    return {name: np.stack([val[n] for n in ids], axis=1) if ids else np.zeros((S, 0), dtype=np.uint64)
            for name, (shape, ids) in g.outputs.items()}
