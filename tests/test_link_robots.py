"""The task dimension of robot descriptions and the planar arms (issue 9 item 4): ``task`` parsing and
its one-line errors, the planar arms' kinematics against hand formulas, and the float64 reference's
task rows."""

import math

import numpy as np
import pytest

from golden import robot as ref
from golden.robots import TASK_AXES, RobotError, load_robot, parse_robot

LINK = """
[[link]]
type = "revolute"
a = 0.5
d = 0.0
alpha = 0.0
mass = 1.0
com = [-0.25, 0.0, 0.0]
inertia = [0.001, 0.02, 0.02]
"""


def robot_text(task_line):
    return f'name = "t"\n{task_line}\n' + LINK + LINK


def test_task_default_and_parsed():
    r = parse_robot(robot_text(""))
    assert r.task == tuple(range(len(TASK_AXES))) and r.m == len(TASK_AXES)
    r = parse_robot(robot_text('task = ["x", "y"]'))
    assert r.task == (TASK_AXES.index("x"), TASK_AXES.index("y")) and r.m == 2


@pytest.mark.parametrize("line, msg", [
    ('task = "x"', "'task' must be a non-empty array"),
    ("task = []", "'task' must be a non-empty array"),
    ('task = ["x", "q"]', "unknown axis 'q'"),
    ('task = ["y", "x"]', "each axis once, in the order"),
    ('task = ["x", "x"]', "each axis once, in the order"),
])
def test_task_errors(line, msg):
    with pytest.raises(RobotError) as e:
        parse_robot(robot_text(line), "arm.toml")
    assert str(e.value).startswith("arm.toml: ") and msg in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("name, axes", [("planar2", ("x", "y")), ("planar3", ("x", "y", "rz"))])
def test_planar_arms(name, axes):
    """Forward kinematics of the planar arms against the textbook formulas; the task rows of the
    reference's x, J and J' q' are those of the description."""
    r = load_robot(name)
    assert r.task == tuple(TASK_AXES.index(a) for a in axes) and r.n == len(axes)
    assert all(link.revolute and link.alpha == 0.0 and link.mass > 0 for link in r.links)
    lengths = [link.a for link in r.links]
    q = np.array([0.3, -0.7, 0.4][:r.n])
    qd = np.array([0.5, 0.2, -0.3][:r.n])
    phi = np.cumsum(q)
    x = sum(ln * math.cos(p) for ln, p in zip(lengths, phi))
    y = sum(ln * math.sin(p) for ln, p in zip(lengths, phi))
    want = [x, y, phi[-1]][:r.m]
    assert np.allclose(ref.fk(r, q)["x"], want, atol=1e-12)
    jac = ref.jacobian(r, q, qd)
    assert jac["J"].shape == (r.m, r.n) and jac["Jdot_qd"].shape == (r.m,)
    # J columns by hand: dx/dq_i = -sum_{k>=i} l_k sin(phi_k), dy/dq_i = sum_{k>=i} l_k cos(phi_k)
    Jx = [-sum(lengths[k] * math.sin(phi[k]) for k in range(i, r.n)) for i in range(r.n)]
    Jy = [sum(lengths[k] * math.cos(phi[k]) for k in range(i, r.n)) for i in range(r.n)]
    rows = [Jx, Jy, [1.0] * r.n][:r.m]
    assert np.allclose(jac["J"], rows, atol=1e-12)
    # J' q' against a central difference of J q' along the motion
    h = 1e-6
    jd = (ref.jacobian(r, q + h * qd, qd)["J"] - ref.jacobian(r, q - h * qd, qd)["J"]) @ qd / (2 * h)
    assert np.allclose(jac["Jdot_qd"], jd, atol=1e-6)
    # gravity acts in the plane: g(q) is not zero, and the z row of a planar Jacobian is
    assert np.max(np.abs(ref.le_terms(r, q)["g"])) > 1.0
    assert np.max(np.abs(ref.jacobian_matrix(r, q)[2])) == 0.0


def redundant_arm():
    """planar3 with the task (x, y): n = 3 joints for m = 2 coordinates."""
    from importlib import resources
    text = resources.files("golden.robots").joinpath("planar3.toml").read_text()
    return parse_robot(text.replace('task = ["x", "y", "rz"]', 'task = ["x", "y"]'), "redundant.toml")


def test_redundant_arm_controller_and_program():
    """A redundant arm (n > m): the controller kernel and the prescribed program on the ISS equal
    their graphs bit for bit and the float64 reference (the minimum-norm solution, and the program's
    damped solve) within float32 bounds."""
    from microasm.host import Session
    from microasm.kernels.kernels import compile_kernel, sample_inputs
    from microasm.kernels.link import BitSession
    from microasm.kernels.programs import ReferenceSession, build
    from microasm.kernels.runner import assemble, decode, expected_bits, run_compiled
    from rtl import isa
    rb = redundant_arm()
    assert (rb.n, rb.m) == (3, 2)
    F = isa.FORMATS["binary32"]
    u = 2.0 ** -F.precision
    ck = compile_kernel("controller", rb)
    img = assemble(ck)
    v = sample_inputs("controller", rb, np.random.default_rng(8))
    outs, res = run_compiled(ck, v, image=img)
    assert res.cycles == ck.cycles
    exp = expected_bits(ck, v)
    assert all(list(outs[k]) == list(exp[k]) for k in outs)
    want = ref.controller(rb, v["q"], v["qd"], v["Td"], v["vd"], v["A"], v["B"])["qdd"]
    s = np.linalg.svd(ref.jacobian(rb, v["q"], v["qd"])["J"], compute_uv=False)
    tol = (64 * u * (s[0] / s[-1]) ** 2 + 1e-6 / s[-1] ** 2) * np.max(np.abs(want))
    assert np.max(np.abs(decode(outs["qdd"], F, (3,)) - want)) <= tol
    p = build("prescribed", rb)
    ins = {"v_q": v["q"], "v_qd": v["qd"], "v_Td": v["Td"], "v_vd": v["vd"], "v_xdd_ff": np.zeros(2)}
    with Session(p.image, engine="iss") as a, BitSession(p.linked) as b, ReferenceSession(p) as f:
        for x in (a, b, f):
            x.write("v_A", v["A"])
            x.write("v_B", v["B"])
        r, e, w = (x.call("period_refresh", inputs=ins, outputs=["v_qdd", "v_tau"]) for x in (a, b, f))
    assert np.array_equal(r.bits["v_qdd"], e.bits["v_qdd"]) and np.array_equal(r.bits["v_tau"], e.bits["v_tau"])
    scale = np.max(np.abs(w.outputs["v_qdd"]))
    assert np.max(np.abs(r.outputs["v_qdd"] - w.outputs["v_qdd"])) <= 64 * u * (s[0] / s[-1]) ** 2 * scale
