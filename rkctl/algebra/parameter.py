"""The RK parameter estimator's algebra on scalars (eq. 29-33).

Written once on :class:`~rkctl.algebra.ops.Ops` scalars: :class:`rkctl.estimation.RKEstimator`
traces it into straight-line Python, ``codegen/fused_trace.py`` into the fused C step.
"""

from __future__ import annotations

from typing import Any, Sequence

from rkctl.algebra.linalg import at_b, normal_equations, spd_solve
from rkctl.algebra.ops import Ops

__all__ = ["estimator_update"]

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

    Parameters
    ----------
    ops : Ops
        Scalar back end (:data:`rkctl.algebra.ops.FLOAT`, the tracer, or CasADi SX).
    theta : sequence (nθ,)
        θ̂[n−1] [parameter units].
    x_hat : sequence (n,)
        EKF estimate x̂[n] [state units].
    x_pred : sequence (n,)
        Prediction F(x̂[n−1], u[n−1], θ̂) [state units].
    dF_dtheta_cm : sequence (n·nθ,)
        ∂F/∂θ, column-major [state unit / parameter unit].
    mu : scalar
        Step size (0, 1] [-].
    delta : scalar
        Regularisation of J0ᵀJ0 [(state unit / parameter unit)²].
    hold_tol : scalar
        Hold threshold on (J0ᵀJ0)_jj [(state unit / parameter unit)²].
    lo, hi : sequence (nθ,)
        Bounds of the estimate [parameter units].
    n, nth : int
        Numbers of states and parameters.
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
