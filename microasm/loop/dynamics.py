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

from golden import robot_scalar as rs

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
    """``f(*inputs) -> tuple of outputs``: ``trace(ops, *arrays)`` run once on traced scalars
    (``inputs``: (name, length) pairs; each argument of ``f`` a flat sequence of floats) returns a
    dict of outputs, (nested) lists of scalars; ``f`` returns them in that order, as nested lists.
    Only the operations the outputs depend on are kept."""
    g = Graph()
    outputs = trace(g.ops, *(g.input(name, (size,)) for name, size in inputs))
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
    return compile_traced(f"plant dynamics of {robot.name}", [("q", n), ("qd", n)], lambda ops, q, qd: {
        "bias": rs.rnea(robot, q, qd, [0.0] * n, ops=ops), "M": rs.mass_matrix(robot, q, ops=ops)})


def _sample(robot, ops, q, qd, Td, vd):
    """The period's kinematics at the sample: pose, J, J' q' and the Cartesian error (eq. 9-13);
    ``Td`` the 12 entries of the desired pose's 3x4 rows."""
    T34, _ = rs.fk(robot, q, ops)
    J, jdq = rs.jacobian(robot, q, qd, ops)
    xe, xe_b, xde = rs.cartesian_error(T34, [Td[4 * i:4 * i + 4] for i in range(3)], J, qd, vd)
    return {"T": T34, "J": J, "jdq": jdq, "xe": xe, "xe_base": xe_b, "xde": xde}


def plain_controller(robot):
    """The reference controller's per-period mathematics on :mod:`golden.robot_scalar` as written
    (the formulation :func:`compile_controller` compiles; the same call signatures)."""
    ops = rs.FLOAT_OPS
    return SimpleNamespace(
        sample=lambda q, qd, Td, vd: tuple(_sample(robot, ops, q, qd, Td, vd).values()),
        jacobian=lambda q, qd: rs.jacobian(robot, q, qd, ops),
        rnea=lambda q, qd, qdd: rs.rnea(robot, q, qd, qdd, ops))


@functools.lru_cache(maxsize=16)
def compile_controller(robot):
    """The reference controller's per-period mathematics, compiled once per robot model:
    ``sample(q, qd, Td, vd) -> (T, J, jdq, xe, xe_base, xde)`` (``Td`` the 12 entries of the 3x4
    rows), ``jacobian(q, qd) -> (J, jdq)``, ``rnea(q, qd, qdd) -> tau``."""
    n, name = robot.n, robot.name
    sample = compile_traced(f"controller sample of {name}", [("q", n), ("qd", n), ("Td", 12), ("vd", 6)],
                            lambda ops, *a: _sample(robot, ops, *a))
    jac = compile_traced(f"controller Jacobian of {name}", [("q", n), ("qd", n)],
                         lambda ops, q, qd: dict(zip(("J", "jdq"), rs.jacobian(robot, q, qd, ops))))
    rnea = compile_traced(f"controller RNEA of {name}", [("q", n), ("qd", n), ("qdd", n)],
                          lambda ops, q, qd, qdd: {"tau": rs.rnea(robot, q, qd, qdd, ops)})
    return SimpleNamespace(sample=sample, jacobian=jac, rnea=lambda q, qd, qdd: rnea(q, qd, qdd)[0])
