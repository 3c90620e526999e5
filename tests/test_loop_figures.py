"""The Done-when figures of the closed loop (issue 9), each from a full run: slow tier.

* prescribed dynamics, three gain sets (zeta 0.4 to 1.0): measured zeta, wn of every Cartesian axis
  within 0.5 % of the exact ZOH discretisation, within 3 % of the continuous prescription at
  t_p = 2.2 ms and 1.2 % at 1 ms; cross-axis coupling of a 5 cm step (and of a 0.05 rad step) below
  0.1 % of the step on every other axis at 2.2 ms, on the same three gain sets;
* the binary32 loop on the ISS within 1e-6 m / 1e-6 rad of the float64 loop over 1,000 periods;
  ISS and Verilator identical torque bits and cycle counts every period;
* Seraji on a circle: RMS error of the last second below half the first; after a +2 kg payload
  the RMS error back within 1.2x of its pre-step value within 5 s; PUMA 560 and the planar arms;
* the force loop: contact force settles to its command within 2 % with the prescribed compliance
  dynamics while the other directions track position.
"""

import json
import shutil

import numpy as np
import pytest

from golden import robot as ref
from golden.robots import load_robot
from microasm.loop import AXES, LoopConfig, run
from microasm.loop.config import START_POSES

pytestmark = pytest.mark.slow

GAIN_SETS = [(0.4, 20.0), (0.7, 20.0), (1.0, 15.0)]
CONTINUOUS_TOL = {2.2e-3: 0.03, 1e-3: 0.012}


def _orientation_axis():
    """A tool-frame rotation axis whose base-frame direction is (1, 1, 1): all three axes move."""
    R0 = ref.fk(load_robot("puma560"), START_POSES["PUMA 560"])["T"][:3, :3]
    return tuple(R0.T @ np.ones(3))


@pytest.mark.parametrize("period", sorted(CONTINUOUS_TOL))
@pytest.mark.parametrize("zeta, wn", GAIN_SETS)
def test_prescribed_dynamics_every_axis(zeta, wn, period):
    steps = [dict(step=(0.05, 0.05, 0.05)), dict(step=(0.0, 0.0, 0.0), step_angle=0.05, step_axis=_orientation_axis())]
    fitted = {}
    for st in steps:
        res = run(LoopConfig(duration=0.3, period=period, zeta=(zeta,) * 6, wn=(wn,) * 6, **st), progress=False)
        fitted.update({a: i for a, i in res.summary["axes"].items() if "zeta_fit" in i})
    assert set(fitted) == {"x", "y", "z", "rx", "ry", "rz"}
    for axis, i in fitted.items():
        assert abs(i["zeta_fit"] / i["zeta_zoh"] - 1) < 0.005, (axis, i)
        assert abs(i["wn_fit"] / i["wn_zoh"] - 1) < 0.005, (axis, i)
        assert abs(i["zeta_fit"] / zeta - 1) < CONTINUOUS_TOL[period], (axis, i)
        assert abs(i["wn_fit"] / wn - 1) < CONTINUOUS_TOL[period], (axis, i)


COUPLING = 1e-3          # the bound: cross-axis coupling below 0.1 % of the step
STEP = 0.05              # 5 cm; the orientation step is 0.05 rad


def _base_axis(axis):
    """The tool-frame rotation axis whose base-frame direction is base axis ``axis``."""
    R0 = ref.fk(load_robot("puma560"), START_POSES["PUMA 560"])["T"][:3, :3]
    return tuple(R0.T @ np.eye(3)[axis])


def _coupling(res, moved):
    """Largest excursion of every other axis over the run, as a fraction of the step: metres and
    radians alike against the step (a tilt in rad against a step in m is the tilt times a 1 m lever
    arm, docs/loop.md)."""
    return {AXES[r]: float(np.max(np.abs(res.e[:, r]))) / STEP for r in range(6) if r != moved}


@pytest.mark.parametrize("zeta, wn", GAIN_SETS)
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_cross_axis_coupling_of_a_5cm_step(axis, zeta, wn):
    """A 5 cm step on one base axis at t_p = 2.2 ms: the other position axes and all three
    orientation axes stay below 0.1 % of the step."""
    step = [0.0, 0.0, 0.0]
    step[axis] = STEP
    res = run(LoopConfig(duration=0.4, period=2.2e-3, zeta=(zeta,) * 6, wn=(wn,) * 6, step=tuple(step)),
              progress=False)
    assert max(_coupling(res, axis).values()) < COUPLING, _coupling(res, axis)


@pytest.mark.parametrize("zeta, wn", GAIN_SETS)
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_cross_axis_coupling_of_an_orientation_step(axis, zeta, wn):
    """A 0.05 rad step about one base axis at t_p = 2.2 ms: the position axes (m against the step in
    rad) and the other orientation axes stay below 0.1 % of the step."""
    res = run(LoopConfig(duration=0.4, period=2.2e-3, zeta=(zeta,) * 6, wn=(wn,) * 6, step=(0.0, 0.0, 0.0),
                         step_angle=STEP, step_axis=_base_axis(axis)), progress=False)
    assert max(_coupling(res, 3 + axis).values()) < COUPLING, _coupling(res, 3 + axis)


def test_tilt_without_the_midpoint_option_is_first_order_in_t_p():
    """With the model at the sample (``midpoint=False``) the torque held over the period drives the
    arm with M, C, g, J and J' q' of the period's start: the tool tilts, about proportionally to t_p,
    above the bound at 2.2 ms; the midpoint prediction removes that first-order term."""
    tilt = {}
    for period in (2.2e-3, 1e-3):
        for midpoint in (False, True):
            res = run(LoopConfig(duration=0.4, period=period, midpoint=midpoint), progress=False)
            tilt[period, midpoint] = float(np.max(np.abs(res.e[:, 3:])))
    assert tilt[2.2e-3, False] > COUPLING * STEP > 10 * tilt[2.2e-3, True], tilt
    assert 1.8 < tilt[2.2e-3, False] / tilt[1e-3, False] < 2.6, tilt        # ~ proportional to t_p


def _same_loop(engine, periods=1000):
    cfg = LoopConfig(engine=engine, duration=periods * 2.2e-3, step=(0.05, 0.0, -0.03), step_angle=0.05)
    return run(cfg, progress=False)


def test_binary32_iss_tracks_float64_and_verilator_is_bit_identical():
    f64 = _same_loop("float64")
    iss = _same_loop("iss")
    assert len(iss.t) == 1000
    assert np.max(np.abs(iss.x[:, :3] - f64.x[:, :3])) < 1e-6
    assert np.max(np.abs(iss.x[:, 3:] - f64.x[:, 3:])) < 1e-6
    assert (iss.cycles == f64.cycles).all() and (iss.cycles > 0).all()
    if shutil.which("make") is None or shutil.which("g++") is None:
        pytest.skip("no C++ toolchain for the Verilator model")
    ver = _same_loop("verilator")
    assert ver.tau_bits == iss.tau_bits
    assert np.array_equal(ver.cycles, iss.cycles)


@pytest.mark.parametrize("robot", ["puma560", "planar2", "planar3"])
def test_seraji_circle_and_payload(robot):
    # the payload is added at 6 s: the first six seconds are the plain circle run
    res = run(LoopConfig(robot=robot, controller="seraji", trajectory="circle", duration=11.05,
                         payload=(2.0, 6.0)), progress=False)
    pos = [r for r in res.rows if r < 3]
    e = np.linalg.norm(res.e[:, pos], axis=1)
    per = int(round(1.0 / res.cfg.period))
    n0 = int(np.searchsorted(res.t, 6.0))
    rms = lambda a, b: float(np.sqrt(np.mean(e[a:b] ** 2)))
    first, before = rms(0, per), rms(n0 - per, n0)
    assert before < 0.5 * first, (first, before)      # the last second of the circle run
    after = [rms(n0 + j * per, n0 + (j + 1) * per) for j in range(5)]
    assert min(after) <= 1.2 * before, (before, after)   # back within 1.2x within 5 s of the payload


def test_force_loop_settles_with_the_compliance_dynamics():
    res = run(LoopConfig(controller="force", trajectory="step", step=(0.03, 0.0, 0.0), duration=0.6),
              progress=False)
    f = res.summary["force"]
    assert f["settled_error"] < 0.02
    # the criterion: within 2 % of the prescribed compliance dynamics (sampled model); zeta
    # fits to 0.01 %, wn 1.3 % low at the start pose (the arm's own dynamics in contact)
    assert abs(f["zeta_fit"] / f["zeta_zoh"] - 1) < 0.01 and abs(f["wn_fit"] / f["wn_zoh"] - 1) < 0.02
    assert abs(f["zeta_fit"] / f["zeta"] - 1) < 0.05 and abs(f["wn_fit"] / f["wn"] - 1) < 0.05
    # position-controlled directions: the 3 cm x step settles, y and the orientation stay put
    ax = res.summary["axes"]
    assert ax["x"]["steady_state"] < 0.01 * 0.03 and res.e[-1, 0] < 1e-3 * 0.03
    assert max(ax[a]["rms"] for a in ("y", "rx", "ry", "rz")) < 1e-4


def test_period_the_program_cannot_meet(capsys, tmp_path):
    from microasm.cli import main
    from microasm.kernels.programs import build
    worst = build("prescribed", load_robot("puma560"), fmt="binary32", k=1).worst_case_cycles
    clock = 50.0
    period = 0.9 * worst / (clock * 1e6)          # 10 % short of the worst-case period
    out = tmp_path / "never.csv"
    assert main(["loop", "--engine", "iss", "--period", repr(period), "--clock-mhz", "50", "--quiet",
                 "--csv", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"takes {worst} cycles per period" in err and err.count("\n") == 1
    assert not out.exists()                       # stopped before the first period
    assert main(["loop", "--engine", "iss", "--period", repr(1.2 * worst / (clock * 1e6)), "--clock-mhz", "50",
                 "--quiet", "--duration", repr(5 * 1.2 * worst / (clock * 1e6)), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["cycles_worst"] == worst and 0.15 < s["slack"] < 0.2
