"""The loop's options (one table) and the scenario they describe: robot, start pose, task rows,
gains, trajectory and plant."""

import math
from dataclasses import dataclass, field, fields

import numpy as np

from golden import trajectory as tr
from golden.plant import Payload, Plant, Sensors, Wall
from golden.robots import Robot, RobotError, load_robot

from .dynamics import compile_dynamics

__all__ = ["LoopError", "LoopConfig", "CONTROLLERS", "TRAJECTORIES", "ENGINES", "TIMINGS", "FRAMES",
           "START_POSES", "start_pose", "gains", "make_trajectory", "make_plant"]


class LoopError(Exception):
    """A loop that cannot be set up or that failed while running (one-line message)."""


CONTROLLERS = {
    "prescribed": "Cartesian prescribed dynamics (eq. 21-22) with Lagrange-Euler torque (LE terms every k periods)",
    "force": "force/compliance loop (eq. 23-28) against a spring-damper wall, selection S on one axis",
    "seraji": "Seraji's adaptive Cartesian controller (eq. 23, 39-51), tau = J^T F",
}
TRAJECTORIES = {
    "step": "Cartesian step (position and orientation) at t = 0",
    "minjerk": "minimum-jerk point to point over --move-time",
    "circle": "circle in a base plane with a superimposed orientation oscillation",
}
ENGINES = {
    "reference": "float64 controller mathematics (compiled per robot), no cycle count (torque applied at the sample)",
    "float64": "the linked control program's float64 twin: the engines' protocol and cycle counts",
    "iss": "the control program on the instruction-set simulator",
    "amaranth": "the control program on the Amaranth RTL simulator (slow)",
    "verilator": "the control program on the Verilator model of the RTL, through its host bus",
}
TIMINGS = {
    "cycles": "torque applied after the cycles RAP took at the clock (previous torque held until then)",
    "next": "torque applied at the start of the next period",
}
FRAMES = {
    "base": "Cartesian error and gains in the base frame (default: each base axis gets its own "
            "prescribed response whatever the tool's orientation)",
    "tool": "error as eq. 9-11 in the tool frame, gains applied there, result rotated to the base",
}

# default start configurations (well inside the joint limits, away from singularities)
START_POSES = {
    # shoulder and elbow 15 degrees inside the Toolbox limits (q2 >= -45, q3 <= 45 degrees)
    "PUMA 560": (0.0, -math.pi / 6, math.pi / 6, 0.0, math.pi / 4, 0.0),
    "Stanford arm": (0.0, 0.5, 0.5, 0.0, 0.6, 0.0),
}


@dataclass
class LoopConfig:
    """Every option of a closed-loop run (``microasm loop`` maps its flags one to one)."""
    robot: str = "puma560"
    controller: str = "prescribed"
    engine: str = "reference"
    fmt: str = "binary32"
    period: float = 2.2e-3
    k: int = 1
    clock_mhz: float = 50.0
    duration: float = 1.0
    trajectory: str = "step"
    timing: str = "cycles"
    frame: str = "base"
    zeta: tuple = (0.7,) * 6
    wn: tuple = (20.0,) * 6
    feedforward: bool = True
    midpoint: bool = True               # prescribed: model at the state predicted to the hold's middle
    velocity_loop: float = 0.0          # joint velocity-loop bandwidth (1/s); 0 = off
    step: tuple = (0.05, 0.0, 0.0)      # m, base frame
    step_angle: float = 0.0             # rad
    step_axis: tuple = (0.0, 0.0, 1.0)  # rotation axis in the tool frame
    move_time: float = 0.5
    radius: float = 0.05
    circle_period: float = 2.0
    orient_amplitude: float = 0.05
    q0: tuple | None = None
    substeps: int = 4                   # RK4 steps per period
    friction: bool = False
    motor: bool = False
    tau_limit: float = 0.0              # N m, 0 = none
    payload: tuple | None = None        # (kg, s)
    payload_point: tuple = (0.0, 0.0, 0.0)   # last link's frame: the tool point
    encoder_counts: int = 0
    noise_q: float = 0.0
    noise_qd: float = 0.0
    seed: int = 0
    force_axis: int = 2
    force: float = 10.0                 # N, desired contact force
    wall_stiffness: float = 5.0e3
    wall_damping: float = 200.0
    compliance: float = 1.0e3           # E on the force axis (N/m)
    seraji_gains: dict = field(default_factory=dict)

    def validate(self) -> None:
        if self.controller not in CONTROLLERS:
            raise LoopError(f"unknown controller '{self.controller}' (known: {', '.join(CONTROLLERS)})")
        if self.trajectory not in TRAJECTORIES:
            raise LoopError(f"unknown trajectory '{self.trajectory}' (known: {', '.join(TRAJECTORIES)})")
        if self.engine not in ENGINES:
            raise LoopError(f"unknown engine '{self.engine}' (known: {', '.join(ENGINES)})")
        if self.timing not in TIMINGS:
            raise LoopError(f"unknown timing '{self.timing}' (known: {', '.join(TIMINGS)})")
        if self.frame not in FRAMES:
            raise LoopError(f"unknown error frame '{self.frame}' (known: {', '.join(FRAMES)})")
        for name in ("period", "duration", "clock_mhz"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise LoopError(f"--{name.replace('_', '-')} must be positive, got {v}")
        if not 1 <= self.k <= 8:
            raise LoopError(f"--k must be 1 to 8, got {self.k}")
        if len(self.zeta) != 6 or len(self.wn) != 6 or min(self.wn) <= 0 or min(self.zeta) <= 0:
            raise LoopError("gains: zeta and wn must be six positive numbers")
        if self.payload is not None and (self.payload[0] < 0 or self.payload[1] < 0):
            raise LoopError("--payload: mass and time must be >= 0")
        if not 1 <= self.substeps <= 1000:
            raise LoopError(f"--substeps must be 1 to 1000, got {self.substeps}")
        if self.force_axis not in (0, 1, 2):
            raise LoopError(f"force axis must be 0, 1 or 2 (x, y, z), got {self.force_axis}")

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def load(cfg: LoopConfig) -> Robot:
    try:
        return load_robot(cfg.robot)
    except RobotError as exc:
        raise LoopError(str(exc)) from None


def start_pose(cfg: LoopConfig, robot: Robot) -> np.ndarray:
    if cfg.q0 is not None:
        q0 = np.asarray(cfg.q0, dtype=np.float64)
        if q0.shape != (robot.n,):
            raise LoopError(f"--q0 needs {robot.n} joint values for {robot.name}")
        return q0
    if robot.name in START_POSES:
        return np.array(START_POSES[robot.name])
    # a generic arm: half-way bends, away from the stretched-out singularity
    return np.array([0.6 if lk.revolute else 0.5 * sum(lk.qlim or (0.0, 0.2)) for lk in robot.links])


def gains(cfg: LoopConfig) -> tuple[np.ndarray, np.ndarray]:
    """A = diag(wn^2), B = diag(2 zeta wn) (the prescribed second-order response per axis)."""
    wn, zeta = np.asarray(cfg.wn, dtype=np.float64), np.asarray(cfg.zeta, dtype=np.float64)
    return wn * wn, 2.0 * zeta * wn


def make_trajectory(cfg: LoopConfig, T0):
    if cfg.trajectory == "step":
        return tr.Step(T0, cfg.step, cfg.step_angle, cfg.step_axis)
    if cfg.trajectory == "minjerk":
        return tr.MinJerk(T0, cfg.step, cfg.step_angle, cfg.step_axis, duration=cfg.move_time)
    normal = np.zeros(3)
    normal[cfg.force_axis if cfg.controller == "force" else 2] = 1.0
    return tr.Circle(T0, cfg.radius, normal, cfg.circle_period, amplitude=cfg.orient_amplitude,
                     axis=cfg.step_axis)


def make_plant(cfg: LoopConfig, robot: Robot, q0, wall: Wall | None) -> Plant:
    payload = Payload(cfg.payload[0], tuple(cfg.payload_point), cfg.payload[1]) if cfg.payload else None
    return Plant(robot, q0, max_step=cfg.period / cfg.substeps, friction=cfg.friction, motor=cfg.motor,
                 tau_limit=cfg.tau_limit or None, payload=payload, wall=wall,
                 sensors=Sensors(cfg.encoder_counts, 0.0, cfg.noise_q, cfg.noise_qd, cfg.seed),
                 dynamics=compile_dynamics)
