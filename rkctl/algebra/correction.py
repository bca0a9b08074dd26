"""Gauss-Newton correction term δu (paper eq. 37-42), shared by NARMA-L2 and GPC.

With u held over the horizon (eq. 18), the objective (37)

    F(u) = Σ_k Σ_q (r_q[n+k] − ŷ_q[n+k](u))² + Σ_r λ_r (u_r − u_r[n−1])²

is the squared norm of ê (eq. 42) with Jacobian Jm = [−∂Ŷ/∂u; diag(√λ)].
One Gauss-Newton step (eq. 39-41) is

    δu = −(JmᵀJm)⁻¹ Jmᵀ ê = (∂Ŷᵀ∂Ŷ + Λ)⁻¹ (∂Ŷᵀ(R − Ŷ) − Λ (u − u[n−1])),

where JmᵀJm is positive definite for λ > 0, so the solve never fails.
"""

from __future__ import annotations

from typing import Any, Sequence

from rkctl.algebra.linalg import at_b, normal_equations, spd_solve
from rkctl.algebra.ops import Ops

__all__ = ["gauss_newton_step", "objective", "clip"]

Scalar = Any


def gauss_newton_step(
    ops: Ops,
    pred: Sequence[Scalar],
    u: Sequence[Scalar],
    u_prev: Sequence[Scalar],
    r_preview: Sequence[Scalar],
    lam: Sequence[float],
    K: int,
    ny: int,
    nu: int,
) -> list[Scalar]:
    """δu of eq. (41) at u from a ``predict_K`` kernel output.

    Parameters
    ----------
    pred : sequence
        Flat ``predict_K`` output at (x̂[n], u, θ̂): Ŷ (K·ny, k-major) then
        ∂Ŷ/∂u (K·ny x nu, column-major).
    u, u_prev : sequence (nu,)
        Linearisation point and the previous input u[n−1] [input units].
    r_preview : sequence (K·ny,)
        r[n+1..n+K], k-major [output units].
    lam : sequence (nu,)
        Move penalties λ_r [(output unit / input unit)²].
    """
    rows = K * ny
    Y, dY = pred[:rows], pred[rows:]
    M = normal_equations(dY, rows, nu)
    g = at_b(dY, [r_preview[i] - Y[i] for i in range(rows)], rows, nu)
    for j in range(nu):
        M[j * nu + j] = M[j * nu + j] + lam[j]
        g[j] = g[j] - lam[j] * (u[j] - u_prev[j])
    du, _ = spd_solve(ops, M, g, nu, 1e-14)
    return du


def objective(pred: Sequence[float], u: Sequence[float], u_prev: Sequence[float], r_preview: Sequence[float], lam: Sequence[float], K: int, ny: int) -> float:
    """F(u) of eq. (37) from a ``predict_K`` output at u."""
    rows = K * ny
    f = 0.0
    for i in range(rows):
        e = r_preview[i] - pred[i]
        f += e * e
    for j in range(len(u)):
        d = u[j] - u_prev[j]
        f += lam[j] * d * d
    return f


def clip(ops: Ops, u: Sequence[Scalar], lo: Sequence[float], hi: Sequence[float]) -> list[Scalar]:
    """Clip each input to [lo, hi]."""
    return [ops.fmin(ops.fmax(u[j], lo[j]), hi[j]) for j in range(len(u))]
