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

from .config import LoopConfig, LoopError, gains

__all__ = ["Sense", "Output", "ReferenceController", "SessionController", "seraji_params", "SERAJI_DEFAULTS",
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
# mu (so a gain acts alike on a heavy position row and a light wrist row); Kp(0) = wn^2 Lambda,
# Kv(0) = 2 zeta wn Lambda (a decoupled Cartesian PD from the nominal model that holds the arm
# while f(t) learns gravity and A, B, C the feedforward).
SERAJI_DEFAULTS = {"w_p": 1.0, "w_v": 0.1, "delta1": 2000.0, "delta2": 50.0, "alpha1": 0.0, "alpha2": 0.0,
                   "beta1": 0.0, "beta2": 0.0, "nu1": 200.0, "nu2": 0.0, "gamma1": 200.0, "gamma2": 0.0,
                   "lambda1": 200.0, "lambda2": 0.0}


def seraji_params(cfg: LoopConfig, robot, q0, rows, dt: float) -> dict:
    """Seraji's parameters for the run (``cfg.seraji_gains`` overrides any entry)."""
    lam, mu = cartesian_inertia(robot, q0, rows)
    wn, zeta = np.asarray(cfg.wn)[list(rows)], np.asarray(cfg.zeta)[list(rows)]
    g = {**SERAJI_DEFAULTS, **cfg.seraji_gains}
    p = {k: float(v) for k, v in g.items() if k not in ("w_p", "w_v")}
    p.update(dt=dt, w_p=g["w_p"] * mu, w_v=g["w_v"] * mu,
             Kp0=np.diag(wn) @ lam @ np.diag(wn), Kv0=np.diag(np.sqrt(2.0 * zeta * wn)) @ lam @
             np.diag(np.sqrt(2.0 * zeta * wn)))
    return p


class _Common:
    """Gains, task rows and the optional joint velocity loop shared by the backends."""

    def __init__(self, cfg: LoopConfig, robot, rows, q0, R0):
        self.cfg, self.robot, self.rows, self.R0 = cfg, robot, list(rows), R0
        self.A, self.B = gains(cfg)
        self.T = cfg.period
        self.kv = None
        if cfg.velocity_loop:
            if cfg.controller == "seraji":
                raise LoopError("the joint velocity loop needs a joint acceleration: not with --controller seraji")
            M = np.asarray(rs.mass_matrix(robot, list(q0)))
            self.kv = cfg.velocity_loop * np.diag(M)
            self.qd_ref = None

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
    """float64 controller mathematics (:mod:`golden.robot`), LE terms refreshed every k periods."""

    def __init__(self, cfg, robot, rows, q0, R0):
        super().__init__(cfg, robot, rows, q0, R0)
        self.le = None
        m = len(self.rows)
        if cfg.controller == "seraji":
            self.params = seraji_params(cfg, robot, q0, self.rows, self.T)
            self.state = ref.seraji_initial_state(m)
        if cfg.controller == "force":
            self.S = np.zeros(6)
            self.S[cfg.force_axis] = 1.0
            self.E = np.full(6, 1.0)
            self.E[cfg.force_axis] = cfg.compliance
            self.Fd = np.zeros(6)
            self.Fd[cfg.force_axis] = cfg.force

    def _torque(self, n, q, qd, qdd):
        """LE torque; with k = 1 the terms are those of this very sample, i.e. RNEA."""
        if self.cfg.k == 1:
            return np.asarray(rs.rnea(self.robot, list(q), list(qd), list(qdd)))
        if n % self.cfg.k == 0 or self.le is None:
            self.le = ref.le_terms(self.robot, q)
        return ref.le_accumulate(self.le["M"], self.le["C"], self.le["g"], qd, qdd)["tau"]

    def _prescribed_qdd(self, s: Sense):
        T34, _ = rs.fk(self.robot, list(s.q))
        J, jdq = rs.jacobian(self.robot, list(s.q), list(s.qd))
        J, jdq = np.asarray(J), np.asarray(jdq)
        xe, xe_b, xde = (np.asarray(v) for v in rs.cartesian_error(T34, s.Td[:3].tolist(), J.tolist(),
                                                                       list(s.qd), list(s.vd)))
        if self.cfg.frame == "tool":
            R = np.asarray(T34)[:, :3]
            xdd = _rot6(R, self.A * xe + self.B * _rot6(R.T, xde))
        else:
            xdd = self.A * xe_b + self.B * xde
        if self.cfg.feedforward:
            xdd = xdd + s.ad
        r = self.rows
        qdd, _, lam2 = ref.solve_acceleration(J[r], (xdd - jdq)[r])
        return qdd, J, {"lambda2": lam2}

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
            out = Output(self._torque(n, s.q, s.qd, qdd) + J.T @ s.F, None, qdd, {"lambda2": res["lambda2"]})
        else:
            out = self._seraji(s)
        return self.velocity_loop(out, s.qd)

    def _seraji(self, s: Sense) -> Output:
        r = self.rows
        Ts = ref.link_transforms(self.robot, s.q)
        J = ref.jacobian_matrix(self.robot, s.q, Ts)
        X = task_coordinates(Ts[-1], self.R0)[r]
        Xd = (J @ s.qd)[r]
        R = task_coordinates(s.Td, self.R0)[r]
        res = ref.seraji_step(self.params, self.state, R, s.vd[r], s.ad[r], X, Xd)
        self.state = res["state"]
        tau = J[r].T @ res["F"]
        gains_now = {k: float(np.linalg.norm(res[k])) for k in ("f", "Kp", "Kv")}
        return Output(tau, None, None, gains_now)


class SessionController(_Common):
    """The control program (``microasm.kernels.programs.build``) on an engine, through a
    :class:`microasm.host.Session`: per period the host writes the sensors and desired values,
    calls the refresh entry every k periods and the period entry every period, reads the torque."""

    def __init__(self, cfg, robot, rows, q0, R0):
        super().__init__(cfg, robot, rows, q0, R0)
        from microasm.host import Session
        from microasm.kernels import programs
        try:
            self.prog = programs.build(cfg.controller, robot, fmt=cfg.fmt, k=cfg.k)
        except (ValueError, KeyError) as exc:
            raise LoopError(f"cannot build the {cfg.controller} program for {robot.name}: {exc}") from None
        self.session = Session(self.prog.image, engine=cfg.engine).__enter__()
        self.inputs = dict(self.prog.inputs)
        self.out_names = [k for k in ("tau", "qdd") if k in self.prog.outputs]
        const = {"A": self.A, "B": self.B}
        if cfg.controller == "seraji":
            const.update(seraji_params(cfg, robot, q0, self.rows, self.T))
        if cfg.controller == "force":
            S = np.zeros(6)
            S[cfg.force_axis] = 1.0
            E = np.ones(6)
            E[cfg.force_axis] = cfg.compliance
            Fd = np.zeros(6)
            Fd[cfg.force_axis] = cfg.force
            const.update(S=S, E=E, Fd=Fd, Rc=np.eye(3))
        self.const = {k: v for k, v in const.items() if k in self.inputs}
        self._write(self.const)

    def _write(self, values: dict):
        for name, v in values.items():
            sym, shape = self.inputs[name]
            self.session.write(sym, np.broadcast_to(np.asarray(v, dtype=np.float64)
                                                   if np.ndim(v) else np.full(1, v), shape).ravel()
                               if np.size(v) != math.prod(shape) else np.asarray(v, dtype=np.float64).ravel())

    def _call(self, role: str):
        from microasm.host import SessionFault
        try:
            return self.session.call(self.prog.entries[role], outputs=[])
        except SessionFault as exc:
            raise LoopError(str(exc)) from None

    def period(self, n: int, s: Sense) -> Output:
        r = self.rows
        vals = {"q": s.q, "qd": s.qd, "Td": s.Td, "vd": s.vd,
                "xdd_ff": s.ad if self.cfg.feedforward else np.zeros(6), "F": s.F}
        if self.cfg.controller == "seraji":
            Ts = ref.link_transforms(self.robot, s.q)
            vals.update(X=task_coordinates(Ts[-1], self.R0)[r], R=task_coordinates(s.Td, self.R0)[r],
                        Rd=s.vd[r], Rdd=s.ad[r])
        self._write({k: v for k, v in vals.items() if k in self.inputs})
        cycles = 0
        if "refresh" in self.prog.entries and n % self.cfg.k == 0:
            cycles += self._call("refresh").cycles
        res = self._call("period")
        cycles += res.cycles
        outs = {k: self.session.read(self.prog.outputs[k][0]) for k in self.out_names}
        out = Output(np.asarray(outs["tau"], dtype=np.float64)[:self.robot.n], cycles, outs.get("qdd"),
                     {"tau_bits": self.session.read_bits(self.prog.outputs["tau"][0])})
        return self.velocity_loop(out, s.qd)

    def close(self):
        self.session.__exit__(None, None, None)


def make_controller(cfg, robot, rows, q0, R0):
    if cfg.engine == "reference":
        return ReferenceController(cfg, robot, rows, q0, R0)
    return SessionController(cfg, robot, rows, q0, R0)
