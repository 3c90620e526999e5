"""Figures of a closed-loop run (matplotlib, written to a PNG)."""

import numpy as np

from . import analysis
from .run import AXES, LoopResult

__all__ = ["plot"]

_UNITS = {"x": "mm", "y": "mm", "z": "mm", "rx": "mrad", "ry": "mrad", "rz": "mrad"}


def _response(ax, res: LoopResult):
    """Each moving axis against its reference model (sampled ZOH and continuous)."""
    cfg, s = res.cfg, res.summary
    t = res.t
    stepped = [r for r in res.rows if abs(res.e[0, r]) > 1e-6] if cfg.trajectory == "step" else []
    if stepped and cfg.controller == "prescribed":
        tf = np.linspace(0.0, t[-1], 600)
        for r in stepped:
            e0 = res.e[0, r]
            line, = ax.plot(t, 1.0 - res.e[:, r] / e0, ".", ms=2.5, label=f"{AXES[r]} measured")
            model = analysis.model_response(cfg.wn[r], cfg.zeta[r], cfg.period, s["delay"], 1.0, len(t))
            ax.plot(t, 1.0 - model, "-", color=line.get_color(), lw=0.8, alpha=0.7)
        ax.plot(tf, 1.0 - analysis.continuous_response(cfg.wn[stepped[0]], cfg.zeta[stepped[0]], 1.0, tf),
                "k--", lw=0.8, label="continuous prescription")
        ax.set_ylabel("step response (1 = commanded)")
        ax.set_title("response vs prescribed model (lines: sampled ZOH model)")
    else:
        for r in res.rows:
            k = 1e3
            line, = ax.plot(t, k * (res.x[:, r] - res.x[0, r]), lw=1.0, label=f"{AXES[r]}")
            ax.plot(t, k * (res.xd[:, r] - res.x[0, r]), "--", color=line.get_color(), lw=0.8)
        ax.set_ylabel("displacement from start (mm, mrad)")
        ax.set_title("actual (solid) and desired (dashed)")
    ax.legend(fontsize=7, ncol=2)


def _errors(ax, res):
    for r in res.rows:
        ax.plot(res.t, 1e3 * res.e[:, r], lw=0.9, label=f"{AXES[r]} ({_UNITS[AXES[r]]})")
    ax.set_title("Cartesian error x_d - x_a (base frame; symlog)")
    ax.set_ylabel("mm / mrad")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.legend(fontsize=7, ncol=3)


def _torques(ax, res):
    for i in range(res.tau.shape[1]):
        ax.plot(res.t, res.tau[:, i], lw=0.9, label=f"joint {i + 1}")
    ax.set_title("commanded joint torques")
    ax.set_ylabel("N m")
    ax.legend(fontsize=7, ncol=3)


def _fourth(ax, res):
    cfg = res.cfg
    if cfg.controller == "force":
        ax.plot(res.t, res.force, lw=1.0, label="measured")
        ax.axhline(cfg.force, color="k", ls="--", lw=0.8, label="command")
        ax.set_title(f"contact force along {'xyz'[cfg.force_axis]}")
        ax.set_ylabel("N")
        ax.legend(fontsize=7)
    elif cfg.controller == "seraji":
        for k, v in res.extra.items():
            ax.plot(res.t, v, lw=1.0, label=f"|{k}|")
        ax.set_yscale("log")
        ax.set_title("adaptive gains (Frobenius norms)")
        ax.legend(fontsize=7)
    elif cfg.controller == "prescribed" and cfg.trajectory == "step":
        _deviation(ax, res)
    elif (res.cycles >= 0).any():
        ax.plot(res.t, res.cycles, lw=1.0)
        ax.axhline(res.summary["cycles_budget"], color="r", ls="--", lw=0.8, label="budget")
        ax.set_title("RAP cycles per period")
        ax.legend(fontsize=7)
    else:
        e = np.linalg.norm(res.e[:, [r for r in res.rows if r < 3]], axis=1)
        ax.semilogy(res.t, np.maximum(e, 1e-12), lw=1.0)
        ax.set_title("position error norm")
        ax.set_ylabel("m")


def _deviation(ax, res):
    """Measured minus the sampled (ZOH) model, and continuous minus ZOH, relative to the step."""
    cfg, t = res.cfg, res.t
    for r in [r for r in res.rows if abs(res.e[0, r]) > 1e-6]:
        model = analysis.model_response(cfg.wn[r], cfg.zeta[r], cfg.period, res.summary["delay"], 1.0, len(t))
        line, = ax.plot(t, 100 * (res.e[:, r] / res.e[0, r] - model), lw=1.0,
                        label=f"{AXES[r]}: measured - ZOH model")
        cont = analysis.continuous_response(cfg.wn[r], cfg.zeta[r], 1.0, t)
        ax.plot(t, 100 * (cont - model), ":", color=line.get_color(), lw=1.0,
                label=f"{AXES[r]}: continuous - ZOH model")
    ax.set_title("deviation from the sampled prescribed model")
    ax.set_ylabel("% of the step")
    ax.legend(fontsize=7)


def plot(res: LoopResult, path, dpi: int = 90) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    _response(axs[0, 0], res)
    _errors(axs[0, 1], res)
    _torques(axs[1, 0], res)
    _fourth(axs[1, 1], res)
    for ax in axs[1]:
        ax.set_xlabel("t (s)")
    for ax in axs.flat:
        ax.grid(True, lw=0.3)
    cfg = res.cfg
    fig.suptitle(f"{res.robot_name}: {cfg.controller} on {cfg.engine}, t_p = {cfg.period * 1e3:g} ms, "
                 f"k = {cfg.k}, {cfg.trajectory}", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
