"""The reference controller's compiled mathematics (microasm.loop.dynamics.compile_controller):
the same values as golden.robot_scalar's plain formulations (== on floats: the tracer's rewrites are
exact for finite values, only the sign of a zero may differ), and the same controller output.  The
LE terms (k > 1) are the control program's formulation (CRBA, Christoffel symbols, RNEA gravity),
not golden.robot.le_terms': the two agree to rounding (LE_BOUND of the entries' scale)."""

import numpy as np
import pytest

from golden import robot as ref
from golden import robot_scalar as rs
from golden.plant import fast_robot
from golden.robots import load_robot
from microasm.loop import LoopConfig
from microasm.loop.config import start_pose
from microasm.loop.controllers import ReferenceController, Sense
from microasm.loop.dynamics import compile_controller, plain_controller

ROBOTS = ["puma560", "planar2", "planar3"]
# two formulations of M, C, g, each a few dozen rounded operations per entry: they differ by a few
# dozen roundings of the entries' scale at most (measured: 11 eps of the largest M or C entry, 9.4 eps
# of the largest torque).  An entry that vanishes (C_111 of a planar arm) is not an exact zero in
# golden.robot.le_terms, so M and C are compared on the scale of the largest entry of either.
LE_BOUND = 64 * np.finfo(np.float64).eps


def _close(a, b, scale=None):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return np.max(np.abs(a - b)) <= LE_BOUND * (np.max(np.abs(b)) if scale is None else scale)


def _states(robot, rng, count):
    """Random (q, qd, qdd, Td, vd): joints anywhere in [-3, 3], the desired pose that of other joints."""
    n = robot.n
    for _ in range(count):
        Td = ref.fk(robot, rng.uniform(-3, 3, n))["T"][:3].ravel().tolist()
        yield (rng.uniform(-3, 3, n).tolist(), rng.uniform(-5, 5, n).tolist(), rng.uniform(-20, 20, n).tolist(),
               Td, rng.uniform(-1, 1, 6).tolist())


def _check_le(robot, fast, plain, q, qd, qdd):
    """The compiled LE torque is rs.le_accumulate of the compiled terms; terms and torque within
    LE_BOUND of golden.robot's (the torque on the scale of the sum of its terms' magnitudes)."""
    n = robot.n
    M, C, gv = fast.le_terms(q)
    Mn = [M[i * n:(i + 1) * n] for i in range(n)]
    Cn = [[C[(i * n + j) * n:(i * n + j + 1) * n] for j in range(n)] for i in range(n)]
    assert fast.le_accumulate(M, C, gv, qd, qdd) == rs.le_accumulate(Mn, Cn, gv, qd, qdd)
    Mr, Cr, gr = plain.le_terms(q)
    scale = max(np.max(np.abs(Mr)), np.max(np.abs(Cr)))
    assert _close(M, Mr, scale) and _close(C, Cr, scale) and _close(gv, gr)
    size = (np.abs(np.reshape(Mr, (n, n))) @ np.abs(qdd) + np.einsum("ijk,j,k->i", np.abs(np.reshape(Cr, (n, n, n))),
                                                                    np.abs(qd), np.abs(qd)) + np.abs(gr))
    assert _close(fast.le_accumulate(M, C, gv, qd, qdd), plain.le_accumulate(Mr, Cr, gr, qd, qdd), max(size))


@pytest.mark.parametrize("name", ROBOTS)
def test_compiled_controller_functions_equal_the_plain_ones(name):
    robot = fast_robot(load_robot(name))
    fast, plain = compile_controller(robot), plain_controller(robot)
    assert compile_controller(robot) is fast                      # compiled once per robot model
    for q, qd, qdd, Td, vd in _states(robot, np.random.default_rng(7), 40):
        got, want = fast.sample(q, qd, Td, vd), plain.sample(q, qd, Td, vd)
        assert len(got) == len(want) == 6 and all(a == b for a, b in zip(got, want))
        assert fast.jacobian(q, qd) == tuple(plain.jacobian(q, qd))
        assert fast.rnea(q, qd, qdd) == plain.rnea(q, qd, qdd)
        _check_le(robot, fast, plain, q, qd, qdd)


OPTIONS = [{}, {"k": 2}, {"frame": "tool", "wn": (20.0, 15.0, 25.0, 20.0, 18.0, 22.0)}, {"midpoint": False},
           {"feedforward": False}, {"timing": "next"}, {"velocity_loop": 30.0}]


@pytest.mark.parametrize("name", ROBOTS)
def test_reference_controller_compiled_equals_plain(name):
    """Whole periods of ReferenceController on the compiled and on the plain model: identical q'' and
    torques for every option of the prescribed controller (k > 1: the torque within LE_BOUND of the
    largest, the torques here being dominated by gravity)."""
    robot = load_robot(name)
    rng = np.random.default_rng(11)
    for opts in OPTIONS:
        cfg = LoopConfig(robot=name, **opts)
        q0 = start_pose(cfg, robot)
        T0 = ref.fk(robot, q0)["T"]
        rows = list(robot.task)
        a = ReferenceController(cfg, robot, rows, q0, T0[:3, :3])
        b = ReferenceController(cfg, robot, rows, q0, T0[:3, :3], model=plain_controller)
        for n in range(5):
            s = Sense(0.0, q0 + rng.normal(0, 0.05, robot.n), rng.normal(0, 0.5, robot.n), T0,
                      rng.normal(0, 0.1, 6), rng.normal(0, 1, 6), np.zeros(6))
            x, y = a.period(n, s), b.period(n, s)
            assert np.array_equal(x.qdd, y.qdd), (opts, n)
            assert _close(x.tau, y.tau) if cfg.k > 1 else np.array_equal(x.tau, y.tau), (opts, n)
