"""The simulated arm (golden.plant): conservation, equilibrium, integrator order, payload, sensors."""

import math

import numpy as np
import pytest

from golden import robot as ref
from golden.plant import Payload, Plant, Sensors, Wall, with_payload
from golden.robots import load_robot

Q0 = np.array([0.0, -math.pi / 4, math.pi / 4, 0.0, math.pi / 4, 0.0])


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


def test_energy_conserved_unforced(puma):
    p = Plant(puma, Q0, [0.5, -0.3, 0.4, 1.0, -0.8, 0.6], substeps=4)
    e0 = p.energy()
    swing = 0.0
    for _ in range(100):
        p.advance(np.zeros(6), 2e-3)
        swing = max(swing, abs(ref.energy(puma, p.q, p.qd)[0]))
    assert swing > 1.0                         # it does move (J of kinetic energy)
    assert abs(p.energy() - e0) < 1e-7 * swing


def test_static_equilibrium_under_gravity_torque(puma):
    g = ref.rnea(puma, Q0, np.zeros(6), np.zeros(6))["tau"]
    p = Plant(puma, Q0)
    for _ in range(50):
        p.advance(g, 2e-3)
    assert np.max(np.abs(p.q - Q0)) < 1e-12
    assert np.max(np.abs(p.qd)) < 1e-11
    # without the torque it falls
    p2 = Plant(puma, Q0)
    p2.advance(np.zeros(6), 0.05)
    assert np.max(np.abs(p2.q - Q0)) > 1e-3


def _final(robot, steps, horizon=0.2):
    p = Plant(robot, Q0, [0.5, -0.3, 0.4, 1.0, -0.8, 0.6], substeps=1)
    for _ in range(steps):
        p.advance(np.zeros(6), horizon / steps)
    return np.concatenate([p.q, p.qd])


def test_rk4_fourth_order(puma):
    exact = _final(puma, 256)
    e1 = np.max(np.abs(_final(puma, 16) - exact))
    e2 = np.max(np.abs(_final(puma, 32) - exact))
    assert 12.0 < e1 / e2 < 20.0               # 2^4 = 16 for a fourth-order method


def test_payload_adds_its_weight(puma):
    point = (0.01, -0.02, 0.08)
    loaded = with_payload(puma, 2.0, point)
    qz = np.zeros(6)
    g0 = ref.rnea(puma, Q0, qz, qz)["tau"]
    g1 = ref.rnea(loaded, Q0, qz, qz)["tau"]
    # the point's weight m g seen through the point's translational Jacobian
    Ts = ref.link_transforms(puma, Q0)
    pw = Ts[-1][:3, :3] @ np.array(point) + Ts[-1][:3, 3]
    Jp = np.zeros((3, 6))
    for i in range(6):
        z, o = Ts[i][:3, 2], Ts[i][:3, 3]
        Jp[:, i] = np.cross(z, pw - o)
    expect = g0 - Jp.T @ (2.0 * np.asarray(puma.gravity))
    assert np.allclose(g1, expect, atol=1e-9)


def test_payload_attached_at_its_time(puma):
    g = ref.rnea(puma, Q0, np.zeros(6), np.zeros(6))["tau"]
    p = Plant(puma, Q0, payload=Payload(2.0, (0.0, 0.0, 0.05), time=0.01))
    p.advance(g, 0.01)
    assert np.max(np.abs(p.q - Q0)) < 1e-12        # before the payload: equilibrium
    p.advance(g, 0.01)
    assert np.max(np.abs(p.q - Q0)) > 1e-6         # after: it sags


def test_torque_limits_saturate(puma):
    p = Plant(puma, Q0, tau_limit=5.0)
    assert np.array_equal(p.applied([10.0, -10.0, 1.0, 0.0, 7.0, -2.0]), [5.0, -5.0, 1.0, 0.0, 5.0, -2.0])


def test_friction_dissipates(puma):
    qd0 = [0.0, 0.0, 0.0, 2.0, 0.0, 0.0]
    g = ref.rnea(puma, Q0, np.zeros(6), np.zeros(6))["tau"]
    p = Plant(puma, Q0, qd0, friction=True, motor=True)
    p2 = Plant(puma, Q0, qd0, motor=True)
    for _ in range(20):
        p.advance(g, 2e-3)
        p2.advance(g, 2e-3)
    ke0 = ref.energy(puma, Q0, qd0)[0] + 0.5 * p.armature[3] * 4.0
    assert p.energy() < p2.energy() - 0.2 * ke0   # friction takes kinetic energy out
    # viscous + Coulomb at the initial speed, link side
    lk = puma.links[3]
    expect = abs(lk.G) * (lk.B * abs(lk.G) * 2.0 + lk.Tc[0])
    assert Plant(puma, Q0, friction=True).friction_torque(np.array(qd0))[3] == pytest.approx(expect)


def test_encoder_quantisation_and_seeded_noise(puma):
    counts = 4096
    p = Plant(puma, Q0, sensors=Sensors(counts=counts))
    q, qd = p.sense()
    step = 2 * math.pi / counts
    assert np.allclose(np.round(q / step) * step, q, atol=1e-15)
    assert np.max(np.abs(q - Q0)) <= step / 2
    a = Plant(puma, Q0, sensors=Sensors(noise_q=1e-4, noise_qd=1e-3, seed=7)).sense()
    b = Plant(puma, Q0, sensors=Sensors(noise_q=1e-4, noise_qd=1e-3, seed=7)).sense()
    c = Plant(puma, Q0, sensors=Sensors(noise_q=1e-4, noise_qd=1e-3, seed=8)).sense()
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    assert 0 < np.max(np.abs(a[0] - Q0)) < 1e-3


def test_wall_spring_damper(puma):
    w = Wall(axis=2, position=0.5, stiffness=1000.0, damping=10.0)
    assert w.contact_force([0, 0, 0.49], [0, 0, 0]) == 0.0
    assert w.contact_force([0, 0, 0.51], [0, 0, 0.0]) == pytest.approx(10.0)
    assert w.contact_force([0, 0, 0.51], [0, 0, 0.1]) == pytest.approx(11.0)
    assert w.contact_force([0, 0, 0.501], [0, 0, -1.0]) == 0.0      # never pulls
    T = ref.fk(puma, Q0)["T"]
    p = Plant(puma, Q0, wall=Wall(2, float(T[2, 3]) - 0.01, 1000.0))
    assert p.contact_wrench()[2] == pytest.approx(10.0)


@pytest.mark.parametrize("name", ["puma560", "stanford", "planar2", "planar3"])
def test_compiled_dynamics_equal_the_scalar_formulations(name):
    """microasm.loop.dynamics (the loop's plant terms, traced and compiled per robot model) returns
    the values of golden.robot_scalar's RNEA and CRBA (== on floats), with and without a payload."""
    from golden import robot_scalar as rs
    from golden.plant import fast_robot
    from microasm.loop.dynamics import compile_dynamics
    rng = np.random.default_rng(5)
    for robot in (fast_robot(load_robot(name)), fast_robot(with_payload(load_robot(name), 2.0, (0.01, 0.02, 0.1)))):
        f = compile_dynamics(robot)
        for _ in range(50):
            q, qd = rng.uniform(-3, 3, robot.n).tolist(), rng.uniform(-5, 5, robot.n).tolist()
            bias, M = f(q, qd)
            assert bias == rs.rnea(robot, q, qd, [0.0] * robot.n)
            assert M == rs.mass_matrix(robot, q)


def test_plant_with_compiled_dynamics_follows_the_same_path(puma):
    from microasm.loop.dynamics import compile_dynamics
    kw = {"substeps": 4, "friction": True, "motor": True, "payload": Payload(1.5, (0.0, 0.0, 0.05), 0.01)}
    a = Plant(puma, Q0, [0.5, -0.3, 0.4, 1.0, -0.8, 0.6], **kw)
    b = Plant(puma, Q0, [0.5, -0.3, 0.4, 1.0, -0.8, 0.6], dynamics=compile_dynamics, **kw)
    tau = np.array([5.0, -20.0, 3.0, 0.5, -0.2, 0.1])
    for _ in range(20):
        a.advance(tau, 2e-3)
        b.advance(tau, 2e-3)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd)
