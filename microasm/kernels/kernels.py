"""The kernel library: each kernel traced once per robot from the scalar formulations in
:mod:`golden.robot_scalar`, with the same JSON input/output names as :data:`golden.robot.KERNELS`.

``build(name, robot, optional=())`` returns the traced :class:`~microasm.kernels.trace.Graph`
(inputs and outputs declared); ``compile_kernel(name, robot, fmt)`` compiles it.  ``KERNELS``
maps a name to a :class:`KernelSpec` (input shapes, optional inputs, outputs, description).
"""

from dataclasses import dataclass
from functools import lru_cache

from golden import robot_scalar as rs

from .compile import compile_graph
from .trace import Graph

__all__ = ["KERNELS", "KernelSpec", "build", "compile_kernel", "DLS_LAMBDA2", "input_shapes",
           "TABLE1", "PAPER_TIMES_MS", "PAPER_CLOCK_MHZ",
           "build_union", "solve_spd", "dls_solve", "c_zero_pattern", "le_terms_traced", "task_rows",
           "trace_kernel", "seraji_step"]

# Damping of the controller's solve on RAP (see docs/kernels.md): q'' = (J^T J + lambda^2 I)^-1 J^T rhs,
# by an LDL^T factorisation without pivoting (sound: the matrix is symmetric positive definite).
DLS_LAMBDA2 = 1e-6

# The RAP paper's Table 1 (PUMA 560): multiplications, additions, transcendental functions, and
# the 1986 RAP's time per term (90 ns cycle).
TABLE1 = {
    "kinematics": {"mul": 387, "add": 272, "transcendental": 23, "time_ms": 0.9,
                   "kernels": ("kinematics",)},
    "dynamics_terms": {"mul": 1312, "add": 1055, "transcendental": None, "time_ms": 2.4,
                       "kernels": ("le_terms",)},
    "accumulation": {"mul": 180, "add": 183, "transcendental": None, "time_ms": 0.36,
                     "kernels": ("le_accumulate",)},
    "controller": {"mul": 48, "add": 60, "transcendental": None, "time_ms": 0.11,
                   "kernels": ("controller",)},
}
PAPER_TIMES_MS = {k: v["time_ms"] for k, v in TABLE1.items()}
PAPER_CLOCK_MHZ = 1000.0 / 90.0


@dataclass(frozen=True)
class KernelSpec:
    name: str
    inputs: tuple          # required input names
    optional: tuple        # optional input names (compiled in when given)
    outputs: tuple
    doc: str


def input_shapes(robot, name):
    """Input shapes for ``robot``: n joints, m = ``robot.m`` task coordinates (the Cartesian vectors
    of the controllers and the rows of J; the force loop's wrench, S and E stay 6-vectors in frame C)."""
    n = robot.n
    m = robot.m
    shapes = {"q": (n,), "qd": (n,), "qdd": (n,), "Td": (4, 4), "vd": (m,), "A": (m,), "B": (m,),
              "xdd_ff": (m,), "M": (n, n), "C": (n, n, n), "g": (n,), "F": (6,), "Fd": (6,), "Rc": (3, 3),
              "S": (6,), "E": (6,), "R": (m,), "Rd": (m,), "Rdd": (m,), "X": (m,), "Xd": (m,), "dt": (),
              "w_p": (m,), "w_v": (m,), "J": (m, n), "f0": (m,),
              "h_tau": (), "h_le": ()}
    for k in ("Kp0", "Kv0", "C0", "B0", "A0"):
        shapes[k] = (m, m)
    for k in _SERAJI_GAINS:
        shapes[k] = ()
    for k in _SERAJI_NAMES:
        shapes[f"I_{k}"] = shapes[f"y_{k}"] = (m,) if k == "f" else (m, m)
    return shapes


_SERAJI_NAMES = ("f", "Kp", "Kv", "C", "B", "A")
_SERAJI_GAINS = ("delta1", "delta2", "alpha1", "alpha2", "beta1", "beta2", "nu1", "nu2", "gamma1", "gamma2",
                 "lambda1", "lambda2")
_SERAJI_STATE = tuple(f"I_{k}" for k in _SERAJI_NAMES) + tuple(f"y_{k}" for k in _SERAJI_NAMES)


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------

def _mtv(R, v):
    return [R[0][i] * v[0] + R[1][i] * v[1] + R[2][i] * v[2] for i in range(3)]


def _mv(R, v):
    return [R[i][0] * v[0] + R[i][1] * v[1] + R[i][2] * v[2] for i in range(3)]


def task_rows(robot, v):
    """The task rows (``robot.task``) of a 6-vector or of a 6-row matrix."""
    return [v[i] for i in robot.task]


def _full6(robot, v, fill=0.0):
    """A task vector (m) placed in the task rows of a 6-vector, ``fill`` elsewhere."""
    out = [fill] * 6
    for k, i in enumerate(robot.task):
        out[i] = v[k]
    return out


def _pose4(T34):
    return [list(row) for row in T34] + [[0.0, 0.0, 0.0, 1.0]]


def _error(robot, g, q, qd, Td, vd):
    T, _ = rs.fk(robot, q, g.ops)
    J, jdq = rs.jacobian(robot, q, qd, g.ops)
    Td34 = [row[:4] for row in Td[:3]]
    xe, xe_base, xde = rs.cartesian_error(T, Td34, J, qd, vd)
    return T, Td34, J, jdq, xe, xe_base, xde


def solve_spd(N, b):
    """Solve N x = b for symmetric positive definite N (lists; lower triangle used) by Gaussian
    elimination in the natural order with reciprocal pivots (LDL^T without pivoting)."""
    n = len(b)
    A = [[N[i][j] for j in range(i + 1)] for i in range(n)]      # lower triangle
    b = list(b)
    L = [[None] * n for _ in range(n)]
    inv = [None] * n
    for k in range(n):
        inv[k] = 1.0 / A[k][k]
        for i in range(k + 1, n):
            L[i][k] = A[i][k] * inv[k]
        for i in range(k + 1, n):
            for j in range(k + 1, i + 1):
                A[i][j] = A[i][j] - L[i][k] * A[j][k]
            b[i] = b[i] - L[i][k] * b[k]
    x = [None] * n
    for i in range(n - 1, -1, -1):          # L^T x = D^-1 b
        t = b[i] * inv[i]
        for j in range(i + 1, n):
            t = t - L[j][i] * x[j]
        x[i] = t
    return x


def dls_solve(J, rhs, lam2=DLS_LAMBDA2):
    """q'' = (J^T J + lambda^2 I)^-1 J^T rhs (J: m rows of n).  For a redundant arm (m < n) as
    J^T (J J^T + lambda^2 I)^-1 rhs, the same vector: J^T J is singular there, and the n x n system's
    null-space eigenvalue lambda^2 would amplify rounding by |J|^2 / lambda^2."""
    m, n = len(J), len(J[0])
    if m < n:
        N = [[sum(J[i][k] * J[j][k] for k in range(n)) + (lam2 if i == j else 0.0) for j in range(m)]
             for i in range(m)]
        y = solve_spd(N, rhs)
        return [sum(J[k][i] * y[k] for k in range(m)) for i in range(n)]
    N = [[sum(J[k][i] * J[k][j] for k in range(m)) + (lam2 if i == j else 0.0) for j in range(n)]
         for i in range(n)]
    b = [sum(J[k][i] * rhs[k] for k in range(m)) for i in range(n)]
    return solve_spd(N, b)


# ----------------------------------------------------------------------------------------------
# kernels
# ----------------------------------------------------------------------------------------------

def _k_fk(robot, g, inp, opt):
    T, x = rs.fk(robot, inp["q"], g.ops)
    return {"T": _pose4(T), "x": task_rows(robot, x)}


def _k_kinematics(robot, g, inp, opt):
    T, x = rs.fk(robot, inp["q"], g.ops)
    J, jdq = rs.jacobian(robot, inp["q"], inp["qd"], g.ops)
    return {"T": _pose4(T), "x": task_rows(robot, x), "J": task_rows(robot, J), "Jdot_qd": task_rows(robot, jdq)}


def _k_jacobian(robot, g, inp, opt):
    J, jdq = rs.jacobian(robot, inp["q"], inp["qd"], g.ops)
    return {"J": task_rows(robot, J), "Jdot_qd": task_rows(robot, jdq)}


def _k_cartesian_error(robot, g, inp, opt):
    q, qd = inp["q"], inp["qd"]
    T, Td34, J, _, xe, xe_base, xde = _error(robot, g, q, qd, inp["Td"], _full6(robot, inp["vd"]))
    R = [row[:3] for row in T]
    Rd = [row[:3] for row in Td34]
    dR = [[sum(R[k][i] * Rd[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    dp = _mtv(R, [Td34[k][3] - T[k][3] for k in range(3)])
    dT = [dR[i] + [dp[i]] for i in range(3)] + [[0.0, 0.0, 0.0, 1.0]]
    xd = [sum(J[k][j] * qd[j] for j in range(robot.n)) for k in robot.task]
    return {"T": _pose4(T), "dT": dT, "xe": task_rows(robot, xe), "xe_base": task_rows(robot, xe_base),
            "xde": task_rows(robot, xde), "xd": xd}


def _error_base(robot, g, q, qd, Td, vd, rows=None):
    """(J, J' q', x_e in the base frame, x'_e) without forming dT: the base-frame differential motion
    diag(R, R) x_e of eq. 10-11 is (p_d - p, vee(skew(R_d R^T))) exactly (R skew(R^T R_d) R^T =
    skew(R_d R^T)), which saves 36 multiplications over rotating the end-effector-frame x_e.  ``vd``
    and the results are the ``rows`` of the 6-vectors (default the robot's task rows)."""
    rows = robot.task if rows is None else rows
    T, _ = rs.fk(robot, q, g.ops)
    J, jdq = rs.jacobian(robot, q, qd, g.ops)
    R = [row[:3] for row in T]
    Rd = [row[:3] for row in Td[:3]]

    def e(i, j):                 # (R_d R^T)_ij
        return Rd[i][0] * R[j][0] + Rd[i][1] * R[j][1] + Rd[i][2] * R[j][2]
    rot = [(0.5, 2, 1, 1, 2), (0.5, 0, 2, 2, 0), (0.5, 1, 0, 0, 1)]
    n = len(qd)
    ang = {i: rot[i - 3][0] * (e(*rot[i - 3][1:3]) - e(*rot[i - 3][3:])) for i in rows if i >= 3}
    pos = {i: Td[i][3] - T[i][3] for i in rows if i < 3}
    xe_base = [pos[i] if i < 3 else ang[i] for i in rows]
    xde = [vd[k] - sum(J[i][j] * qd[j] for j in range(n)) for k, i in enumerate(rows)]
    return [J[i] for i in rows], [jdq[i] for i in rows], xe_base, xde


def _k_controller(robot, g, inp, opt):
    q, qd = inp["q"], inp["qd"]
    J, jdq, xe_base, xde = _error_base(robot, g, q, qd, inp["Td"], inp["vd"])
    A, B = inp["A"], inp["B"]
    m = robot.m
    xdd = [A[k] * xe_base[k] + B[k] * xde[k] for k in range(m)]
    if "xdd_ff" in inp:
        xdd = [xdd[k] + inp["xdd_ff"][k] for k in range(m)]
    rhs = [xdd[k] - jdq[k] for k in range(m)]
    return {"qdd": dls_solve(J, rhs), "xdd": xdd, "xe": xe_base, "xde": xde, "lambda2": DLS_LAMBDA2, "_rhs": rhs}


def _k_rnea(robot, g, inp, opt):
    return {"tau": rs.rnea(robot, inp["q"], inp["qd"], inp["qdd"], g.ops)}


def le_terms_traced(robot, g, q, wrt=None):
    """(M, C, g) over traced q: g = RNEA(q, 0, 0); M by the composite-rigid-body algorithm
    (:func:`golden.robot_scalar.mass_matrix`, exactly symmetric); C the Christoffel symbols of M,
    C_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i), by forward-mode differentiation of the traced
    M with the seed 1/2 (so no multiplication by 1/2 is needed), exactly symmetric in (j, k).
    ``q`` may be an expression of the inputs ``wrt`` with dq/dwrt = I (a predicted q = q_in + h q'):
    the derivatives are taken with respect to ``wrt`` (default ``q``, which must then be inputs)."""
    n = robot.n
    zero = [0.0] * n
    wrt = q if wrt is None else wrt
    grav = rs.rnea(robot, q, zero, zero, g.ops)
    M = rs.mass_matrix(robot, q, g.ops)
    memo = {}

    def dM(i, j, k):          # derivatives on demand, so that each C entry follows its terms in trace order
        return g.derivative(g.lift(M[i][j]), wrt[k], 0.5, memo)
    C = [[[None] * n for _ in range(n)] for _ in range(n)]
    # trace order: by the largest joint index involved (the order that gave the shortest schedules)
    entries = sorted(((i, j, k) for i in range(n) for j in range(n) for k in range(j, n)),
                     key=lambda e: (max(e), e))
    for i, j, k in entries:
        C[i][j][k] = C[i][k][j] = dM(i, j, k) + dM(i, k, j) - dM(j, k, i)
    return M, C, grav


def _k_le_terms(robot, g, inp, opt):
    M, C, grav = le_terms_traced(robot, g, inp["q"])
    return {"M": M, "C": C, "g": grav}


@lru_cache(maxsize=16)
def c_zero_pattern(robot):
    """Entries (i, j, k) of C that the traced le_terms folds to the constant 0 for this robot."""
    g = Graph()
    q = g.input("q", (robot.n,))
    _, C, _ = le_terms_traced(robot, g, q)
    n = robot.n
    return frozenset((i, j, k) for i in range(n) for j in range(n) for k in range(n)
                     if g.cval(g.lift(C[i][j][k])) == 0.0)


def _tree_sum(terms):
    """The sum of ``terms`` as a balanced tree of additions (depth ceil(log2 n))."""
    while len(terms) > 1:
        terms = [terms[i] + terms[i + 1] if i + 1 < len(terms) else terms[i] for i in range(0, len(terms), 2)]
    return terms[0]


def _k_le_accumulate(robot, g, inp, opt):
    """tau_i = (g_i + sum_j C_ijj qd_j^2 + sum_{j<k} C_ijk (2 qd_j) qd_k) + sum_j M_ij qdd_j: C is
    symmetric in (j, k) (as le_terms produces it) and its structural zeros for this robot are
    skipped.  The velocity and gravity part comes first and M q'' last, as a tree: in a control
    period q'' is the end of the controller's solve, so only the n products and a log2(n)-deep sum
    wait for it (the rest is computed while the solve runs)."""
    M, C, gv, qd, qdd = inp["M"], inp["C"], inp["g"], inp["qd"], inp["qdd"]
    n = robot.n
    zeros = c_zero_pattern(robot)
    qd2 = [qd[j] + qd[j] for j in range(n)]
    prods = {}
    for j in range(n):
        for k in range(j, n):
            if any((i, j, k) not in zeros for i in range(n)):
                prods[(j, k)] = qd[j] * qd[k] if j == k else qd2[j] * qd[k]
    tau = []
    for i in range(n):
        vel = [C[i][j][k] * p for (j, k), p in prods.items() if (i, j, k) not in zeros]
        t = gv[i] + _tree_sum(vel) if vel else gv[i]
        tau.append(t + _tree_sum([M[i][j] * qdd[j] for j in range(n)]))
    return {"tau": tau}


def _k_force_loop(robot, g, inp, opt):
    """Eq. 23-28 with the compliance frame's 6-vectors (F, Fd, S, E); for a task of m < 6 rows the
    desired twist's other rows are zero and X_es, X'_es, Xdd_d and the solve keep the task rows."""
    q, qd = inp["q"], inp["qd"]
    J, jdq, xe_base, xde = _error_base(robot, g, q, qd, inp["Td"], _full6(robot, inp["vd"]), range(6))
    Rc = inp["Rc"]
    S, E, A, B = inp["S"], inp["E"], inp["A"], inp["B"]

    def to_c(v):
        return _mtv(Rc, v[:3]) + _mtv(Rc, v[3:])

    def to_base(v):
        return _mv(Rc, v[:3]) + _mv(Rc, v[3:])
    xe_c, xde_c, F_c = to_c(xe_base), to_c(xde), to_c(inp["F"])
    Fd = inp["Fd"]
    dxf = [S[k] * (Fd[k] - F_c[k]) / E[k] for k in range(6)]
    xes = task_rows(robot, to_base([dxf[k] + (1.0 - S[k]) * xe_c[k] for k in range(6)]))
    xdes = task_rows(robot, to_base([(1.0 - S[k]) * xde_c[k] for k in range(6)]))
    m = robot.m
    xdd = [A[k] * xes[k] + B[k] * xdes[k] for k in range(m)]
    qdd = dls_solve(task_rows(robot, J), [xdd[k] - jdq[i] for k, i in enumerate(robot.task)])
    return {"dX_F": dxf, "X_es": xes, "Xd_es": xdes, "Xdd_d": xdd, "qdd": qdd, "lambda2": DLS_LAMBDA2}


def seraji_step(p, state, R, Rd, Rdd, X=None, Xd=None, E=None, Ed=None):
    """:func:`golden.robot_scalar.seraji_step` (same operations, same summation order of F) with
    each gain element consumed by the control law right after it is computed, so that a sequential
    evaluation keeps few values live.  The errors are E = R - X, Ed = Rd - Xd, or given (``E``,
    ``Ed``: a control program forms them from the pose as the prescribed controller does)."""
    m = len(R)
    E = [R[k] - X[k] for k in range(m)] if E is None else E
    Ed = [Rd[k] - Xd[k] for k in range(m)] if Ed is None else Ed
    r = [p["w_p"][k] * E[k] + p["w_v"][k] * Ed[k] for k in range(m)]
    h = 0.5 * p["dt"]
    sig = {"E": E, "Ed": Ed, "R": R, "Rd": Rd, "Rdd": Rdd}
    spec = {"f": ("delta1", "delta2", None), "Kp": ("alpha1", "alpha2", "E"), "Kv": ("beta1", "beta2", "Ed"),
            "C": ("nu1", "nu2", "R"), "B": ("gamma1", "gamma2", "Rd"), "A": ("lambda1", "lambda2", "Rdd")}
    gains, new = {}, {}
    F = [None] * m
    for name, (k1, k2, v) in spec.items():
        g0 = p.get(f"{name}0")
        if v is None:
            y = list(r)
            I = [state[f"I_{name}"][i] + h * (state[f"y_{name}"][i] + y[i]) for i in range(m)]
            gains[name] = [(0.0 if g0 is None else g0[i]) + p[k2] * y[i] + p[k1] * I[i] for i in range(m)]
            F = list(gains[name])
        else:
            y = [[None] * m for _ in range(m)]
            I = [[None] * m for _ in range(m)]
            G = [[None] * m for _ in range(m)]
            for i in range(m):
                for j in range(m):
                    y[i][j] = r[i] * sig[v][j]
                    I[i][j] = state[f"I_{name}"][i][j] + h * (state[f"y_{name}"][i][j] + y[i][j])
                    G[i][j] = (0.0 if g0 is None else g0[i][j]) + p[k2] * y[i][j] + p[k1] * I[i][j]
                    F[i] = F[i] + G[i][j] * sig[v][j]
            gains[name] = G
        new[f"I_{name}"], new[f"y_{name}"] = I, y
    return F, gains, new


def _k_seraji(robot, g, inp, opt):
    m = robot.m
    p = {k: inp[k] for k in ("dt", "w_p", "w_v") + _SERAJI_GAINS}
    for k in ("f0", "Kp0", "Kv0", "C0", "B0", "A0"):
        if k in inp:
            p[k] = inp[k]
    state = {}
    for k in _SERAJI_STATE:
        if k in inp:
            state[k] = inp[k]
        else:
            state[k] = [0.0] * m if k.endswith("_f") else [[0.0] * m for _ in range(m)]
    F, gains, new = seraji_step(p, state, inp["R"], inp["Rd"], inp["Rdd"], inp["X"], inp["Xd"])
    out = {"F": F}
    if "J" in inp:
        J = inp["J"]
        out["tau"] = [sum(J[k][i] * F[k] for k in range(m)) for i in range(robot.n)]
    out.update(gains)
    out.update(new)
    return out


_BUILDERS = {
    "fk": _k_fk, "kinematics": _k_kinematics, "jacobian": _k_jacobian, "cartesian_error": _k_cartesian_error,
    "controller": _k_controller,
    "rnea": _k_rnea, "le_terms": _k_le_terms, "le_accumulate": _k_le_accumulate, "force_loop": _k_force_loop,
    "seraji": _k_seraji,
}

KERNELS = {
    "fk": KernelSpec("fk", ("q",), (), ("T", "x"), "forward kinematics T_n (4x4) and x = (p, roll, pitch, yaw)"),
    "jacobian": KernelSpec("jacobian", ("q", "qd"), (), ("J", "Jdot_qd"),
                           "geometric Jacobian (6 x n, base frame) and J' q'"),
    "kinematics": KernelSpec("kinematics", ("q", "qd"), (), ("T", "x", "J", "Jdot_qd"),
                             "fk and jacobian in one program (shared subexpressions)"),
    "cartesian_error": KernelSpec("cartesian_error", ("q", "qd", "Td", "vd"), (),
                                  ("T", "dT", "xe", "xe_base", "xde", "xd"), "Cartesian error, eq. 9-14"),
    "controller": KernelSpec("controller", ("q", "qd", "Td", "vd", "A", "B"), ("xdd_ff",),
                             ("qdd", "xdd", "xe", "xde", "lambda2"),
                             "Cartesian controller eq. 21-22 (damped normal equations, diagonal A, B)"),
    "rnea": KernelSpec("rnea", ("q", "qd", "qdd"), (), ("tau",), "recursive Newton-Euler inverse dynamics"),
    "le_terms": KernelSpec("le_terms", ("q",), (), ("M", "C", "g"), "Lagrange-Euler terms M, C, g"),
    "le_accumulate": KernelSpec("le_accumulate", ("M", "C", "g", "qd", "qdd"), (), ("tau",),
                                "tau = M q'' + q'^T C q' + g"),
    "force_loop": KernelSpec("force_loop", ("q", "qd", "Td", "vd", "F", "Fd", "Rc", "S", "E", "A", "B"), (),
                             ("dX_F", "X_es", "Xd_es", "Xdd_d", "qdd", "lambda2"),
                             "force/compliance loop, eq. 23-28 (diagonal S, E, A, B)"),
    "seraji": KernelSpec("seraji", ("R", "Rd", "Rdd", "X", "Xd", "dt", "w_p", "w_v") + _SERAJI_GAINS,
                         ("J", "f0", "Kp0", "Kv0", "C0", "B0", "A0") + _SERAJI_STATE,
                         ("F", "tau") + _SERAJI_NAMES + _SERAJI_STATE,
                         "Seraji's adaptive controller: one adaptation step and the control law"),
}

# optional inputs compiled in by default (``microasm compile``): the Seraji state and J
DEFAULT_OPTIONAL = {"seraji": ("J",) + _SERAJI_STATE}


def trace_kernel(name, robot, g, inputs):
    """The traced outputs (name -> nested lists of T) of kernel ``name`` on ``inputs`` (name -> nested
    lists of traced values or numbers of graph ``g``): for composing kernels into one entry."""
    return _BUILDERS[name](robot, g, inputs, tuple(k for k in KERNELS[name].optional if k in inputs))


def _trace_into(g, cache, name, robot, optional):
    spec = KERNELS[name]
    shapes = input_shapes(robot, name)
    inp = {}
    for k in spec.inputs + tuple(k for k in spec.optional if k in optional):
        if k not in cache:
            cache[k] = g.input(k, shapes[k])
        inp[k] = cache[k]
    return _BUILDERS[name](robot, g, inp, optional)


def _optional(name, optional):
    spec = KERNELS[name]
    optional = DEFAULT_OPTIONAL.get(name, ()) if optional is None else tuple(optional)
    bad = [k for k in optional if k not in spec.optional]
    if bad:
        raise ValueError(f"kernel '{name}': unknown optional input(s) {', '.join(bad)}")
    return optional


def build(name, robot, optional=None) -> Graph:
    """Trace kernel ``name`` for ``robot``; ``optional`` names the optional inputs present
    (default: ``DEFAULT_OPTIONAL``)."""
    optional = _optional(name, optional)
    g = Graph()
    outs = _trace_into(g, {}, name, robot, optional)
    for k in KERNELS[name].outputs:
        if k in outs:
            g.output(k, outs[k])
    return g


def build_union(parts, robot) -> Graph:
    """One graph holding several kernels' outputs (``parts``: (kernel, output names or None)), inputs
    of the same name shared, so common subexpressions are counted once.  Outputs are named
    ``kernel.output``; names starting with ``_`` are internal intermediate values."""
    g = Graph()
    cache = {}
    for name, outs_wanted in parts:
        outs = _trace_into(g, cache, name, robot, _optional(name, None))
        for k in (KERNELS[name].outputs if outs_wanted is None else outs_wanted):
            if k in outs:
                g.output(f"{name}.{k}", outs[k])
    return g


def compile_kernel(name, robot, fmt="binary32", optional=None, nregs=None, progress=None):
    """Compile kernel ``name`` for ``robot`` in format ``fmt``.  A robot number that overflows the
    format (``golden.robots.check_format``), or a constant derived from them that does, raises
    ``golden.robots.RobotError`` (one line naming the file, and the link and key where known)."""
    from golden.robots import RobotError, check_format
    from rtl import isa
    F = fmt if isinstance(fmt, isa.Format) else isa.FORMATS.get(fmt)
    if F is not None:                   # an unknown format name is compile_graph's error to report
        check_format(robot, F)
    g = build(name, robot, optional)
    header = (f"robot: {robot.name} ({robot.source})",)
    try:
        return compile_graph(g, name=name, fmt=fmt, nregs=nregs or isa.NUM_FREGS, header=header,
                             progress=progress)
    except FloatingPointError:
        raise RobotError(f"{robot.source}: a constant the {name} kernel derives from the robot's numbers "
                         f"overflows {F.name if F else fmt}") from None


def sample_inputs(name, robot, rng, min_sigma=0.05):
    """Realistic random inputs for kernel ``name`` (a dict of float64 arrays): joint values within
    the limits, a desired pose near the actual one, positive gains; for the controller and force loop
    a configuration whose Jacobian has sigma_min >= ``min_sigma``; le_accumulate's M, C, g from the
    float64 reference at a random q."""
    import numpy as np

    from golden import robot as ref
    n = robot.n

    def joint_q():
        while True:
            q = np.empty(n)
            for i, link in enumerate(robot.links):
                lo, hi = link.qlim if link.qlim else ((-1.5, 1.5) if link.revolute else (0.3, 1.2))
                q[i] = rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))
            J = ref.jacobian_matrix(robot, q)[list(robot.task)]
            if np.linalg.svd(J, compute_uv=False)[-1] >= min_sigma:
                return q

    spec = KERNELS[name]
    q = joint_q()
    qd, qdd = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    T = ref.fk(robot, q)["T"]
    Td = T.copy()
    Td[:3, :3] = T[:3, :3] @ ref.R_from_rpy(rng.uniform(-0.05, 0.05, 3))
    Td[:3, 3] += rng.uniform(-0.02, 0.02, 3)
    m = robot.m
    out = {"q": q, "qd": qd, "qdd": qdd, "Td": Td, "vd": rng.uniform(-0.2, 0.2, m),
           "A": rng.uniform(10, 50, m), "B": rng.uniform(5, 15, m)}
    if name == "le_accumulate":
        t = ref.le_terms(robot, q)
        out.update(M=t["M"], C=t["C"], g=t["g"])
    if name == "force_loop":
        out.update(F=rng.uniform(-10, 10, 6), Fd=rng.uniform(-10, 10, 6),
                   Rc=ref.R_from_rpy(rng.uniform(-1, 1, 3)), S=rng.integers(0, 2, 6).astype(float),
                   E=rng.uniform(100, 1000, 6))
    if name == "seraji":
        for k in ("R", "Rd", "Rdd", "X", "Xd"):
            out[k] = rng.uniform(-1, 1, m)
        out.update(dt=np.float64(1e-3), w_p=rng.uniform(1, 10, m), w_v=rng.uniform(0.5, 2, m),
                   J=ref.jacobian_matrix(robot, q)[list(robot.task)])
        for k in _SERAJI_GAINS:
            out[k] = np.float64(rng.uniform(0.1, 5))
        for k in _SERAJI_STATE:
            out[k] = rng.uniform(-0.1, 0.1, (m,) if k.endswith("_f") else (m, m))
    return {k: np.asarray(out[k], dtype=np.float64) for k in spec.inputs + spec.optional if k in out}
