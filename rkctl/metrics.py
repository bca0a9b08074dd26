"""Performance measures: index J (eq. 45), task share (Fig. 5/7/9), timing, settling."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

__all__ = ["IndexScales", "index_scales", "performance_index", "task_share", "timing_stats", "tracking_after_steps", "output_metrics"]


@dataclass(frozen=True)
class IndexScales:
    """What the index J divides by.

    Attributes
    ----------
    kind : {"eq45", "scaled"}
        ``eq45``: the paper's eq. (45), relative to r, u_max and θ (the
        three-tank benchmark; r and u_max are > 0 there). ``scaled``: any plant,
        by the declared output scales and the input and parameter ranges,
        which are never 0.
    u : tuple of float, (nu,)
        Input move scale: u_max (eq45) or the input range hi − lo [input units].
    y : tuple of float or None, (ny,)
        Output scale [output units]; None for eq45 (relative to r).
    theta : tuple of float or None, (nθ,)
        Parameter scale [parameter units]; None for eq45 (relative to θ).
    """

    kind: str
    u: tuple[float, ...]
    y: tuple[float, ...] | None = None
    theta: tuple[float, ...] | None = None
    theta_range: tuple[float, ...] | None = None  #: eq45: the scale of a parameter whose true value is 0 [parameter units]


def index_scales(kind: str, outputs: Sequence[Any], inputs: Sequence[Any], theta_info: Sequence[Any],
                 y_scale: Sequence[float] | None = None) -> IndexScales:
    """The scales of index J for a model (signals with ``lo``/``hi``, units in messages).

    Parameters
    ----------
    kind : {"eq45", "scaled"}
        The scenario's index.
    outputs, inputs, theta_info : sequence
        Declared signals and uncertain parameters (bounds in their units).
    y_scale : sequence (ny,), optional
        Output scales the plant declares [output units] (default: the outputs' ranges).

    Raises
    ------
    ValueError
        A scale that is not finite and > 0 (an unbounded signal without a declared scale).
    """
    def span(s: Any, what: str) -> float:
        d = s.hi - s.lo
        if not (math.isfinite(d) and d > 0):
            raise ValueError(f"J: the scaled index needs a finite range of {what} {s.name} [{s.unit}] (declare its bounds"
                             + (" or tuning y_scale)" if what == "output" else ")"))
        return float(d)

    if kind == "eq45":
        u = tuple(float(s.hi) for s in inputs)
        for s, v in zip(inputs, u):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"J: eq. (45) divides input moves by u_max; {s.name} has u_max = {v} [{s.unit}]: use the scaled index (scenario index 'scaled')")
        ranges = tuple(float(p.hi - p.lo) if math.isfinite(p.hi - p.lo) and p.hi > p.lo else math.nan for p in theta_info)
        return IndexScales("eq45", u, theta_range=ranges)
    if kind != "scaled":
        raise ValueError(f"J: index must be 'eq45' or 'scaled', got {kind!r}")
    ys = tuple(float(v) for v in y_scale) if y_scale is not None else tuple(span(s, "output") for s in outputs)
    return IndexScales("scaled", tuple(span(s, "input") for s in inputs), ys, tuple(span(p, "parameter") for p in theta_info))


def performance_index(
    r: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
    u_max: Sequence[float] | IndexScales,
    theta_true: np.ndarray,
    theta_hat: np.ndarray,
    start: int = 2,
    known: np.ndarray | None = None,
) -> dict[str, float]:
    """Index J and its three parts: eq. (45), or the scaled index of any plant.

    eq. (45): J = Σ_{n>=start} [ Σ_q ((r_q − y_q)/r_q)² + Σ_r ((u_r[n] − u_r[n−1])/u_max_r)²
    + Σ_j ((θ_j − θ̂_j)/θ_j)² ], with y the *true* plant outputs (SPEC.md); a
    parameter whose true value is 0 is taken relative to its declared range.
    Scaled: the same sums with r_q, u_max_r and θ_j replaced by the output
    scale s_q, the input range (hi − lo)_r and the parameter range (hi − lo)_j.

    Parameters
    ----------
    r, y : ndarray (N, ny)
        Reference and true controlled outputs [output units].
    u : ndarray (N, nu)
        Applied inputs [input units].
    u_max : sequence (nu,) or IndexScales
        The upper input bounds [input units] (eq. 45), or the scales of :func:`index_scales`.
    theta_true, theta_hat : ndarray (N, nθ)
        True and estimated parameters [parameter units].
    start : int
        First sample index included (2, as the sum in eq. 45 starts at n = 2).
    known : ndarray of bool (N,), optional
        Samples whose true outputs are known (a real rig with gaps): the tracking
        and θ terms sum over those only (θ also only where θ is finite; NaN when
        nowhere, and then left out of J), the move term over all samples.

    Raises
    ------
    ValueError
        A divisor that is 0 (eq. 45 with r = 0 or θ = 0), or a J that is not finite.
    """
    sc = u_max if isinstance(u_max, IndexScales) else IndexScales("eq45", tuple(float(v) for v in u_max))
    r, y, u = np.asarray(r, float), np.asarray(y, float), np.asarray(u, float)
    tt, th = np.atleast_2d(np.asarray(theta_true, float).T).T, np.atleast_2d(np.asarray(theta_hat, float).T).T
    du = float(np.sum(((u[start:] - u[start - 1:-1]) / np.asarray(sc.u, float)) ** 2))
    if known is not None:  # only the rows with known truth enter the tracking and θ terms
        rows = np.asarray(known, bool).copy()
        rows[:start] = False
        th_rows = rows & np.all(np.isfinite(tt), axis=1)
        track = _tracking(r[rows], y[rows], sc) if rows.any() else math.nan
        theta = _theta_error(tt[th_rows], th[th_rows], sc) if th_rows.any() else math.nan
        J = (track if math.isfinite(track) else 0.0) + du + (theta if math.isfinite(theta) else 0.0)
        return {"J": J, "J_track": track, "J_du": du, "J_theta": theta}
    track = _tracking(r[start:], y[start:], sc)
    theta = _theta_error(tt[start:], th[start:], sc)
    J = track + du + theta
    if not math.isfinite(J):
        raise ValueError(f"J: the index is not finite (track {track}, du {du}, theta {theta}): a true output or state was not finite")
    return {"J": J, "J_track": track, "J_du": du, "J_theta": theta}


def _tracking(r: np.ndarray, y: np.ndarray, sc: IndexScales) -> float:
    """Σ ((r − y)/s)² with s = r (eq. 45) or the output scales."""
    y_div = r if sc.y is None else np.asarray(sc.y, float)
    if np.any(y_div == 0):
        raise ValueError("r: eq. (45) divides by the reference, which is 0 in this run: use the scaled index (scenario index 'scaled')")
    return float(np.sum(((r - y) / y_div) ** 2))


def _theta_error(tt: np.ndarray, th: np.ndarray, sc: IndexScales) -> float:
    """Σ ((θ − θ̂)/s)² with s = θ (eq. 45; its range where θ = 0) or the parameter ranges."""
    th_div = tt if sc.theta is None else np.asarray(sc.theta, float)
    if sc.theta is None and sc.theta_range is not None:  # a true value of 0 (a leak that has not started): relative to the range
        th_div = np.where(th_div == 0, np.asarray(sc.theta_range, float), th_div)
    if np.any(th_div == 0):
        raise ValueError("theta: eq. (45) divides by the true parameter, which is 0 in this run: use the scaled index")
    return float(np.sum(((tt - th) / th_div) ** 2))


def task_share(ustar: np.ndarray, du: np.ndarray) -> np.ndarray:
    """Per-sample share of u* in the command, 100·|u*|/(|u*| + |δu|) [%] (Fig. 5)."""
    a, b = np.abs(np.asarray(ustar, float)), np.abs(np.asarray(du, float))
    den = a + b
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, 100.0 * a / np.where(den > 0, den, 1.0), 100.0)


def timing_stats(t_us: np.ndarray) -> dict[str, float]:
    """Median, p99, max, and max after the first sample of per-step times [µs]."""
    t = np.asarray(t_us, float)
    return {
        "t_ctrl_median_us": float(np.median(t)),
        "t_ctrl_p99_us": float(np.percentile(t, 99)),
        "t_ctrl_max_us": float(np.max(t)),
        "t_ctrl_max_after_first_us": float(np.max(t[1:])) if len(t) > 1 else float(t[0]),
    }


def tracking_after_steps(
    t: np.ndarray, r: np.ndarray, y: np.ndarray, changes: Sequence[float], *, settle: float = 60.0, tail: float = 20.0, lead: float = 0.0
) -> dict[str, float]:
    """Worst |r − y| from ``settle`` s after each change until the next, and steady-state error.

    The windows are [settle, first change − lead) and [c + settle, next change
    − lead) for each change c; ``lead`` [s] excludes the samples in which a
    controller with preview (K > 1) already moves towards the next step. The
    steady-state error is the largest |mean(r − y)| over the last ``tail`` s
    of each window. Units: output units; ``steady_state_error_rel`` is the same
    relative to |mean(r)| over that tail [-].
    """
    t = np.asarray(t, float)
    bounds = [0.0, *sorted(changes), float(t[-1]) + (t[1] - t[0] if len(t) > 1 else 1.0)]
    worst, steady, steady_rel = 0.0, 0.0, 0.0
    for a, b in zip(bounds[:-1], bounds[1:]):
        b = b - lead
        win = (t >= a + settle) & (t < b)
        if np.any(win):
            e = np.asarray(r)[win] - np.asarray(y)[win]
            worst = max(worst, float(np.max(np.abs(e))))
            tw = win & (t >= b - tail)
            if np.any(tw):
                mean_e = np.abs(np.mean(np.asarray(r)[tw] - np.asarray(y)[tw], axis=0))
                steady = max(steady, float(np.max(mean_e)))
                with np.errstate(divide="ignore", invalid="ignore"):  # r = 0 gives inf, not a warning
                    steady_rel = max(steady_rel, float(np.max(mean_e / np.abs(np.mean(np.asarray(r)[tw], axis=0)))))
    return {"worst_error_after_settle": worst, "steady_state_error": steady, "steady_state_error_rel": steady_rel}


def output_metrics(
    t: np.ndarray,
    r: np.ndarray,
    y: np.ndarray,
    names: Sequence[str],
    bands: Sequence[float],
    *,
    settle: float,
    lead: float,
    tail: float = 20.0,
) -> dict[str, dict[str, float | None]]:
    """Step-response metrics per output, in the output's own unit and relative to its step.

    For every step of output q (a change of r_q at t_c, from r_old to r_new,
    Δ = r_new − r_old), over its window [t_c, next change of any output −
    ``lead``) — ``lead`` = K·Ts removes the samples where a controller with
    preview already moves towards the next step:

    - settling time: from t_c until |y_q − r_new| stays within ``band`` [s];
      None when it never does within the window;
    - overshoot: largest (y_q − r_new)·sign(Δ) as a fraction of |Δ| [-] (0 if none);
    - steady-state error: |mean(r_q − y_q)| over the window's last ``tail`` s;
    - worst error after settling: max |r_q − y_q| from t_c + ``settle`` on.

    Per output the worst over its steps is reported: ``settling_time_s``,
    ``overshoot`` [-], ``steady_state_error`` and ``worst_error_after_settle``
    [output unit], and the last two relative to the step they belong to
    (``*_rel`` [-]), plus ``steps`` (how many steps it made).

    Parameters
    ----------
    t : ndarray (N,)
        Sample times [s].
    r, y : ndarray (N, ny)
        Reference and true outputs [output units].
    names : sequence of str
        Output names (the keys of the result).
    bands : sequence of float
        Settling band per output [output units].
    settle : float
        Settling window for the worst error [s].
    lead : float
        Preview lead K·Ts [s].
    tail : float
        Averaging window of the steady-state error [s].
    """
    t, r, y = np.asarray(t, float), np.asarray(r, float), np.asarray(y, float)
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    change_idx = sorted({int(i) + 1 for q in range(r.shape[1]) for i in np.flatnonzero(np.diff(r[:, q]) != 0)})
    out: dict[str, dict[str, float | None]] = {}
    for q, name in enumerate(names):
        worst: dict[str, Any] = {"steps": 0, "settling_time_s": 0.0, "overshoot": 0.0, "steady_state_error": 0.0,
                                 "steady_state_error_rel": 0.0, "worst_error_after_settle": 0.0, "worst_error_after_settle_rel": 0.0}
        for i in change_idx:
            step = r[i, q] - r[i - 1, q]
            if step == 0:
                continue
            nxt = next((j for j in change_idx if j > i), len(t))
            end_t = (t[nxt] if nxt < len(t) else t[-1] + dt) - lead
            win = (t >= t[i]) & (t < end_t)
            if not np.any(win):
                continue
            worst["steps"] += 1
            e = r[win, q] - y[win, q]
            tw = t[win]
            outside = np.flatnonzero(np.abs(e) > bands[q])
            if outside.size == 0:
                ts: float | None = 0.0
            elif outside[-1] + 1 < len(tw):
                ts = float(tw[outside[-1] + 1] - t[i])
            else:
                ts = None
            if worst["settling_time_s"] is not None:
                worst["settling_time_s"] = None if ts is None else max(worst["settling_time_s"], ts)
            over = float(np.max((y[win, q] - r[i, q]) * np.sign(step))) / abs(step)
            worst["overshoot"] = max(worst["overshoot"], over, 0.0)
            tailw = tw >= end_t - tail
            if np.any(tailw):
                ss = abs(float(np.mean(e[tailw])))
                if ss > worst["steady_state_error"]:
                    worst["steady_state_error"], worst["steady_state_error_rel"] = ss, ss / abs(step)
            after = tw >= t[i] + settle
            if np.any(after):
                we = float(np.max(np.abs(e[after])))
                if we > worst["worst_error_after_settle"]:
                    worst["worst_error_after_settle"], worst["worst_error_after_settle_rel"] = we, we / abs(step)
        out[name] = worst
    return out
