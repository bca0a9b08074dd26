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
    w_x: Sequence[Scalar] | None = None,
    s_th: Sequence[Scalar] | None = None,
) -> tuple[list[Scalar], list[Scalar]]:
    """One step of eq. (29) on scalars, in the coordinates the scales make dimensionless; returns (θ̂ new, held flag per parameter).

    ``dF_dtheta_cm`` is ∂F/∂θ (n x nθ, column-major) at the point of
    ``x_pred``. With state scales s_x (``w_x`` = 1/s_x²) and parameter scales s_θ,
    ẽ = S_x⁻¹e and J̃0 = S_x⁻¹ J0 S_θ, the step is taken there and mapped back:

        Δθ = μ S_θ (J̃0ᵀJ̃0 + δI)⁻¹ (∂F̃/∂θ̃)ᵀ ẽ,   J̃0ᵀJ̃0 = S_θ J0ᵀ W J0 S_θ,  (∂F̃/∂θ̃)ᵀẽ = S_θ (∂F/∂θ)ᵀ W e,

    with W = diag(w_x) (J0 = −∂F/∂θ, so −J0ᵀe = (∂F/∂θ)ᵀe). μ, δ and
    ``hold_tol`` are then dimensionless. Scales of 1 (``None``: nothing
    multiplied) give the paper's eq. (29) on raw units to the last bit. Parameter j is held when
    (J̃0ᵀJ̃0)_jj < ``hold_tol``: its row and column are replaced by the identity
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
        Regularisation of J̃0ᵀJ̃0 [-] (raw units, (state unit / parameter unit)², when the scales are 1).
    hold_tol : scalar
        Hold threshold on (J̃0ᵀJ̃0)_jj [-] (raw units when the scales are 1).
    lo, hi : sequence (nθ,)
        Bounds of the estimate [parameter units].
    n, nth : int
        Numbers of states and parameters.
    w_x : sequence (n,), optional
        State weights 1/s_x² [1/state unit²] (None: 1).
    s_th : sequence (nθ,), optional
        Parameter scales s_θ [parameter units] (None: 1).
    """
    e = [x_hat[i] - x_pred[i] for i in range(n)]
    M = normal_equations(dF_dtheta_cm, n, nth, w_x)
    g = at_b(dF_dtheta_cm, e if w_x is None else [w_x[i] * e[i] for i in range(n)], n, nth)
    if s_th is not None:
        M = [(s_th[j] * s_th[k]) * M[j * nth + k] for j in range(nth) for k in range(nth)]
        g = [s_th[j] * g[j] for j in range(nth)]
    held = [M[j * nth + j] < hold_tol for j in range(nth)]
    for j in range(nth):
        keep = 1 - held[j]
        g[j] = keep * g[j]
        for k in range(nth):
            if k != j:
                M[j * nth + k] = keep * (1 - held[k]) * M[j * nth + k]
        M[j * nth + j] = ops.if_else(held[j], 1.0, M[j * nth + j] + delta)
    step, _ = spd_solve(ops, M, g, nth, 1e-14)
    if s_th is not None:
        step = [s_th[j] * step[j] for j in range(nth)]
    # A non-finite step (NaN/inf in e or ∂F/∂θ) leaves θ̂ where it is: clipping alone would let a
    # NaN through (Python's max/min return the NaN), and an inf would slam θ̂ onto a bound.
    out = [ops.if_else(ops.is_finite(step[j]), ops.fmin(ops.fmax(theta[j] + mu * step[j], lo[j]), hi[j]), theta[j]) for j in range(nth)]
    return out, held
