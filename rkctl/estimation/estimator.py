"""RK parameter estimator (paper eq. 29-33).

After the EKF update, the one-step model error e = x̂[n] − F(x̂[n−1], u[n−1], θ̂)
(eq. 31) drives a regularised Gauss-Newton step on θ with J0 = −∂F/∂θ (eq. 30),
both taken from the EKF's prediction call (no extra kernel call):

    θ̂ ← clip(θ̂ − μ (J0ᵀJ0 + δI)⁻¹ J0ᵀ e, θmin, θmax)        (eq. 29)

A parameter whose column of J0 is nearly zero (unobservable, e.g. az13 when
h1 ≈ h3) is held instead of being pushed by noise through a tiny denominator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from rkctl.settings import TUNING_DEFAULTS
from rkctl.model.kernels import Kernels
from rkctl.algebra.linalg import at_b, normal_equations, spd_solve
from rkctl.algebra.ops import Ops
from rkctl.algebra.trace import Tracer, compile_traced
from rkctl.model.checks import as_vector

__all__ = ["RKEstimator", "EstimatorUpdate", "estimator_update"]

Scalar = Any


def estimator_update(
    ops: Ops,
    theta: Sequence[Scalar],
    x_hat: Sequence[Scalar],
    x_pred: Sequence[Scalar],
    dF_dtheta_cm: Sequence[Scalar],
    mu: float,
    delta: float,
    hold_tol: float,
    lo: Sequence[float],
    hi: Sequence[float],
    n: int,
    nth: int,
) -> tuple[list[Scalar], list[Scalar]]:
    """One step of eq. (29) on scalars; returns (θ̂ new, held flag per parameter).

    ``dF_dtheta_cm`` is ∂F/∂θ (n x nθ, column-major) at the point of
    ``x_pred``. With J0 = −∂F/∂θ, −J0ᵀe = (∂F/∂θ)ᵀe, so the step is
    Δθ = μ (J0ᵀJ0 + δI)⁻¹ (∂F/∂θ)ᵀ e. Parameter j is held when
    (J0ᵀJ0)_jj < ``hold_tol``: its row and column are replaced by the identity
    and its right-hand side by 0, so Δθ_j = 0 exactly. A non-finite Δθ_j (NaN or
    inf in the inputs) leaves θ̂_j unchanged, so θ̂ is always finite and within bounds.
    """
    e = [x_hat[i] - x_pred[i] for i in range(n)]
    M = normal_equations(dF_dtheta_cm, n, nth)
    g = at_b(dF_dtheta_cm, e, n, nth)
    held = [M[j * nth + j] < hold_tol for j in range(nth)]
    for j in range(nth):
        keep = 1 - held[j]
        g[j] = keep * g[j]
        for k in range(nth):
            if k != j:
                M[j * nth + k] = keep * (1 - held[k]) * M[j * nth + k]
        M[j * nth + j] = ops.if_else(held[j], 1.0, M[j * nth + j] + delta)
    step, _ = spd_solve(ops, M, g, nth, 1e-14)
    # A non-finite step (NaN/inf in e or ∂F/∂θ) leaves θ̂ where it is: clipping alone would let a
    # NaN through (Python's max/min return the NaN), and an inf would slam θ̂ onto a bound.
    out = [ops.if_else(ops.is_finite(step[j]), ops.fmin(ops.fmax(theta[j] + mu * step[j], lo[j]), hi[j]), theta[j]) for j in range(nth)]
    return out, held


@dataclass(frozen=True)
class EstimatorUpdate:
    """Diagnostics of the last :meth:`RKEstimator.update`."""

    held: tuple[bool, ...]  #: parameter held (unobservable this sample)
    at_bound: tuple[bool, ...]  #: θ̂ clipped to a bound


class RKEstimator:
    """Online estimate of the uncertain parameters θ (eq. 29-33).

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels; θ is the set chosen at generation time.
    theta0 : float or array_like (nθ,)
        Initial estimate, in each parameter's unit (SPEC: az13 = 0.52).
    mu : float
        Step size in (0, 1] (dimensionless; SPEC 0.5).
    delta : float
        Regularisation of J0ᵀJ0 [(state unit / θ unit)²], >= 0 (SPEC 1e-7).
    bounds : (lo, hi), optional
        θ bounds, each scalar or (nθ,); default: the parameters' declared
        ranges (TTS az13: [0.05, 1.5]).
    hold_tol : float
        Hold a parameter while (J0ᵀJ0)_jj < hold_tol [(state unit / θ unit)²]
        (default 1e-9; at the TTS-A operating point it is ~6e-5).

    Attributes
    ----------
    theta : list of float
        Current estimate θ̂.
    last : EstimatorUpdate or None
    """

    def __init__(
        self,
        kernels: Kernels,
        *,
        theta0: object,
        mu: float = TUNING_DEFAULTS["mu"],
        delta: float = TUNING_DEFAULTS["delta"],
        bounds: tuple[object, object] | None = None,
        hold_tol: float = TUNING_DEFAULTS["hold_tol"],
    ):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        self.kernels = kernels
        nth = kernels.ntheta
        info = kernels.theta_info
        if bounds is None:
            lo = [p.lo for p in info]
            hi = [p.hi for p in info]
        else:
            if not isinstance(bounds, (tuple, list)) or len(bounds) != 2:
                raise ValueError("bounds: expected (lo, hi)")
            lo = as_vector(bounds[0], nth, "bounds[0] (theta lower bound)", info, allow_nonfinite=True)
            hi = as_vector(bounds[1], nth, "bounds[1] (theta upper bound)", info, allow_nonfinite=True)
        for j, p in enumerate(info):
            if math.isnan(lo[j]) or math.isnan(hi[j]) or lo[j] > hi[j]:
                raise ValueError(f"bounds: for {p.name} lo={lo[j]} must be <= hi={hi[j]} [{p.unit}]")
        self._lo, self._hi = lo, hi
        th = as_vector(theta0, nth, "theta0", info)
        for j, p in enumerate(info):
            if not lo[j] <= th[j] <= hi[j]:
                raise ValueError(f"theta0: {p.name} = {th[j]} [{p.unit}] lies outside its bounds [{lo[j]}, {hi[j]}]")
        if isinstance(mu, bool) or not (isinstance(mu, (int, float)) and 0 < mu <= 1):
            raise ValueError(f"mu: step size must be in (0, 1] [-], got {mu!r}")
        if not (isinstance(delta, (int, float)) and math.isfinite(delta) and delta >= 0):
            raise ValueError(f"delta: regularisation must be finite and >= 0 [(state unit/theta unit)^2], got {delta!r}")
        if not (isinstance(hold_tol, (int, float)) and math.isfinite(hold_tol) and hold_tol >= 0):
            raise ValueError(f"hold_tol: must be finite and >= 0 [(state unit/theta unit)^2], got {hold_tol!r}")
        self.theta: list[float] = th
        self.mu, self.delta, self.hold_tol = float(mu), float(delta), float(hold_tol)
        self._held: list[float] | None = None
        n, nth = kernels.nx, nth
        consts = (self.mu, self.delta, self.hold_tol, self._lo, self._hi)

        def build(tr: Tracer, theta: list, x_hat: list, x_pred: list, dth: list) -> list:
            new, held = estimator_update(tr.ops, theta, x_hat, x_pred, dth, *consts, n, nth)
            return [*new, *held]

        self._update_fn = compile_traced(build, [nth, n, n, n * nth], name=f"{kernels.model}_estimator_update")

    def update(self, x_hat: Sequence[float], x_pred: Sequence[float], dtheta: Sequence[float]) -> list[float]:
        """θ̂[n] from the EKF estimate and its prediction (eq. 29-31).

        Parameters
        ----------
        x_hat : sequence (nx,)
            x̂[n] after the EKF update [state units].
        x_pred : sequence (nx,)
            F(x̂[n−1], u[n−1], θ̂) from the same sample's prediction.
        dtheta : sequence (nx·nθ,)
            ∂F/∂θ at that point, column-major (``Prediction.dtheta``).
        """
        nth = self.kernels.ntheta
        out = self._update_fn(*self.theta, *x_hat, *x_pred, *dtheta)
        new, held = out[:nth], out[nth:]
        self.theta = new
        self._held = held
        return new

    @property
    def last(self) -> EstimatorUpdate | None:
        """Diagnostics of the last update (built on access, off the hot path)."""
        if self._held is None:
            return None
        return EstimatorUpdate(tuple(bool(h) for h in self._held), tuple(v <= lo or v >= hi for v, lo, hi in zip(self.theta, self._lo, self._hi)))
