"""float64 reference robot mathematics for RAP's kernels (documented in ``docs/robots.md``).

Every function takes a :class:`golden.robots.Robot` and NumPy arrays.  The kernel-level
functions (``fk``, ``jacobian``, ``cartesian_error``, ``controller``, ``rnea``, ``le_terms``,
``le_accumulate``, ``force_loop``, ``seraji``) return a ``dict`` of named arrays whose keys are
the JSON names used by ``microasm eval``; :data:`KERNELS` and :func:`evaluate` map a kernel name
and a JSON-style input dict to its outputs.

Conventions (the RAP paper's eq. numbers in brackets):

* Standard DH, A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i); T_n = A_1 ... A_n [1, 3].
* x = (p_x, p_y, p_z, roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll) [2].
* The Jacobian is geometric, in the base frame, rows [v; w] [5]; ``Jdot_qd`` = J' q' [6, 7].
* The Cartesian error x_e (eq. 9-11) is read from dT_e = T_na^-1 T_nd and is expressed in the
  actual end-effector frame; ``xe_base`` is the same vector rotated into the base frame.
* Coriolis/centrifugal coefficients ``C`` have shape (n, n, n) with
  tau_c[i] = sum_jk C[i, j, k] qd[j] qd[k] and C[i, j, k] = C[i, k, j] (the h_ijk of the
  Uicker-Kahn Lagrange-Euler formulation).
* A robot's task (``robot.task``, m <= 6 rows of [v; w], e.g. (x, y) for a planar two-link arm):
  the kernel-level outputs keep those rows of x, J, J' q', the errors and the commanded
  accelerations, and take m-vectors for vd, A, B, xdd_ff (all six rows for a spatial arm).
* Rigid-body torques exclude motor inertia and friction; ``motor=True`` adds G^2 Jm qdd_i and
  ``friction=True`` adds |G| (B |G| qd_i + Tc(sign qd_i)).
"""

import math

import numpy as np

from golden.robots import Robot, exact_cos_sin

__all__ = [
    "task_rows", "task_full6", "link_transform", "link_transforms", "fk", "rpy_from_R", "R_from_rpy", "jacobian_matrix",
    "jdot_qd", "jacobian", "differential_motion", "desired_twist", "cartesian_error",
    "DLS_SIGMA_THRESHOLD", "DLS_LAMBDA_MAX", "solve_acceleration", "controller", "rnea",
    "le_terms", "le_accumulate", "le_tau", "motor_friction_torque", "energy", "forward_dynamics",
    "force_loop_terms", "force_loop", "SERAJI_GAINS", "SERAJI_STATE", "seraji_initial_state",
    "seraji_step", "seraji", "KERNELS", "evaluate",
]


def task_rows(robot: Robot, v) -> np.ndarray:
    """The task rows (``robot.task``) of a 6-vector or of a 6-row matrix."""
    return np.asarray(v)[list(robot.task)]


def task_full6(robot: Robot, v) -> np.ndarray:
    """A task vector (m) in the task rows of a 6-vector, zero elsewhere."""
    out = np.zeros(6)
    out[list(robot.task)] = _vec(v, robot.m, "task vector")
    return out


def _cross(a, b):
    """The cross product of two 3-vectors (the operations of ``numpy.cross``, without its overhead)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _vec(x, n=None, name="array"):
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1 or (n is not None and a.shape[0] != n):
        raise ValueError(f"{name} must be a vector of {n} numbers, got shape {a.shape}")
    return a


def _mat(x, shape, name="array"):
    a = np.asarray(x, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    return a


def _gain(x, m, name):
    """A gain given as an m-vector (diagonal) or an m x m matrix."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape == (m,):
        return np.diag(a)
    if a.shape == (m, m):
        return a
    raise ValueError(f"{name} must be a {m}-vector (diagonal) or a {m}x{m} matrix, got shape {a.shape}")


# --------------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------------

def link_transform(link, qi: float) -> np.ndarray:
    """A_i (4x4) for joint value qi."""
    if link.revolute:
        th = link.theta + qi
        ct, st = math.cos(th), math.sin(th)
        d = link.d
    else:
        ct, st = exact_cos_sin(link.theta)
        d = link.d + qi
    ca, sa = link.cos_alpha, link.sin_alpha
    a = link.a
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def link_transforms(robot: Robot, q) -> list:
    """[0T_0 = I, 0T_1, ..., 0T_n] (each 4x4)."""
    q = _vec(q, robot.n, "q")
    Ts = [np.eye(4)]
    for link, qi in zip(robot.links, q):
        Ts.append(Ts[-1] @ link_transform(link, float(qi)))
    return Ts


def rpy_from_R(R) -> np.ndarray:
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll); pitch in [-pi/2, pi/2] (uses
    atan2 and sqrt only: pitch = atan2(-R31, sqrt(R11^2 + R21^2))).  Degenerate at |pitch| = pi/2."""
    roll = math.atan2(R[2, 1], R[2, 2])
    pitch = math.atan2(-R[2, 0], math.sqrt(R[0, 0] ** 2 + R[1, 0] ** 2))
    yaw = math.atan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def R_from_rpy(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def fk(robot: Robot, q) -> dict:
    """Forward kinematics [eq. 1-4]: ``T`` = T_n (4x4), ``x`` = the task rows of
    (p, roll, pitch, yaw) (m; yaw is the angle about z of a planar arm)."""
    T = link_transforms(robot, q)[-1]
    return {"T": T, "x": task_rows(robot, np.concatenate([T[:3, 3], rpy_from_R(T[:3, :3])]))}


def jacobian_matrix(robot: Robot, q, Ts=None) -> np.ndarray:
    """Geometric Jacobian in the base frame (6 x n), rows [v; w]: column i is
    [z_{i-1} x (p_n - o_{i-1}); z_{i-1}] for a revolute joint, [z_{i-1}; 0] for a prismatic one."""
    Ts = link_transforms(robot, q) if Ts is None else Ts
    pn = Ts[-1][:3, 3]
    J = np.zeros((6, robot.n))
    for i, link in enumerate(robot.links):
        z, o = Ts[i][:3, 2], Ts[i][:3, 3]
        if link.revolute:
            J[:3, i] = _cross(z, pn - o)
            J[3:, i] = z
        else:
            J[:3, i] = z
    return J


def jdot_qd(robot: Robot, q, qd, Ts=None) -> np.ndarray:
    """J' q' (6): the end-effector's classical acceleration [a; alpha] when q'' = 0 [eq. 6-7].

    Column by column: with w_{i-1} the angular velocity of frame i-1, z' = w_{i-1} x z,
    o'_{i-1} the velocity of origin i-1 and p' = v_n, a revolute column's derivative is
    [z' x (p_n - o) + z x (p' - o'); z'] and a prismatic one's [z'; 0]."""
    q = _vec(q, robot.n, "q")
    qd = _vec(qd, robot.n, "qd")
    Ts = link_transforms(robot, q) if Ts is None else Ts
    J = jacobian_matrix(robot, q, Ts)
    pn = Ts[-1][:3, 3]
    pn_dot = J[:3] @ qd
    out = np.zeros(6)
    w = np.zeros(3)            # angular velocity of frame i-1
    for i, link in enumerate(robot.links):
        z, o = Ts[i][:3, 2], Ts[i][:3, 3]
        # velocity of origin i-1: contributions of joints 1..i-1 evaluated at o_{i-1}
        o_dot = np.zeros(3)
        for j in range(i):
            zj, oj = Ts[j][:3, 2], Ts[j][:3, 3]
            if robot.links[j].revolute:
                o_dot += _cross(zj, o - oj) * qd[j]
            else:
                o_dot += zj * qd[j]
        z_dot = _cross(w, z)
        if link.revolute:
            out[:3] += (_cross(z_dot, pn - o) + _cross(z, pn_dot - o_dot)) * qd[i]
            out[3:] += z_dot * qd[i]
            w = w + z * qd[i]
        else:
            out[:3] += z_dot * qd[i]
    return out


def jacobian(robot: Robot, q, qd) -> dict:
    """``J`` (the task rows of the 6 x n base-frame Jacobian [v; w]) and ``Jdot_qd`` (its task rows)."""
    Ts = link_transforms(robot, q)
    return {"J": task_rows(robot, jacobian_matrix(robot, q, Ts)),
            "Jdot_qd": task_rows(robot, jdot_qd(robot, q, qd, Ts))}


# --------------------------------------------------------------------------------------------
# Cartesian error and controller (eq. 8-22)
# --------------------------------------------------------------------------------------------

def differential_motion(dT) -> np.ndarray:
    """(x_e, y_e, z_e, dx, dy, dz) of a near-identity transform [eq. 10-11].

    The translation is dT's last column; the rotation is the vee of the skew-symmetric part,
    dx = (dT[2,1] - dT[1,2]) / 2 etc., which equals eq. 10's elements for a small rotation and is
    exact to second order (R = I + [d]x + [d]x^2/2 + ..., [d]x^2 is symmetric)."""
    dT = np.asarray(dT, dtype=np.float64)
    return np.array([dT[0, 3], dT[1, 3], dT[2, 3],
                     0.5 * (dT[2, 1] - dT[1, 2]),
                     0.5 * (dT[0, 2] - dT[2, 0]),
                     0.5 * (dT[1, 0] - dT[0, 1])])


def _inv_T(T):
    R, p = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ p
    return out


def _rot6(R, v):
    return np.concatenate([R @ v[:3], R @ v[3:]])


def desired_twist(Td_now, Td_next, dt: float) -> np.ndarray:
    """Desired velocity from two samples of T_nd [eq. 14]: the differential motion of
    T_nd(t)^-1 T_nd(t + dt) divided by dt, rotated into the base frame (6, [v; w])."""
    Td_now = _mat(Td_now, (4, 4), "Td_now")
    dm = differential_motion(_inv_T(Td_now) @ _mat(Td_next, (4, 4), "Td_next")) / dt
    return _rot6(Td_now[:3, :3], dm)


def cartesian_error(robot: Robot, q, qd, Td, vd) -> dict:
    """Cartesian position and velocity error [eq. 8-14].

    Inputs: ``q``, ``qd`` (n), ``Td`` desired pose T_nd (4x4, base frame), ``vd`` desired twist
    (6, base frame [v; w], e.g. from :func:`desired_twist`).
    Outputs: ``T`` actual pose T_na, ``dT`` = T_na^-1 T_nd (eq. 9), ``xe`` the differential
    motion of dT (eq. 10-11, end-effector frame), ``xe_base`` = diag(R_a, R_a) xe (base frame),
    ``xde`` = vd - J q' (eq. 12-13, base frame), ``xd`` = J q' (actual twist)."""
    Td = _mat(Td, (4, 4), "Td")
    vd = _vec(vd, robot.m, "vd")
    Ts = link_transforms(robot, q)
    T = Ts[-1]
    dT = _inv_T(T) @ Td
    xe = differential_motion(dT)
    xd = task_rows(robot, jacobian_matrix(robot, q, Ts) @ _vec(qd, robot.n, "qd"))
    return {"T": T, "dT": dT, "xe": task_rows(robot, xe), "xe_base": task_rows(robot, _rot6(T[:3, :3], xe)),
            "xde": vd - xd, "xd": xd}


# Damped least squares: when the smallest singular value sigma_min of J is below
# DLS_SIGMA_THRESHOLD the damping lambda^2 = DLS_LAMBDA_MAX^2 (1 - (sigma_min / threshold)^2) is
# used; it is 0 at the threshold, so q'' is continuous there, and DLS_LAMBDA_MAX^2 at a singularity,
# where |q''| <= |xdd| / (2 DLS_LAMBDA_MAX).  J's singular values mix metres (position rows) and 1
# (orientation rows); over random PUMA 560 configurations the median sigma_min is 0.08 and 10 % are
# below 0.008 (Stanford arm: 0.21 and 0.028).
DLS_SIGMA_THRESHOLD = 0.02
DLS_LAMBDA_MAX = 0.05


def solve_acceleration(J, xdd, threshold=DLS_SIGMA_THRESHOLD, lambda_max=DLS_LAMBDA_MAX):
    """Solve J q'' = xdd [eq. 22]: LU (``numpy.linalg.solve``) for a square J with
    sigma_min >= threshold, otherwise damped least squares
    q'' = J^T (J J^T + lambda^2 I)^-1 xdd (minimum-norm least squares when lambda = 0).
    Returns (q'', sigma_min, lambda^2)."""
    J = np.asarray(J, dtype=np.float64)
    m, n = J.shape
    smin = float(np.linalg.svd(J, compute_uv=False)[-1])   # smallest of the min(m, n) values
    if m == n and smin >= threshold:
        return np.linalg.solve(J, xdd), smin, 0.0
    lam2 = lambda_max ** 2 * (1.0 - (smin / threshold) ** 2) if smin < threshold else 0.0
    if lam2 == 0.0:
        return np.linalg.lstsq(J, xdd, rcond=None)[0], smin, 0.0
    return J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(m), xdd), smin, lam2


def controller(robot: Robot, q, qd, Td, vd, A, B, xdd_ff=None) -> dict:
    """The Cartesian controller of eq. 21-22: q''_d = J^-1 (A x_e + B x'_e - J' q').

    Inputs: ``q``, ``qd``, ``Td``, ``vd`` as in :func:`cartesian_error`; ``A``, ``B`` (6-vectors
    = diagonal, or 6x6), positive for a stable error response; ``xdd_ff`` an optional desired
    Cartesian acceleration added to the feedback (zero in the paper).  All Cartesian vectors are in
    the base frame (x_e is ``xe_base``).  Outputs: ``qdd`` (n), ``xdd`` the commanded Cartesian
    acceleration A x_e + B x'_e (+ ff), ``xe``, ``xde``, ``sigma_min`` of J and ``lambda2``
    (the damping used, 0 when J was solved exactly)."""
    err = cartesian_error(robot, q, qd, Td, vd)
    jac = jacobian(robot, q, qd)
    A = _gain(A, robot.m, "A")
    B = _gain(B, robot.m, "B")
    xdd = A @ err["xe_base"] + B @ err["xde"]
    if xdd_ff is not None:
        xdd = xdd + _vec(xdd_ff, robot.m, "xdd_ff")
    qdd, smin, lam2 = solve_acceleration(jac["J"], xdd - jac["Jdot_qd"])
    return {"qdd": qdd, "xdd": xdd, "xe": err["xe_base"], "xde": err["xde"],
            "sigma_min": np.float64(smin), "lambda2": np.float64(lam2)}


# --------------------------------------------------------------------------------------------
# Inverse dynamics: recursive Newton-Euler
# --------------------------------------------------------------------------------------------

def motor_friction_torque(robot: Robot, qd, qdd, motor=True, friction=True) -> np.ndarray:
    """Joint torque of the motors' armature inertia (G^2 Jm q'') and friction
    (|G| (B |G| q' + Tc+ if q' > 0, Tc- if q' < 0)), all referred to the link side."""
    qd = _vec(qd, robot.n, "qd")
    qdd = _vec(qdd, robot.n, "qdd")
    tau = np.zeros(robot.n)
    for i, link in enumerate(robot.links):
        if motor:
            tau[i] += link.G ** 2 * link.Jm * qdd[i]
        if friction:
            g = abs(link.G)
            tc = link.Tc[0] if qd[i] > 0 else link.Tc[1] if qd[i] < 0 else 0.0
            tau[i] += g * (link.B * g * qd[i] + tc)
    return tau


def rnea(robot: Robot, q, qd, qdd, gravity=None, motor=False, friction=False) -> dict:
    """Recursive Newton-Euler inverse dynamics in the base frame: ``tau`` (n) from ``q``, ``qd``,
    ``qdd``.  Gravity is the robot's (or ``gravity``), applied as a base acceleration -g."""
    q = _vec(q, robot.n, "q")
    qd = _vec(qd, robot.n, "qd")
    qdd = _vec(qdd, robot.n, "qdd")
    g = np.asarray(robot.gravity if gravity is None else gravity, dtype=np.float64)
    Ts = link_transforms(robot, q)
    n = robot.n
    w = np.zeros(3)
    wd = np.zeros(3)
    a = -g                              # linear acceleration of origin i-1
    F, N, c, o = [], [], [], []
    for i, link in enumerate(robot.links):
        z, o_prev = Ts[i][:3, 2], Ts[i][:3, 3]
        Ri, oi = Ts[i + 1][:3, :3], Ts[i + 1][:3, 3]
        r = oi - o_prev
        if link.revolute:
            wd = wd + z * qdd[i] + _cross(w, z) * qd[i]
            w = w + z * qd[i]
            a = a + _cross(wd, r) + _cross(w, _cross(w, r))
        else:
            a = a + _cross(wd, r) + _cross(w, _cross(w, r)) + 2 * _cross(w, z) * qd[i] + z * qdd[i]
        rc = Ri @ np.asarray(link.com)
        ac = a + _cross(wd, rc) + _cross(w, _cross(w, rc))
        Ib = Ri @ np.asarray(link.inertia) @ Ri.T
        F.append(link.mass * ac)
        N.append(Ib @ wd + _cross(w, Ib @ w))
        c.append(oi + rc)
        o.append(oi)
    tau = np.zeros(n)
    f = np.zeros(3)
    nm = np.zeros(3)
    for i in range(n - 1, -1, -1):
        o_prev, z = Ts[i][:3, 3], Ts[i][:3, 2]
        nm = nm + _cross(o[i] - o_prev, f) + N[i] + _cross(c[i] - o_prev, F[i])
        f = f + F[i]
        tau[i] = nm @ z if robot.links[i].revolute else f @ z
    if motor or friction:
        tau = tau + motor_friction_torque(robot, qd, qdd, motor, friction)
    return {"tau": tau}


# --------------------------------------------------------------------------------------------
# Inverse dynamics: Lagrange-Euler terms (Uicker-Kahn, 4x4 matrices)
# --------------------------------------------------------------------------------------------

_QR = np.array([[0.0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
_QP = np.array([[0.0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]])


def _pseudo_inertia(link) -> np.ndarray:
    """J_i = integral of r r^T dm (4x4, link frame), r = (x, y, z, 1)."""
    m = link.mass
    c = np.asarray(link.com)
    Io = np.asarray(link.inertia) + m * (c @ c * np.eye(3) - np.outer(c, c))   # about the origin
    out = np.zeros((4, 4))
    out[:3, :3] = 0.5 * np.trace(Io) * np.eye(3) - Io
    out[:3, 3] = out[3, :3] = m * c
    out[3, 3] = m
    return out


def le_terms(robot: Robot, q, gravity=None, motor=False) -> dict:
    """Lagrange-Euler terms at ``q``: ``M`` (n x n) inertia matrix, ``C`` (n x n x n)
    Coriolis/centrifugal coefficients with tau_c[i] = sum_jk C[i,j,k] qd_j qd_k, ``g`` (n)
    gravity torques.  M_ik = sum_{j>=max(i,k)} tr(U_jk J_j U_ji^T),
    C[i,k,m] = sum_{j>=max(i,k,m)} tr(U_jkm J_j U_ji^T), g_i = -sum_{j>=i} m_j g^T U_ji r_j,
    with U_ij = dT_i/dq_j = D_j T_i, D_j = T_{j-1} Q_j T_{j-1}^-1 and U_ijk = D_min D_max T_i.
    ``motor=True`` adds G_i^2 Jm_i to M's diagonal."""
    q = _vec(q, robot.n, "q")
    g = np.asarray(robot.gravity if gravity is None else gravity, dtype=np.float64)
    n = robot.n
    Ts = link_transforms(robot, q)
    D = [Ts[j] @ (_QR if robot.links[j].revolute else _QP) @ _inv_T(Ts[j]) for j in range(n)]
    # U[i][j] = d 0T_{i+1} / d q_j (0-based), zero for j > i
    U = [[D[j] @ Ts[i + 1] if j <= i else None for j in range(n)] for i in range(n)]
    Jp = [_pseudo_inertia(link) for link in robot.links]
    M = np.zeros((n, n))
    C = np.zeros((n, n, n))
    gv = np.zeros(n)
    gt = np.append(g, 0.0)
    for j in range(n):                       # link j
        UJ = [U[j][i] @ Jp[j] for i in range(j + 1)]
        for i in range(j + 1):
            for k in range(j + 1):
                M[i, k] += np.vdot(UJ[k], U[j][i])               # tr(U_jk J U_ji^T)
            rbar = np.append(np.asarray(robot.links[j].com), 1.0)
            gv[i] -= robot.links[j].mass * (gt @ U[j][i] @ rbar)
        for k in range(j + 1):
            for m_ in range(k, j + 1):
                Ujkm_J = D[k] @ D[m_] @ Ts[j + 1] @ Jp[j]
                for i in range(j + 1):
                    v = np.vdot(Ujkm_J, U[j][i])
                    C[i, k, m_] += v
                    if m_ != k:
                        C[i, m_, k] += v
    if motor:
        M = M + np.diag([link.G ** 2 * link.Jm for link in robot.links])
    return {"M": M, "C": C, "g": gv}


def le_accumulate(M, C, g, qd, qdd) -> dict:
    """tau = M q'' + q'^T C q' + g, i.e. tau_i = sum_j M_ij qdd_j + sum_jk C_ijk qd_j qd_k + g_i."""
    M = np.asarray(M, dtype=np.float64)
    n = M.shape[0]
    C = _mat(C, (n, n, n), "C")
    qd = _vec(qd, n, "qd")
    qdd = _vec(qdd, n, "qdd")
    return {"tau": M @ qdd + np.einsum("ijk,j,k->i", C, qd, qd) + _vec(g, n, "g")}


def le_tau(robot: Robot, q, qd, qdd, motor=False, friction=False) -> np.ndarray:
    """Torque by the Lagrange-Euler terms (compare :func:`rnea`)."""
    t = le_terms(robot, q, motor=motor)
    tau = le_accumulate(t["M"], t["C"], t["g"], qd, qdd)["tau"]
    if friction:
        tau = tau + motor_friction_torque(robot, qd, qdd, motor=False, friction=True)
    return tau


def energy(robot: Robot, q, qd) -> tuple[float, float]:
    """(kinetic, potential) energy of the rigid arm; potential is -sum m_i g . c_i."""
    t = le_terms(robot, q)
    Ts = link_transforms(robot, q)
    g = np.asarray(robot.gravity)
    pe = -sum(link.mass * g @ (Ts[i + 1][:3, :3] @ np.asarray(link.com) + Ts[i + 1][:3, 3])
              for i, link in enumerate(robot.links))
    qd = _vec(qd, robot.n, "qd")
    return 0.5 * qd @ t["M"] @ qd, float(pe)


def forward_dynamics(robot: Robot, q, qd, tau=None) -> np.ndarray:
    """q'' = M^-1 (tau - q'^T C q' - g) (rigid body)."""
    t = le_terms(robot, q)
    qd = _vec(qd, robot.n, "qd")
    rhs = -np.einsum("ijk,j,k->i", t["C"], qd, qd) - t["g"]
    if tau is not None:
        rhs = rhs + _vec(tau, robot.n, "tau")
    return np.linalg.solve(t["M"], rhs)


# --------------------------------------------------------------------------------------------
# Force/compliance loop (eq. 23-28)
# --------------------------------------------------------------------------------------------

def force_loop_terms(xe_c, xde_c, F_c, Fd_c, S, E, Rc, A, B) -> dict:
    """Eq. 24-28 in the compliance frame C.  ``xe_c`` = cX_d - cX_a, ``xde_c`` = cX'_d - cX'_a,
    ``F_c`` actual and ``Fd_c`` desired wrench, all 6-vectors in frame C; ``S`` the compliance
    selection (6-vector, the diagonal: 1 = force controlled, 0 = position controlled); ``E`` the
    stiffness (6-vector diagonal or 6x6, invertible); ``Rc`` the orientation of C in the base
    frame (3x3); ``A``, ``B`` as in :func:`controller`.
    dX_Fs = E^-1 S (Fd - F) (eq. 27, by solving E dX_Fs = S (Fd - F));
    X_es = dX_Fs + (I - S) xe (eq. 25); X'_es = (I - S) xde (eq. 26); both rotated into the base
    frame by diag(Rc, Rc); Xdd_d = A X_es + B X'_es (eq. 28)."""
    S = _vec(S, 6, "S")
    E = _gain(E, 6, "E")
    Rc = _mat(Rc, (3, 3), "Rc")
    dxf = np.linalg.solve(E, S * (_vec(Fd_c, 6, "Fd") - _vec(F_c, 6, "F")))
    xes_c = dxf + (1.0 - S) * _vec(xe_c, 6, "xe")
    xdes_c = (1.0 - S) * _vec(xde_c, 6, "xde")
    xes, xdes = _rot6(Rc, xes_c), _rot6(Rc, xdes_c)
    xdd = _gain(A, 6, "A") @ xes + _gain(B, 6, "B") @ xdes
    return {"dX_F": dxf, "X_es": xes, "Xd_es": xdes, "Xdd_d": xdd}


def force_loop(robot: Robot, q, qd, Td, vd, F, Fd, Rc, S, E, A, B) -> dict:
    """The sensory loop of Fig. 2: the Cartesian error (base frame) and the measured wrench ``F``
    (base frame [force; torque]) are rotated into frame C (orientation ``Rc``), the desired wrench
    ``Fd`` is given in C; :func:`force_loop_terms` gives ``X_es``, ``Xd_es``, ``Xdd_d`` (base) and
    the joint acceleration ``qdd`` solves J q'' = Xdd_d - J' q' as in :func:`controller`.
    For a task of m < 6 rows, ``vd``, ``A``, ``B`` are m-vectors (the other rows of the desired twist
    are zero), ``F``, ``Fd``, ``S``, ``E`` stay 6-vectors, and X_es, Xd_es, Xdd_d keep the task rows."""
    Rc = _mat(Rc, (3, 3), "Rc")
    Ts = link_transforms(robot, q)
    R = Ts[-1][:3, :3]
    xe6 = _rot6(R, differential_motion(_inv_T(Ts[-1]) @ _mat(Td, (4, 4), "Td")))
    xde6 = task_full6(robot, vd) - jacobian_matrix(robot, q, Ts) @ _vec(qd, robot.n, "qd")
    jac = jacobian(robot, q, qd)
    zero = np.zeros(6)
    out = force_loop_terms(_rot6(Rc.T, xe6), _rot6(Rc.T, xde6), _rot6(Rc.T, _vec(F, 6, "F")), Fd, S, E, Rc,
                           zero, zero)
    for k in ("X_es", "Xd_es"):
        out[k] = task_rows(robot, out[k])
    out["Xdd_d"] = _gain(A, robot.m, "A") @ out["X_es"] + _gain(B, robot.m, "B") @ out["Xd_es"]
    qdd, smin, lam2 = solve_acceleration(jac["J"], out["Xdd_d"] - jac["Jdot_qd"])
    out.update(qdd=qdd, sigma_min=np.float64(smin), lambda2=np.float64(lam2))
    return out


# --------------------------------------------------------------------------------------------
# Seraji's adaptive Cartesian controller (Seraji, eq. 23 and 39-51)
# --------------------------------------------------------------------------------------------

# gain name -> (integral gain, proportional gain, right-hand factor of the outer product r(t) v')
SERAJI_GAINS = {
    "f": ("delta1", "delta2", None),      # auxiliary input f(t), eq. 39 / 46 (integrand r(t))
    "Kp": ("alpha1", "alpha2", "E"),      # position feedback, eq. 40 / 47
    "Kv": ("beta1", "beta2", "Ed"),       # velocity feedback, eq. 41 / 48
    "C": ("nu1", "nu2", "R"),             # feedforward on R, eq. 42 / 49
    "B": ("gamma1", "gamma2", "Rd"),      # feedforward on R', eq. 43 / 50
    "A": ("lambda1", "lambda2", "Rdd"),   # feedforward on R'', eq. 44 / 51
}
SERAJI_STATE = tuple(f"I_{k}" for k in SERAJI_GAINS) + tuple(f"y_{k}" for k in SERAJI_GAINS)


def seraji_initial_state(m: int = 6) -> dict:
    """Zero integrals and zero previous integrands (exact when the initial error is zero, the case
    the paper assumes for eq. 46-51)."""
    st = {}
    for k in SERAJI_GAINS:
        shape = (m,) if k == "f" else (m, m)
        st[f"I_{k}"] = np.zeros(shape)
        st[f"y_{k}"] = np.zeros(shape)
    return st


def seraji_step(params: dict, state: dict, R, Rd, Rdd, X, Xd) -> dict:
    """One sampling period of Seraji's controller.

    Signals (m-vectors, Cartesian, m = 6 for an arm): reference ``R``, ``Rd``, ``Rdd``; actual
    ``X``, ``Xd``.  E = R - X, Ed = Rd - Xd and r = diag(w_p) E + diag(w_v) Ed (eq. 45).
    Integrands (outer products): y_f = r, y_Kp = r E^T, y_Kv = r Ed^T, y_C = r R^T, y_B = r Rd^T,
    y_A = r Rdd^T; each gain G(t) = G(0) + k2 y(t) + k1 integral_0^t y (eq. 46-51),
    the integral advanced by the trapezoidal rule I += dt/2 (y_prev + y).  Control law (eq. 23):
    F = f + Kp E + Kv Ed + C R + B Rd + A Rdd.

    ``params``: ``dt``; ``w_p``, ``w_v`` (m-vectors); scalars delta1, delta2, alpha1, alpha2,
    beta1, beta2, nu1, nu2, gamma1, gamma2, lambda1, lambda2 (the *1 integral gains positive, the
    *2 proportional gains >= 0); initial gains ``f0`` (m), ``Kp0``, ``Kv0``, ``C0``, ``B0``, ``A0``
    (m x m; default zero).  ``state``: I_<gain> and y_<gain> (see :func:`seraji_initial_state`).
    Returns ``F`` (m), the gains ``f``, ``Kp``, ``Kv``, ``C``, ``B``, ``A`` and the new state."""
    R, Rd, Rdd, X, Xd = (np.asarray(v, dtype=np.float64) for v in (R, Rd, Rdd, X, Xd))
    m = R.shape[0]
    sig = {"E": R - X, "Ed": Rd - Xd, "R": R, "Rd": Rd, "Rdd": Rdd}
    r = np.asarray(params["w_p"], dtype=np.float64) * sig["E"] + \
        np.asarray(params["w_v"], dtype=np.float64) * sig["Ed"]
    dt = float(params["dt"])
    out, new = {}, {}
    for k, (k1, k2, v) in SERAJI_GAINS.items():
        y = r.copy() if v is None else np.outer(r, sig[v])
        integral = np.asarray(state[f"I_{k}"], dtype=np.float64) + \
            0.5 * dt * (np.asarray(state[f"y_{k}"], dtype=np.float64) + y)
        g0 = params.get(f"{k}0")
        g0 = np.zeros(y.shape) if g0 is None else np.asarray(g0, dtype=np.float64)
        out[k] = g0 + float(params[k2]) * y + float(params[k1]) * integral
        new[f"I_{k}"], new[f"y_{k}"] = integral, y
    F = out["f"] + out["Kp"] @ sig["E"] + out["Kv"] @ sig["Ed"] + out["C"] @ R + out["B"] @ Rd + \
        out["A"] @ Rdd
    if F.shape != (m,):
        raise ValueError("inconsistent signal sizes")
    return {"F": F, **out, "state": new}


def seraji(robot: Robot, params: dict, state: dict, R, Rd, Rdd, X, Xd, J=None) -> dict:
    """:func:`seraji_step` plus the joint torque ``tau`` = J^T F (Seraji eq. 6) when ``J`` is given."""
    out = seraji_step(params, state, R, Rd, Rdd, X, Xd)
    if J is not None:
        out["tau"] = _mat(J, (robot.m, robot.n), "J").T @ out["F"]
    return out


# --------------------------------------------------------------------------------------------
# Kernel table for ``microasm eval --engine reference``
# --------------------------------------------------------------------------------------------

def _k_seraji(robot, inp):
    params = {k: inp[k] for k in inp if k not in SERAJI_STATE and k not in
              ("R", "Rd", "Rdd", "X", "Xd", "J")}
    m = len(inp["R"])
    state = seraji_initial_state(m)
    state.update({k: inp[k] for k in SERAJI_STATE if k in inp})
    out = seraji(robot, params, state, inp["R"], inp["Rd"], inp["Rdd"], inp["X"], inp["Xd"], inp.get("J"))
    st = out.pop("state")
    out.update(st)
    return out


# name -> (function(robot, inputs) -> outputs, required inputs, optional inputs, outputs)
KERNELS = {
    "fk": (lambda r, i: fk(r, i["q"]), ("q",), (), ("T", "x")),
    "jacobian": (lambda r, i: jacobian(r, i["q"], i["qd"]), ("q", "qd"), (), ("J", "Jdot_qd")),
    "cartesian_error": (lambda r, i: cartesian_error(r, i["q"], i["qd"], i["Td"], i["vd"]),
                        ("q", "qd", "Td", "vd"), (), ("T", "dT", "xe", "xe_base", "xde", "xd")),
    "controller": (lambda r, i: controller(r, i["q"], i["qd"], i["Td"], i["vd"], i["A"], i["B"],
                                           i.get("xdd_ff")),
                   ("q", "qd", "Td", "vd", "A", "B"), ("xdd_ff",),
                   ("qdd", "xdd", "xe", "xde", "sigma_min", "lambda2")),
    "rnea": (lambda r, i: rnea(r, i["q"], i["qd"], i["qdd"]), ("q", "qd", "qdd"), (), ("tau",)),
    "le_terms": (lambda r, i: le_terms(r, i["q"]), ("q",), (), ("M", "C", "g")),
    "le_accumulate": (lambda r, i: le_accumulate(i["M"], i["C"], i["g"], i["qd"], i["qdd"]),
                      ("M", "C", "g", "qd", "qdd"), (), ("tau",)),
    "force_loop": (lambda r, i: force_loop(r, i["q"], i["qd"], i["Td"], i["vd"], i["F"], i["Fd"], i["Rc"],
                                           i["S"], i["E"], i["A"], i["B"]),
                   ("q", "qd", "Td", "vd", "F", "Fd", "Rc", "S", "E", "A", "B"), (),
                   ("dX_F", "X_es", "Xd_es", "Xdd_d", "qdd", "sigma_min", "lambda2")),
    "seraji": (_k_seraji,
               ("R", "Rd", "Rdd", "X", "Xd", "dt", "w_p", "w_v") + tuple(
                   p for k1, k2, _ in SERAJI_GAINS.values() for p in (k1, k2)),
               ("J", "f0", "Kp0", "Kv0", "C0", "B0", "A0") + SERAJI_STATE,
               ("F", "tau") + tuple(SERAJI_GAINS) + SERAJI_STATE),
}


def evaluate(kernel: str, robot: Robot, inputs: dict) -> dict:
    """Run a kernel's reference on a dict of named inputs (lists or arrays); returns named arrays.
    Raises KeyError/ValueError with a one-line message for an unknown kernel or bad inputs."""
    if kernel not in KERNELS:
        raise KeyError(f"unknown kernel '{kernel}' (known: {', '.join(KERNELS)})")
    fn, req, opt, _ = KERNELS[kernel]
    missing = [k for k in req if k not in inputs]
    if missing:
        raise ValueError(f"kernel '{kernel}': missing input(s) {', '.join(missing)}")
    unknown = [k for k in inputs if k not in req and k not in opt]
    if unknown:
        raise ValueError(f"kernel '{kernel}': unknown input(s) {', '.join(unknown)}")
    return {k: np.asarray(v) for k, v in fn(robot, inputs).items()}
