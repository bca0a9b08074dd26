"""Step-response metrics as control engineers know them: rise, peak, overshoot, settling, steady state.

The definitions are python-control's ``step_info`` (and MATLAB's ``stepinfo``)
on one step of a closed-loop run, taken in deviation from where the output was
when its reference changed (y(t_c) = 0, as ``step_info`` assumes of response
data). The steady-state value is the mean of the output over the step window's
last ``tail`` seconds, which a sampled closed loop needs (its last sample
carries noise). docs/metrics.md lists them; tests/test_step_metrics.py checks
them against ``control.step_info`` on the same response.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

__all__ = ["step_info", "step_metrics", "step_windows", "change_samples", "mean0"]


def mean0(a: np.ndarray) -> np.ndarray:
    """``np.mean(a, axis=0)`` of a non-empty float array, bit for bit (the same pairwise sum, divided by the count), without its dispatch."""
    return _add(a, 0) / a.shape[0]


_add = np.add.reduce


def change_samples(r: np.ndarray) -> list[int]:
    """The samples i where any column of ``r`` (N, ny) differs from sample i − 1, in order."""
    r = np.asarray(r, float)
    return [int(i) + 1 for i in ((r[1:] - r[:-1]) != 0).any(axis=1).nonzero()[0]]  # np.diff(r, axis=0) != 0


def _first(mask: np.ndarray) -> int | None:
    k = int(mask.argmax())  # the first True, if there is one
    return k if mask[k] else None


def step_info(t: np.ndarray, y: np.ndarray, target: float, band: float, *, tail: float = 20.0,
              rise_limits: tuple[float, float] = (0.1, 0.9)) -> dict[str, float | None]:
    """Metrics of one step response, from the sample where the reference changed.

    With z = y − y[0] the response in deviation and z_ss = y_ss − y[0] its
    steady-state change (y_ss: the mean of y over the last ``tail`` seconds):

    - ``rise_time_s``: from the first sample with z reaching 10 % of z_ss to the
      first reaching 90 % (``rise_limits``) [s];
    - ``peak_time_s``, ``peak``: time [s] and value [output unit] of the largest |z|;
    - ``overshoot_pct``: 100·(max(sign(z_ss)·z) − |z_ss|)/|z_ss| when positive, else 0 [%];
    - ``undershoot_pct``: 100·(−min(sign(z_ss)·z))/|z_ss| when z goes the wrong way, else 0 [%];
    - ``settling_time_s``: from the step until |y − target| stays below ``band`` [s];
    - ``steady_state_value``: y_ss [output unit]; ``steady_state_error``: |target − y_ss| [output unit].

    Rise, peak and overshoot are None when the output does not move
    (z_ss = 0) or never reaches a limit; the settling time when the output
    never stays within the band.

    Parameters
    ----------
    t : ndarray (N,)
        Sample times of the step's window, t[0] the sample where the reference changed [s].
    y : ndarray (N,)
        The output over the window [output unit].
    target : float
        The new reference [output unit].
    band : float
        Settling band around the reference, > 0 [output unit].
    tail : float
        Averaging window of the steady-state value [s].
    rise_limits : tuple of float
        Fractions of the steady-state change that start and end the rise [-].

    Raises
    ------
    ValueError
        Empty or mismatched arrays, a band or tail that is not > 0.
    """
    t, y = np.asarray(t, float).ravel(), np.asarray(y, float).ravel()
    if t.size == 0 or t.shape != y.shape:
        raise ValueError(f"t, y: one value per sample [s, output unit], got {t.size} and {y.size}")
    if not (band > 0 and math.isfinite(band)) or not tail > 0:
        raise ValueError(f"band [output unit] and tail [s] must be > 0, got {band}, {tail}")
    rel = t - t[0]
    last = y[rel >= rel[-1] - tail]
    y_ss = float(mean0(last)) if last.size else float("nan")  # np.mean's bits; none only where t is NaN
    z, z_ss = y - y[0], y_ss - y[0]
    outside = (abs(y - target) >= band).nonzero()[0]
    settled = 0 if outside.size == 0 else int(outside[-1]) + 1
    out: dict[str, float | None] = {
        "rise_time_s": None, "peak_time_s": None, "peak": None, "overshoot_pct": None, "undershoot_pct": None,
        "settling_time_s": float(rel[settled]) if settled < len(rel) else None,
        "steady_state_value": y_ss, "steady_state_error": abs(float(target) - y_ss),
    }
    if z_ss == 0 or not math.isfinite(z_ss):
        return out
    s = math.copysign(1.0, z_ss)
    lo, hi = _first(s * (z - rise_limits[0] * z_ss) >= 0), _first(s * (z - rise_limits[1] * z_ss) >= 0)
    if lo is not None and hi is not None:
        out["rise_time_s"] = float(rel[hi] - rel[lo])
    k = int(abs(z).argmax())
    out["peak_time_s"], out["peak"] = float(rel[k]), float(y[k])
    sz = s * z
    out["overshoot_pct"] = max(0.0, 100.0 * (float(sz.max()) - abs(z_ss)) / abs(z_ss))
    out["undershoot_pct"] = max(0.0, -100.0 * float(sz.min()) / abs(z_ss))
    return out


def step_windows(t: np.ndarray, r: np.ndarray, *, lead: float) -> list[tuple[int, int, int]]:
    """The steps of a run's references: (output index, first sample, end sample) of each.

    A step of output q starts at the sample where r_q changes and its window
    ends at the next change of any output, less the preview ``lead`` (the
    samples where a controller with preview already moves towards that change),
    as for :func:`rkctl.metrics.output_metrics`.

    Parameters
    ----------
    t : ndarray (N,)
        Sample times [s].
    r : ndarray (N, ny)
        References [output units].
    lead : float
        Preview lead K·Ts [s].
    """
    t, r = np.asarray(t, float), np.asarray(r, float)
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    changes = change_samples(r)
    out = []
    for q in range(r.shape[1]):
        for i in changes:
            if r[i, q] == r[i - 1, q]:
                continue
            nxt = next((j for j in changes if j > i), len(t))
            end_t = (t[nxt] if nxt < len(t) else t[-1] + dt) - lead
            end = int(t.searchsorted(end_t, "left"))
            if end > i:
                out.append((q, i, end))
    return out


def step_metrics(t: np.ndarray, r: np.ndarray, y: np.ndarray, names: Sequence[str], bands: Sequence[float], *,
                 lead: float, tail: float = 20.0) -> dict[str, dict[str, Any]]:
    """:func:`step_info` of every step of every output, and the worst of each per output.

    Per output: ``steps_info``, one entry per step of its reference
    (``t_step_s`` [s], ``from`` and ``to`` [output unit] and the keys of
    :func:`step_info`), and the worst (largest) ``rise_time_s``,
    ``peak_time_s`` and ``overshoot_pct`` over them (None when a step has
    none: it never rose).

    Parameters
    ----------
    t : ndarray (N,)
        Sample times [s].
    r, y : ndarray (N, ny)
        References and true outputs [output units].
    names : sequence of str
        Output names (the keys of the result).
    bands : sequence of float
        Settling band per output [output units].
    lead : float
        Preview lead K·Ts [s] (:func:`step_windows`).
    tail : float
        Averaging window of the steady-state value [s].
    """
    t, r, y = np.asarray(t, float), np.asarray(r, float), np.asarray(y, float)
    out: dict[str, dict[str, Any]] = {n: {"steps_info": []} for n in names}
    for q, i, end in step_windows(t, r, lead=lead):
        info = step_info(t[i:end], y[i:end, q], float(r[i, q]), float(bands[q]), tail=tail)
        out[names[q]]["steps_info"].append({"t_step_s": float(t[i]), "from": float(r[i - 1, q]), "to": float(r[i, q]), **info})
    for entry in out.values():
        for key in ("rise_time_s", "peak_time_s", "overshoot_pct"):
            vals = [s[key] for s in entry["steps_info"]]
            entry[key] = None if any(v is None for v in vals) else max(vals, default=0.0)
    return out
