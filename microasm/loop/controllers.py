"""Controller backends: what RAP computes in one sampling period, on the float64 reference or on
an engine through a host session.

Every backend has ``period(n, s) -> Output`` where ``s`` is the period's :class:`Sense` (the
measured joints, the desired pose/twist/acceleration, the measured contact wrench) and the output
holds the torque and RAP's cycle count (``None`` on the reference, which takes no time).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from golden import robot as ref
from golden import robot_scalar as rs
from golden.plant import fast_robot

from .config import LoopConfig, LoopError, gains
from .dynamics import compile_controller

__all__ = ["Sense", "Output", "ReferenceController", "SessionController", "seraji_params", "SERAJI_DEFAULTS",
           "SERAJI_ROBOT_GAINS",
           "cartesian_inertia",
           "task_coordinates", "make_controller"]


@dataclass
class Sense:
    t: float
    q: np.ndarray
    qd: np.ndarray
    Td: np.ndarray
    vd: np.ndarray
    ad: np.ndarray
    F: np.ndarray


@dataclass
class Output:
    tau: np.ndarray
    cycles: int | None = None
    qdd: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def _rot6(R, v):
    return np.concatenate([R @ v[:3], R @ v[3:]])


def _log_rot(R) -> np.ndarray:
    """Rotation vector of R (angle * axis)."""
    c = max(-1.0, min(1.0, 0.5 * (np.trace(R) - 1.0)))
    ang = math.acos(c)
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return v if ang < 1e-9 else v * (ang / math.sin(ang))


def task_coordinates(T, R0) -> np.ndarray:
    """(p, phi): the tool point and the rotation vector of R R0^T (base frame, small near the
    start orientation R0, so phi' = w to first order) -- Seraji's Cartesian X."""
    return np.concatenate([T[:3, 3], _log_rot(T[:3, :3] @ R0.T)])


def cartesian_inertia(robot, q, rows) -> tuple[np.ndarray, np.ndarray]:
    """(Lambda, mu) at q under the controller's model: the task-space inertia
    Lambda = (J M^-1 J^T)^-1 and the row masses mu_i = 1 / (J M^-1 J^T)_ii (the inertia a force on
    row i alone moves).  They set the scale of Seraji's gains; the adaptation never uses the model."""
    J = ref.jacobian_matrix(robot, q)[list(rows)]
    M = np.asarray(rs.mass_matrix(robot, list(q)))
    W = J @ np.linalg.solve(M, J.T)
    return np.linalg.inv(W), 1.0 / np.diag(W)


# Seraji's adaptation gains (eq. 45-51).  The weights w_p, w_v are scaled per row by the row mass
# mu (so a gain acts alike on a heavy position row and a light wrist row).  The gains start at zero
# (as on RAP); the proportional term delta2 r of the auxiliary input f(t) is a Cartesian PD
# (delta2 w_p mu, delta2 w_v mu) from the first period while the integrals learn gravity (f) and the
# feedforward (C, B, A on R, R', R'').
SERAJI_DEFAULTS = {"w_p": 1.0, "w_v": 0.1, "delta1": 4000.0, "delta2": 400.0, "alpha1": 2000.0, "alpha2": 0.0,
                   "beta1": 200.0, "beta2": 0.0, "nu1": 1000.0, "nu2": 0.0, "gamma1": 20000.0, "gamma2": 0.0,
                   "lambda1": 4000.0, "lambda2": 0.0}


# per-robot choices of the designer (found by running the circle + payload scenario): the planar
# three-link arm, whose task includes the tool's angle, needs the stronger feedforward adaptation.
SERAJI_ROBOT_GAINS = {
    "Planar 3R": {"w_v": 0.07, "nu1": 20000.0, "lambda1": 20000.0},
}


def seraji_params(cfg: LoopConfig, robot, q0, rows, dt: float) -> dict:
    """Seraji's parameters for the run: :data:`SERAJI_DEFAULTS`, the robot's entry in
    :data:`SERAJI_ROBOT_GAINS`, then ``cfg.seraji_gains``."""
    _, mu = cartesian_inertia(robot, q0, rows)
    g = {**SERAJI_DEFAULTS, **SERAJI_ROBOT_GAINS.get(robot.name, {}), **cfg.seraji_gains}
    p = {k: float(v) for k, v in g.items() if k not in ("w_p", "w_v")}
    p.update(dt=dt, w_p=g["w_p"] * mu, w_v=g["w_v"] * mu)
    return p


class _Common:
    """Gains, task rows and the optional joint velocity loop shared by the backends."""

    def __init__(self, cfg: LoopConfig, robot, rows, q0, R0):
        self.cfg, self.robot, self.rows, self.R0 = cfg, robot, list(rows), R0
        self.A, self.B = gains(cfg)
        self.T = cfg.period
        self.midpoint = cfg.midpoint and cfg.controller == "prescribed"
        self.kv = None
        if cfg.velocity_loop:
            if cfg.controller == "seraji":
                raise LoopError("the joint velocity loop needs a joint acceleration: not with --controller seraji")
            M = np.asarray(rs.mass_matrix(robot, list(q0)))
            self.kv = cfg.velocity_loop * np.diag(M)
            self.qd_ref = None

    def horizons(self, cycles=None) -> dict:
        """The prediction horizons of option ``midpoint`` for a torque applied d seconds after the
        sample (one period with timing ``next``, else ``cycles`` at the clock, 0 without a cycle
        count) and held one period: h_tau = d + t_p / 2 for J, J' q' and q' in the velocity terms,
        h_le = d + k t_p / 2 for M, C, g (the middle of the k periods they serve)."""
        if self.cfg.timing == "next":
            d = self.T
        else:
            d = 0.0 if cycles is None else cycles / (self.cfg.clock_mhz * 1e6)
        return {"h_tau": d + 0.5 * self.T, "h_le": d + 0.5 * self.cfg.k * self.T}

    def velocity_loop(self, out: Output, qd) -> Output:
        """tau += Kv (q'_ref - q'), q'_ref the integral of the commanded q'' (RAP paper, Fig. 1)."""
        if self.kv is None or out.qdd is None:
            return out
        if self.qd_ref is None:
            self.qd_ref = np.array(qd, dtype=np.float64)
        out.tau = out.tau + self.kv * (self.qd_ref - qd)
        self.qd_ref = self.qd_ref + self.T * out.qdd
        return out


class ReferenceController(_Common):
    """float64 controller mathematics, LE terms refreshed every k periods: the kinematics, Jacobian,
    RNEA and LE terms of ``model`` (default :func:`~microasm.loop.dynamics.compile_controller`,
    compiled once per robot), the solve of :func:`golden.robot.solve_acceleration`."""

    def __init__(self, cfg, robot, rows, q0, R0, model=compile_controller):
        super().__init__(cfg, fast_robot(robot), rows, q0, R0)
        self.model = model(self.robot)
        self.h = self.horizons() if self.midpoint else {"h_tau": 0.0, "h_le": 0.0}
        self.le = None
        m = len(self.rows)
        if cfg.controller == "seraji":
            self.params = seraji_params(cfg, robot, q0, self.rows, self.T)
            self.state = ref.seraji_initial_state(m)
        if cfg.controller == "force":
            f = force_parameters(cfg)
            self.S, self.E, self.Fd = f["S"], f["E"], f["Fd"]

    def _torque(self, n, q, qd, qdd):
        """LE torque; with k = 1 the terms are those of this very sample, i.e. RNEA.  With option
        ``midpoint`` (no cycle count: the torque acts at the sample, or a period later with timing
        ``next``) M, C, g are those of q + h_le q' and the velocity terms use q' + h_tau q''."""
        h_tau, h_le = self.h["h_tau"], self.h["h_le"]
        qd_m = [a + h_tau * b for a, b in zip(qd.tolist(), qdd.tolist())]
        q_m = [a + h_le * b for a, b in zip(q.tolist(), qd.tolist())]
        if self.cfg.k == 1:
            return np.array(self.model.rnea(q_m, qd_m, qdd.tolist()))
        if n % self.cfg.k == 0 or self.le is None:
            self.le = self.model.le_terms(q_m)
        return np.array(self.model.le_accumulate(*self.le, qd_m, qdd.tolist()))

    def _prescribed_qdd(self, s: Sense):
        q, qd = s.q.tolist(), s.qd.tolist()
        T34, J, jdq, xe, xe_b, xde = self.model.sample(q, qd, s.Td[:3].ravel().tolist(), s.vd.tolist())
        if self.cfg.frame == "tool":
            R = np.asarray(T34)[:, :3]
            xdd = _rot6(R, self.A * np.asarray(xe) + self.B * _rot6(R.T, np.asarray(xde))).tolist()
        else:
            xdd = [a * e + b * v for a, e, b, v in zip(self.A.tolist(), xe_b, self.B.tolist(), xde)]
        if self.cfg.feedforward:
            xdd = [x + a for x, a in zip(xdd, s.ad.tolist())]
        qdd, _, lam2 = self._solve(J, jdq, xdd)
        if self.midpoint:             # J, J' q' at the state predicted to the middle of the hold
            h = self.h["h_tau"]
            hh = 0.5 * h * h
            J, jdq = self.model.jacobian([a + h * b + hh * c for a, b, c in zip(q, qd, qdd.tolist())],
                                         [b + h * c for b, c in zip(qd, qdd.tolist())])
            qdd, _, lam2 = self._solve(J, jdq, xdd)
        return qdd, np.array(J), {"lambda2": lam2}

    def _solve(self, J, jdq, xdd):
        """Eq. 22 on the task rows: J q'' = x''_cmd - J' q' (``golden.robot.solve_acceleration``)."""
        r = self.rows
        return ref.solve_acceleration(np.array(J)[r], np.array([x - a for x, a in zip(xdd, jdq)])[r])

    def period(self, n: int, s: Sense) -> Output:
        c = self.cfg.controller
        if c == "prescribed":
            qdd, _, extra = self._prescribed_qdd(s)
            out = Output(self._torque(n, s.q, s.qd, qdd), None, qdd, extra)
        elif c == "force":
            Rc = np.eye(3)
            r = self.rows
            res = ref.force_loop(self.robot, s.q, s.qd, s.Td, s.vd[r], s.F, self.Fd, Rc, self.S, self.E,
                                 self.A[r], self.B[r])
            J = ref.jacobian_matrix(self.robot, s.q)
            qdd = res["qdd"]
            if self.cfg.feedforward:       # the desired acceleration added to eq. 28's, as on RAP
                jac = ref.jacobian(self.robot, s.q, s.qd)
                qdd = ref.solve_acceleration(jac["J"], res["Xdd_d"] + s.ad[r] - jac["Jdot_qd"])[0]
            out = Output(self._torque(n, s.q, s.qd, qdd) + J.T @ s.F, None, qdd, {"lambda2": res["lambda2"]})
        else:
            out = self._seraji(s)
        return self.velocity_loop(out, s.qd)

    def _seraji(self, s: Sense) -> Output:
        """X = (p, roll, pitch, yaw) task rows and X' = J q' (as the RAP program computes them)."""
        r = self.rows
        Ts = ref.link_transforms(self.robot, s.q)
        J = ref.jacobian_matrix(self.robot, s.q, Ts)[r]
        X = seraji_reference(Ts[-1])[r]
        res = ref.seraji_step(self.params, self.state, seraji_reference(s.Td)[r], s.vd[r], s.ad[r], X, J @ s.qd)
        self.state = res["state"]
        return Output(J.T @ res["F"], None, None, {k: float(np.linalg.norm(res[k])) for k in ref.SERAJI_GAINS})


class SessionController(_Common):
    """The linked control program (:func:`microasm.kernels.programs.build`) on an engine through a
    :class:`microasm.host.Session` -- or, for engine ``float64``, on the program's float64 twin
    (:class:`microasm.kernels.programs.ReferenceSession`: the same protocol, the same cycle counts).

    Protocol (the program's docstring): the gains once (``params``) and the initial state; every
    period the sensors and desired values (``inputs``), then the roles of ``calls(n)`` (the fused
    refresh + period every k periods), then the torque (``outputs``)."""

    def __init__(self, cfg, robot, rows, q0, R0):
        super().__init__(cfg, robot, rows, q0, R0)
        from microasm.kernels import programs
        opts = {"prescribed": {"feedforward": cfg.feedforward, "frame": cfg.frame, "midpoint": cfg.midpoint},
                "force": {"feedforward": cfg.feedforward, "contact": True},
                "seraji": {"gains": True}}[cfg.controller]
        try:
            self.prog = programs.build(cfg.controller, robot, fmt=cfg.fmt, k=cfg.k, **opts)
        except programs.ProgramError as exc:
            raise LoopError(f"cannot build the {cfg.controller} program for {robot.name}: {exc}") from None
        if cfg.engine == "float64":
            self.session = programs.ReferenceSession(self.prog)
        else:
            from microasm.host import Session
            try:
                self.session = Session(self.prog.image, engine=cfg.engine)
            except (OSError, RuntimeError) as exc:
                raise LoopError(f"cannot start the {cfg.engine} engine: {exc}") from None
        try:
            self._write_once(cfg, robot, q0)
        except BaseException:
            self.close()
            raise
        self.want = [k for k in ("tau", "qdd", "F") + tuple(f"gain_{g}" for g in ref.SERAJI_GAINS)
                     if k in self.prog.outputs]

    def _write_once(self, cfg, robot, q0):
        r = self.rows
        values = {"A": self.A[r], "B": self.B[r]}
        if self.midpoint:
            values.update(self.horizons(self.prog.worst_case_cycles))
        if cfg.controller == "force":
            values.update(force_parameters(cfg))
        if cfg.controller == "seraji":
            values.update(seraji_params(cfg, robot, q0, r, self.T))
        values.update(self.prog.initial_state())
        table = {**self.prog.params, **self.prog.state}
        for name, (sym, shape) in table.items():
            if name in values:
                self.session.write(sym, np.broadcast_to(np.asarray(values[name], dtype=np.float64), shape).ravel())
            elif name in self.prog.params:
                raise LoopError(f"the {cfg.controller} program wants a parameter '{name}' the loop does not know")

    @property
    def worst_case_cycles(self):
        return self.prog.worst_case_cycles

    def _inputs(self, s: Sense) -> dict:
        r = self.rows
        vals = {"q": s.q, "qd": s.qd, "Td": s.Td, "vd": s.vd[r], "xdd_ff": s.ad[r], "F": s.F}
        if self.cfg.controller == "seraji":
            vals.update(R=seraji_reference(s.Td)[r], Rd=s.vd[r], Rdd=s.ad[r])
        return {sym: np.asarray(vals[name], dtype=np.float64).ravel() for name, (sym, _) in self.prog.inputs.items()}

    def period(self, n: int, s: Sense) -> Output:
        from microasm.host import SessionFault
        inputs = self._inputs(s)
        cycles = 0
        roles = self.prog.calls(n)
        try:
            for i, role in enumerate(roles):
                last = i == len(roles) - 1
                res = self.session.call(self.prog.entries[role], inputs=inputs if i == 0 else None,
                                        outputs=[self.prog.outputs[k][0] for k in self.want] if last else [])
                cycles += res.cycles
        except SessionFault as exc:
            raise LoopError(f"RAP fault in period {n}: {exc}") from None
        sym = {k: self.prog.outputs[k][0] for k in self.want}
        tau = np.asarray(res.outputs[sym["tau"]], dtype=np.float64)
        extra = {"tau_bits": tuple(int(b) for b in res.bits[sym["tau"]])}
        for g in ref.SERAJI_GAINS:
            if f"gain_{g}" in sym:
                extra[g] = float(np.linalg.norm(res.outputs[sym[f"gain_{g}"]]))
        out = Output(tau, cycles, res.outputs[sym["qdd"]] if "qdd" in sym else None, extra)
        return self.velocity_loop(out, s.qd)

    def engine_cpu(self) -> float:
        """CPU seconds used so far by the engine's own process (the Verilator harness; 0 in-process)."""
        stats = getattr(self.session, "stats", None)
        return stats().get("engine_cpu_seconds", 0.0) if stats else 0.0

    def close(self):
        close = getattr(self.session, "close", None)
        if close:
            close()


def force_parameters(cfg) -> dict:
    """The force loop's constants: selection S (1 on the wall axis), stiffness E, desired wrench
    Fd (frame C = base), Rc = I."""
    S, E, Fd = np.zeros(6), np.ones(6), np.zeros(6)
    S[cfg.force_axis] = 1.0
    E[cfg.force_axis] = cfg.compliance
    Fd[cfg.force_axis] = cfg.force
    return {"S": S, "E": E, "Fd": Fd, "Rc": np.eye(3)}


def seraji_reference(T) -> np.ndarray:
    """Seraji's Cartesian coordinates of a pose: (p, roll, pitch, yaw), as RAP computes X."""
    return np.concatenate([T[:3, 3], ref.rpy_from_R(T[:3, :3])])


def make_controller(cfg, robot, rows, q0, R0):
    if cfg.engine == "reference":
        return ReferenceController(cfg, robot, rows, q0, R0)
    return SessionController(cfg, robot, rows, q0, R0)
