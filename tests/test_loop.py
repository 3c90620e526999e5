"""The closed loop (microasm.loop): analysis, trajectories, reference controller, short runs, CLI.

The Done-when figures with long runs are in tests/test_loop_figures.py (slow)."""

import csv
import json
import math

import numpy as np
import pytest

from golden import robot as ref
from golden import trajectory as tr
from golden.robots import load_robot
from microasm.cli import main
from microasm.loop import LoopConfig, analysis, run
from microasm.loop.config import START_POSES
from microasm.loop.controllers import ReferenceController, Sense


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


# ---- analysis ------------------------------------------------------------------------------

def test_zoh_tends_to_continuous():
    for zeta, wn in [(0.4, 20.0), (1.0, 15.0)]:
        z1, w1 = analysis.zoh_equivalent(wn, zeta, 1e-3)
        z2, w2 = analysis.zoh_equivalent(wn, zeta, 0.5e-3)
        # first order in t_p: halving the period halves the deviation
        assert abs(w2 - wn) == pytest.approx(abs(w1 - wn) / 2, rel=0.05)
        assert abs(z2 - zeta) < abs(z1 - zeta)
        assert analysis.zoh_equivalent(wn, zeta, 1e-6)[1] == pytest.approx(wn, rel=1e-5)


@pytest.mark.parametrize("delay", [0.0, 0.3e-3, 2.2e-3])
def test_fit_recovers_the_sampled_model(delay):
    T, zeta, wn = 2.2e-3, 0.5, 18.0
    e = analysis.model_response(wn, zeta, T, delay, 0.05, 300)
    fz, fw = analysis.fit_response(e, T, 2 if delay == 0.0 else 3)
    zz, zw = analysis.zoh_equivalent(wn, zeta, T, delay)
    assert fz == pytest.approx(zz, rel=1e-6) and fw == pytest.approx(zw, rel=1e-6)


def test_continuous_response_matches_fine_sampling():
    t = np.arange(400) * 1e-5
    for zeta in (0.4, 1.0, 1.5):
        fine = analysis.model_response(20.0, zeta, 1e-5, 0.0, 1.0, 400)
        assert np.max(np.abs(analysis.continuous_response(20.0, zeta, 1.0, t) - fine)) < 1e-3


def test_fit_rejects_no_response():
    with pytest.raises(analysis.AnalysisError):
        analysis.fit_response(np.zeros(50), 1e-3)


# ---- trajectories --------------------------------------------------------------------------

def _fd_check(traj, t, h=1e-6):
    a, b = traj(t - h), traj(t + h)
    s = traj(t)
    v_fd = ref.desired_twist(a.T, b.T, 2 * h)
    assert np.allclose(s.v, v_fd, atol=1e-6)
    assert np.allclose(s.a, (b.v - a.v) / (2 * h), atol=1e-4)


def test_trajectory_derivatives(puma):
    T0 = ref.fk(puma, START_POSES["PUMA 560"])["T"]
    for traj in (tr.MinJerk(T0, (0.05, -0.02, 0.03), 0.2, (1, 0, 1), duration=0.5),
                 tr.Circle(T0, 0.05, (0, 0, 1), 2.0, 0.5, 0.05, (0, 1, 0), 1.5)):
        for t in (0.1, 0.3, 0.45, 0.7):
            _fd_check(traj, t)
    mj = tr.MinJerk(T0, (0.05, 0, 0), duration=0.5)
    assert np.allclose(mj(0.0).T, T0) and np.allclose(mj(0.5).T[:3, 3], T0[:3, 3] + [0.05, 0, 0])
    st = tr.Step(T0, (0.0, 0.05, 0.0), 0.1, (0, 0, 1))
    assert np.allclose(st(0.0).T[:3, 3] - T0[:3, 3], [0, 0.05, 0]) and not st(0.0).v.any()


def test_trajectory_checks(puma):
    q0 = np.array(START_POSES["PUMA 560"])
    T0 = ref.fk(puma, q0)["T"]
    path = tr.check_path(puma, tr.MinJerk(T0, (0.05, 0, 0), duration=0.2), q0, 0.2, 0.02)
    assert path.shape == (11, 6)
    with pytest.raises(tr.TrajectoryError, match="leaves the workspace"):
        tr.check_path(puma, tr.Step(T0, (2.0, 0.0, 0.0)), q0, 0.1, 0.05)
    # q5 -> 0 aligns the wrist axes 4 and 6: a move to that pose ends in a singularity
    q1 = q0.copy()
    q1[4] = 0.0
    T1 = ref.fk(puma, q1)["T"]
    dR = T0[:3, :3].T @ T1[:3, :3]
    ang = math.acos((np.trace(dR) - 1) / 2)
    axis = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
    move = tr.MinJerk(T0, T1[:3, 3] - T0[:3, 3], ang, axis, duration=1.0)
    assert np.allclose(move(1.0).T, T1, atol=1e-9)
    with pytest.raises(tr.TrajectoryError, match="singularity"):
        tr.check_path(puma, move, q0, 1.0, 0.02)


# ---- controller and short runs -------------------------------------------------------------

def test_reference_prescribed_is_eq_21(puma):
    q0 = np.array(START_POSES["PUMA 560"])
    rng = np.random.default_rng(3)
    q, qd = q0 + rng.normal(0, 0.05, 6), rng.normal(0, 0.3, 6)
    Td = ref.fk(puma, q0)["T"]
    vd, ad = rng.normal(0, 0.1, 6), rng.normal(0, 0.1, 6)
    s = Sense(0.0, q, qd, Td, vd, ad, np.zeros(6))
    A, B = np.full(6, 400.0), np.full(6, 28.0)
    law = ref.controller(puma, q, qd, Td, vd, A, B, ad)
    want = law["qdd"]
    # the model at the sample (midpoint off): eq. 21-22 and the RNEA torque of that q''
    plain = ReferenceController(LoopConfig(midpoint=False), puma, range(6), q0, np.eye(3)).period(0, s)
    assert np.allclose(plain.qdd, want, rtol=1e-10, atol=1e-10)
    assert np.allclose(plain.tau, ref.rnea(puma, q, qd, want)["tau"], atol=1e-9)
    # option midpoint (default): J, J' q' and the dynamics at the state predicted to the middle of
    # the held period with the sample's q''; the same commanded Cartesian acceleration
    cfg = LoopConfig()
    out = ReferenceController(cfg, puma, range(6), q0, np.eye(3)).period(0, s)
    h = cfg.period / 2
    jac = ref.jacobian(puma, q + h * qd + h * h / 2 * want, qd + h * want)
    mid = ref.solve_acceleration(jac["J"], law["xdd"] - jac["Jdot_qd"])[0]
    assert np.allclose(out.qdd, mid, rtol=1e-10, atol=1e-10) and not np.allclose(mid, want, atol=1e-3)
    assert np.allclose(out.tau, ref.rnea(puma, q + h * qd, qd + h * mid, mid)["tau"], atol=1e-9)
    # the tool-frame law equals the base-frame one for isotropic gains
    tool = ReferenceController(LoopConfig(frame="tool", midpoint=False), puma, range(6), q0, np.eye(3))
    assert np.allclose(tool.period(0, s).qdd, want, atol=1e-9)


def test_short_step_matches_sampled_model():
    res = run(LoopConfig(duration=0.15, step=(0.05, 0, 0), zeta=(0.7,) * 6, wn=(20.0,) * 6), progress=False)
    x = res.summary["axes"]["x"]
    assert x["zeta_fit"] == pytest.approx(x["zeta_zoh"], rel=5e-3)
    assert x["wn_fit"] == pytest.approx(x["wn_zoh"], rel=5e-3)
    assert res.e[0, 0] == pytest.approx(0.05)
    assert res.summary["cycles_worst"] is None and (res.cycles == -1).all()


def test_k_refresh_changes_torque_only_between_refreshes():
    a = run(LoopConfig(duration=0.02, k=1), progress=False)
    b = run(LoopConfig(duration=0.02, k=4), progress=False)
    # period 0 refreshes in both: same torque; later periods differ (stale M, C, g)
    assert np.allclose(a.tau[0], b.tau[0], rtol=1e-9, atol=1e-9)
    assert not np.allclose(a.tau[1:4], b.tau[1:4], rtol=1e-9, atol=1e-9)


def test_next_period_timing_delays_the_response():
    a = run(LoopConfig(duration=0.02), progress=False)
    b = run(LoopConfig(duration=0.02, timing="next"), progress=False)
    # the first result is applied a period later: the arm has not moved by the second sample
    assert abs(b.e[1, 0] - b.e[0, 0]) < 1e-9 < abs(a.e[1, 0] - a.e[0, 0])


# ---- command line --------------------------------------------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["--controller", "pid"], "unknown controller 'pid'"),
    (["--trajectory", "zigzag"], "unknown trajectory 'zigzag'"),
    (["--period", "0"], "expected a positive number"),
    (["--period", "-0.001"], "expected a positive number"),
    (["--step", "1.5,0,0"], "leaves the workspace"),
    (["--k", "9"], "--k must be 1 to 8"),
    (["--payload", "two"], "--payload"),
])
def test_cli_bad_input(capsys, argv, message):
    assert main(["loop", "--quiet", "--duration", "0.01"] + argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_cli_unstable_gains_keep_csv(tmp_path, capsys):
    out = tmp_path / "run.csv"
    # wn t_p = 1.5 at zeta 0.7: the sampled loop's poles are outside the unit circle (|z| = 1.2)
    assert max(abs(np.linalg.eigvals(analysis.zoh_matrix(680.0, 0.7, 2.2e-3)))) > 1.1
    assert main(["loop", "--quiet", "--duration", "0.5", "--wn", "680", "--step", "0.0001,0,0",
                 "--csv", str(out)]) == 2
    err = capsys.readouterr().err
    assert "loop unstable at t = " in err and err.count("\n") == 1
    rows = list(csv.reader(out.open()))
    assert rows[0][:3] == ["t", "cycles", "tau1"] and 2 < len(rows) < 0.5 / 2.2e-3


def test_cli_json_and_plot(tmp_path, capsys):
    png = tmp_path / "step.png"
    assert main(["loop", "--quiet", "--duration", "0.1", "--json", "--plot", str(png)]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["periods"] == round(0.1 / 2.2e-3) and set(s["axes"]) == {"x", "y", "z", "rx", "ry", "rz"}
    assert s["axes"]["x"]["zeta"] == 0.7 and "zeta_fit" in s["axes"]["x"]
    assert png.stat().st_size > 10_000


def test_cli_no_midpoint(capsys):
    """--no-midpoint: the model at the sample; the 5 cm x step then tilts the tool (ry) more."""
    rms = {}
    for flag in ([], ["--no-midpoint"]):
        assert main(["loop", "--quiet", "--duration", "0.1", "--json"] + flag) == 0
        rms[bool(flag)] = json.loads(capsys.readouterr().out)["axes"]["ry"]["rms"]
    assert rms[True] > 10 * rms[False], rms


def test_cli_text_summary(capsys):
    assert main(["loop", "--quiet", "--duration", "0.05", "--robot", "planar2", "--step", "0.03,0.02,0"]) == 0
    out = capsys.readouterr().out
    assert "Planar 2R" in out and "peak torque" in out and "cycle budget" in out
    assert out.splitlines()[2].startswith("x") and out.splitlines()[3].startswith("y")


def test_joint_velocity_loop(puma):
    q0 = np.array(START_POSES["PUMA 560"])
    Td = ref.fk(puma, q0)["T"]
    plain = ReferenceController(LoopConfig(), puma, range(6), q0, np.eye(3))
    vel = ReferenceController(LoopConfig(velocity_loop=30.0), puma, range(6), q0, np.eye(3))
    rng = np.random.default_rng(5)
    s0 = Sense(0.0, q0, rng.normal(0, 0.2, 6), Td, np.zeros(6), np.zeros(6), np.zeros(6))
    a0, b0 = plain.period(0, s0), vel.period(0, s0)
    assert np.array_equal(a0.tau, b0.tau)                    # q'_ref starts at the measured q'
    s1 = Sense(2.2e-3, q0, rng.normal(0, 0.2, 6), Td, np.zeros(6), np.zeros(6), np.zeros(6))
    a1, b1 = plain.period(1, s1), vel.period(1, s1)
    qd_ref = s0.qd + 2.2e-3 * a0.qdd                         # the integral of the commanded q''
    M = ref.le_terms(puma, q0)["M"]
    assert np.allclose(b1.tau - a1.tau, 30.0 * np.diag(M) * (qd_ref - s1.qd), rtol=1e-9, atol=1e-12)


def test_seraji_short_run_adapts():
    res = run(LoopConfig(controller="seraji", trajectory="circle", duration=0.1), progress=False)
    f = res.extra["f"]
    assert f[0] < f[-1] and np.all(np.isfinite(res.tau))
    assert set(res.extra) == {"f", "Kp", "Kv", "C", "B", "A"}
    assert res.summary["tracking"]["rms"] < 0.01
