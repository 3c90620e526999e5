"""``microasm loop``: closed-loop control of a simulated arm by RAP (or its float64 reference)."""

import json
import math
from pathlib import Path

from . import options
from .errors import UsageError

__all__ = ["register"]


def _positive(text):
    try:
        v = float(text)
    except ValueError:
        raise UsageError(f"expected a number, got '{text}'") from None
    if not (math.isfinite(v) and v > 0):
        raise UsageError(f"expected a positive number, got '{text}'")
    return v


def _floats(n):
    def parse(text):
        try:
            vals = [float(x) for x in text.split(",")]
        except ValueError:
            raise UsageError(f"expected comma-separated numbers, got '{text}'") from None
        if len(vals) == 1:
            vals = vals * n
        if len(vals) != n or not all(math.isfinite(v) for v in vals):
            raise UsageError(f"expected 1 or {n} numbers, got '{text}'")
        return tuple(vals)
    return parse


def _payload(text):
    mass, sep, at = text.partition("@")
    try:
        m, t = float(mass), float(at) if sep else 0.0
    except ValueError:
        raise UsageError(f"--payload: expected KG@SECONDS (e.g. 2@1.5), got '{text}'") from None
    if not (math.isfinite(m) and math.isfinite(t)) or m < 0 or t < 0:
        raise UsageError(f"--payload: mass and time must be >= 0, got '{text}'")
    return (m, t)


def register(sub):
    from .loop import CONTROLLERS, ENGINES, FRAMES, TIMINGS, TRAJECTORIES
    p = sub.add_parser("loop", help="run a closed Cartesian control loop on a simulated arm",
                       description="Close the Cartesian control loop of a robot arm: a simulated arm "
                       "(rigid-body dynamics, RK4) controlled period by period by RAP's control program "
                       "on an engine (or the float64 reference). Prints per Cartesian axis the "
                       "prescribed, sampled (zero-order hold) and measured damping ratio and natural "
                       "frequency, the steady-state and RMS errors, the peak torques and the cycle "
                       "budget. See docs/loop.md.")
    a = p.add_argument
    a("--robot", default="puma560", help="built-in robot name or .toml file (default puma560)")
    a("--controller", default="prescribed", metavar="|".join(CONTROLLERS),
      help="; ".join(f"{k}: {v}" for k, v in CONTROLLERS.items()))
    options.add_engine(p, list(ENGINES), "reference")
    a("--format", dest="fmt", default="binary32", choices=("binary32", "binary64"),
      help="RAP's number format on an engine (default binary32)")
    a("--period", type=_positive, default=2.2e-3, metavar="S", help="sampling period t_p in s (default 0.0022)")
    a("--k", type=int, default=1, metavar="N", help="LE terms refreshed every N periods, 1..8 (default 1)")
    a("--clock-mhz", type=_positive, default=50.0, metavar="F", help="RAP clock in MHz (default 50)")
    a("--duration", type=_positive, default=1.0, metavar="S", help="simulated time in s (default 1)")
    a("--trajectory", default="step", metavar="|".join(TRAJECTORIES),
      help="; ".join(f"{k}: {v}" for k, v in TRAJECTORIES.items()))
    a("--timing", default="cycles", metavar="|".join(TIMINGS),
      help="; ".join(f"{k}: {v}" for k, v in TIMINGS.items()))
    a("--frame", default="base", metavar="|".join(FRAMES),
      help="; ".join(f"{k}: {v}" for k, v in FRAMES.items()))
    a("--zeta", type=_floats(6), default=(0.7,) * 6, metavar="Z[,..]",
      help="prescribed damping ratio, one or six (default 0.7)")
    a("--wn", type=_floats(6), default=(20.0,) * 6, metavar="W[,..]",
      help="prescribed natural frequency in rad/s, one or six (default 20)")
    a("--no-feedforward", dest="feedforward", action="store_false", help="no desired-acceleration feedforward")
    a("--no-midpoint", dest="midpoint", action="store_false",
      help="prescribed: the model (J, J' q', M, C, g, q') at the sample, not at the state predicted "
           "to the middle of the torque's hold")
    a("--velocity-loop", type=float, default=0.0, metavar="BW",
      help="joint velocity loop bandwidth in 1/s (default off)")
    a("--step", type=_floats(3), default=(0.05, 0.0, 0.0), metavar="DX,DY,DZ",
      help="step / move in m, base frame (default 0.05,0,0)")
    a("--step-angle", type=float, default=0.0, metavar="RAD", help="orientation step / move in rad (default 0)")
    a("--step-axis", type=_floats(3), default=(0.0, 0.0, 1.0), metavar="X,Y,Z",
      help="its axis, tool frame (default 0,0,1)")
    a("--move-time", type=_positive, default=0.5, metavar="S", help="minimum-jerk move time (default 0.5)")
    a("--radius", type=_positive, default=0.05, metavar="M", help="circle radius (default 0.05)")
    a("--circle-period", type=_positive, default=2.0, metavar="S", help="circle revolution time (default 2)")
    a("--substeps", type=int, default=4, metavar="N", help="plant: RK4 steps per period (default 4)")
    a("--payload", type=_payload, metavar="KG@T", help="unmodelled payload of KG added at time T s")
    a("--friction", action="store_true", help="plant: friction and motor armature inertia from the robot file")
    a("--tau-limit", type=float, default=0.0, metavar="NM", help="plant: torque limit per joint (default none)")
    a("--encoder-counts", type=int, default=0, metavar="N", help="plant: encoder counts per revolution (default ideal)")
    a("--noise", type=_floats(2), default=(0.0, 0.0), metavar="SQ,SQD", help="sensor noise std of q, q' (default 0,0)")
    a("--seed", type=int, default=0, help="noise seed (default 0)")
    a("--force", type=float, default=10.0, metavar="N", help="force loop: desired contact force (default 10)")
    a("--force-axis", default="z", choices=("x", "y", "z"), help="force loop: wall normal (default z)")
    a("--csv", metavar="OUT", help="write every period to OUT (rows written as they come)")
    a("--plot", metavar="OUT.png", help="write figures (response, errors, torques, gains or force)")
    a("--json", action="store_true", help="print the summary as JSON")
    a("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_run)


def _config(args):
    from .loop import LoopConfig
    friction = bool(args.friction)
    return LoopConfig(robot=args.robot, controller=args.controller, engine=args.engine, fmt=args.fmt,
                      period=args.period, k=args.k, clock_mhz=args.clock_mhz, duration=args.duration,
                      trajectory=args.trajectory, timing=args.timing, frame=args.frame, zeta=args.zeta,
                      wn=args.wn, feedforward=args.feedforward, midpoint=args.midpoint,
                      velocity_loop=args.velocity_loop,
                      step=args.step, step_angle=args.step_angle, step_axis=args.step_axis,
                      move_time=args.move_time, radius=args.radius, circle_period=args.circle_period,
                      payload=args.payload, friction=friction, motor=friction, tau_limit=args.tau_limit,
                      encoder_counts=args.encoder_counts, noise_q=args.noise[0], noise_qd=args.noise[1],
                      seed=args.seed, force=args.force, force_axis="xyz".index(args.force_axis),
                      substeps=args.substeps)


def _run(args):
    from .loop import LoopError, run
    cfg = _config(args)
    for path in (args.csv, args.plot):
        if path and not Path(path).parent.exists():
            Path(path).parent.mkdir(parents=True, exist_ok=True)
    try:
        res = run(cfg, csv_path=args.csv, progress=not args.quiet)
    except LoopError as exc:
        raise UsageError(str(exc)) from None
    if args.plot:
        from .loop.plot import plot
        plot(res, args.plot)
    if args.json:
        print(json.dumps(res.summary, indent=2))
    else:
        print(format_summary(res.summary))
    return 0


def _f(v, spec):
    return format("-", spec.rstrip("fegd").split(".")[0]) if v is None else format(v, spec)


def format_summary(s) -> str:
    lines = [f"{s['robot']}, {s['controller']} controller on {s['engine']}: {s['periods']} periods"]
    lines.append(f"{'axis':<5}{'zeta':>7}{'zeta_zoh':>10}{'zeta_fit':>10}{'wn':>8}{'wn_zoh':>9}{'wn_fit':>9}"
                 f"{'steady-state':>14}{'rms':>11}")
    for ax, i in s["axes"].items():
        lines.append(f"{ax:<5}{i['zeta']:>7.3f}{_f(i.get('zeta_zoh'), '>10.4f')}{_f(i.get('zeta_fit'), '>10.4f')}"
                     f"{i['wn']:>8.2f}{_f(i.get('wn_zoh'), '>9.3f')}{_f(i.get('wn_fit'), '>9.3f')}"
                     f"{i['steady_state']:>14.3e}{i['rms']:>11.3e}")
    lines.append("peak torque: " + ", ".join(f"{v:.3g}" for v in s["peak_torque"]) + " N m")
    if s["cycles_worst"] is None:
        lines.append(f"cycle budget: {s['cycles_budget']} cycles per period (reference engine: no cycle count)")
    else:
        lines.append(f"cycles: worst {s['cycles_worst']} of {s['cycles_budget']} per period "
                     f"(slack {100 * s['slack']:.1f} %), torque applied {s['delay'] * 1e6:.1f} us after the sample")
    if "force" in s:
        lines.append(f"contact force: final {s['force']['final']:.4g} N, command {s['force']['command']:.4g} N")
    lines.append(f"speed: {s['periods_per_second']:.0f} periods per second, {s['periods_per_cpu_second']:.0f} per CPU "
                 "second (controller and plant; the CPU time counts an engine's own process)")
    return "\n".join(lines)
