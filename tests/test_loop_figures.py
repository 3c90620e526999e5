"""The Done-when figures of the closed loop (issue 9), each from a full run: slow tier.

* prescribed dynamics, three gain sets (zeta 0.4 to 1.0): measured zeta, wn of every Cartesian axis
  within 0.5 % of the exact ZOH discretisation, within 3 % of the continuous prescription at
  t_p = 2.2 ms and 1.2 % at 1 ms; cross-axis coupling of a 5 cm step below 0.1 % of the step;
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
from microasm.loop import LoopConfig, run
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


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_cross_axis_coupling_of_a_5cm_step(axis):
    step = [0.0, 0.0, 0.0]
    step[axis] = 0.05
    res = run(LoopConfig(duration=0.4, step=tuple(step)), progress=False)
    others = [r for r in range(3) if r != axis]
    coupling = np.max(np.abs(res.e[:, others])) / 0.05
    assert coupling < 1e-3, coupling


@pytest.mark.parametrize("axis", [0, 2])
def test_orientation_coupling_of_a_5cm_step_is_a_sampling_effect(axis):
    """A position step also tilts the tool a little (J' q' and M change within the held period):
    first order in t_p.  At 2.2 ms it reaches 1e-4 rad for a 5 cm step (0.2 % taken as rad per metre);
    at 1 ms it is below 0.1 % of the step."""
    step = [0.0, 0.0, 0.0]
    step[axis] = 0.05
    tilt = {}
    for period in (2.2e-3, 1e-3):
        res = run(LoopConfig(duration=0.4, period=period, step=tuple(step)), progress=False)
        tilt[period] = np.max(np.abs(res.e[:, 3:]))
    assert tilt[1e-3] < 1e-3 * 0.05, tilt
    assert 1.8 < tilt[2.2e-3] / tilt[1e-3] < 2.6, tilt        # proportional to t_p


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
