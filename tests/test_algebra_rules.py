"""The per-sample rules of rkctl.algebra against references written out here (numpy from the textbook formulas, or by hand).

Each rule is called on plain floats (rkctl.algebra.ops.FLOAT) with small synthetic
inputs, not through the objects or the fused C (both are traced from this same
algebra, so comparing them cannot catch a wrong rule). The EKF update is checked
against the batch Kalman update in tests/test_ekf_update.py, the sensor FDI in
tests/test_fdi.py, the Gauss-Newton step of eq. (41) in tests/test_objective.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rkctl.algebra.correction import clip, corrected_input, safe_command
from rkctl.algebra.kalman import predict_covariance, update_sequential
from rkctl.algebra.narma import narma_candidate
from rkctl.algebra.ops import FLOAT
from rkctl.algebra.parameter import estimator_update

INF, NAN = math.inf, math.nan


# ------------------------------------------------------------------ the safe command and the bounds
def test_clip_by_hand():
    assert clip(FLOAT, [-1.0, 0.5, 2.0, 0.0, 1.0], [0.0] * 5, [1.0] * 5) == [0.0, 0.5, 1.0, 0.0, 1.0]
    assert clip(FLOAT, [3.0, -3.0], [-2.0, -2.0], [2.5, 2.5]) == [2.5, -2.0]


def test_the_safe_command_is_the_clipped_previous_one_where_the_computed_one_is_not_finite():
    """u[n] = u if finite, else clip(u[n−1], lo, hi), per input; the flag says whether all were finite."""
    u, ok = safe_command(FLOAT, [NAN, 0.3, INF, -INF, 0.9], [5.0, 0.1, 0.2, -3.0, 0.4], [0.0] * 5, [1.0] * 5)
    assert u == [1.0, 0.3, 0.2, 0.0, 0.9] and not ok
    u, ok = safe_command(FLOAT, [0.25, 0.75], [0.1, 0.2], [0.0, 0.0], [1.0, 1.0])
    assert u == [0.25, 0.75] and ok  # a finite command is kept as it is


def test_the_controllers_fall_back_to_exactly_the_previous_command(kernels):
    """A NaN reference makes the computed command non-finite: the command applied is u[n−1] itself, bit for bit
    (u_init on the first sample), in object mode and in the fused C."""
    from rkctl.control.fused import FusedController
    from rkctl.control.narma_l2 import NarmaL2Controller
    from rkctl.settings import Settings
    from rkctl.sim.scenario import scenario_from_manifest

    sc = scenario_from_manifest(kernels.manifest)
    st = Settings.resolve(kernels.manifest, {"estimator": "paper"})  # a new command each finite sample (derived: saturated twice)
    m0 = [float(v) for v in sc.x0]
    u_init = [0.6 * hi for hi in kernels.u_hi]
    fused = FusedController(kernels, "narma-l2", settings=st, x0=sc.x0, u_init=u_init)
    ctl = NarmaL2Controller(kernels, settings=st, u_init=u_init)
    theta = list(st.theta0)
    refs = [[NAN, 0.1], [0.3, 0.12], [0.31, 0.12], [0.3, NAN], [NAN, NAN], [0.3, 0.1]]
    prev_f, prev_o = list(u_init), list(u_init)
    fell = 0
    for r in refs:
        uf = fused.make_step(m0, r)
        uo = ctl.make_step(m0, theta, r)
        if not all(map(math.isfinite, r)):
            assert fused.last.fallback and ctl.last.fallback
            assert uf == prev_f and uo == prev_o, (r, uf, prev_f, uo, prev_o)
            fell += 1
        else:
            assert not fused.last.fallback and uf != prev_f
        prev_f, prev_o = list(uf), list(uo)
    assert fell == 3


# ------------------------------------------------------------------ RK-NARMA-L2's candidate (eq. 5-10)
def _linear_kernel(c, J, nx=3):
    """A ``predict`` kernel (x..., u..., θ...) of an affine model ŷ(u) = c + J u: returns ŷ, then ∂ŷ/∂u column-major."""
    def k(*args):
        u = np.array(args[nx:nx + J.shape[1]])
        return [*(c + J @ u), *J.ravel(order="F")]
    return k


def test_narma_candidate_is_the_least_squares_input_about_the_taylor_point():
    """u* = clip(u0 + (GᵀG)⁻¹Gᵀ(r − f(u0))), G = ∂ŷ/∂u at u0 (eq. 10, numpy), about u0 = 0 and about u[n−1]."""
    rng = np.random.default_rng(5)
    G = rng.normal(size=(2, 2)) + 2 * np.eye(2)
    c = np.array([0.2, 0.1])
    x, th = [0.1, 0.2, 0.3], [0.5]
    kern = _linear_kernel(c, G)
    r = np.array([0.35, 0.05])
    for u0 in ([0.0, 0.0], [0.3, -0.2]):
        f = c + G @ np.array(u0)
        want = np.array(u0) + np.linalg.solve(G.T @ G, G.T @ (r - f))
        got, ok = narma_candidate(FLOAT, kern, x, th, u0, list(r), [-10.0, -10.0], [10.0, 10.0], 2, 2)
        np.testing.assert_allclose(got, want, rtol=1e-12)
        assert ok
        lo, hi = [-10.0, want[1] + 0.01], [want[0] - 0.01, 10.0]  # the first above its upper bound, the second below its lower
        got, _ = narma_candidate(FLOAT, kern, x, th, u0, list(r), lo, hi, 2, 2)
        assert got == [hi[0], lo[1]]
    singular = _linear_kernel(c, np.array([[1.0, 2.0], [2.0, 4.0]]))
    got, ok = narma_candidate(FLOAT, singular, x, th, [0.0, 0.0], list(r), [-10.0] * 2, [10.0] * 2, 2, 2)
    assert not ok and all(map(math.isfinite, got))  # rank-deficient G: flagged, still finite


# ------------------------------------------------------------------ the Gauss-Newton correction with rate limits
def test_corrected_input_is_the_clipped_minimiser_within_the_rate_limited_bounds():
    """An affine predictor Ŷ(u) = c + J u: one Gauss-Newton iteration reaches the minimiser of
    |r − Ŷ(u)|² + Σ λ (u − u[n−1])² (numpy); it is clipped to [max(lo, u[n−1] − Δ), min(hi, u[n−1] + Δ)]."""
    rng = np.random.default_rng(9)
    K, ny, nu = 2, 2, 2
    J = rng.normal(size=(K * ny, nu))
    c = rng.normal(size=K * ny) * 0.1
    lam = np.array([0.5, 2.0])
    u_prev = np.array([0.4, 0.5])
    r = rng.normal(size=K * ny)
    kern = _linear_kernel(c, J)
    x, th = [0.0] * 3, [0.5]
    opt = np.linalg.solve(J.T @ J + np.diag(lam), J.T @ (r - c) + lam * u_prev)
    u, total = corrected_input(FLOAT, kern, x, th, list(u_prev), list(u_prev), list(r), list(lam), K, 1, [-9.0] * 2, [9.0] * 2, ny, nu)
    np.testing.assert_allclose(u, opt, rtol=1e-10)
    np.testing.assert_allclose(total, opt - u_prev, rtol=1e-10)
    du_max = np.abs(opt - u_prev) / 2  # half the move: both inputs are rate-limited
    u, _ = corrected_input(FLOAT, kern, x, th, list(u_prev), list(u_prev), list(r), list(lam), K, 1, [-9.0] * 2, [9.0] * 2, ny, nu,
                           du_max=list(du_max))
    np.testing.assert_allclose(u, u_prev + np.sign(opt - u_prev) * du_max, rtol=1e-12)
    lo, hi = list(u_prev - 0.1 * du_max), list(u_prev + 0.1 * du_max)  # the bounds tighter than the rate limit
    u, _ = corrected_input(FLOAT, kern, x, th, list(u_prev), list(u_prev), list(r), list(lam), K, 1, lo, hi, ny, nu, du_max=list(du_max))
    np.testing.assert_allclose(u, np.where(opt > u_prev, hi, lo), rtol=1e-12)
    u, total = corrected_input(FLOAT, kern, x, th, [0.0, 0.0], list(u_prev), list(r), list(lam), K, 3, [-9.0] * 2, [9.0] * 2, ny, nu,
                               du_max=[INF, INF])
    np.testing.assert_allclose(u, opt, rtol=1e-10)  # from another start, more iterations: the same minimiser
    # Σδu over the three iterations: the first reaches the minimiser, the next two add about nothing (not the last step alone)
    np.testing.assert_allclose(total, opt - 0.0, rtol=1e-10)


# ------------------------------------------------------------------ the RK parameter estimator (eq. 29-33)
def test_estimator_update_is_regularised_gauss_newton_with_held_parameters():
    """Δθ = μ (J0ᵀJ0 + δI)⁻¹ (∂F/∂θ)ᵀ e (numpy) over the parameters whose (J0ᵀJ0)_jj >= hold_tol; a held one
    does not move and drops out of the others' system; the result clipped to [lo, hi]; a non-finite step keeps θ̂."""
    rng = np.random.default_rng(4)
    n, nth = 4, 3
    D = rng.normal(size=(n, nth))
    D[:, 2] *= 1e-4  # (J0ᵀJ0)_22 ~ 1e-8: below hold_tol
    e = rng.normal(size=n) * 0.1
    x_pred = rng.normal(size=n)
    theta = np.array([0.5, 0.4, 0.3])
    mu, delta, hold = 0.7, 0.3, 1e-6
    args = (list(x_pred + e), list(x_pred), list(D.ravel(order="F")), mu, delta, hold)
    got, held = estimator_update(FLOAT, list(theta), *args, [-9.0] * 3, [9.0] * 3, n, nth)
    M = D.T @ D
    free = [j for j in range(nth) if M[j, j] >= hold]
    assert held == [M[j, j] < hold for j in range(nth)] == [False, False, True]
    want = theta.copy()
    want[free] += mu * np.linalg.solve(M[np.ix_(free, free)] + delta * np.eye(len(free)), D[:, free].T @ e)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert got[2] == theta[2]
    # clipped to the bounds
    lo, hi = list(want - 1.0), [want[0] - 1e-3, 9.0, 9.0]
    got, _ = estimator_update(FLOAT, list(theta), *args, lo, hi, n, nth)
    assert got[0] == hi[0] and got[1] == pytest.approx(want[1], rel=1e-12)
    # no parameter held: the full system
    got, held = estimator_update(FLOAT, list(theta), *args[:5], 0.0, [-9.0] * 3, [9.0] * 3, n, nth)
    full = theta + mu * np.linalg.solve(M + delta * np.eye(nth), D.T @ e)
    np.testing.assert_allclose(got, full, rtol=1e-10)
    assert held == [False] * 3
    # a non-finite error leaves θ̂ where it is
    bad = list(x_pred + e)
    bad[1] = NAN
    got, _ = estimator_update(FLOAT, list(theta), bad, *args[1:], [-9.0] * 3, [9.0] * 3, n, nth)
    assert got == list(theta)


# ------------------------------------------------------------------ the EKF's prediction and plausibility rules
def test_predicted_covariance_is_A_P_At_plus_Q():
    rng = np.random.default_rng(2)
    n = 3
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, n))
    P, Q = B @ B.T, np.diag([1e-3, 2e-3, 3e-3]) + 1e-4
    got = np.array(predict_covariance(list(A.ravel(order="F")), list(P.ravel()), list(Q.ravel()), n)).reshape(n, n)
    np.testing.assert_allclose(got, A @ P @ A.T + Q, rtol=1e-12)


def test_a_measurement_is_used_within_its_plausible_range_inclusive():
    """A value exactly at either end of [lo, hi] is used; one ulp outside, or NaN, or masked, is not (x unchanged)."""
    for m, used in [(0.0, True), (1.0, True), (math.nextafter(1.0, 2.0), False), (math.nextafter(0.0, -1.0), False), (NAN, False)]:
        x, _, flags = update_sequential(FLOAT, [0.5], [1.0], [0.5], [1.0], [m], [1.0], [1.0], [0.0], [1.0], INF, 1, 1)
        assert (x != [0.5]) == used, m
        assert bool(flags[0][0] * flags[0][1]) == used
        # the textbook scalar update where used: x + P/(P + R) (m − x)
        if used:
            assert x[0] == pytest.approx(0.5 + 0.5 * (m - 0.5), rel=1e-15)
    x, _, _ = update_sequential(FLOAT, [0.5], [1.0], [0.5], [1.0], [0.7], [0.0], [1.0], [0.0], [1.0], INF, 1, 1)
    assert x == [0.5]  # masked
