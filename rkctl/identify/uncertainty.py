"""How well the data determine the estimates: Fisher matrix, intervals, correlations, identifiability.

At the estimate, J = ∂r/∂(x0 of every experiment, θ) is the Jacobian of the
weighted residuals r = w ∘ (m − ĥ) of the free simulation (single shooting,
the nodes of a converged multiple-shooting fit lie on it). The Gauss-Newton
Fisher matrix is JᵀJ and the covariance of the estimates

    C = s² (JᵀJ)⁻¹,   s² = Σ r² / (n_obs − n_unknowns),

the inverse with the initial states as nuisance parameters (its θ block is
the inverse of the Schur complement). The factor s² (the reduced χ²) makes
the intervals hold when the declared noise R is off by a common factor; it
is reported, and s² far from 1 says R was not the noise of the data.

Identifiability comes from the singular values of J with its columns scaled
to relative changes (θ_i, and each state's range): a direction whose singular
value is below ``1e-7·σ_max`` is not determined at all by these data
(parameters that enter only as a product, a parameter with no effect); one
whose relative standard error s/σ_k exceeds 1 is determined worse than ±100 %.
Such parameters get no interval: the report names the combination instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from rkctl.identify.fit import FitResult

__all__ = ["Z95", "Identifiability", "GaussNewton", "gauss_newton", "identifiability", "parameter_scales"]

#: Two-sided 95 % quantile of the standard normal distribution.
Z95 = 1.959963984540054
#: Singular values below this fraction of the largest are structurally zero.
RANK_TOL = 1e-7


@dataclass(frozen=True)
class GaussNewton:
    """The Gauss-Newton uncertainty of the estimated parameters.

    Attributes
    ----------
    names : tuple of str
        Estimated parameters.
    theta : ndarray (p,)
        Estimates [parameter units].
    cov : ndarray (p, p)
        Covariance s²·[(JᵀJ)⁻¹]_θθ [parameter unit products]; NaN where not identifiable.
    s2 : float
        Reduced χ² of the fit [-].
    dof : int
        Degrees of freedom n_obs − n_unknowns.
    """

    names: tuple[str, ...]
    theta: np.ndarray
    cov: np.ndarray
    s2: float
    dof: int

    @property
    def se(self) -> np.ndarray:
        """Standard errors [parameter units]."""
        return np.sqrt(np.diag(self.cov))

    @property
    def interval(self) -> np.ndarray:
        """95 % intervals θ ± 1.96·se, shape (p, 2) [parameter units]."""
        return np.column_stack([self.theta - Z95 * self.se, self.theta + Z95 * self.se])

    @property
    def corr(self) -> np.ndarray:
        """Correlation matrix of the estimates (p, p) [-]."""
        se = self.se
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.cov / np.outer(se, se)


@dataclass(frozen=True)
class Identifiability:
    """What the data can and cannot determine.

    Attributes
    ----------
    rank : int
        Numerical rank of the scaled Jacobian (of ``n`` unknowns: initial states and parameters).
    n : int
        Number of unknowns.
    singular_values : ndarray
        Of the column-scaled Jacobian, largest first [-].
    directions : tuple of dict
        Each weak direction: ``{"singular_value", "relative_se", "structural", "combination"}``,
        ``combination`` the parameter names with their weights in it (largest first).
    unidentifiable : tuple of str
        Parameters that take part in a structurally undetermined direction.
    poorly_determined : tuple of str
        Parameters whose relative standard error along a weak direction exceeds 1.
    """

    rank: int
    n: int
    singular_values: np.ndarray
    directions: tuple[dict, ...]
    unidentifiable: tuple[str, ...]
    poorly_determined: tuple[str, ...]


def parameter_scales(result: FitResult) -> np.ndarray:
    """Column scales of the Jacobian: per experiment each state's range (else 1), then |θ| (else the parameter's scale)."""
    xs = []
    for s in result.model.plant.states:
        span = s.hi - s.lo
        xs.append(span if np.isfinite(span) and span > 0 else 1.0)
    th = np.where(np.abs(result.theta) > 0, np.abs(result.theta), result.model.scale)
    return np.concatenate([np.tile(xs, len(result.experiments)), th])


def gauss_newton(result: FitResult) -> GaussNewton:
    """The Gauss-Newton covariance of the parameters (initial states as nuisance).

    Parameters
    ----------
    result : FitResult
        A fit.
    """
    J = result.jacobian
    n = J.shape[1]
    dof = max(result.n_obs - n, 1)
    s2 = 2.0 * result.cost / dof
    scale = parameter_scales(result)
    Js = J * scale
    U, sv, Vt = np.linalg.svd(Js, full_matrices=False)
    keep = sv > RANK_TOL * sv[0]
    inv = (Vt[keep].T / sv[keep] ** 2) @ Vt[keep]
    C = s2 * inv * np.outer(scale, scale)
    p = result.model.p
    Ct = C[n - p:, n - p:]
    bad = _undetermined(Vt[~keep], n - p, p)
    Ct[bad, :] = np.nan
    Ct[:, bad] = np.nan
    return GaussNewton(result.model.estimate, result.theta.copy(), Ct, float(s2), int(dof))


def _undetermined(null: np.ndarray, off: int, p: int, tol: float = 1e-3) -> list[int]:
    """Parameters with a weight in a structurally undetermined direction."""
    if null.size == 0:
        return []
    w = np.abs(null[:, off:off + p])
    return [i for i in range(p) if np.any(w[:, i] > tol)]


def identifiability(result: FitResult, weak: float = 1.0) -> Identifiability:
    """Rank and weak directions of the scaled Jacobian.

    Parameters
    ----------
    result : FitResult
        A fit.
    weak : float
        A direction is reported when its relative standard error s/σ_k exceeds this [-].
    """
    J = result.jacobian
    n, p = J.shape[1], result.model.p
    dof = max(result.n_obs - n, 1)
    s = np.sqrt(2.0 * result.cost / dof)
    Js = J * parameter_scales(result)
    _, sv, Vt = np.linalg.svd(Js, full_matrices=False)
    structural = sv <= RANK_TOL * sv[0]
    with np.errstate(divide="ignore"):
        rel = np.where(sv > 0, s / sv, np.inf)
    names = result.model.estimate
    dirs, unid, poor = [], set(), set()
    for k in np.argsort(sv):
        if not (structural[k] or rel[k] > weak):
            continue
        v = Vt[k, n - p:]
        if np.linalg.norm(v) < 0.1 * np.linalg.norm(Vt[k]):  # a weak direction of the initial states only
            continue
        order = np.argsort(-np.abs(v))
        comb = [(names[i], float(v[i])) for i in order if abs(v[i]) > 0.1 * np.max(np.abs(v))]
        dirs.append({"singular_value": float(sv[k]), "relative_se": float(rel[k]), "structural": bool(structural[k]),
                     "combination": comb})
        (unid if structural[k] else poor).update(nm for nm, _ in comb)
    return Identifiability(int((~structural).sum()), n, sv, tuple(dirs), tuple(sorted(unid, key=names.index)),
                           tuple(sorted(poor - unid, key=names.index)))


def correlated_pairs(corr: np.ndarray, names: Sequence[str], limit: float = 0.9) -> list[tuple[str, str, float]]:
    """Pairs of parameters whose estimates correlate beyond ``limit`` in magnitude, strongest first."""
    out = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            c = corr[i, j]
            if np.isfinite(c) and abs(c) > limit:
                out.append((names[i], names[j], float(c)))
    return sorted(out, key=lambda t: -abs(t[2]))
