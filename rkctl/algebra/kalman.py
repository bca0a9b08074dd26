"""The RK-EKF's algebra on scalars (eq. 20-21): covariance prediction, sequential Joseph update.

Written once on :class:`~rkctl.algebra.ops.Ops` scalars: :class:`rkctl.estimation.RKEKF`
traces it into straight-line Python, ``codegen/fused_trace.py`` into the fused C step.

The update (:func:`update_sequential`): for channel i with row h of H, b = P h, s = hᵀb + R_i, K = w·b/s, where
w ∈ {0, 1} accepts or rejects it. The Joseph form
(I − K hᵀ) P (I − K hᵀ)ᵀ + R_i K Kᵀ expands, using b = P h, to
P − K bᵀ − b Kᵀ + s K Kᵀ, computed on the upper triangle and mirrored:
exactly symmetric, and P unchanged when w = 0. The innovation accounts
for earlier channels: ν = m_i − m̂_i − h·(x − x⁻), m̂ = h(x⁻) (exact for linear h).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from rkctl.algebra.ops import Ops

__all__ = ["predict_covariance", "update_sequential"]

Scalar = Any


def predict_covariance(A_cm: Sequence[Scalar], P: Sequence[Scalar], Q: Sequence[Scalar], n: int) -> list[Scalar]:
    """P⁻ = A P Aᵀ + Q (eq. 20); A column-major, P and Q symmetric flat (n x n).

    Parameters
    ----------
    A_cm : sequence (n·n,)
        A = ∂F/∂x, column-major [state unit / state unit].
    P : sequence (n·n,)
        Covariance P[n−1], row-major flat [state unit²].
    Q : sequence (n·n,)
        Process noise covariance [state unit²].
    n : int
        Number of states.
    """
    # AP[i][j] = sum_k A[i][k] P[k][j]; A[i][k] = A_cm[k*n + i]
    AP = [0.0] * (n * n)
    for i in range(n):
        for j in range(n):
            s = A_cm[i] * P[j]
            for k in range(1, n):
                s = s + A_cm[k * n + i] * P[k * n + j]
            AP[i * n + j] = s
    out = [0.0] * (n * n)
    for i in range(n):
        for j in range(i, n):
            s = AP[i * n] * A_cm[j]
            for k in range(1, n):
                s = s + AP[i * n + k] * A_cm[k * n + j]
            s = s + Q[i * n + j]
            out[i * n + j] = s
            out[j * n + i] = s
    return out


def update_sequential(
    ops: Ops,
    x: Sequence[Scalar],
    P: Sequence[Scalar],
    m_pred: Sequence[Scalar],
    H_cm: Sequence[Scalar],
    m: Sequence[Scalar],
    mask: Sequence[Scalar],
    R: Sequence[float],
    lo: Sequence[float],
    hi: Sequence[float],
    gate2: float,
    n: int,
    nm: int,
) -> tuple[list[Scalar], list[Scalar], list[tuple[Scalar, Scalar, Scalar]]]:
    """EKF measurement update (eq. 21), one channel at a time, Joseph form.

    Parameters
    ----------
    ops : Ops
        Scalar back end (:data:`rkctl.algebra.ops.FLOAT`, the tracer, or CasADi SX).
    x : sequence (n,)
        Predicted state x⁻ [state units].
    P : sequence (n·n,)
        Predicted covariance, flat [state unit²].
    m_pred : sequence (nm,)
        Predicted measurement h(x⁻) [measurement units].
    H_cm : sequence (nm·n,)
        H = ∂h/∂x at x⁻, column-major [measurement unit / state unit].
    m : sequence (nm,)
        Measurements [measurement units]; non-finite entries are skipped.
    mask : sequence (nm,)
        1/0 per channel: 0 skips the channel (e.g. a known dropout).
    R : sequence (nm,)
        Measurement noise variances, > 0 [measurement unit²].
    lo, hi : sequence (nm,)
        Plausible range per channel; outside it the value is rejected [measurement units].
    gate2 : scalar
        Squared Mahalanobis gate; a channel with ν² > gate2·s is rejected [standard deviations²].
    n, nm : int
        Numbers of states and measurements.

    Returns
    -------
    x, P : updated state and covariance.
    flags : per channel (finite, in_range, in_gate), each 1/0 (or True/False).

    See the module docstring for the form of the update.
    """
    x = list(x)
    P = list(P)
    x_prior = list(x)
    flags = []
    for i in range(nm):
        h = [H_cm[j * nm + i] for j in range(n)]
        b = _times(P, h, n)
        s = R[i]
        for r in range(n):
            s = s + h[r] * b[r]
        finite = ops.is_finite(m[i])
        zi = ops.if_else(finite, m[i], m_pred[i])
        pred = m_pred[i]
        for r in range(n):
            pred = pred + h[r] * (x[r] - x_prior[r])
        nu = zi - pred
        in_range = (zi >= lo[i]) * (zi <= hi[i])
        in_gate = True if gate2 == math.inf else nu * nu <= gate2 * s
        w = mask[i] * finite * in_range * in_gate
        ws = w / s
        K = [ws * b[r] for r in range(n)]
        for r in range(n):
            x[r] = x[r] + K[r] * nu
        _joseph(P, K, b, s, n)
        flags.append((finite, in_range, in_gate))
    return x, P, flags


def _times(P: Sequence[Scalar], h: Sequence[Scalar], n: int) -> list[Scalar]:
    """b = P h, each row summed left to right."""
    b = []
    for r in range(n):
        s_ = P[r * n] * h[0]
        for c in range(1, n):
            s_ = s_ + P[r * n + c] * h[c]
        b.append(s_)
    return b


def _joseph(P: list[Scalar], K: Sequence[Scalar], b: Sequence[Scalar], s: Scalar, n: int) -> None:
    """P ← P − K bᵀ − b Kᵀ + s K Kᵀ in place (the Joseph form with b = P h), on the upper triangle, mirrored."""
    for r in range(n):
        for c in range(r, n):
            v = P[r * n + c] - K[r] * b[c] - b[r] * K[c] + s * K[r] * K[c]
            P[r * n + c] = v
            P[c * n + r] = v
