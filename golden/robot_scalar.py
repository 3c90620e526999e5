"""Kernel-friendly formulations of the robot mathematics: plain Python arithmetic over scalars.

Every function here uses only ``+ - *`` (and ``/`` where noted) on its scalar arguments, the
transcendental functions of an ``ops`` namespace (``ops.sin``, ``ops.cos``, ``ops.sqrt``,
``ops.atan2``), nested Python lists for vectors and matrices, and Python branches on *robot
constants only* (joint type, never on a value derived from the inputs).  So the same code runs
on floats (``ops = FLOAT_OPS``, checked against :mod:`golden.robot` in
``tests/test_robot_reference.py``) and on a traced expression type whose scalars overload the
operators: the robot's parameters enter as Python floats for constant folding (``exact_cos_sin``
makes sin/cos of right angles exact 0/1).

The formulations are chosen for operation count, and are deliberately different from the NumPy
reference's (an independent check): J' q' by forward recursion of accelerations, RNEA in the link
frames (Luh-Walker-Paul), q'^T C q' over the symmetric products q'_j q'_k (j <= k).

Layouts: vectors are lists; a 3x3 matrix is a list of 3 rows; a pose is the 3x4 list of rows
[R | p] (the constant last row 0 0 0 1 omitted); J is 6 rows of n; C is C[i][j][k].
"""

import math
from types import SimpleNamespace

from golden.robots import Robot, exact_cos_sin

__all__ = ["FLOAT_OPS", "link_rt", "fk", "rpy", "jacobian", "cartesian_error", "rnea", "mass_matrix",
           "le_accumulate", "force_loop_terms", "seraji_step"]

FLOAT_OPS = SimpleNamespace(sin=math.sin, cos=math.cos, sqrt=math.sqrt, atan2=math.atan2)


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _add(a, b):
    return [x + y for x, y in zip(a, b)]


def _sub(a, b):
    return [x - y for x, y in zip(a, b)]


def _scale(a, s):
    return [x * s for x in a]


def _mv(R, v):
    return [R[i][0] * v[0] + R[i][1] * v[1] + R[i][2] * v[2] for i in range(3)]


def _mtv(R, v):
    return [R[0][i] * v[0] + R[1][i] * v[1] + R[2][i] * v[2] for i in range(3)]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _joint_cs(link, qi, ops):
    if link.revolute:
        th = qi if link.theta == 0.0 else qi + link.theta
        return ops.cos(th), ops.sin(th), link.d
    ct, st = exact_cos_sin(link.theta)
    return ct, st, (qi if link.d == 0.0 else qi + link.d)


def link_rt(link, qi, ops=FLOAT_OPS):
    """(R, p) of A_i: R = [[ct, -st ca, st sa], [st, ct ca, -ct sa], [0, sa, ca]],
    p = (a ct, a st, d)."""
    return _link_rt(link, *_joint_cs(link, qi, ops))


def _link_rt(link, ct, st, d):
    ca, sa = link.cos_alpha, link.sin_alpha
    R = [[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0.0, sa, ca]]
    return R, [link.a * ct, link.a * st, d]


def _compose(R1, p1, R2, p2):
    R = [[R1[i][0] * R2[0][j] + R1[i][1] * R2[1][j] + R1[i][2] * R2[2][j] for j in range(3)]
         for i in range(3)]
    return R, _add(_mv(R1, p2), p1)


def _frames(robot, q, ops):
    """[(R, p) of 0T_0 .. 0T_n] and the link (R, p) list."""
    frames = [([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.0, 0.0])]
    links = []
    for i, link in enumerate(robot.links):
        R, p = link_rt(link, q[i], ops)
        links.append((R, p))
        frames.append((R, p) if i == 0 else _compose(*frames[-1], R, p))
    return frames, links


def rpy(R, ops=FLOAT_OPS):
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll) (2 multiplies, 1 add, 1 sqrt, 3 atan2)."""
    return [ops.atan2(R[2][1], R[2][2]),
            ops.atan2(-R[2][0], ops.sqrt(R[0][0] * R[0][0] + R[1][0] * R[1][0])),
            ops.atan2(R[1][0], R[0][0])]


def fk(robot: Robot, q, ops=FLOAT_OPS):
    """(T, x): T the 3x4 rows [R | p] of T_n, x = p + rpy(R)."""
    R, p = _frames(robot, q, ops)[0][-1]
    return [R[i] + [p[i]] for i in range(3)], list(p) + rpy(R, ops)


def jacobian(robot: Robot, q, qd, ops=FLOAT_OPS):
    """(J, Jdot_qd): J 6 rows of n (base frame, rows [v; w]); Jdot_qd the end-effector's
    acceleration [a; alpha] with q'' = 0, by forward recursion of velocities and accelerations."""
    n = robot.n
    frames, _ = _frames(robot, q, ops)
    pn = frames[-1][1]
    J = [[0.0] * n for _ in range(6)]
    w = [0.0, 0.0, 0.0]       # angular velocity of frame i-1, then i
    wd = [0.0, 0.0, 0.0]      # angular acceleration (q'' = 0)
    a = [0.0, 0.0, 0.0]       # linear acceleration of origin i-1, then i (q'' = 0)
    for i, link in enumerate(robot.links):
        Rz = frames[i][0]
        z = [Rz[0][2], Rz[1][2], Rz[2][2]]
        o, o_next = frames[i][1], frames[i + 1][1]
        r = _sub(o_next, o)
        if link.revolute:
            c = _cross(z, _sub(pn, o))
            for k in range(3):
                J[k][i], J[3 + k][i] = c[k], z[k]
            zq = _scale(z, qd[i])
            wd = _add(wd, _cross(w, zq))
            w = _add(w, zq)
            a = _add(a, _add(_cross(wd, r), _cross(w, _cross(w, r))))
        else:
            for k in range(3):
                J[k][i] = z[k]
            zq = _scale(z, qd[i])
            wz = _cross(w, zq)
            a = _add(a, _add(_add(_cross(wd, r), _cross(w, _cross(w, r))), _add(wz, wz)))
    return J, a + wd


def cartesian_error(T, Td, J, qd, vd):
    """Eq. 9-13 from the actual pose ``T`` and desired ``Td`` (3x4 rows), J (6 rows), q', the
    desired twist vd (base).  Returns (xe, xe_base, xde): xe the differential motion of
    dT = T^-1 Td in the end-effector frame (rotation = vee of dT's skew part), xe_base = diag(R, R) xe,
    xde = vd - J q'."""
    R = [row[:3] for row in T]
    Rd = [row[:3] for row in Td]
    dp = _mtv(R, [Td[k][3] - T[k][3] for k in range(3)])
    dR = [[sum(R[k][i] * Rd[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    rot = [0.5 * (dR[2][1] - dR[1][2]), 0.5 * (dR[0][2] - dR[2][0]), 0.5 * (dR[1][0] - dR[0][1])]
    xe = dp + rot
    xe_base = _mv(R, dp) + _mv(R, rot)
    n = len(qd)
    xde = [vd[k] - sum(J[k][j] * qd[j] for j in range(n)) for k in range(6)]
    return xe, xe_base, xde


def rnea(robot: Robot, q, qd, qdd, ops=FLOAT_OPS, gravity=None):
    """Inverse dynamics, recursive Newton-Euler in the link frames (Luh, Walker & Paul).

    Frame-i quantities; R_i = (i-1)R_i, p*_i = (a, d sa, d ca) is origin i from origin i-1 in
    frame i, s_i the centre of mass.  Forward: w_i = R^T (w + z0 q'), w'_i = R^T (w' + z0 q'' +
    w x z0 q'), v'_i = w'_i x p* + w_i x (w_i x p*) + R^T v'_{i-1} (revolute; prismatic adds the
    sliding terms); v'_0 = -g.  Backward: f_i = R_{i+1} f_{i+1} + F_i,
    n_i = R_{i+1} n_{i+1} + p* x f_i + s x F_i + N_i, tau_i = (0, sa, ca) . n_i (or . f_i)."""
    n = robot.n
    g = robot.gravity if gravity is None else gravity
    rots = []
    w = [0.0, 0.0, 0.0]
    wd = [0.0, 0.0, 0.0]
    vd = [-g[0], -g[1], -g[2]]
    Fs, Ns, ps = [], [], []
    for i, link in enumerate(robot.links):
        ct, st, d = _joint_cs(link, q[i], ops)
        R, _ = _link_rt(link, ct, st, d)
        rots.append(R)
        ca, sa = link.cos_alpha, link.sin_alpha
        ps_ = [link.a, d * sa, d * ca]
        if link.revolute:
            wd = _mtv(R, [wd[0] + w[1] * qd[i], wd[1] - w[0] * qd[i], wd[2] + qdd[i]])   # + w x z0 q'
            w = _mtv(R, [w[0], w[1], w[2] + qd[i]])
            vd = _add(_add(_cross(wd, ps_), _cross(w, _cross(w, ps_))), _mtv(R, vd))
        else:
            w = _mtv(R, w)
            wd = _mtv(R, wd)
            zq = [0.0, sa * qd[i], ca * qd[i]]               # R^T z0 q'
            wz = _cross(w, zq)
            vd = _add(_add(_mtv(R, [vd[0], vd[1], vd[2] + qdd[i]]), _cross(wd, ps_)),
                      _add(_add(wz, wz), _cross(w, _cross(w, ps_))))
        s = list(link.com)
        ac = _add(_add(_cross(wd, s), _cross(w, _cross(w, s))), vd)
        Ic = [list(row) for row in link.inertia]
        Fs.append(_scale(ac, link.mass))
        Ns.append(_add(_mv(Ic, wd), _cross(w, _mv(Ic, w))))
        ps.append(ps_)
    tau = [0.0] * n
    f = nm = None
    for i in range(n - 1, -1, -1):
        link = robot.links[i]
        s = list(link.com)
        if f is None:
            f_i = Fs[i]
            n_i = _add(_add(_cross(ps[i], f_i), _cross(s, Fs[i])), Ns[i])
        else:
            Rn = rots[i + 1]
            f_i = _add(_mv(Rn, f), Fs[i])
            n_i = _add(_add(_mv(Rn, nm), _cross(ps[i], f_i)), _add(_cross(s, Fs[i]), Ns[i]))
        f, nm = f_i, n_i
        axis = [0.0, link.sin_alpha, link.cos_alpha]
        tau[i] = _dot(axis, n_i) if link.revolute else _dot(axis, f_i)
    return tau


def mass_matrix(robot: Robot, q, ops=FLOAT_OPS):
    """M(q) by the composite-rigid-body algorithm in the link frames (n x n lists, exactly symmetric).

    Composite body i (links i..n) about origin i in frame i: mass m, first moment h, rotational
    inertia K; the child's are rotated by R_{i+1} and shifted by r = R_{i+1} p*_{i+1}:
    K += R K' R^T + m' (|r|^2 E - r r^T) + 2 (r . h_r) E - r h_r^T - h_r r^T, h += h_r + m' r.
    A unit acceleration of joint i (axis u = (0, sa, ca) through origin i-1; origin i accelerates by
    a = u x p*) needs f = m a + u x h and, about origin i-1, n = K u + h x a + p* x f (prismatic:
    f = m u, n = h x u + p* x f); M_ji = u_j . n (or u_j . f) as (f, n) is carried down the chain,
    f <- R_j f, n <- R_j n + p*_{j-1} x f."""
    n = robot.n
    rots, pstar, axes = [], [], []
    for i, link in enumerate(robot.links):
        ct, st, d = _joint_cs(link, q[i], ops)
        R, _ = _link_rt(link, ct, st, d)
        rots.append(R)
        pstar.append([link.a, d * link.sin_alpha, d * link.cos_alpha])
        axes.append([0.0, link.sin_alpha, link.cos_alpha])
    comp = [None] * n
    for i in range(n - 1, -1, -1):
        link = robot.links[i]
        m = link.mass
        s = list(link.com)
        Ic = link.inertia
        ss = s[0] * s[0] + s[1] * s[1] + s[2] * s[2]
        K = [[Ic[a][b] + m * ((ss if a == b else 0.0) - s[a] * s[b]) for b in range(3)] for a in range(3)]
        h = [m * x for x in s]
        if i + 1 < n:
            mc, hc, Kc = comp[i + 1]
            R = rots[i + 1]
            hr = _mv(R, hc)
            RK = [[R[a][0] * Kc[0][b] + R[a][1] * Kc[1][b] + R[a][2] * Kc[2][b] for b in range(3)] for a in range(3)]
            r = _mv(R, pstar[i + 1])
            rr = _dot(r, r)
            rh = _dot(r, hr)
            for a in range(3):
                for b in range(a, 3):
                    t = RK[a][0] * R[b][0] + RK[a][1] * R[b][1] + RK[a][2] * R[b][2]
                    t = t + mc * ((rr if a == b else 0.0) - r[a] * r[b]) - (r[a] * hr[b] + hr[a] * r[b])
                    if a == b:
                        t = t + (rh + rh)
                    K[a][b] = K[a][b] + t
                    if a != b:
                        K[b][a] = K[a][b]
            h = _add(h, _add(hr, [mc * x for x in r]))
            m = m + mc
        comp[i] = (m, h, K)
    M = [[None] * n for _ in range(n)]
    for i in range(n):
        m, h, K = comp[i]
        u, p = axes[i], pstar[i]
        if robot.links[i].revolute:
            acc = _cross(u, p)
            f = _add([m * x for x in acc], _cross(u, h))
            nm = _add(_add(_mv(K, u), _cross(h, acc)), _cross(p, f))
        else:
            f = [m * x for x in u]
            nm = _add(_cross(h, u), _cross(p, f))
        for j in range(i, -1, -1):
            M[j][i] = M[i][j] = _dot(axes[j], nm) if robot.links[j].revolute else _dot(axes[j], f)
            if j > 0:
                R = rots[j]
                f = _mv(R, f)
                nm = _add(_mv(R, nm), _cross(pstar[j - 1], f))
    return M


def le_accumulate(M, C, g, qd, qdd):
    """tau_i = sum_j M_ij qdd_j + sum_{j<=k} w_ijk qd_j qd_k + g_i with w_ijj = C_ijj and
    w_ijk = C_ijk + C_ikj (j < k): the n(n+1)/2 velocity products are shared by all rows."""
    n = len(qd)
    prods = {(j, k): qd[j] * qd[k] for j in range(n) for k in range(j, n)}
    tau = []
    for i in range(n):
        t = g[i]
        for j in range(n):
            t = t + M[i][j] * qdd[j]
        for (j, k), p in prods.items():
            t = t + (C[i][j][j] if j == k else C[i][j][k] + C[i][k][j]) * p
        tau.append(t)
    return tau


def force_loop_terms(xe_c, xde_c, F_c, Fd_c, S, E, Rc, A, B):
    """Eq. 24-28 with diagonal S, E (stiffness), A, B given as 6-lists (divides by E); vectors in
    the compliance frame C, Rc its orientation (3x3 rows).  Returns (X_es, Xd_es, Xdd_d) in the
    base frame."""
    xes = [S[k] * (Fd_c[k] - F_c[k]) / E[k] + (1.0 - S[k]) * xe_c[k] for k in range(6)]
    xdes = [(1.0 - S[k]) * xde_c[k] for k in range(6)]
    xes = _mv(Rc, xes[:3]) + _mv(Rc, xes[3:])
    xdes = _mv(Rc, xdes[:3]) + _mv(Rc, xdes[3:])
    return xes, xdes, [A[k] * xes[k] + B[k] * xdes[k] for k in range(6)]


def seraji_step(p, state, R, Rd, Rdd, X, Xd):
    """One step of Seraji's controller (see :func:`golden.robot.seraji_step`) over lists.
    ``p``: dict of scalars (``dt``, delta1 .. lambda2) and lists (``w_p``, ``w_v``, initial gains
    ``f0``, ``Kp0`` ... optional).  Returns (F, gains dict, new state dict)."""
    m = len(R)
    E = [R[k] - X[k] for k in range(m)]
    Ed = [Rd[k] - Xd[k] for k in range(m)]
    r = [p["w_p"][k] * E[k] + p["w_v"][k] * Ed[k] for k in range(m)]
    h = 0.5 * p["dt"]
    sig = {"E": E, "Ed": Ed, "R": R, "Rd": Rd, "Rdd": Rdd}
    spec = {"f": ("delta1", "delta2", None), "Kp": ("alpha1", "alpha2", "E"), "Kv": ("beta1", "beta2", "Ed"),
            "C": ("nu1", "nu2", "R"), "B": ("gamma1", "gamma2", "Rd"), "A": ("lambda1", "lambda2", "Rdd")}
    gains, new = {}, {}
    for name, (k1, k2, v) in spec.items():
        if v is None:
            y = list(r)
            I = [state[f"I_{name}"][i] + h * (state[f"y_{name}"][i] + y[i]) for i in range(m)]
            g0 = p.get(f"{name}0")
            g0 = [0.0] * m if g0 is None else g0
            gains[name] = [g0[i] + p[k2] * y[i] + p[k1] * I[i] for i in range(m)]
        else:
            y = [[r[i] * sig[v][j] for j in range(m)] for i in range(m)]
            I = [[state[f"I_{name}"][i][j] + h * (state[f"y_{name}"][i][j] + y[i][j]) for j in range(m)]
                 for i in range(m)]
            g0 = p.get(f"{name}0")
            gains[name] = [[(0.0 if g0 is None else g0[i][j]) + p[k2] * y[i][j] + p[k1] * I[i][j]
                            for j in range(m)] for i in range(m)]
        new[f"I_{name}"], new[f"y_{name}"] = I, y
    F = []
    for i in range(m):
        t = gains["f"][i]
        for name, v in (("Kp", E), ("Kv", Ed), ("C", R), ("B", Rd), ("A", Rdd)):
            for j in range(m):
                t = t + gains[name][i][j] * v[j]
        F.append(t)
    return F, gains, new
