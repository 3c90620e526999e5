"""Response analysis of a closed-loop run: prescribed, sampled and measured second-order dynamics.

With A = diag(wn^2), B = diag(2 zeta wn) each Cartesian error axis obeys e'' = -wn^2 e - 2 zeta wn e'
in continuous time (eq. 20-21).  RAP samples every t_p and the arm then sees that acceleration held
for the period, applied ``delay`` seconds after the sample (the previous command before that).  The
exact zero-order-hold discretisation of that loop has state (e, e', u_prev):

    e_{n+1}  = e_n + t_p e'_n + g_prev u_{n-1} + g_now u_n
    e'_{n+1} = e'_n + (delay) u_{n-1} + (t_p - delay) u_n,     u_n = -(wn^2 e_n + 2 zeta wn e'_n)

with g = ((t_p - a)^2 - (t_p - b)^2) / 2 for an input held over [a, b] of the period.  Its two
dominant poles z map to s = ln(z) / t_p, and the equivalent damping ratio and natural frequency
are wn = sqrt(s1 s2), zeta = -(s1 + s2) / (2 wn) (:func:`zoh_equivalent`).

The measured values come from the run: a discrete autoregressive model of the same order (2 without
delay, 3 with) is fitted by least squares to an axis's error sequence, and its dominant poles are
mapped the same way (:func:`fit_response`).
"""

import cmath
import math

import numpy as np

__all__ = ["AnalysisError", "zoh_matrix", "zoh_equivalent", "poles_to_zeta_wn", "fit_response",
           "axis_metrics", "model_response", "continuous_response"]


class AnalysisError(ValueError):
    """A response that cannot be analysed (one line)."""


def _held(T, a, b):
    return 0.5 * ((T - a) ** 2 - (T - b) ** 2), b - a


def zoh_matrix(wn: float, zeta: float, T: float, delay: float = 0.0) -> np.ndarray:
    """The 3x3 closed-loop transition matrix of (e, e', u_prev) (see the module text)."""
    if not 0.0 <= delay <= T:
        raise AnalysisError(f"delay {delay} outside the period [0, {T}]")
    gp_e, gp_v = _held(T, 0.0, delay)
    gn_e, gn_v = _held(T, delay, T)
    K = np.array([-wn * wn, -2.0 * zeta * wn, 0.0])      # u_n = K . s_n
    base = np.array([[1.0, T, gp_e], [0.0, 1.0, gp_v], [0.0, 0.0, 0.0]])
    return base + np.outer([gn_e, gn_v, 1.0], K)


def poles_to_zeta_wn(poles, T: float) -> tuple[float, float]:
    """(zeta, wn) of the two dominant discrete poles (largest modulus)."""
    p = sorted(poles, key=abs, reverse=True)[:2]
    if any(abs(z) == 0.0 for z in p):
        raise AnalysisError("a dominant pole at z = 0: no second-order response")
    if any(abs(complex(z).imag) < 1e-14 and complex(z).real < 0 for z in p):
        raise AnalysisError("a pole on the negative real axis: sampled response has no continuous equivalent")
    s = [cmath.log(complex(z)) / T for z in p]
    prod = (s[0] * s[1]).real
    if prod <= 0.0:
        raise AnalysisError("unstable or non-oscillatory pole pair: no natural frequency")
    wn = math.sqrt(prod)
    return -(s[0] + s[1]).real / (2.0 * wn), wn


def zoh_equivalent(wn: float, zeta: float, T: float, delay: float = 0.0) -> tuple[float, float]:
    """(zeta, wn) of the exactly sampled prescribed loop (its dominant pole pair)."""
    return poles_to_zeta_wn(np.linalg.eigvals(zoh_matrix(wn, zeta, T, delay)), T)


def fit_response(e, T: float, order: int = 2, rel_floor: float = 1e-4) -> tuple[float, float]:
    """(zeta, wn) fitted to an error sequence ``e`` (from the step on) by a least-squares
    autoregressive model e_k = a_1 e_{k-1} + ... + a_order e_{k-order} + c.  Samples after the
    response has decayed below ``rel_floor`` of its peak are left out (they carry only rounding)."""
    e = np.asarray(e, dtype=np.float64)
    peak = float(np.max(np.abs(e))) if e.size else 0.0
    if peak == 0.0:
        raise AnalysisError("no response on this axis")
    above = np.nonzero(np.abs(e - e[-1]) > rel_floor * peak)[0]
    end = min(e.size, (int(above[-1]) + 2) if above.size else 0)
    if end < 4 * order + 4:
        raise AnalysisError(f"response too short to fit ({end} samples)")
    seg = e[:end]
    rows = np.column_stack([seg[order - i - 1:end - i - 1] for i in range(order)] + [np.ones(end - order)])
    coef = np.linalg.lstsq(rows, seg[order:], rcond=None)[0]
    poles = np.roots(np.concatenate([[1.0], -coef[:order]]))
    return poles_to_zeta_wn(poles, T)


def axis_metrics(e, T: float, settle_fraction: float = 0.1) -> dict:
    """Steady-state error (mean |e| over the last ``settle_fraction`` of the run) and RMS error."""
    e = np.asarray(e, dtype=np.float64)
    tail = e[-max(1, int(len(e) * settle_fraction)):]
    return {"steady_state": float(np.mean(np.abs(tail))), "rms": float(np.sqrt(np.mean(e * e)))}


def model_response(wn: float, zeta: float, T: float, delay: float, e0: float, N: int) -> np.ndarray:
    """The sampled prescribed loop's error e_n (n = 0..N-1) from e_0 = ``e0`` at rest."""
    Phi = zoh_matrix(wn, zeta, T, delay)
    s = np.array([e0, 0.0, 0.0])
    out = np.empty(N)
    for n in range(N):
        out[n] = s[0]
        s = Phi @ s
    return out


def continuous_response(wn: float, zeta: float, e0: float, t) -> np.ndarray:
    """The continuous prescription's error e(t) from e(0) = ``e0`` at rest (closed form)."""
    t = np.asarray(t, dtype=np.float64)
    if abs(zeta - 1.0) < 1e-9:
        return e0 * (1.0 + wn * t) * np.exp(-wn * t)
    if zeta < 1.0:
        wd = wn * math.sqrt(1.0 - zeta * zeta)
        return e0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    r = wn * math.sqrt(zeta * zeta - 1.0)
    s1, s2 = -zeta * wn + r, -zeta * wn - r
    return e0 * (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1)
