"""Offline estimation references in NumPy: an extended Kalman pass, its RTS smoother, the posterior Cramér–Rao bound.

These measure how far the RK-EKF is from the best estimate a record allows;
they are analysis, not the runtime estimator (which is
:mod:`rkctl.algebra.kalman`, traced into the Python objects and the C steps).

- :func:`kalman_pass`: the EKF's recursion on recorded inputs and
  measurements with the model's generated ``ekf_predict`` kernel (F, ∂F/∂x,
  h, ∂h/∂x): prediction P⁻ = A P Aᵀ + Q, then one channel at a time in the
  Joseph form, as the runtime does (with the runtime's settings it gives its
  x̂ to rounding). Keeps every prior, posterior, A and each channel's
  normalised innovation squared ν²/s.
- :func:`rts_smooth`: the Rauch–Tung–Striebel fixed-interval smoother on a
  pass: C_k = P_k Aᵀ_{k+1} (P⁻_{k+1})⁻¹, x^s_k = x_k + C_k (x^s_{k+1} − x⁻_{k+1}),
  P^s_k = P_k + C_k (P^s_{k+1} − P⁻_{k+1}) C_kᵀ. For a linear Gaussian model it
  is the batch least-squares (maximum a posteriori) estimate of the whole
  trajectory.
- :func:`pcrb`: the posterior Cramér–Rao bound of causal estimation by the
  information recursion J_k = (A_k J_{k−1}⁻¹ A_kᵀ + Q)⁻¹ + H_kᵀ R⁻¹ H_k
  (Tichavský et al. 1998, additive Gaussian noise, Jacobians evaluated along
  the true trajectory); its inverse bounds the covariance of any unbiased
  causal estimator. For a linear model it equals the Kalman filter's P.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

__all__ = ["KalmanPass", "kalman_pass", "rts_smooth", "pcrb"]


@dataclass
class KalmanPass:
    """A forward pass: posteriors, priors, the Jacobians used, each channel's ν²/s.

    Attributes
    ----------
    x, P : ndarray, (N, nx), (N, nx, nx)
        Posterior x̂[n], P[n] (sample 0: the initial estimate).
    x_pred, P_pred : ndarray, (N, nx), (N, nx, nx)
        Prior x⁻[n] = F(x̂[n−1], u[n−1], θ[n−1]) and P⁻[n] (sample 0: the initial estimate).
    A : ndarray, (N, nx, nx)
        ∂F/∂x at x̂[n−1] (sample 0: identity).
    nis : ndarray, (N, nm)
        ν²/s of each channel as processed (NaN where not used, and at sample 0).
    """

    x: np.ndarray
    P: np.ndarray
    x_pred: np.ndarray
    P_pred: np.ndarray
    A: np.ndarray
    nis: np.ndarray


def kalman_pass(predict: Any, m: np.ndarray, u: np.ndarray, theta: np.ndarray, x0: Sequence[float], P0: np.ndarray,
                Q: np.ndarray, R: Sequence[float], mask: np.ndarray | None = None) -> KalmanPass:
    """Extended Kalman filter over a record, sequential Joseph update (the runtime's form).

    Parameters
    ----------
    predict : callable
        ``predict(x, u, theta)`` returning ``x_next, A, m_next, H_next`` attributes
        (:meth:`rkctl.model.kernels.Kernels.ekf_predict`).
    m : ndarray, (N, nm)
        Measurements; sample 0 is not used (the initial estimate stands for it).
    u, theta : ndarray, (N, nu), (N, nθ)
        Input and parameter of each sample; sample n−1's predict sample n.
    x0, P0 : initial estimate and covariance.
    Q : ndarray, (nx, nx)
        Process noise covariance.
    R : sequence (nm,)
        Measurement noise variances (> 0).
    mask : ndarray of bool, (N, nm), optional
        Channels to use (default: every finite value).
    """
    m = np.asarray(m, float)
    N, nm = m.shape
    nx = len(x0)
    use = np.isfinite(m) if mask is None else (np.asarray(mask, bool) & np.isfinite(m))
    xs, Ps = np.empty((N, nx)), np.empty((N, nx, nx))
    xp, Pp, As = np.empty((N, nx)), np.empty((N, nx, nx)), np.empty((N, nx, nx))
    nis = np.full((N, nm), np.nan)
    x, P = np.array(x0, float), np.array(P0, float)
    xs[0], Ps[0], xp[0], Pp[0], As[0] = x, P, x, P, np.eye(nx)
    for n in range(1, N):
        e = predict(x, u[n - 1], theta[n - 1])
        x = np.array(e.x_next, float)
        P = e.A @ P @ e.A.T + Q
        xp[n], Pp[n], As[n] = x, P, e.A
        x_prior = x.copy()
        for i in range(nm):
            if not use[n, i]:
                continue
            h = e.H_next[i]
            b = P @ h
            s = h @ b + R[i]
            nu = m[n, i] - (e.m_next[i] + h @ (x - x_prior))
            K = b / s
            x = x + K * nu
            P = P - np.outer(K, b) - np.outer(b, K) + s * np.outer(K, K)
            nis[n, i] = nu * nu / s
        xs[n], Ps[n] = x, P
    return KalmanPass(xs, Ps, xp, Pp, As, nis)


def rts_smooth(f: KalmanPass) -> tuple[np.ndarray, np.ndarray]:
    """The RTS fixed-interval smoother on a forward pass: (x^s, P^s), shapes (N, nx), (N, nx, nx)."""
    N = len(f.x)
    x_s, P_s = f.x.copy(), f.P.copy()
    for k in range(N - 2, -1, -1):
        # C = P_k Aᵀ (P⁻)⁻¹, from the symmetric system P⁻ Cᵀ = A P_k
        C = np.linalg.solve(f.P_pred[k + 1], f.A[k + 1] @ f.P[k]).T
        x_s[k] = f.x[k] + C @ (x_s[k + 1] - f.x_pred[k + 1])
        P_s[k] = f.P[k] + C @ (P_s[k + 1] - f.P_pred[k + 1]) @ C.T
    return x_s, P_s


def pcrb(A: np.ndarray, H: np.ndarray, Q: np.ndarray, R: Sequence[float], P0: np.ndarray) -> np.ndarray:
    """Posterior Cramér–Rao bound of filtering, inv(J_k) per sample, shape (N, nx, nx).

    J_0 = P0⁻¹ (sample 0's information is the prior, as in :func:`kalman_pass`);
    J_k = (A_k J_{k−1}⁻¹ A_kᵀ + Q)⁻¹ + H_kᵀ R⁻¹ H_k.

    Parameters
    ----------
    A : ndarray, (N, nx, nx)
        ∂F/∂x from sample k−1 to k along the true trajectory (A[0] unused).
    H : ndarray, (N, nm, nx)
        ∂h/∂x at the true state of each sample (H[0] unused).
    Q : ndarray, (nx, nx)
        Process noise covariance (zero for a plant without process noise; then A must be invertible).
    R : sequence (nm,)
        Measurement noise variances (> 0).
    P0 : ndarray, (nx, nx)
        Prior covariance of the initial state.
    """
    Rinv = np.diag(1.0 / np.asarray(R, float))
    N = len(A)
    out = np.empty_like(np.asarray(A, float))
    out[0] = P0
    J = np.linalg.inv(P0)
    no_q = not np.any(Q)
    for k in range(1, N):
        if no_q:  # the prior's information A⁻ᵀ J A⁻¹: the covariance may fall below what inv() resolves, the information does not
            Ai = np.linalg.inv(A[k])
            J = Ai.T @ J @ Ai + H[k].T @ Rinv @ H[k]
        else:
            J = np.linalg.inv(A[k] @ out[k - 1] @ A[k].T + Q) + H[k].T @ Rinv @ H[k]
        out[k] = np.linalg.inv(J)
    return out
