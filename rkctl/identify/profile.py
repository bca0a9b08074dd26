"""Profile-likelihood intervals: what the data allow for one parameter when all others adapt.

For parameter i, the profile cost f_i(t) is the fit's cost with θ_i held at t
and every other unknown (the other parameters and the initial states)
re-fitted. The 95 % interval is where the signed root

    ρ(t) = sign(t − θ̂_i) · √(2 (f_i(t) − f̂) / s²)

lies within ±1.96 (the likelihood-ratio test of one parameter, χ²₁ at 95 %,
with the fit's reduced χ² s² as the noise scale, as for the Gauss-Newton
intervals). Where the model is linear in θ near the estimate, ρ is linear in
t and the interval is the Gauss-Newton one; where it is not (wide intervals,
a parameter near zero, strong curvature), the profile interval is asymmetric
and keeps its coverage where the Gauss-Newton one does not.

Each end is found by the secant method on ρ, started at the Gauss-Newton end;
every profile fit is warm-started at the nodes and parameters of the nearest
fit already done. An end that would pass a declared bound stops there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rkctl.identify.fit import FitOptions, FitResult, fit
from rkctl.identify.uncertainty import Z95, GaussNewton

__all__ = ["ProfileIntervals", "profile_intervals"]


@dataclass(frozen=True)
class ProfileIntervals:
    """Profile-likelihood 95 % intervals.

    Attributes
    ----------
    interval : ndarray (p, 2)
        Lower and upper ends [parameter units]; NaN where no profile was computed.
    at_bound : ndarray (p, 2) of bool
        The end is a declared bound (the data allow more).
    fits : int
        Profile fits run.
    better : bool
        A profile fit found a lower cost than the estimate (the fit had stopped in a local minimum).
    """

    interval: np.ndarray
    at_bound: np.ndarray
    fits: int
    better: bool


def _profile_fit(result: FitResult, i: int, t: float, warm: FitResult, options: FitOptions) -> FitResult:
    """The fit with θ_i = t, started where the Gauss-Newton covariance predicts the others go (from ``warm``)."""
    m = result.model
    n = result.jacobian.shape[1]
    k = n - m.p + i
    JtJ = result.jacobian.T @ result.jacobian
    try:
        col = np.linalg.solve(JtJ, np.eye(n)[:, k])
        shift = col / col[k] * (t - float(warm.theta[i]))
    except np.linalg.LinAlgError:
        shift = np.zeros(n)
        shift[k] = t - float(warm.theta[i])
    lo = np.array([m.plant.parameter(nm).lo for nm in m.estimate])
    hi = np.array([m.plant.parameter(nm).hi for nm in m.estimate])
    theta0 = np.clip(warm.theta + shift[n - m.p:], lo, hi)
    theta0[i] = t
    x0 = warm.x0 + shift[: n - m.p].reshape(warm.x0.shape)
    return fit(m, result.experiments, result.sigma, theta0, fixed={m.estimate[i]: t}, x0=x0, init="simulation", options=options)


def _end(result: FitResult, gn: GaussNewton, i: int, side: int, options: FitOptions, tol: float) -> tuple[float, bool, int, bool]:
    """One end of parameter i's interval: (value, at a bound, fits run, found a better cost)."""
    q = result.model.plant.parameter(result.model.estimate[i])
    bound = q.hi if side > 0 else q.lo
    th, se, s2, f0 = float(result.theta[i]), float(gn.se[i]), gn.s2, result.cost
    target = side * Z95
    pts = [(th, 0.0)]
    warm = result
    t = th + side * Z95 * se
    fits, better = 0, False
    for _ in range(8):
        t = min(t, bound) if side > 0 else max(t, bound)
        res = _profile_fit(result, i, t, warm, options)
        fits += 1
        d = 2.0 * (res.cost - f0) / s2
        better |= d < -1e-6
        rho = side * np.sqrt(max(d, 0.0))
        pts.append((t, rho))
        warm = res if res.converged else warm
        if abs(rho - target) < tol:
            return t, False, fits, better
        if t == bound and abs(rho) < abs(target):
            return t, True, fits, better
        (t1, r1), (t2, r2) = pts[-2], pts[-1]
        slope = (r2 - r1) / (t2 - t1) if t2 != t1 else 0.0
        if slope <= 0 or not np.isfinite(slope):  # ρ rises with t on both sides; flat or turned: step out further
            t = t2 + side * Z95 * se
            continue
        t = t2 + (target - r2) / slope
    return (min(t, bound) if side > 0 else max(t, bound)), False, fits, better


def profile_intervals(result: FitResult, gn: GaussNewton, *, options: FitOptions = FitOptions(), tol: float = 0.05) -> ProfileIntervals:
    """Both ends of the 95 % profile-likelihood interval of every identifiable parameter.

    Parameters
    ----------
    result : FitResult
        The converged fit.
    gn : GaussNewton
        Its Gauss-Newton uncertainty (the start of each search, and s²).
    options : FitOptions
        Stopping rules of the profile fits.
    tol : float
        Accepted error of ρ at an end [-] (0.05: the end within ~2.5 % of the interval's half width).
    """
    p = result.model.p
    out = np.full((p, 2), np.nan)
    at = np.zeros((p, 2), bool)
    fits, better = 0, False
    for i in range(p):
        if not np.isfinite(gn.se[i]) or gn.se[i] <= 0:
            continue
        for k, side in enumerate((-1, 1)):
            v, b, n, bt = _end(result, gn, i, side, options, tol)
            out[i, k], at[i, k] = v, b
            fits += n
            better |= bt
    return ProfileIntervals(out, at, fits, better)
