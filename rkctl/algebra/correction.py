"""Gauss-Newton correction term δu (paper eq. 37-42), shared by NARMA-L2 and GPC.

With u held over the horizon (eq. 18), the objective (37), with output weights
w_q = 1/s_q² (s_q the output scale; the paper's objective has w = 1),

    F(u) = Σ_k Σ_q w_q (r_q[n+k] − ŷ_q[n+k](u))² + Σ_r λ_r (u_r − u_r[n−1])²

is the squared norm of ê (eq. 42) with Jacobian Jm = [−W^½ ∂Ŷ/∂u; diag(√λ)].
One Gauss-Newton step (eq. 39-41) is

    δu = −(JmᵀJm)⁻¹ Jmᵀ ê = (∂ŶᵀW∂Ŷ + Λ)⁻¹ (∂ŶᵀW(R − Ŷ) − Λ (u − u[n−1])),

where JmᵀJm is positive definite for λ > 0, so the solve never fails. An
optional rate limit |u − u[n−1]| <= Δu_max is applied with the bounds, after
each step (:func:`corrected_input`).
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

from rkctl.algebra.linalg import at_b, normal_equations, spd_solve
from rkctl.algebra.ops import Ops

__all__ = ["gauss_newton_step", "objective", "clip", "corrected_input", "safe_command"]

Scalar = Any
KernelFn = Callable[..., Sequence[Scalar]]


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
    w_y: Sequence[Scalar] | None = None,
) -> list[Scalar]:
    """δu of eq. (41) at u from a ``predict_K`` kernel output.

    Parameters
    ----------
    ops : Ops
        Scalar back end (:data:`rkctl.algebra.ops.FLOAT`, the tracer, or CasADi SX).
    pred : sequence
        Flat ``predict_K`` output at (x̂[n], u, θ̂): Ŷ (K·ny, k-major) then
        ∂Ŷ/∂u (K·ny x nu, column-major) [output units, output unit / input unit].
    u, u_prev : sequence (nu,)
        Linearisation point and the previous input u[n−1] [input units].
    r_preview : sequence (K·ny,)
        r[n+1..n+K], k-major [output units].
    lam : sequence (nu,)
        Move penalties λ_r [(output unit / input unit)²; with weights: (1 / input unit)²].
    K, ny, nu : int
        Horizon [samples] and sizes.
    w_y : sequence (ny,), optional
        Output weights w_q = 1/s_q² [1/output unit²] (None: all 1, the paper's objective).
    """
    rows = K * ny
    Y, dY = pred[:rows], pred[rows:]
    e = [r_preview[i] - Y[i] for i in range(rows)]
    if w_y is None:
        M = normal_equations(dY, rows, nu)
        g = at_b(dY, e, rows, nu)
    else:
        w = [w_y[i % ny] for i in range(rows)]  # rows are k-major: r[n+k], output q = i mod ny
        M = normal_equations(dY, rows, nu, w)
        g = at_b(dY, [w[i] * e[i] for i in range(rows)], rows, nu)
    for j in range(nu):
        M[j * nu + j] = M[j * nu + j] + lam[j]
        g[j] = g[j] - lam[j] * (u[j] - u_prev[j])
    du, _ = spd_solve(ops, M, g, nu, 1e-14)
    return du


def objective(pred: Sequence[float], u: Sequence[float], u_prev: Sequence[float], r_preview: Sequence[float], lam: Sequence[float], K: int, ny: int,
              w_y: Sequence[float] | None = None) -> float:
    """F(u) of eq. (37) from a ``predict_K`` output at u (output weights ``w_y``: None for all 1).

    Parameters
    ----------
    pred : sequence
        Flat ``predict_K`` output at u (Ŷ first, k-major) [output units].
    u, u_prev : sequence (nu,)
        The input and u[n−1] [input units].
    r_preview : sequence (K·ny,)
        r[n+1..n+K], k-major [output units].
    lam : sequence (nu,)
        Move penalties λ_r [(output unit / input unit)²].
    K, ny : int
        Horizon [samples] and number of outputs.
    w_y : sequence (ny,), optional
        Output weights [1/output unit²].
    """
    rows = K * ny
    f = 0.0
    for i in range(rows):
        e = r_preview[i] - pred[i]
        f += e * e if w_y is None else w_y[i % ny] * e * e
    for j in range(len(u)):
        d = u[j] - u_prev[j]
        f += lam[j] * d * d
    return f


def clip(ops: Ops, u: Sequence[Scalar], lo: Sequence[float], hi: Sequence[float]) -> list[Scalar]:
    """Clip each input to [lo, hi].

    Parameters
    ----------
    ops : Ops
        Scalar back end (:data:`rkctl.algebra.ops.FLOAT`, the tracer, or CasADi SX).
    u : sequence (nu,)
        Inputs [input units].
    lo, hi : sequence (nu,)
        Bounds [input units].
    """
    return [ops.fmin(ops.fmax(u[j], lo[j]), hi[j]) for j in range(len(u))]


def corrected_input(
    ops: Ops,
    predict_K: KernelFn,
    x_hat: Sequence[Scalar],
    theta: Sequence[Scalar],
    u_start: Sequence[Scalar],
    u_prev: Sequence[Scalar],
    r_preview: Sequence[Scalar],
    lam: Sequence[float],
    K: int,
    iterations: int,
    lo: Sequence[float],
    hi: Sequence[float],
    ny: int,
    nu: int,
    w_y: Sequence[Scalar] | None = None,
    du_max: Sequence[Scalar] | None = None,
) -> tuple[list[Scalar], list[Scalar]]:
    """Gauss-Newton iterations from ``u_start``; returns (u[n], Σδu).

    Each iteration linearises at the current u, takes the step of eq. (41)
    and clips to the bounds; the first is exactly u[n] = clip(u_start + δu).
    With ``du_max`` [input units] the bounds are narrowed to
    [max(lo, u[n−1] − Δu_max), min(hi, u[n−1] + Δu_max)] (inf: no limit, the same bits).

    Parameters
    ----------
    ops : Ops
        Scalar back end (:data:`rkctl.algebra.ops.FLOAT`, the tracer, or CasADi SX).
    predict_K : callable
        The ``predict_K`` kernel: (x, u, θ) -> flat Ŷ and ∂Ŷ/∂u.
    x_hat : sequence (nx,)
        State estimate x̂[n] [state units].
    theta : sequence (nθ,)
        Parameter estimate θ̂[n] [parameter units].
    u_start : sequence (nu,)
        Where the iterations start (NARMA-L2's u*, or u[n−1]) [input units].
    u_prev : sequence (nu,)
        u[n−1] [input units].
    r_preview : sequence (K·ny,)
        r[n+1..n+K], k-major [output units].
    lam : sequence (nu,)
        Move penalties [(output unit / input unit)²].
    K, iterations, ny, nu : int
        Horizon [samples], Gauss-Newton iterations and sizes.
    lo, hi : sequence (nu,)
        Input bounds [input units].
    w_y : sequence (ny,), optional
        Output weights [1/output unit²] (None: all 1).
    du_max : sequence (nu,), optional
        Rate limits [input units per sample] (None: none).
    """
    if du_max is not None:
        lo = [ops.fmax(lo[j], u_prev[j] - du_max[j]) for j in range(nu)]
        hi = [ops.fmin(hi[j], u_prev[j] + du_max[j]) for j in range(nu)]
    u = list(u_start)
    total = [0.0] * nu
    for _ in range(iterations):
        pred = predict_K(*x_hat, *u, *theta)
        du = gauss_newton_step(ops, pred, u, u_prev, r_preview, lam, K, ny, nu, w_y)
        total = [total[j] + du[j] for j in range(nu)]
        u = clip(ops, [u[j] + du[j] for j in range(nu)], lo, hi)
    return u, total


def safe_command(ops: Ops, u: Sequence[Scalar], u_prev: Sequence[Scalar], lo: Sequence[float], hi: Sequence[float]) -> tuple[list[Scalar], Scalar]:
    """Replace non-finite entries by the (clipped) previous command; returns (u, all_finite).

    Parameters
    ----------
    ops : Ops
        Scalar back end (:data:`rkctl.algebra.ops.FLOAT`, the tracer, or CasADi SX).
    u : sequence (nu,)
        The computed command [input units].
    u_prev : sequence (nu,)
        u[n−1], the fallback [input units].
    lo, hi : sequence (nu,)
        Input bounds [input units].
    """
    out, ok = [], True
    for j in range(len(u)):
        fin = ops.is_finite(u[j])
        ok = ok * fin
        out.append(ops.if_else(fin, u[j], ops.fmin(ops.fmax(u_prev[j], lo[j]), hi[j])))
    return out, ok
