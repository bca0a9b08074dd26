"""Timing, settling and per-output tracking measures of a run."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from rkctl.analysis.step_response import change_samples, mean0

__all__ = ["timing_stats", "tracking_after_steps", "output_metrics"]


def timing_stats(t_us: np.ndarray) -> dict[str, float]:
    """Median, p99, max, and max after the first sample of per-step times [µs].

    Parameters
    ----------
    t_us : ndarray, (N,)
        The controller's step time of each sample [µs].
    """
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

    Parameters
    ----------
    t : ndarray, (N,)
        Sample times [s].
    r, y : ndarray, (N, ny)
        Reference and controlled output [output units].
    changes : sequence of float
        Times of the reference changes [s].
    settle : float
        Settling allowance after each change [s].
    tail : float
        Length of the steady-state window at the end of each window [s].
    lead : float
        Preview lead excluded before each change [s].
    """
    t = np.asarray(t, float)
    r, y = np.ascontiguousarray(r, float), np.ascontiguousarray(y, float)  # rows of a window: contiguous blocks, as a masked copy would be
    window = _window_of(t)
    bounds = [0.0, *sorted(changes), float(t[-1]) + (t[1] - t[0] if len(t) > 1 else 1.0)]
    worst, steady, steady_rel = 0.0, 0.0, 0.0
    for a, b in zip(bounds[:-1], bounds[1:]):
        b = b - lead
        win = window(a + settle, b)
        if win is not None:
            worst = max(worst, float(abs(r[win] - y[win]).max()))
            tw = window(max(a + settle, b - tail), b)
            if tw is not None:
                r_tw = r[tw]
                mean_e = abs(mean0(r_tw - y[tw]))
                steady = max(steady, float(mean_e.max()))
                with np.errstate(divide="ignore", invalid="ignore"):  # r = 0 gives inf, not a warning
                    steady_rel = max(steady_rel, float((mean_e / abs(mean0(r_tw))).max()))
    return {"worst_error_after_settle": worst, "steady_state_error": steady, "steady_state_error_rel": steady_rel}


def _window_of(t: np.ndarray):
    """``window(lo, hi)``: the samples with lo <= t < hi [s] as a slice (increasing t, the runs' case) or a mask; None if none."""
    if len(t) < 2 or bool(np.all(t[1:] > t[:-1])):
        search = t.searchsorted

        def window(lo: float, hi: float) -> slice | None:
            a, b = int(search(lo, "left")), int(search(hi, "left"))
            return slice(a, b) if b > a else None
    else:
        def window(lo: float, hi: float) -> slice | None:
            mask = (t >= lo) & (t < hi)
            return mask if np.any(mask) else None  # type: ignore[return-value]

    return window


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
    - steady-state error: |mean(r_q − y_q)| over the window's last ``tail`` s
      (never before ``settle`` s after the step);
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
    change_idx = change_samples(r)
    window = _window_of(t)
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
            win = window(t[i], end_t)
            if win is not None:
                _worse(worst, _step_measures(t, r[:, q], y[:, q], i, win, end_t, bands[q], settle, tail))
        out[name] = worst
    return out


def _step_measures(t: np.ndarray, r: np.ndarray, y: np.ndarray, i: int, win: slice | np.ndarray, end_t: float, band: float, settle: float,
                   tail: float) -> dict[str, Any]:
    """The measures of one step of one output (at sample ``i``, over the samples ``win`` of its window)."""
    step = r[i] - r[i - 1]
    e = r[win] - y[win]
    tw = t[win]
    outside = (abs(e) > band).nonzero()[0]
    if outside.size == 0:
        ts: float | None = 0.0
    elif outside[-1] + 1 < len(tw):
        ts = float(tw[outside[-1] + 1] - t[i])
    else:
        ts = None
    out: dict[str, Any] = {"settling_time_s": ts, "overshoot": float(((y[win] - r[i]) * np.sign(step)).max()) / abs(step)}
    increasing = isinstance(win, slice)  # a slice of the increasing time axis (_window_of)
    tail_e = _from(tw, e, max(end_t - tail, t[i] + settle), increasing)  # the tail of the settled part only
    if tail_e.size:
        ss = abs(float(mean0(tail_e)))
        out["steady_state_error"], out["steady_state_error_rel"] = ss, ss / abs(step)
    after_e = _from(tw, e, t[i] + settle, increasing)
    if after_e.size:
        we = float(abs(after_e).max())
        out["worst_error_after_settle"], out["worst_error_after_settle_rel"] = we, we / abs(step)
    return out


def _from(tw: np.ndarray, e: np.ndarray, t0: float, increasing: bool) -> np.ndarray:
    """The values of ``e`` at the times ``tw >= t0`` (a slice where ``tw`` increases, else a masked copy)."""
    if increasing:
        return e[int(tw.searchsorted(t0, "left")):]
    return e[tw >= t0]


def _worse(worst: dict[str, Any], one: dict[str, Any]) -> None:
    """Fold one step's measures into the worst over an output's steps (a step that never settles makes it None)."""
    worst["steps"] += 1
    if worst["settling_time_s"] is not None:
        ts = one["settling_time_s"]
        worst["settling_time_s"] = None if ts is None else max(worst["settling_time_s"], ts)
    worst["overshoot"] = max(worst["overshoot"], one["overshoot"], 0.0)
    for key in ("steady_state_error", "worst_error_after_settle"):
        if key in one and one[key] > worst[key]:
            worst[key], worst[f"{key}_rel"] = one[key], one[f"{key}_rel"]
