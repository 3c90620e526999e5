"""The simulated arm for closed-loop runs: rigid-body forward dynamics of a robot description.

M(q) q'' = tau + J^T w_ext - (C(q, q') q' + g(q)) - tau_f(q') - G^2 Jm q''  (float64)

* M(q) by the composite-rigid-body algorithm and the bias C q' + g by recursive Newton-Euler
  (:mod:`golden.robot_scalar`, the fast plain-Python formulations; checked against the NumPy
  reference in ``tests/test_robot_reference.py``), q'' by a Cholesky-free ``numpy.linalg.solve``.
* ``dynamics`` (optional): a function of a robot giving ``f(q, qd) -> (bias, M)`` with the same
  values, e.g. :func:`microasm.loop.dynamics.compile_dynamics` (the loop's, compiled per model).
* Integrated by classical fourth-order Runge-Kutta with ``substeps`` steps per call of
  :meth:`Plant.advance` (or steps of at most ``max_step`` seconds); the torque is held constant
  over the call (a zero-order hold).
* Options: friction from the robot file (viscous + Coulomb, link side, as
  :func:`golden.robot.motor_friction_torque`; the friction is motor-side, so use it with the motor
  armature inertia ``motor=True``, without which a light wrist link is a stiff system), motor
  armature inertia, per-joint torque limits (saturation), an
  unmodelled point payload in the last link's frame added at a given time (:class:`Payload`),
  a spring-damper contact wall (:class:`Wall`), encoder quantisation and seeded Gaussian sensor
  noise (:class:`Sensors`).

The plant has its own robot model; a controller may use another one (or the same file without the
payload), so model mismatch is a matter of passing two robots.
"""

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from golden import robot as ref
from golden import robot_scalar as rs
from golden.robots import Link, Robot, exact_cos_sin

__all__ = ["Payload", "Wall", "Sensors", "Plant", "with_payload", "fast_robot"]


class _CachedLink(Link):
    """A Link whose cos/sin(alpha) are computed once (the properties recompute them per access,
    and the plain-Python dynamics read them in every inner loop); values are identical."""

    @functools.cached_property
    def cos_alpha(self) -> float:
        return exact_cos_sin(self.alpha)[0]

    @functools.cached_property
    def sin_alpha(self) -> float:
        return exact_cos_sin(self.alpha)[1]


def fast_robot(robot: Robot) -> Robot:
    """The same robot with :class:`_CachedLink` links (bit-identical results, faster)."""
    links = tuple(lk if isinstance(lk, _CachedLink) else
                  _CachedLink(**{f.name: getattr(lk, f.name) for f in dataclasses.fields(lk)})
                  for lk in robot.links)
    return dataclasses.replace(robot, links=links)


@dataclass(frozen=True)
class Payload:
    """A point mass ``mass`` (kg) at ``point`` (m, last link's frame) attached at ``time`` (s)."""
    mass: float
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    time: float = 0.0


@dataclass(frozen=True)
class Wall:
    """A one-sided spring-damper wall normal to base axis ``axis`` (0 = x, 1 = y, 2 = z) at
    ``position`` (m): when the tool point is past it (``side`` = +1: beyond in +axis), the wall
    pushes back with stiffness * depth + damping * penetration speed (never pulling).  The force
    the tool exerts on the wall is what a wrist sensor reads (:meth:`wrench`, base frame)."""
    axis: int
    position: float
    stiffness: float
    damping: float = 0.0
    side: int = 1

    def contact_force(self, p, v) -> float:
        """Magnitude (>= 0) of the force along ``side * axis`` the tool exerts on the wall."""
        depth = self.side * (p[self.axis] - self.position)
        if depth <= 0.0:
            return 0.0
        return max(0.0, self.stiffness * depth + self.damping * self.side * v[self.axis])

    def wrench(self, p, v) -> np.ndarray:
        """The tool's wrench on the wall (6, base frame [force; torque about the tool point])."""
        w = np.zeros(6)
        w[self.axis] = self.side * self.contact_force(p, v)
        return w


@dataclass(frozen=True)
class Sensors:
    """Encoder quantisation (``counts`` per joint revolution for revolute joints, ``resolution`` m
    for prismatic ones; 0 = ideal) and Gaussian noise (standard deviations, rad or m and per s)."""
    counts: int = 0
    resolution: float = 0.0
    noise_q: float = 0.0
    noise_qd: float = 0.0
    seed: int = 0


def with_payload(robot: Robot, mass: float, point) -> Robot:
    """The robot with a point mass rigidly attached to its last link (combined mass, centre of mass
    and inertia about the new centre of mass, by the parallel-axis theorem)."""
    if mass <= 0.0:
        return robot
    link = robot.links[-1]
    m0, c0, p = link.mass, np.asarray(link.com), np.asarray(point, dtype=np.float64)
    m = m0 + mass
    c = (m0 * c0 + mass * p) / m

    def shift(mi, r):
        return mi * (r @ r * np.eye(3) - np.outer(r, r))

    inertia = np.asarray(link.inertia) + shift(m0, c0 - c) + shift(mass, p - c)
    new = dataclasses.replace(link, mass=m, com=tuple(c), inertia=tuple(map(tuple, inertia)))
    return dataclasses.replace(robot, links=robot.links[:-1] + (new,))


def _scalar_terms(robot: Robot):
    """(bias, M) of ``robot`` at (q, q') by the plain-Python formulations: RNEA with q'' = 0 and the
    composite-rigid-body mass matrix."""
    zeros = [0.0] * robot.n
    return lambda q, qd: (rs.rnea(robot, q, qd, zeros), rs.mass_matrix(robot, q))


class Plant:
    """The arm's state (``t``, ``q``, ``qd``) and its integrator.

    ``advance(tau, dt)`` integrates over ``dt`` with ``tau`` held; ``sense()`` returns the measured
    (q, q') and ``contact_wrench()`` the wall sensor's reading."""

    COULOMB_BAND = 1e-3      # rad/s (m/s): the Coulomb friction's linear zone around q' = 0

    def __init__(self, robot: Robot, q0, qd0=None, *, substeps: int = 4, max_step: float | None = None,
                 friction: bool = False,
                 motor: bool = False, tau_limit=None, payload: Payload | None = None,
                 wall: Wall | None = None, sensors: Sensors | None = None, dynamics=None):
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        robot = fast_robot(robot)
        self.robot = robot
        self.n = robot.n
        self.q = np.array(q0, dtype=np.float64).reshape(self.n)
        self.qd = np.zeros(self.n) if qd0 is None else np.array(qd0, dtype=np.float64).reshape(self.n)
        self.t = 0.0
        self.substeps = substeps
        self.max_step = max_step
        self.friction = friction
        self.armature = np.array([lk.G ** 2 * lk.Jm for lk in robot.links]) if motor else np.zeros(self.n)
        self.tau_limit = None if tau_limit is None else np.broadcast_to(
            np.asarray(tau_limit, dtype=np.float64), (self.n,)).copy()
        self.payload = payload
        self.loaded = fast_robot(with_payload(robot, payload.mass, payload.point)) if payload else robot
        self._terms = {id(r): (dynamics or _scalar_terms)(r) for r in (self.robot, self.loaded)}
        self._armature_matrix = np.diag(self.armature)
        self.wall = wall
        self.sensors = sensors or Sensors()
        self._rng = np.random.default_rng(self.sensors.seed)

    # ---- dynamics ---------------------------------------------------------------------------

    def model(self, t: float) -> Robot:
        """The rigid-body model in force at time ``t`` (with the payload once it is attached)."""
        return self.loaded if self.payload is not None and t >= self.payload.time else self.robot

    def applied(self, tau) -> np.ndarray:
        """The torque the actuators deliver (saturated at the limits)."""
        tau = np.asarray(tau, dtype=np.float64)
        return tau if self.tau_limit is None else np.clip(tau, -self.tau_limit, self.tau_limit)

    def accel(self, q, qd, tau, robot: Robot) -> np.ndarray:
        """q'' from state and applied torque under ``robot``'s rigid-body model."""
        bias, M = self._terms[id(robot)](q.tolist(), qd.tolist())
        rhs = tau - np.asarray(bias)
        if self.friction:
            rhs = rhs - self.friction_torque(qd)
        if self.wall is not None:
            Ts = ref.link_transforms(robot, q)
            J = ref.jacobian_matrix(robot, q, Ts)
            rhs = rhs - J.T @ self.wall.wrench(Ts[-1][:3, 3], J[:3] @ qd)
        return np.linalg.solve(np.asarray(M) + self._armature_matrix, rhs)

    def friction_torque(self, qd) -> np.ndarray:
        """Link-side friction |G| (B |G| q' + Tc(q')) of the robot file, the Coulomb part regularised
        linearly within |q'| < ``COULOMB_BAND`` (a sign function would chatter in the integrator)."""
        out = np.zeros(self.n)
        for i, lk in enumerate(self.robot.links):
            g = abs(lk.G)
            tc = lk.Tc[0] if qd[i] > 0 else lk.Tc[1]
            out[i] = g * (lk.B * g * qd[i] + abs(tc) * max(-1.0, min(1.0, qd[i] / self.COULOMB_BAND)))
        return out

    def advance(self, tau, dt: float) -> None:
        """Integrate over ``dt`` seconds with ``tau`` held (RK4, ``substeps`` steps)."""
        if dt <= 0.0:
            return
        tau = self.applied(tau)
        robot = self.model(self.t)
        steps = self.substeps if self.max_step is None else max(1, math.ceil(dt / self.max_step - 1e-9))
        h = dt / steps
        q, qd = self.q, self.qd
        for _ in range(steps):
            k1q, k1v = qd, self.accel(q, qd, tau, robot)
            k2q, k2v = qd + 0.5 * h * k1v, self.accel(q + 0.5 * h * k1q, qd + 0.5 * h * k1v, tau, robot)
            k3q, k3v = qd + 0.5 * h * k2v, self.accel(q + 0.5 * h * k2q, qd + 0.5 * h * k2v, tau, robot)
            k4q, k4v = qd + h * k3v, self.accel(q + h * k3q, qd + h * k3v, tau, robot)
            q = q + h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
            qd = qd + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise FloatingPointError(f"plant state not finite at t = {self.t + dt:.6g} s")
        self.q, self.qd, self.t = q, qd, self.t + dt

    # ---- sensors ----------------------------------------------------------------------------

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured (q, q'): quantised to the encoder resolution, plus seeded Gaussian noise."""
        s = self.sensors
        q = self.q.copy()
        if s.counts or s.resolution:
            for i, link in enumerate(self.robot.links):
                step = 2.0 * math.pi / s.counts if link.revolute and s.counts else \
                    s.resolution if link.prismatic else 0.0
                if step:
                    q[i] = step * math.floor(q[i] / step + 0.5)
        qd = self.qd.copy()
        if s.noise_q:
            q = q + self._rng.normal(0.0, s.noise_q, self.n)
        if s.noise_qd:
            qd = qd + self._rng.normal(0.0, s.noise_qd, self.n)
        return q, qd

    def contact_wrench(self) -> np.ndarray:
        """The wall sensor's reading (6, base frame; zeros without a wall)."""
        if self.wall is None:
            return np.zeros(6)
        robot = self.model(self.t)
        Ts = ref.link_transforms(robot, self.q)
        J = ref.jacobian_matrix(robot, self.q, Ts)
        return self.wall.wrench(Ts[-1][:3, 3], J[:3] @ self.qd)

    def energy(self) -> float:
        """Kinetic + potential energy of the current model (for conservation checks)."""
        ke, pe = ref.energy(self.model(self.t), self.q, self.qd)
        return ke + pe + 0.5 * float(self.qd @ (self.armature * self.qd))
