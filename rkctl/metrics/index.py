"""The index J of eq. (45) and its scales, for any plant."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

__all__ = ["IndexScales", "index_scales", "performance_index"]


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
    theta_range : tuple of float or None, (nθ,)
        eq45: the scale of a parameter whose true value is 0, its declared range [parameter units]; None otherwise.
    """

    kind: str
    u: tuple[float, ...]
    y: tuple[float, ...] | None = None
    theta: tuple[float, ...] | None = None
    theta_range: tuple[float, ...] | None = None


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
    + Σ_j ((θ_j − θ̂_j)/θ_j)² ], with y the *true* plant outputs (docs/assumptions.md); a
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
