"""Performance measures: index J (eq. 45), task share (Fig. 5/7/9), timing, settling."""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["performance_index", "task_share", "timing_stats", "tracking_after_steps"]


def performance_index(
    r: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
    u_max: Sequence[float],
    theta_true: np.ndarray,
    theta_hat: np.ndarray,
    start: int = 2,
) -> dict[str, float]:
    """Index J of eq. (45) and its three parts.

    J = Σ_{n>=start} [ Σ_q ((r_q − y_q)/r_q)² + Σ_r ((u_r[n] − u_r[n−1])/u_max_r)²
    + Σ_j ((θ_j − θ̂_j)/θ_j)² ], with y the *true* plant outputs (SPEC.md).

    Parameters
    ----------
    r, y : ndarray (N, ny)
        Reference and true controlled outputs [output units].
    u : ndarray (N, nu)
        Applied inputs [input units].
    u_max : sequence (nu,)
        Normalisation of input moves (the upper input bounds) [input units].
    theta_true, theta_hat : ndarray (N, nθ)
        True and estimated parameters.
    start : int
        First sample index included (2, as the sum in eq. 45 starts at n = 2).
    """
    r, y, u = np.asarray(r, float), np.asarray(y, float), np.asarray(u, float)
    tt, th = np.atleast_2d(np.asarray(theta_true, float).T).T, np.atleast_2d(np.asarray(theta_hat, float).T).T
    if np.any(r[start:] == 0):
        raise ValueError("r: J divides by the reference; r must be nonzero")
    track = float(np.sum(((r[start:] - y[start:]) / r[start:]) ** 2))
    du = float(np.sum(((u[start:] - u[start - 1:-1]) / np.asarray(u_max, float)) ** 2))
    theta = float(np.sum(((tt[start:] - th[start:]) / tt[start:]) ** 2))
    return {"J": track + du + theta, "J_track": track, "J_du": du, "J_theta": theta}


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
