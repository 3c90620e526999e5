"""The closed loop: RAP (or its float64 reference) controlling a simulated arm (``docs/loop.md``).

``run(LoopConfig(...))`` returns a :class:`LoopResult` with every period's error, torque and cycle
count and a ``summary`` (per-axis prescribed / sampled / measured dynamics, errors, peak torque,
cycle budget).  ``microasm loop`` is its command line.
"""

from .analysis import AnalysisError, fit_response, zoh_equivalent
from .config import CONTROLLERS, ENGINES, FRAMES, TIMINGS, TRAJECTORIES, LoopConfig, LoopError
from .run import AXES, LoopResult, run

__all__ = ["AXES", "AnalysisError", "CONTROLLERS", "ENGINES", "FRAMES", "TIMINGS", "TRAJECTORIES",
           "LoopConfig", "LoopError", "LoopResult", "fit_response", "run", "zoh_equivalent"]
