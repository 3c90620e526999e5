"""The loop's robot mathematics compiled per robot model to straight-line Python.

:class:`golden.plant.Plant` evaluates the bias C(q, q') q' + g(q) (RNEA with q'' = 0) and the mass
matrix M(q) (composite rigid bodies) of :mod:`golden.robot_scalar` four times per RK4 step; the
float64 reference controller evaluates the pose, the Jacobian and J' q', the Cartesian error and
RNEA every period (twice the Jacobian with option ``midpoint``).  Traced with
:class:`microasm.kernels.trace.Graph` (the kernel compiler's scalar tracer) the robot's constants
fold away (the zeros and ones of the link twists, the common subexpressions of the algorithms), and
the remaining operations become one Python function with no lists, loops or calls but sin and cos.
The tracer's rewrites are exact for finite values (``docs/kernels.md``): it never reassociates, so
the functions return what the plain-Python formulations return, but for the sign of a zero.
"""

import functools
import math
from types import SimpleNamespace

import numpy as np

from golden import robot as ref
from golden import robot_scalar as rs

from ..kernels.kernels import c_zero_pattern, le_terms_traced
from ..kernels.trace import Graph

__all__ = ["compile_traced", "compile_dynamics", "compile_controller", "plain_controller"]

_BINARY = {"add": "+", "sub": "-", "mul": "*", "div": "/"}
_FUNCTIONS = {"sin": math.sin, "cos": math.cos, "sqrt": math.sqrt, "atan2": math.atan2}


def _expr(g, nid):
    op, args = g.op[nid], g.args[nid]
    if op in _BINARY:
        return f"v{args[0]} {_BINARY[op]} v{args[1]}"
    if op == "neg":
        return f"-v{args[0]}"
    if op == "const":
        return repr(g.extra[nid])
    if op == "input":
        name, k = g.extra[nid]
        return f"{name}[{k}]"
    return f"{op}({', '.join(f'v{a}' for a in args)})"


def _nested(shape, ids):
    """Source of a (nested) list literal of the nodes ``ids`` (row-major) of the given shape."""
    if not shape:
        return f"v{ids[0]}"
    step = len(ids) // shape[0]
    return "[" + ", ".join(_nested(shape[1:], ids[i * step:(i + 1) * step]) for i in range(shape[0])) + "]"


def compile_traced(title, inputs, trace):
    """``f(*inputs) -> tuple of outputs``: ``trace(g, *arrays)`` run once on traced scalars of the
    :class:`Graph` ``g``
    (``inputs``: (name, length) pairs; each argument of ``f`` a flat sequence of floats) returns a
    dict of outputs, (nested) lists of scalars; ``f`` returns them in that order, as nested lists.
    Only the operations the outputs depend on are kept."""
    g = Graph()
    outputs = trace(g, *(g.input(name, (size,)) for name, size in inputs))
    for name, value in outputs.items():
        g.output(name, value)
    lines = [f"def traced({', '.join(name for name, _ in inputs)}):"]
    lines += [f"    v{i} = {_expr(g, i)}" for i in g.live()]
    lines.append(f"    return ({''.join(_nested(*g.outputs[name]) + ', ' for name in outputs)})")
    ns = dict(_FUNCTIONS)
    exec(compile("\n".join(lines) + "\n", f"<{title}>", "exec"), ns)
    return ns["traced"]


def compile_dynamics(robot):
    """``f(q, qd) -> (bias, M)``: lists (bias: n, M: n rows of n) for the plant's robot model."""
    n = robot.n
    return compile_traced(f"plant dynamics of {robot.name}", [("q", n), ("qd", n)], lambda g, q, qd: {
        "bias": rs.rnea(robot, q, qd, [0.0] * n, ops=g.ops), "M": rs.mass_matrix(robot, q, ops=g.ops)})


def _sample(robot, ops, q, qd, Td, vd):
    """The period's kinematics at the sample: pose, J, J' q' and the Cartesian error (eq. 9-13);
    ``Td`` the 12 entries of the desired pose's 3x4 rows."""
    T34, _ = rs.fk(robot, q, ops)
    J, jdq = rs.jacobian(robot, q, qd, ops)
    xe, xe_b, xde = rs.cartesian_error(T34, [Td[4 * i:4 * i + 4] for i in range(3)], J, qd, vd)
    return {"T": T34, "J": J, "jdq": jdq, "xe": xe, "xe_base": xe_b, "xde": xde}


def _le_tau(robot, M, C, gv, qd, qdd):
    """tau = M q'' + q'^T C q' + g (:func:`golden.robot_scalar.le_accumulate`) on flat M (n n) and C
    (n n n); the entries of C that the traced LE terms fold to 0 for this robot enter as the
    constant 0 (so their products vanish)."""
    n = robot.n
    zeros = c_zero_pattern(robot)
    Cn = [[[0.0 if (i, j, k) in zeros else C[(i * n + j) * n + k] for k in range(n)] for j in range(n)]
          for i in range(n)]
    return rs.le_accumulate([M[i * n:(i + 1) * n] for i in range(n)], Cn, gv, qd, qdd)


def _flat(x):
    return [v for row in x for v in _flat(row)] if isinstance(x, list) else [x]


def plain_controller(robot):
    """The reference controller's per-period mathematics as written: :mod:`golden.robot_scalar` on
    floats, and :func:`golden.robot.le_terms` / ``le_accumulate`` (NumPy) for the LE terms (the
    formulations :func:`compile_controller` compiles, but for the LE terms; the same call
    signatures)."""
    ops = rs.FLOAT_OPS

    def le_terms(q):
        t = ref.le_terms(robot, np.array(q))
        return t["M"].ravel().tolist(), t["C"].ravel().tolist(), t["g"].tolist()
    n = robot.n
    return SimpleNamespace(
        sample=lambda q, qd, Td, vd: tuple(_sample(robot, ops, q, qd, Td, vd).values()),
        jacobian=lambda q, qd: rs.jacobian(robot, q, qd, ops),
        rnea=lambda q, qd, qdd: rs.rnea(robot, q, qd, qdd, ops),
        le_terms=le_terms,
        le_accumulate=lambda M, C, gv, qd, qdd: ref.le_accumulate(
            np.reshape(M, (n, n)), np.reshape(C, (n, n, n)), gv, qd, qdd)["tau"].tolist())


@functools.lru_cache(maxsize=16)
def compile_controller(robot):
    """The reference controller's per-period mathematics, compiled once per robot model:
    ``sample(q, qd, Td, vd) -> (T, J, jdq, xe, xe_base, xde)`` (``Td`` the 12 entries of the 3x4
    rows), ``jacobian(q, qd) -> (J, jdq)``, ``rnea(q, qd, qdd) -> tau``; for k > 1
    ``le_terms(q) -> (M, C, g)`` (M, C flat, row-major) by the control program's formulation
    (:func:`microasm.kernels.kernels.le_terms_traced`: CRBA, the Christoffel symbols of M, RNEA
    gravity) and ``le_accumulate(M, C, g, qd, qdd) -> tau``."""
    n, name = robot.n, robot.name
    sample = compile_traced(f"controller sample of {name}", [("q", n), ("qd", n), ("Td", 12), ("vd", 6)],
                            lambda g, *a: _sample(robot, g.ops, *a))
    jac = compile_traced(f"controller Jacobian of {name}", [("q", n), ("qd", n)],
                         lambda g, q, qd: dict(zip(("J", "jdq"), rs.jacobian(robot, q, qd, g.ops))))
    rnea = compile_traced(f"controller RNEA of {name}", [("q", n), ("qd", n), ("qdd", n)],
                          lambda g, q, qd, qdd: {"tau": rs.rnea(robot, q, qd, qdd, g.ops)})
    terms = compile_traced(f"controller LE terms of {name}", [("q", n)], lambda g, q: dict(
        zip(("M", "C", "g"), (_flat(x) for x in le_terms_traced(robot, g, q)))))
    acc = compile_traced(f"controller LE torque of {name}", [("M", n * n), ("C", n ** 3), ("g", n), ("qd", n),
                                                             ("qdd", n)],
                         lambda g, *a: {"tau": _le_tau(robot, *a)})
    return SimpleNamespace(sample=sample, jacobian=jac, rnea=lambda q, qd, qdd: rnea(q, qd, qdd)[0],
                           le_terms=terms, le_accumulate=lambda *a: acc(*a)[0])
