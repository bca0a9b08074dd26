"""The offline estimation references (rkctl.analysis.smoother) against independent forms."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from rkctl.analysis.smoother import kalman_pass, pcrb, rts_smooth
from rkctl.runner import RunConfig, run_closed_loop

A = np.array([[0.95, 0.1], [0.0, 0.9]])
B = np.array([0.0, 0.05])
H = np.array([[1.0, 0.0]])
Q = np.array([[1e-3, 2e-4], [2e-4, 4e-4]])
R = [0.04]
P0 = np.diag([0.5, 0.3])
N = 40


def _linear():
    rng = np.random.default_rng(7)
    u = rng.normal(size=(N, 1))
    x = np.zeros((N, 2))
    x[0] = [1.0, -0.5]
    for n in range(1, N):
        x[n] = A @ x[n - 1] + B * u[n - 1, 0] + rng.multivariate_normal([0, 0], Q)
    m = x @ H.T + rng.normal(scale=0.2, size=(N, 1))

    def predict(x_, u_, th_):
        xn = A @ x_ + B * u_[0]
        return SimpleNamespace(x_next=xn, A=A, m_next=H @ xn, H_next=H)

    return u, m, predict


def _batch_least_squares(u, m, x0):
    """MAP estimate of the whole trajectory: one weighted least-squares problem in all N·nx unknowns."""
    nx = 2
    rows, rhs, w = [], [], []
    e = np.zeros((nx, N * nx))
    e[:, :nx] = np.eye(nx)
    rows.append(e), rhs.append(np.asarray(x0)), w.append(np.linalg.inv(P0))
    for n in range(1, N):
        d = np.zeros((nx, N * nx))
        d[:, n * nx:(n + 1) * nx], d[:, (n - 1) * nx:n * nx] = np.eye(nx), -A
        rows.append(d), rhs.append(B * u[n - 1, 0]), w.append(np.linalg.inv(Q))
        h = np.zeros((1, N * nx))
        h[:, n * nx:(n + 1) * nx] = H
        rows.append(h), rhs.append(m[n]), w.append(np.array([[1 / R[0]]]))
    # normal equations Σ Mᵀ W M z = Σ Mᵀ W b
    Nm = sum(M.T @ W @ M for M, W in zip(rows, w))
    b = sum(M.T @ W @ r for M, W, r in zip(rows, w, rhs))
    z = np.linalg.solve(Nm, b)
    cov = np.linalg.inv(Nm)
    return z.reshape(N, nx), np.array([cov[n * nx:(n + 1) * nx, n * nx:(n + 1) * nx] for n in range(N)])


def test_rts_smoother_equals_batch_least_squares_on_a_linear_system():
    u, m, predict = _linear()
    x0 = [0.8, -0.2]
    f = kalman_pass(predict, m, u, np.zeros((N, 1)), x0, P0, Q, R)
    xs, Ps = rts_smooth(f)
    xb, Pb = _batch_least_squares(u, m, x0)
    assert np.max(np.abs(xs - xb)) < 1e-10
    assert np.max(np.abs(Ps - Pb)) < 1e-12
    assert np.array_equal(xs[-1], f.x[-1])  # the last sample: smoothed = filtered
    assert np.all(np.isnan(f.nis[0])) and np.all(f.nis[1:] >= 0)


def test_pcrb_of_a_linear_system_is_the_kalman_covariance():
    """Information form J_k = (A J⁻¹ Aᵀ + Q)⁻¹ + Hᵀ R⁻¹ H against the filter's Joseph-form P (independent algebra)."""
    u, m, predict = _linear()
    f = kalman_pass(predict, m, u, np.zeros((N, 1)), [0.0, 0.0], P0, Q, R)
    bound = pcrb(np.repeat(A[None], N, 0), np.repeat(H[None], N, 0), Q, R, P0)
    assert np.max(np.abs(bound - f.P)) < 1e-12
    # with no process noise the information only grows: the bound falls monotonically in trace
    b0 = pcrb(np.repeat(A[None], N, 0), np.repeat(H[None], N, 0), np.zeros((2, 2)), R, P0)
    tr = np.trace(b0, axis1=1, axis2=2)
    assert np.all(np.diff(tr) < 0) and tr[-1] < np.trace(bound[-1])


def test_kalman_pass_with_the_runtime_settings_gives_the_runtime_estimate(kernels):
    res = run_closed_loop(RunConfig(controller="narma-l2", case="noise", steps=100, seed=2), kernels=kernels)
    d, st = res.data, res.summary["settings"]
    nx = kernels.nx
    f = kalman_pass(kernels.ekf_predict, d["m"] - d["sensor_bias"], d["u"], d["theta_hat"], d["x_hat"][0],
                    np.reshape(st["P0"], (nx, nx)), np.reshape(st["Q"], (nx, nx)), st["R"], mask=d["accepted"])
    assert np.max(np.abs(f.x - d["x_hat"])) < 1e-12
    assert np.max(np.abs(np.sqrt(np.diagonal(f.P, axis1=1, axis2=2)) - d["x_std"])) < 1e-12


def test_bound_windows_are_the_tracking_measures():
    """60 s after 0 and after the change at 100 s until the next change (or the end), minus the preview lead."""
    from rkctl.metrics.tracking import tracking_after_steps
    from rkctl.studies.bound import windows

    t = np.arange(200.0)
    w = windows(t, [100.0], 60.0)
    assert np.flatnonzero(w).tolist() == list(range(60, 100)) + list(range(160, 200))
    assert np.flatnonzero(windows(t, [100.0], 60.0, lead=5.0)).tolist() == list(range(60, 95)) + list(range(160, 195))
    rng = np.random.default_rng(1)
    r, y = rng.normal(size=(200, 2)), rng.normal(size=(200, 2))
    worst = tracking_after_steps(t, r, y, [100.0], settle=60.0)["worst_error_after_settle"]
    assert worst == np.max(np.abs(r - y)[w])  # the same samples as the tracking error
