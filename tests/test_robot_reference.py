"""Cross-checks of the float64 robot reference (golden/robot.py).  About 3 s in total, most of it
the RK4 energy-balance runs."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from golden import robot as gr
from golden import robot_scalar as rs
from golden.robots import load_robot

ROBOTS = ["puma560", "stanford"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


def random_state(robot, seed, count=3):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(-math.pi, math.pi, robot.n)
        for i, lk in enumerate(robot.links):
            if lk.prismatic:
                q[i] = rng.uniform(*lk.qlim)
        yield q, rng.uniform(-1.5, 1.5, robot.n), rng.uniform(-2, 2, robot.n)


def test_puma_fk_known_poses():
    r = load_robot("puma560")
    cases = {   # standard DH table: (a2 + a3, -d3, d1 + d4) at q = 0, etc.
        (0, 0, 0, 0, 0, 0):
            ([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0.4318 + 0.0203, -0.15005, 0.67183 + 0.4318]),
        (0, math.pi / 2, -math.pi / 2, 0, 0, 0):           # "qr": arm straight up
            ([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0.0203, -0.15005, 0.67183 + 2 * 0.4318]),
        (0, 0, -math.pi / 2, 0, 0, 0):                      # "qs": stretched along x
            ([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], [2 * 0.4318, -0.15005, 0.67183 - 0.0203]),
    }
    for q, (R, p) in cases.items():
        out = gr.fk(r, q)
        np.testing.assert_allclose(out["T"][:3, :3], R, atol=1e-15)
        np.testing.assert_allclose(out["T"][:3, 3], p, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(out["T"][3], [0, 0, 0, 1])
        np.testing.assert_allclose(out["x"][:3], p, atol=1e-15)
    np.testing.assert_allclose(gr.fk(r, np.zeros(6))["x"][3:], 0, atol=1e-15)
    np.testing.assert_allclose(gr.fk(r, (0, 0, -math.pi / 2, 0, 0, 0))["x"][3:], [0, math.pi / 2, 0],
                               atol=1e-12)


def test_rpy_round_trip():
    rng = np.random.default_rng(5)
    for _ in range(20):
        rpy = rng.uniform([-math.pi, -1.5, -math.pi], [math.pi, 1.5, math.pi])
        np.testing.assert_allclose(gr.rpy_from_R(gr.R_from_rpy(rpy)), rpy, atol=1e-12)


def _skew_vee(W):
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def test_jacobian_against_fk_differences(robot):
    h = 1e-6
    for q, qd, _ in random_state(robot, 1):
        J = gr.jacobian(robot, q, qd)["J"]
        R = gr.fk(robot, q)["T"][:3, :3]
        for i in range(robot.n):
            dq = np.zeros(robot.n)
            dq[i] = h
            Tp, Tm = gr.fk(robot, q + dq)["T"], gr.fk(robot, q - dq)["T"]
            np.testing.assert_allclose(J[:3, i], (Tp[:3, 3] - Tm[:3, 3]) / (2 * h), atol=1e-8)
            w = _skew_vee((Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ R.T)
            np.testing.assert_allclose(J[3:, i], w, atol=1e-8)


def test_jdot_qd_against_jacobian_differences(robot):
    h = 1e-6
    for q, qd, _ in random_state(robot, 2):
        ref = (gr.jacobian_matrix(robot, q + h * qd) - gr.jacobian_matrix(robot, q - h * qd)) / (2 * h) @ qd
        np.testing.assert_allclose(gr.jacobian(robot, q, qd)["Jdot_qd"], ref, atol=1e-7)


def test_lagrange_euler_equals_newton_euler(robot):
    for q, qd, qdd in random_state(robot, 3):
        tau = gr.rnea(robot, q, qd, qdd)["tau"]
        scale = max(1.0, np.max(np.abs(tau)))
        np.testing.assert_allclose(gr.le_tau(robot, q, qd, qdd), tau, rtol=0, atol=1e-10 * scale)
        # with the motors' inertia and friction, both ways
        tm = gr.rnea(robot, q, qd, qdd, motor=True, friction=True)["tau"]
        np.testing.assert_allclose(gr.le_tau(robot, q, qd, qdd, motor=True, friction=True), tm,
                                   rtol=0, atol=1e-10 * scale)
        extra = tm - tau
        for i, lk in enumerate(robot.links):
            tc = lk.Tc[0] if qd[i] > 0 else lk.Tc[1]
            g = abs(lk.G)
            assert extra[i] == pytest.approx(lk.G ** 2 * lk.Jm * qdd[i] + g * (lk.B * g * qd[i] + tc))


def test_le_terms_structure(robot):
    n = robot.n
    for q, _, _ in random_state(robot, 4):
        t = gr.le_terms(robot, q)
        M, C, g = t["M"], t["C"], t["g"]
        assert M.shape == (n, n) and C.shape == (n, n, n) and g.shape == (n,)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-12 * np.max(np.abs(M)))
        assert np.linalg.eigvalsh(M).min() > 0
        np.testing.assert_allclose(C, C.transpose(0, 2, 1), rtol=0, atol=1e-12 * np.max(np.abs(C)))
        # each column of M is the torque of a unit acceleration without gravity and velocity
        for k in range(n):
            e = np.eye(n)[k]
            np.testing.assert_allclose(gr.rnea(robot, q, np.zeros(n), e, gravity=(0, 0, 0))["tau"], M[:, k],
                                       atol=1e-12 * np.max(np.abs(M)))
        np.testing.assert_allclose(gr.rnea(robot, q, np.zeros(n), np.zeros(n))["tau"], g, atol=1e-10)
        # C from the Christoffel symbols of numerically differentiated M
        h = 1e-6
        Mk = lambda k, s, q=q, h=h: gr.le_terms(robot, q + s * h * np.eye(n)[k])["M"]
        dM = np.stack([(Mk(k, 1) - Mk(k, -1)) / (2 * h) for k in range(n)], axis=2)   # dM_ij / dq_k
        chris = 0.5 * (dM + dM.transpose(0, 2, 1) - dM.transpose(2, 0, 1))
        np.testing.assert_allclose(C, chris, atol=1e-6 * max(1.0, np.max(np.abs(C))))
        tm = gr.le_terms(robot, q, motor=True)["M"]
        np.testing.assert_allclose(np.diag(tm - M), [lk.G ** 2 * lk.Jm for lk in robot.links], rtol=1e-12)


def test_le_accumulate_layout():
    rng = np.random.default_rng(6)
    M, C, g = rng.normal(size=(3, 3)), rng.normal(size=(3, 3, 3)), rng.normal(size=3)
    qd, qdd = rng.normal(size=3), rng.normal(size=3)
    tau = gr.le_accumulate(M, C, g, qd, qdd)["tau"]
    ref = [sum(M[i, j] * qdd[j] for j in range(3)) + sum(C[i, j, k] * qd[j] * qd[k] for j in range(3)
           for k in range(3)) + g[i] for i in range(3)]
    np.testing.assert_allclose(tau, ref, rtol=1e-14)


def test_energy_balance_unforced_arm(robot):
    """RK4 of q'' = M^-1 (-q'^T C q' - g) for 0.1 s: total energy stays constant."""
    rng = np.random.default_rng(7)
    q, qd, _ = next(random_state(robot, 8, 1))
    qd = rng.uniform(-0.5, 0.5, robot.n)
    f = lambda s: np.concatenate([s[robot.n:], gr.forward_dynamics(robot, s[:robot.n], s[robot.n:])])
    s = np.concatenate([q, qd])
    ke0, pe0 = gr.energy(robot, q, qd)
    dt, steps = 1e-3, 100
    for _ in range(steps):
        k1 = f(s)
        k2 = f(s + dt / 2 * k1)
        k3 = f(s + dt / 2 * k2)
        k4 = f(s + dt * k3)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    ke1, pe1 = gr.energy(robot, s[:robot.n], s[robot.n:])
    assert abs(pe1 - pe0) > 1e-3 * (ke0 + abs(pe0))          # the arm really moved
    assert abs((ke1 + pe1) - (ke0 + pe0)) < 1e-7 * max(ke1, ke0, abs(pe1 - pe0))


def _transl_rot(dp, dr):
    T = np.eye(4)
    T[:3, :3] = gr.R_from_rpy(dr)
    T[:3, 3] = dp
    return T


def test_cartesian_error(robot):
    q, qd, _ = next(random_state(robot, 9, 1))
    T = gr.fk(robot, q)["T"]
    out = gr.cartesian_error(robot, q, qd, T, np.zeros(6))
    np.testing.assert_allclose(out["xe"], 0, atol=1e-15)
    np.testing.assert_allclose(out["xde"], -gr.jacobian(robot, q, qd)["J"] @ qd, atol=1e-14)
    dp, dr = np.array([1e-3, -2e-3, 0.5e-3]), np.array([2e-4, -1e-4, 3e-4])
    out = gr.cartesian_error(robot, q, qd, T @ _transl_rot(dp, dr), np.zeros(6))
    np.testing.assert_allclose(out["dT"], _transl_rot(dp, dr), atol=1e-14)
    np.testing.assert_allclose(out["xe"], np.concatenate([dp, dr]), atol=1e-7)   # second-order terms
    R = T[:3, :3]
    np.testing.assert_allclose(out["xe_base"], np.concatenate([R @ out["xe"][:3], R @ out["xe"][3:]]))
    # eq. 14: the twist of a pose moving at a constant rate
    v, w, dt = np.array([0.1, 0.2, -0.3]), np.array([0.5, -0.2, 0.1]), 1e-4
    Tn = T @ _transl_rot(R.T @ v * dt, R.T @ w * dt)
    np.testing.assert_allclose(gr.desired_twist(T, Tn, dt), np.concatenate([v, w]), atol=1e-4)


def test_controller_solves_eq22_and_damps_near_singularity():
    r = load_robot("puma560")
    q, qd = np.array([0.1, 0.5, -1.0, 0.3, 0.8, 0.1]), np.array([0.2, -0.1, 0.3, 0.1, -0.2, 0.4])
    Td = gr.fk(r, q + 0.02)["T"]
    vd = np.array([0.01, 0, 0.02, 0, 0.1, 0])
    A, B = [25.0] * 6, np.diag([10.0] * 6)
    out = gr.controller(r, q, qd, Td, vd, A, B)
    jac, err = gr.jacobian(r, q, qd), gr.cartesian_error(r, q, qd, Td, vd)
    xdd = 25 * err["xe_base"] + 10 * err["xde"]
    np.testing.assert_allclose(out["xdd"], xdd)
    np.testing.assert_allclose(jac["J"] @ out["qdd"] + jac["Jdot_qd"], xdd, atol=1e-12)
    assert out["lambda2"] == 0 and out["sigma_min"] > gr.DLS_SIGMA_THRESHOLD
    # wrist singularity (q5 = 0): J is rank deficient, DLS gives a finite, bounded answer
    qs = q.copy()
    qs[4] = 0.0
    sing = gr.controller(r, qs, qd, Td, vd, A, B)
    assert sing["sigma_min"] < 1e-12 and sing["lambda2"] == pytest.approx(gr.DLS_LAMBDA_MAX ** 2)
    rhs = sing["xdd"] - gr.jacobian(r, qs, qd)["Jdot_qd"]
    assert np.all(np.isfinite(sing["qdd"]))
    assert np.linalg.norm(sing["qdd"]) <= np.linalg.norm(rhs) / (2 * gr.DLS_LAMBDA_MAX) + 1e-9
    # continuity across the threshold
    J = gr.jacobian_matrix(r, q)
    U, s, Vt = np.linalg.svd(J)
    b = np.ones(6)
    lo = gr.solve_acceleration(U @ np.diag(np.r_[s[:5], gr.DLS_SIGMA_THRESHOLD * (1 - 1e-9)]) @ Vt, b)[0]
    hi = gr.solve_acceleration(U @ np.diag(np.r_[s[:5], gr.DLS_SIGMA_THRESHOLD]) @ Vt, b)[0]
    np.testing.assert_allclose(lo, hi, rtol=1e-6)


def test_controller_closed_loop_converges():
    r = load_robot("stanford")
    q = np.array([0.1, 0.6, 0.7, 0.3, 0.8, 0.1])
    Td = gr.fk(r, q + np.array([0.05, -0.05, 0.02, 0.05, 0.05, -0.05]))["T"]
    qd = np.zeros(6)
    dt = 2e-3
    for _ in range(500):    # a perfect double integrator q'' = q''_d, 1 s, critically damped at 10 rad/s
        out = gr.controller(r, q, qd, Td, np.zeros(6), [100.0] * 6, [20.0] * 6)
        qd = qd + dt * out["qdd"]
        q = q + dt * qd
    assert np.linalg.norm(out["xe"]) < 1e-4


def test_force_loop():
    r = load_robot("puma560")
    q, qd = np.array([0.1, 0.5, -1.0, 0.3, 0.8, 0.1]), np.array([0.2, -0.1, 0.3, 0.1, -0.2, 0.4])
    Td, vd = gr.fk(r, q + 0.01)["T"], np.array([0.01, 0, 0.02, 0, 0.1, 0])
    Rc = gr.R_from_rpy([0.3, -0.2, 0.5])
    F, Fd = np.array([1.0, 2, 3, 0.1, 0.2, 0.3]), np.array([0.5, 1, 4, 0, 0, 0.1])
    E, A, B = np.array([1e3, 2e3, 3e3, 10, 20, 30]), [25.0] * 6, [10.0] * 6
    # all position controlled: the plain controller
    pos = gr.force_loop(r, q, qd, Td, vd, F, Fd, Rc, np.zeros(6), E, A, B)
    ctl = gr.controller(r, q, qd, Td, vd, A, B)
    np.testing.assert_allclose(pos["Xdd_d"], ctl["xdd"], atol=1e-13)
    np.testing.assert_allclose(pos["qdd"], ctl["qdd"], atol=1e-10)
    # mixed: z of C force controlled
    S = np.array([0, 0, 1, 0, 0, 0.0])
    out = gr.force_loop(r, q, qd, Td, vd, F, Fd, Rc, S, E, A, B)
    err = gr.cartesian_error(r, q, qd, Td, vd)
    rot = lambda R, v: np.concatenate([R @ v[:3], R @ v[3:]])
    F_c = rot(Rc.T, F)
    xes_c = rot(Rc.T, err["xe_base"])
    xes_c[2] = (Fd[2] - F_c[2]) / E[2]
    xdes_c = rot(Rc.T, err["xde"])
    xdes_c[2] = 0
    np.testing.assert_allclose(out["X_es"], rot(Rc, xes_c), atol=1e-15)
    np.testing.assert_allclose(out["Xd_es"], rot(Rc, xdes_c), atol=1e-15)
    np.testing.assert_allclose(out["Xdd_d"], 25 * out["X_es"] + 10 * out["Xd_es"], rtol=1e-14)


SERAJI_PARAMS = dict(dt=1e-3, w_p=[2.0] * 6, w_v=[0.5] * 6, delta1=0.1, delta2=0.01, alpha1=4.0,
                     alpha2=0.2, beta1=1.0, beta2=0.05, nu1=0.3, nu2=0.0, gamma1=0.2, gamma2=0.0,
                     lambda1=0.1, lambda2=0.0)


def test_seraji_trapezoidal_adaptation():
    rng = np.random.default_rng(10)
    R, Rd, Rdd, X, Xd = (rng.normal(size=6) for _ in range(5))
    Kp0 = np.diag(rng.uniform(1, 2, 6))
    p = dict(SERAJI_PARAMS, Kp0=Kp0)
    state = gr.seraji_initial_state(6)
    E, Ed = R - X, Rd - Xd
    r = 2.0 * E + 0.5 * Ed
    for k in range(1, 6):   # constant signals: integral_k = (k - 1/2) dt y with the zero initial state
        out = gr.seraji_step(p, state, R, Rd, Rdd, X, Xd)
        state = out["state"]
        t = (k - 0.5) * p["dt"]
        np.testing.assert_allclose(out["Kp"], Kp0 + (0.2 + 4.0 * t) * np.outer(r, E), rtol=1e-13)
        np.testing.assert_allclose(out["f"], 0.01 * r + 0.1 * t * r, rtol=1e-13)
        np.testing.assert_allclose(out["A"], 0.1 * t * np.outer(r, Rdd), rtol=1e-13)
    F = out["f"] + out["Kp"] @ E + out["Kv"] @ Ed + out["C"] @ R + out["B"] @ Rd + out["A"] @ Rdd
    np.testing.assert_allclose(out["F"], F, rtol=1e-14)
    # trapezoidal rule on a varying integrand: integral of t from 0 to T is exact (T^2 / 2)
    state = gr.seraji_initial_state(1)
    p1 = dict(SERAJI_PARAMS, w_p=[1.0], w_v=[0.0], delta1=1.0, delta2=0.0)
    for k in range(11):
        out = gr.seraji_step(p1, state, [k * 1e-3], [0.0], [0.0], [0.0], [0.0])
        state = out["state"]
    assert out["f"][0] == pytest.approx((10e-3) ** 2 / 2, rel=1e-12)


def test_evaluate_every_kernel(robot):
    n = robot.n
    q, qd, qdd = (v.tolist() for v in next(random_state(robot, 11, 1)))
    Td = gr.fk(robot, np.asarray(q) + 0.01)["T"].tolist()
    common = dict(q=q, qd=qd, Td=Td, vd=[0.0] * 6)
    AB = dict(A=[25.0] * 6, B=[10.0] * 6)
    inputs = {
        "fk": dict(q=q), "jacobian": dict(q=q, qd=qd), "rnea": dict(q=q, qd=qd, qdd=qdd),
        "le_terms": dict(q=q), "cartesian_error": common, "controller": dict(common, **AB),
        "force_loop": dict(common, F=[0.0] * 6, Fd=[1.0] * 6, Rc=np.eye(3).tolist(), S=[0, 0, 1, 0, 0, 0],
                           E=[1e3] * 6, **AB),
        "seraji": dict(SERAJI_PARAMS, R=[0.1] * 6, Rd=[0.0] * 6, Rdd=[0.0] * 6, X=[0.0] * 6, Xd=[0.0] * 6,
                       J=gr.jacobian_matrix(robot, q).tolist()),
    }
    t = gr.evaluate("le_terms", robot, inputs["le_terms"])
    inputs["le_accumulate"] = dict(M=t["M"], C=t["C"], g=t["g"], qd=qd, qdd=qdd)
    assert set(inputs) == set(gr.KERNELS)
    shapes = {"T": (4, 4), "x": (6,), "J": (6, n), "Jdot_qd": (6,), "tau": (n,), "M": (n, n), "C": (n, n, n),
              "g": (n,), "qdd": (n,), "F": (6,)}
    for name, inp in inputs.items():
        out = gr.evaluate(name, robot, inp)
        assert set(out) == set(gr.KERNELS[name][3])
        for k, v in out.items():
            assert np.all(np.isfinite(v)), (name, k)
            if k in shapes and name != "seraji":     # Seraji's A, B, C are its own gains
                assert v.shape == shapes[k], (name, k)
    np.testing.assert_allclose(gr.evaluate("le_accumulate", robot, inputs["le_accumulate"])["tau"],
                               gr.evaluate("rnea", robot, inputs["rnea"])["tau"], atol=1e-10)
    with pytest.raises(ValueError, match="kernel 'fk': missing input"):
        gr.evaluate("fk", robot, {})
    with pytest.raises(ValueError, match="kernel 'fk': unknown input"):
        gr.evaluate("fk", robot, dict(q=q, qq=q))
    with pytest.raises(KeyError):
        gr.evaluate("nope", robot, {})


# --------------------------------------------------------------------------------------------
# golden/robot_scalar.py: the kernel-friendly formulations agree with the NumPy reference
# --------------------------------------------------------------------------------------------

class Traced:
    """A scalar that records nothing but refuses every data-dependent decision."""
    __slots__ = ("v",)

    def __init__(self, v):
        self.v = float(v)

    @staticmethod
    def _v(x):
        return x.v if isinstance(x, Traced) else float(x)

    def __add__(self, o):
        return Traced(self.v + self._v(o))

    def __radd__(self, o):
        return Traced(self._v(o) + self.v)

    def __sub__(self, o):
        return Traced(self.v - self._v(o))

    def __rsub__(self, o):
        return Traced(self._v(o) - self.v)

    def __mul__(self, o):
        return Traced(self.v * self._v(o))

    def __rmul__(self, o):
        return Traced(self._v(o) * self.v)

    def __truediv__(self, o):
        return Traced(self.v / self._v(o))

    def __rtruediv__(self, o):
        return Traced(self._v(o) / self.v)

    def __neg__(self):
        return Traced(-self.v)

    def __bool__(self):
        raise AssertionError("data-dependent branch on a traced value")

    __eq__ = __lt__ = __le__ = __gt__ = __ge__ = __bool__
    __hash__ = None


TRACED_OPS = SimpleNamespace(
    sin=lambda x: Traced(math.sin(x.v)), cos=lambda x: Traced(math.cos(x.v)),
    sqrt=lambda x: Traced(math.sqrt(x.v)), atan2=lambda y, x: Traced(math.atan2(Traced._v(y), Traced._v(x))))


def _tr(x):
    return [_tr(v) for v in x] if isinstance(x, list | tuple | np.ndarray) else Traced(x)


def _val(x):
    if isinstance(x, Traced):
        return np.array(x.v)
    if isinstance(x, float):        # a constant the formulation folded
        return np.array(x)
    return np.array([_val(v) for v in x])


def test_scalar_kinematics_and_dynamics(robot):
    for q, qd, qdd in random_state(robot, 12, 2):
        T, x = rs.fk(robot, _tr(q), TRACED_OPS)
        ref = gr.fk(robot, q)
        np.testing.assert_allclose(_val(T), ref["T"][:3], rtol=0, atol=1e-14)
        np.testing.assert_allclose(_val(x), ref["x"], rtol=0, atol=1e-14)
        J, jd = rs.jacobian(robot, _tr(q), _tr(qd), TRACED_OPS)
        ref = gr.jacobian(robot, q, qd)
        np.testing.assert_allclose(_val(J), ref["J"], rtol=0, atol=1e-14)
        np.testing.assert_allclose(_val(jd), ref["Jdot_qd"], rtol=0, atol=1e-13)
        tau = gr.rnea(robot, q, qd, qdd)["tau"]
        np.testing.assert_allclose(_val(rs.rnea(robot, _tr(q), _tr(qd), _tr(qdd), TRACED_OPS)), tau,
                                   rtol=0, atol=1e-12 * max(1, np.max(np.abs(tau))))
        t = gr.le_terms(robot, q)
        acc = rs.le_accumulate(_tr(t["M"]), _tr(t["C"]), _tr(t["g"]), _tr(qd), _tr(qdd))
        np.testing.assert_allclose(_val(acc), tau, rtol=0, atol=1e-10 * max(1, np.max(np.abs(tau))))


def test_scalar_cartesian_force_seraji(robot):
    q, qd, _ = next(random_state(robot, 13, 1))
    Td = gr.fk(robot, q + 0.02)["T"]
    vd = np.array([0.1, -0.2, 0.05, 0.3, 0.0, -0.1])
    ref = gr.cartesian_error(robot, q, qd, Td, vd)
    T = gr.fk(robot, q)["T"]
    J = gr.jacobian_matrix(robot, q)
    xe, xe_base, xde = rs.cartesian_error(_tr(T[:3]), _tr(Td[:3]), _tr(J), _tr(qd), _tr(vd))
    np.testing.assert_allclose(_val(xe), ref["xe"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(_val(xe_base), ref["xe_base"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(_val(xde), ref["xde"], rtol=0, atol=1e-14)
    rng = np.random.default_rng(14)
    args = [rng.normal(size=6) for _ in range(4)]
    S, E = np.array([0, 1, 0, 1, 0, 0.0]), rng.uniform(10, 100, 6)
    A, B = rng.uniform(1, 5, 6), rng.uniform(1, 5, 6)
    Rc = gr.R_from_rpy([0.1, 0.2, 0.3])
    fl = gr.force_loop_terms(*args, S, E, Rc, A, B)
    got = rs.force_loop_terms(*(_tr(a) for a in args), _tr(S), _tr(E), _tr(Rc), _tr(A), _tr(B))
    for g_, k in zip(got, ("X_es", "Xd_es", "Xdd_d")):
        np.testing.assert_allclose(_val(g_), fl[k], rtol=1e-14, atol=1e-16)
    R, Rd, Rdd, X, Xd = (rng.normal(size=6) for _ in range(5))
    p = dict(SERAJI_PARAMS, Kp0=np.diag(rng.uniform(1, 2, 6)))
    st_np, st_s = gr.seraji_initial_state(6), {k: _tr(v) for k, v in gr.seraji_initial_state(6).items()}
    for _ in range(3):
        ref = gr.seraji_step(p, st_np, R, Rd, Rdd, X, Xd)
        F, gains, st_s = rs.seraji_step({k: (_tr(v) if k != "dt" else v) for k, v in p.items()}, st_s,
                                        *(_tr(v) for v in (R, Rd, Rdd, X, Xd)))
        st_np = ref["state"]
        np.testing.assert_allclose(_val(F), ref["F"], rtol=1e-13)
        for k in ("f", "Kp", "Kv", "C", "B", "A"):
            np.testing.assert_allclose(_val(gains[k]), ref[k], rtol=1e-13, atol=1e-300)
