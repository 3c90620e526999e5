"""The closed loop: plant, sensors, trajectory, controller backend and RAP's timing, period by period.

Per period n (t_n = n t_p):
  1. sample the sensors (q, q' with quantisation and noise; the wall's wrench);
  2. form the desired pose, twist and acceleration from the trajectory at t_n;
  3. compute the torque on the controller backend (RAP: its cycle count is recorded);
  4. integrate the plant over [t_n, t_n+1]: with timing "cycles" the previous torque is held for
     cycles / f_clock and the new one for the rest of the period; with timing "next" the new
     torque is applied at t_n+1 (the previous one held over the whole period).
Before the first period one warm-up period at the start pose gives the torque held before the first
result arrives and, on an engine, the cycle count to check against t_p at the clock: a program that
cannot fit the period stops the run before it starts.
"""

import csv
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from golden import robot as ref
from golden.plant import Wall
from golden.trajectory import TrajectoryError, check_path

from . import analysis
from .config import LoopConfig, LoopError, load, make_plant, make_trajectory, start_pose
from .controllers import Sense, make_controller

__all__ = ["LoopResult", "run", "AXES"]

AXES = ("x", "y", "z", "rx", "ry", "rz")
RUNAWAY_POSITION = 1.0        # m of Cartesian error, or
RUNAWAY_SPEED = 50.0          # rad/s (m/s) of joint speed: the loop is unstable


@dataclass
class LoopResult:
    cfg: LoopConfig
    robot_name: str
    rows: list
    t: np.ndarray
    e: np.ndarray              # (N, 6) Cartesian error x_d - x_a (base frame, true state)
    x: np.ndarray              # (N, 6) actual (p, phi) task coordinates
    xd: np.ndarray             # (N, 6) desired
    tau: np.ndarray            # (N, n) torque commanded in period n
    q: np.ndarray              # (N, n)
    cycles: np.ndarray         # (N,) RAP cycles per period (-1 on the reference)
    force: np.ndarray          # (N,) contact force along the force axis
    extra: dict = field(default_factory=dict)   # per-period series (e.g. Seraji's gain norms)
    tau_bits: list = field(default_factory=list)
    wall_time: float = 0.0
    cpu_time: float = 0.0      # CPU time over the periods: this process and an engine's own (Verilator)
    summary: dict = field(default_factory=dict)


class _Progress:
    """A one-line progress bar on stderr, shown once a run has taken more than a second."""

    def __init__(self, total, enabled=True):
        self.total, self.enabled = total, enabled
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.shown = False

    def update(self, i):
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.t0 < 1.0 or (now - self.last < 0.2 and i < self.total):
            return
        self.last, self.shown = now, True
        frac = i / self.total
        bar = "#" * int(30 * frac)
        rate = i / (now - self.t0)
        sys.stderr.write(f"\rloop [{bar:<30}] {100 * frac:5.1f}% {i}/{self.total} periods, {rate:.0f}/s")
        sys.stderr.flush()

    def done(self):
        if self.shown:
            sys.stderr.write("\n")


def _wall(cfg, T0):
    if cfg.controller != "force":
        return None
    return Wall(cfg.force_axis, float(T0[cfg.force_axis, 3]), cfg.wall_stiffness, cfg.wall_damping)


def _csv_header(n):
    return (["t", "cycles"] + [f"tau{i + 1}" for i in range(n)] + [f"q{i + 1}" for i in range(n)] +
            [f"x_{a}" for a in AXES] + [f"xd_{a}" for a in AXES] + [f"e_{a}" for a in AXES] + ["force"])


def _setup(cfg: LoopConfig):
    cfg.validate()
    robot = load(cfg)
    q0 = start_pose(cfg, robot)
    rows = list(robot.task)
    T0 = ref.fk(robot, q0)["T"]
    traj = make_trajectory(cfg, T0)
    try:
        check_path(robot, traj, q0, cfg.duration, max(cfg.period, cfg.duration / 200))
    except TrajectoryError as exc:
        raise LoopError(str(exc)) from None
    wall = _wall(cfg, T0)
    plant = make_plant(cfg, robot, q0, wall)
    return robot, q0, rows, T0, traj, plant


def _sense(plant, traj, t):
    q, qd = plant.sense()
    d = traj(t)
    return Sense(t, q, qd, d.T, d.v, d.a, plant.contact_wrench())


def _true_error(robot, q, qd, Td, vd):
    """The arm's actual pose and its Cartesian error in all six base-frame rows."""
    Ts = ref.link_transforms(robot, q)
    T = Ts[-1]
    R = T[:3, :3]
    dT = np.linalg.solve(T, Td)
    xe = ref.differential_motion(dT)
    xd = ref.jacobian_matrix(robot, q, Ts) @ qd
    return {"T": T, "xe_base": np.concatenate([R @ xe[:3], R @ xe[3:]]), "xde": vd - xd}


def _delay(cfg, cycles):
    if cfg.timing == "next" or cycles is None:
        return cfg.period if cfg.timing == "next" else 0.0
    return cycles / (cfg.clock_mhz * 1e6)


def _check_budget(cfg, cycles):
    if cycles is None:
        return
    budget = cfg.period * cfg.clock_mhz * 1e6
    if cycles > budget:
        raise LoopError(f"the {cfg.controller} program takes {cycles} cycles per period, more than "
                        f"t_p = {cfg.period * 1e3:g} ms allows at {cfg.clock_mhz:g} MHz ({int(budget)} cycles)")


def run(cfg: LoopConfig, csv_path=None, progress: bool = True) -> LoopResult:
    """Run the closed loop; raises :class:`LoopError` (one line) on bad options, an unreachable
    trajectory, a program that does not fit the period, or an unstable loop (the CSV written so far
    is kept)."""
    robot, q0, rows, T0, traj, plant = _setup(cfg)
    ctrl = make_controller(cfg, robot, rows, q0, T0[:3, :3])
    try:
        return _loop(cfg, robot, rows, T0, traj, plant, ctrl, csv_path, progress)
    finally:
        if hasattr(ctrl, "close"):
            ctrl.close()


def engine_cpu(ctrl) -> float:
    """CPU seconds of the controller's engine process so far (0 without one)."""
    return ctrl.engine_cpu() if hasattr(ctrl, "engine_cpu") else 0.0


def _loop(cfg, robot, rows, T0, traj, plant, ctrl, csv_path, progress):
    from .controllers import task_coordinates
    N = int(round(cfg.duration / cfg.period))
    _check_budget(cfg, getattr(ctrl, "worst_case_cycles", None))
    warm = ctrl.period(0, Sense(0.0, plant.q.copy(), plant.qd.copy(), T0, np.zeros(6), np.zeros(6), np.zeros(6)))
    tau_prev = warm.tau
    R0 = T0[:3, :3]
    rec = {k: [] for k in ("e", "x", "xd", "tau", "q", "cycles", "force")}
    extra, bits = {}, []
    fh = open(csv_path, "w", newline="") if csv_path else None
    writer = csv.writer(fh) if fh else None
    if writer:
        writer.writerow(_csv_header(robot.n))
    bar = _Progress(N, progress)
    t_start, c_start, e_start = time.perf_counter(), time.process_time(), engine_cpu(ctrl)
    try:
        for n in range(N):
            t = n * cfg.period
            s = _sense(plant, traj, t)
            true = _true_error(robot, plant.q, plant.qd, s.Td, s.vd)
            x = task_coordinates(true["T"], R0)
            out = ctrl.period(n, s)
            if not np.all(np.isfinite(out.tau)):
                raise LoopError(f"loop unstable at t = {t:.4f} s: the controller's torque is not finite")
            _check_budget(cfg, out.cycles)
            d = _delay(cfg, out.cycles)
            try:
                if cfg.timing == "next":
                    plant.advance(tau_prev, cfg.period)
                else:
                    plant.advance(tau_prev, d)
                    plant.advance(out.tau, cfg.period - d)
            except FloatingPointError:
                raise LoopError(f"loop unstable at t = {t:.4f} s: the arm's state is not finite") from None
            tau_prev = out.tau
            fz = float(s.F[cfg.force_axis]) if cfg.controller == "force" else 0.0
            row = {"e": true["xe_base"], "x": x, "xd": task_coordinates(s.Td, R0), "tau": out.tau,
                   "q": plant.q.copy(), "cycles": -1 if out.cycles is None else out.cycles, "force": fz}
            for k, v in row.items():
                rec[k].append(v)
            for k, v in out.extra.items():
                if k == "tau_bits":
                    bits.append(v)
                elif np.ndim(v) == 0:
                    extra.setdefault(k, []).append(float(v))
            if writer:
                writer.writerow([f"{t:.6f}", row["cycles"]] + [repr(float(v)) for v in
                                np.concatenate([out.tau, row["q"], x, row["xd"], row["e"]])] + [repr(fz)])
                fh.flush()
            if np.max(np.abs(true["xe_base"][:3])) > RUNAWAY_POSITION or np.max(np.abs(plant.qd)) > RUNAWAY_SPEED:
                raise LoopError(f"loop unstable at t = {t:.4f} s: runaway (Cartesian error "
                                f"{np.max(np.abs(true['xe_base'][:3])):.3g} m, joint speed "
                                f"{np.max(np.abs(plant.qd)):.3g}) -- lower the gains or lengthen the period")
            bar.update(n + 1)
    finally:
        bar.done()
        if fh:
            fh.close()
    res = LoopResult(cfg, robot.name, rows, np.arange(N) * cfg.period,
                     *(np.array(rec[k]) for k in ("e", "x", "xd", "tau", "q", "cycles", "force")),
                     extra={k: np.array(v) for k, v in extra.items()}, tau_bits=bits,
                     wall_time=time.perf_counter() - t_start,
                     cpu_time=time.process_time() - c_start + engine_cpu(ctrl) - e_start)
    res.summary = summarise(res)
    return res


def summarise(res: LoopResult) -> dict:
    """Per task axis: prescribed, sampled (ZOH) and measured zeta / wn (step responses), steady-state
    and RMS error; peak torque per joint; the cycle budget."""
    cfg = res.cfg
    T = cfg.period
    delay = 0.0
    cyc = res.cycles[res.cycles >= 0]
    worst = int(cyc.max()) if cyc.size else None
    if cfg.timing == "next":
        delay = T
    elif worst is not None:
        delay = min(T, worst / (cfg.clock_mhz * 1e6))
    axes = {}
    step_like = cfg.trajectory == "step" and cfg.controller == "prescribed"
    for r in res.rows:
        info = {"zeta": float(cfg.zeta[r]), "wn": float(cfg.wn[r]), **analysis.axis_metrics(res.e[:, r], T)}
        if step_like and abs(res.e[0, r]) > 1e-6:
            try:
                info["zeta_zoh"], info["wn_zoh"] = analysis.zoh_equivalent(cfg.wn[r], cfg.zeta[r], T, delay)
            except analysis.AnalysisError:
                pass
            try:
                info["zeta_fit"], info["wn_fit"] = analysis.fit_response(res.e[:, r], T, 2 if delay == 0.0 else 3)
            except analysis.AnalysisError:
                pass
        axes[AXES[r]] = info
    budget = T * cfg.clock_mhz * 1e6
    extra = {"tracking": _tracking(res)}
    if cfg.controller == "force":
        extra["force"] = _force_summary(res, delay)
    return {**extra, "robot": res.robot_name, "controller": cfg.controller, "engine": cfg.engine,
            "periods": int(len(res.t)), "axes": axes,
            "peak_torque": [float(v) for v in np.max(np.abs(res.tau), axis=0)],
            "cycles_worst": worst, "cycles_budget": int(budget),
            "slack": None if worst is None else float(1.0 - worst / budget),
            "delay": delay, "periods_per_second": len(res.t) / res.wall_time if res.wall_time else math.inf,
            "periods_per_cpu_second": len(res.t) / res.cpu_time if res.cpu_time else math.inf}


def _tracking(res):
    """RMS of the position error norm over the first and the last second (and before/after a payload)."""
    pos = [r for r in res.rows if r < 3]
    e = np.linalg.norm(res.e[:, pos], axis=1)
    per = max(1, int(round(1.0 / res.cfg.period)))
    rms = lambda a: float(np.sqrt(np.mean(a * a))) if a.size else None
    out = {"rms_first_second": rms(e[:per]), "rms_last_second": rms(e[-per:]), "rms": rms(e)}
    if res.cfg.payload is not None:
        n0 = int(round(res.cfg.payload[1] / res.cfg.period))
        out["rms_second_before_payload"] = rms(e[max(0, n0 - per):n0])
        out["rms_by_second_after_payload"] = [rms(e[i:i + per]) for i in range(n0, len(e), per)]
    return out


def _force_summary(res, delay):
    """The contact force against its command and the prescribed compliance dynamics of the force
    axis: x'' = A E^-1 (F_d - F) with F = K_w depth + b_w depth' gives wn^2 = A K_w / E and
    2 zeta wn = A b_w / E."""
    cfg = res.cfg
    a = cfg.wn[cfg.force_axis] ** 2
    wn = math.sqrt(a * cfg.wall_stiffness / cfg.compliance)
    zeta = a * cfg.wall_damping / (cfg.compliance * 2.0 * wn)
    tail = res.force[-max(1, len(res.force) // 10):]
    out = {"command": cfg.force, "final": float(np.mean(tail)),
           "settled_error": float(np.max(np.abs(tail - cfg.force)) / cfg.force), "zeta": zeta, "wn": wn}
    try:
        out["zeta_zoh"], out["wn_zoh"] = analysis.zoh_equivalent(wn, zeta, cfg.period, delay)
        out["zeta_fit"], out["wn_fit"] = analysis.fit_response(res.force - cfg.force, cfg.period,
                                                               2 if delay == 0.0 else 3)
    except analysis.AnalysisError:
        pass
    return out
