"""Cartesian trajectories for closed-loop runs: desired pose, twist and acceleration at time t.

Every trajectory is p(t) for the tool point and R(t) = R0 Rot(k, theta(t)) for the orientation
(k a fixed unit axis in the start frame R0), so the desired twist and acceleration are exact:
v = p', a = p'', w = R0 k theta', w' = R0 k theta'' (base frame, rows [v; w] as in
:mod:`golden.robot`).

* :class:`Step`: p and theta jump at ``t0`` (position step ``dp`` in the base frame, rotation
  ``angle`` about ``axis``); twist and acceleration are zero.
* :class:`MinJerk`: the same displacement along the minimum-jerk profile
  s = 10 u^3 - 15 u^4 + 6 u^5, u = (t - t0) / T.
* :class:`Circle`: a circle of ``radius`` in the plane normal to ``normal`` through the start point,
  one revolution every ``period`` seconds (smoothly ramped up over ``ramp`` s), with a superimposed
  orientation oscillation theta = ``amplitude`` sin(2 pi t / ``orient_period``) about ``axis``.

:func:`check_path` walks a trajectory by differential inverse kinematics from a start
configuration and raises :class:`TrajectoryError` (one line) when it leaves the workspace, passes a
joint limit or comes near a singularity; it returns the joint path.
"""

import math
from dataclasses import dataclass

import numpy as np

from golden import robot as ref
from golden.robots import Robot

__all__ = ["TrajectoryError", "Sample", "Step", "MinJerk", "Circle", "rotation", "check_path"]


class TrajectoryError(ValueError):
    """A trajectory the arm cannot follow (one-line message)."""


@dataclass(frozen=True)
class Sample:
    """Desired pose ``T`` (4x4), twist ``v`` and acceleration ``a`` (6, base frame [lin; ang])."""
    T: np.ndarray
    v: np.ndarray
    a: np.ndarray


def rotation(axis, angle: float) -> np.ndarray:
    """Rot(axis, angle) (Rodrigues); ``axis`` need not be normalised."""
    k = np.asarray(axis, dtype=np.float64)
    k = k / np.linalg.norm(k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


class _Base:
    """p(t), theta(t) and their derivatives from the subclass; the pose assembled here."""

    def __init__(self, T0, axis):
        self.T0 = np.array(T0, dtype=np.float64)
        axis = np.asarray(axis, dtype=np.float64)
        self.axis = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 0 else np.array([0.0, 0.0, 1.0])

    def position(self, t):   # -> (p, p', p'') offsets from the start point
        raise NotImplementedError

    def angle(self, t):      # -> (theta, theta', theta'')
        raise NotImplementedError

    def __call__(self, t: float) -> Sample:
        (dp, v, a), (th, thd, thdd) = self.position(t), self.angle(t)
        R0 = self.T0[:3, :3]
        T = np.eye(4)
        T[:3, :3] = R0 @ rotation(self.axis, th)
        T[:3, 3] = self.T0[:3, 3] + dp
        w = R0 @ self.axis
        return Sample(T, np.concatenate([v, w * thd]), np.concatenate([a, w * thdd]))


def _profile(u):
    """Minimum-jerk s(u), s'(u), s''(u) on [0, 1], constant outside."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    return (u ** 3 * (10 - 15 * u + 6 * u * u), 30 * u * u * (1 - u) ** 2, 60 * u * (1 - u) * (1 - 2 * u))


class Step(_Base):
    def __init__(self, T0, dp=(0.0, 0.0, 0.0), angle=0.0, axis=(0.0, 0.0, 1.0), t0=0.0):
        super().__init__(T0, axis)
        self.dp, self.th, self.t0 = np.asarray(dp, dtype=np.float64), float(angle), float(t0)

    def position(self, t):
        z = np.zeros(3)
        return (self.dp.copy() if t >= self.t0 else z), z, z

    def angle(self, t):
        return (self.th if t >= self.t0 else 0.0), 0.0, 0.0


class MinJerk(_Base):
    def __init__(self, T0, dp=(0.0, 0.0, 0.0), angle=0.0, axis=(0.0, 0.0, 1.0), t0=0.0, duration=1.0):
        super().__init__(T0, axis)
        if duration <= 0.0:
            raise TrajectoryError(f"minimum-jerk duration must be positive, got {duration}")
        self.dp, self.th, self.t0, self.T = np.asarray(dp, dtype=np.float64), float(angle), float(t0), duration

    def _s(self, t):
        s, sd, sdd = _profile((t - self.t0) / self.T)
        return s, sd / self.T, sdd / self.T ** 2

    def position(self, t):
        s, sd, sdd = self._s(t)
        return self.dp * s, self.dp * sd, self.dp * sdd

    def angle(self, t):
        s, sd, sdd = self._s(t)
        return self.th * s, self.th * sd, self.th * sdd


class Circle(_Base):
    def __init__(self, T0, radius=0.05, normal=(0.0, 0.0, 1.0), period=2.0, ramp=0.5,
                 amplitude=0.0, axis=(0.0, 0.0, 1.0), orient_period=2.0):
        super().__init__(T0, axis)
        if radius <= 0.0 or period <= 0.0 or orient_period <= 0.0 or ramp < 0.0:
            raise TrajectoryError("circle radius and periods must be positive (ramp >= 0)")
        nrm = np.asarray(normal, dtype=np.float64)
        nrm = nrm / np.linalg.norm(nrm)
        u = np.cross(nrm, [1.0, 0.0, 0.0] if abs(nrm[0]) < 0.9 else [0.0, 1.0, 0.0])
        self.u = u / np.linalg.norm(u)
        self.w = np.cross(nrm, self.u)
        self.r, self.omega, self.ramp = radius, 2.0 * math.pi / period, ramp
        self.amp, self.Omega = amplitude, 2.0 * math.pi / orient_period

    def _phase(self, t):
        """phi(t), phi', phi'': the angle along the circle, speed ramped by a minimum-jerk s(t)."""
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if self.ramp == 0.0:
            return self.omega * t, self.omega, 0.0
        # phi' = omega s(t / ramp): integrate s exactly (u^4 (10/4 - 3 u + u^2) over [0, u])
        u = min(t / self.ramp, 1.0)
        integ = self.ramp * u ** 4 * (2.5 - 3.0 * u + u * u)
        s, sd, _ = _profile(t / self.ramp)
        phi = self.omega * (integ + max(0.0, t - self.ramp))
        return phi, self.omega * s, self.omega * sd / self.ramp

    def position(self, t):
        phi, phd, phdd = self._phase(t)
        c, s = math.cos(phi), math.sin(phi)
        # start point at phi = 0: p = r ((cos phi - 1) u + sin phi w)
        p = self.r * ((c - 1.0) * self.u + s * self.w)
        dp = self.r * (-s * self.u + c * self.w)
        ddp = self.r * (-c * self.u - s * self.w)
        return p, dp * phd, dp * phdd + ddp * phd * phd

    def angle(self, t):
        if t <= 0.0 or self.amp == 0.0:
            return 0.0, 0.0, 0.0
        x = self.Omega * t
        return (self.amp * math.sin(x), self.amp * self.Omega * math.cos(x),
                -self.amp * self.Omega ** 2 * math.sin(x))


def check_path(robot: Robot, traj, q0, duration: float, dt: float,
               sigma_min: float = 2.0 * ref.DLS_SIGMA_THRESHOLD, iterations: int = 20) -> np.ndarray:
    """Joint configurations following ``traj`` every ``dt`` over ``duration`` from ``q0`` (a
    configuration at the start pose), by Newton steps on the Cartesian error in the robot's task
    rows (``robot.task``).  Raises :class:`TrajectoryError` naming the time when the pose cannot be
    reached (outside the workspace), a joint passes its limit, or the smallest singular value of
    the task Jacobian falls below ``sigma_min``."""
    rows = list(robot.task)
    q = np.array(q0, dtype=np.float64)
    path = []
    steps = max(1, int(round(duration / dt)))
    for i in range(steps + 1):
        t = i * dt
        Td = traj(t).T
        for _ in range(iterations):
            e = ref.cartesian_error(robot, q, np.zeros(robot.n), Td, np.zeros(robot.m))["xe_base"]
            if np.max(np.abs(e)) < 1e-10:
                break
            J = ref.jacobian_matrix(robot, q)[rows]
            q = q + np.linalg.lstsq(J, e, rcond=None)[0]
        else:
            raise TrajectoryError(f"trajectory leaves the workspace of {robot.name} at t = {t:.3f} s "
                                  f"(pose error {np.max(np.abs(e)):.3g} after {iterations} steps)")
        _check_limits(robot, q, t)
        s = float(np.linalg.svd(ref.jacobian_matrix(robot, q)[rows], compute_uv=False)[-1])
        if s < sigma_min:
            raise TrajectoryError(f"trajectory passes near a singularity of {robot.name} at t = {t:.3f} s "
                                  f"(smallest singular value of J {s:.3g} < {sigma_min:.3g})")
        path.append(q.copy())
    return np.array(path)


def _check_limits(robot, q, t):
    for i, link in enumerate(robot.links):
        if link.qlim is not None and not (link.qlim[0] <= q[i] <= link.qlim[1]):
            raise TrajectoryError(f"trajectory leaves the workspace of {robot.name} at t = {t:.3f} s "
                                  f"(joint {i + 1} at {q[i]:.3f} outside its limits "
                                  f"[{link.qlim[0]:.3f}, {link.qlim[1]:.3f}])")
