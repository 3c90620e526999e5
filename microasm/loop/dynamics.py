"""The plant's rigid-body dynamics compiled to straight-line Python, once per robot model.

:class:`golden.plant.Plant` evaluates the bias C(q, q') q' + g(q) (RNEA with q'' = 0) and the mass
matrix M(q) (composite rigid bodies) of :mod:`golden.robot_scalar` four times per RK4 step.  Traced
with :class:`microasm.kernels.trace.Graph` (the kernel compiler's scalar tracer) the robot's constants
fold away (the zeros and ones of the link twists, the common subexpressions of the two algorithms),
and the remaining operations become one Python function of (q, q') with no lists, loops or calls
but sin and cos.  The tracer's rewrites are exact for finite values (``docs/kernels.md``), so the
function returns what the plain-Python formulations return, but for the sign of a zero.
"""

import math

from golden import robot_scalar as rs

from ..kernels.trace import Graph

__all__ = ["compile_dynamics"]

_BINARY = {"add": "+", "sub": "-", "mul": "*", "div": "/"}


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


def compile_dynamics(robot):
    """``f(q, qd) -> (bias, M)``: lists (bias: n, M: n rows of n) for the plant's robot model."""
    n = robot.n
    g = Graph()
    q, qd = g.input("q", (n,)), g.input("qd", (n,))
    g.output("bias", rs.rnea(robot, q, qd, [0.0] * n, ops=g.ops))
    g.output("M", rs.mass_matrix(robot, q, ops=g.ops))
    lines = ["def dynamics(q, qd):"] + [f"    v{i} = {_expr(g, i)}" for i in range(len(g.op))]
    (_, bias), (_, m) = g.outputs["bias"], g.outputs["M"]
    rows = ", ".join("[" + ", ".join(f"v{i}" for i in m[r * n:(r + 1) * n]) + "]" for r in range(n))
    lines.append(f"    return [{', '.join(f'v{i}' for i in bias)}], [{rows}]")
    ns = {"sin": math.sin, "cos": math.cos, "sqrt": math.sqrt, "atan2": math.atan2}
    exec(compile("\n".join(lines) + "\n", f"<plant dynamics of {robot.name}>", "exec"), ns)
    return ns["dynamics"]
