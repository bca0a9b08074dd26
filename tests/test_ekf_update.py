"""The RK-EKF measurement update against the textbook batch Kalman update.

The reference is written here in NumPy, independently of rkctl's scalar
algebra (``predict_covariance``, ``update_sequential``): from a known prior
(x̂, P) the prediction is x⁻ = F(x̂, u, θ), A = ∂F/∂x from
``Kernels.step_jacobians`` (tested against finite differences in
test_kernels.py), P⁻ = A P Aᵀ + Q, and the update is the batch form

    S = H P⁻ Hᵀ + R,   K = P⁻ Hᵀ S⁻¹,   x⁺ = x⁻ + K (z − h(x⁻)),
    P⁺ = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ   (Joseph form)

with h(x⁻) and H = ∂h/∂x(x⁻) from ``Kernels.measure`` or written out in NumPy.
For a linear measurement and diagonal R the sequential (channel by channel)
update RKEKF runs is algebraically equal to this batch form; for a nonlinear
one it is equal to the batch update linearised at x⁻. The filter is driven
only through its public API (constructor ``x0``/``P0``/``Q``/``R``,
``predict``, ``update``, ``x``, ``P``, ``last``).

Tolerances. The two computations differ only in rounding (different order of
operations, a 2x2/3x3 solve against scalar divisions). The priors are chosen
so that S is well conditioned (cond(S) < 100), so the expected discrepancy is
a few hundred ulp of the quantities involved; we allow 1e-12 relative to the
size of the correction (x⁺ − x⁻) and of P⁻, i.e. ~5000 ulp. Measured:
≤ 1.4e-15 of the correction in x̂ and ≤ 1e-16 of |P⁻| in P (quadruple tank
and TTS). The mutants of tools/mutation.py move the result of
test_update_equals_batch_kalman_update by 0.23 (no correction of later
channels) to 1e9 (gain over R) of the correction in x̂, and P⁻ by 1.5e-3
(Q dropped) and 4.5e-2 (A transposed) of |P⁻|: nine or more orders of
magnitude above the tolerance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import rkctl
from rkctl.codegen import generate
from rkctl.estimation.ekf import RKEKF
from rkctl.plant import Parameter, Plant, Signal

TOL = 1e-12  # relative; see the module docstring


# ------------------------------------------------------------------ the textbook reference (NumPy only)
def reference_prior(k, x, P, Q, u, theta):
    """x⁻ = F(x̂, u, θ), P⁻ = A P Aᵀ + Q with F and A from the step_jac kernel."""
    s = k.step_jacobians(x, u, theta)
    return s.x_next, s.A @ P @ s.A.T + Q


def batch_update(x, P, m, H, z, R, rows=None):
    """The batch Kalman update on the measurement rows ``rows`` (all by default), Joseph form."""
    rows = list(range(len(z))) if rows is None else list(rows)
    if not rows:
        return x.copy(), P.copy()
    H, m, z, R = H[rows], m[rows], np.asarray(z, float)[rows], np.diag(np.asarray(R, float)[rows])
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T  # P Hᵀ S⁻¹ (P and S symmetric)
    IKH = np.eye(len(x)) - K @ H
    return x + K @ (z - m), IKH @ P @ IKH.T + K @ R @ K.T


def correlated(std, corr):
    """Covariance with standard deviations ``std`` and correlation matrix ``corr`` (checked PD)."""
    C = np.asarray(corr, float)
    assert np.all(np.linalg.eigvalsh(C) > 0.05)
    return np.outer(std, std) * C


def assert_update_close(ekf, x_pred, P_pred, x_ref, P_ref):
    """x̂ within TOL of the size of the correction, P within TOL of |P⁻|; returns the measured deviations."""
    dx = np.max(np.abs(ekf.x - x_ref)) / max(np.max(np.abs(x_ref - x_pred)), 1e-300)
    dP = np.max(np.abs(ekf.P - P_ref)) / np.max(np.abs(P_pred))
    assert dx <= TOL, f"x: {dx:.3g} of the correction (max |x - x_ref| = {np.max(np.abs(ekf.x - x_ref)):.3g})"
    assert dP <= TOL, f"P: {dP:.3g} of |P-|"
    assert np.array_equal(ekf.P, ekf.P.T)
    return dx, dP


# ------------------------------------------------------------------ models and priors
@pytest.fixture(scope="module")
def qt(cache_dir):
    """Quadruple tank: 4 states, 2 measured (H = kc·[I2 0], not I)."""
    return rkctl.load("quadruple_tank", cache_dir=cache_dir)


QT_X = [12.26, 12.78, 1.63, 1.41]  # ~ the equilibrium at v = (3, 3) V [cm]
QT_U = [3.0, 3.2]  # [V]
QT_THETA = [0.071]  # a1 [cm^2]
#: correlated prior [cm^2]: h1-h2 +0.7 (so the two channels are coupled), h1-h3 +0.5, h2-h4 -0.4, h3-h4 +0.3
QT_P = correlated([0.5, 0.4, 0.8, 0.6], [[1.0, 0.7, 0.5, 0.1], [0.7, 1.0, 0.2, -0.4], [0.5, 0.2, 1.0, 0.3], [0.1, -0.4, 0.3, 1.0]])
QT_Q = correlated([0.02, 0.03, 0.01, 0.015], [[1.0, 0.3, 0.0, 0.0], [0.3, 1.0, 0.0, 0.2], [0.0, 0.0, 1.0, 0.0], [0.0, 0.2, 0.0, 1.0]])
QT_R = [1e-3, 2e-3]  # [V^2]

TTS_X = [0.29, 0.14, 0.2]  # [m]
TTS_U = [5e-5, 3e-5]  # [m^3/s]
#: correlated prior [m^2]: all three levels coupled (+0.6, +0.5, -0.3)
TTS_P = correlated([0.01, 0.008, 0.012], [[1.0, 0.6, 0.5], [0.6, 1.0, -0.3], [0.5, -0.3, 1.0]])
TTS_Q = correlated([1e-4, 1e-4, 2e-4], [[1.0, 0.2, 0.0], [0.2, 1.0, 0.1], [0.0, 0.1, 1.0]])
TTS_R = [1e-5, 2e-5, 4e-5]  # [m^2]


def _setup(request, name):
    """(kernels, x, u, theta, P, Q, R, innovation) for ``name``; innovations of a few σ of S."""
    if name == "quadruple_tank":
        return request.getfixturevalue("qt"), QT_X, QT_U, QT_THETA, QT_P, QT_Q, QT_R, np.array([0.12, -0.2])
    return request.getfixturevalue("kernels"), TTS_X, TTS_U, [0.52], TTS_P, TTS_Q, TTS_R, np.array([4e-3, -6e-3, 5e-3])


def _filter_and_reference(k, x, u, th, P, Q, R, **kw):
    ekf = RKEKF(k, Q=Q, R=R, P0=P, x0=x, **kw)
    x_pred, P_pred = reference_prior(k, np.array(x), P, Q, u, th)
    pred = ekf.predict(u, th)
    m, H = k.measure(x_pred, u)
    return ekf, pred, x_pred, P_pred, m, H


# ------------------------------------------------------------------ the update equals the batch form
@pytest.mark.parametrize("name", ["quadruple_tank", "tts"])
def test_update_equals_batch_kalman_update(request, name):
    """One predict + update from a correlated prior equals A P Aᵀ + Q and the batch Joseph update."""
    k, x, u, th, P, Q, R, nu = _setup(request, name)
    ekf, pred, x_pred, P_pred, m, H = _filter_and_reference(k, x, u, th, P, Q, R)
    if name == "quadruple_tank":
        assert not np.allclose(H, np.eye(k.nm, k.nx))  # H is not I here
    S = H @ P_pred @ H.T + np.diag(R)
    assert abs(S[0, 1]) / math.sqrt(S[0, 0] * S[1, 1]) > 0.4  # the channels really are coupled
    assert np.linalg.cond(S) < 100
    # the prediction step (P⁻ = A P Aᵀ + Q, x⁻ = F)
    np.testing.assert_allclose(pred.x_pred, x_pred, rtol=1e-15, atol=0)
    np.testing.assert_allclose(pred.m_pred, m, rtol=1e-15, atol=0)
    assert np.max(np.abs(ekf.P - P_pred)) <= TOL * np.max(np.abs(P_pred))
    # the update
    z = m + nu
    ekf.update(list(z))
    assert ekf.last.accepted == (True,) * k.nm
    x_ref, P_ref = batch_update(x_pred, P_pred, m, H, z, R)
    assert_update_close(ekf, x_pred, P_pred, x_ref, P_ref)
    # the standard form (I − K H) P⁻ is the same posterior (to rounding)
    Kb = np.linalg.solve(S, H @ P_pred).T
    assert np.max(np.abs((np.eye(k.nx) - Kb @ H) @ P_pred - P_ref)) <= TOL * np.max(np.abs(P_pred))


@pytest.mark.parametrize("name", ["quadruple_tank", "tts"])
def test_update_equals_batch_over_several_samples(request, name):
    """Ten predict/update cycles, each checked against the batch update from the filter's own prior."""
    k, x, u, th, P, Q, R, nu = _setup(request, name)
    ekf = RKEKF(k, Q=Q, R=R, P0=P, x0=x)
    rng = np.random.default_rng(14)
    for n in range(10):
        x_prev, P_prev = ekf.x, ekf.P
        x_pred, P_pred = reference_prior(k, x_prev, P_prev, Q, u, th)
        ekf.predict(u, th)
        m, H = k.measure(x_pred, u)
        z = m + nu * rng.uniform(-1, 1, k.nm)
        ekf.update(list(z))
        x_ref, P_ref = batch_update(x_pred, P_pred, m, H, z, R)
        assert_update_close(ekf, x_pred, P_pred, x_ref, P_ref)


@pytest.mark.parametrize("name", ["quadruple_tank", "tts"])
@pytest.mark.parametrize("how", ["nan", "inf", "mask"])
def test_skipped_channel_is_the_batch_update_without_that_row(request, name, how):
    """A NaN/inf or masked channel: the update equals the batch update on the remaining rows."""
    k, x, u, th, P, Q, R, nu = _setup(request, name)
    skip = 0 if name == "quadruple_tank" else 1  # the first of two; the middle one of three
    ekf, pred, x_pred, P_pred, m, H = _filter_and_reference(k, x, u, th, P, Q, R)
    z = m + nu
    mask = None
    if how == "mask":
        mask = [1.0] * k.nm
        mask[skip] = 0.0
    else:
        z[skip] = math.nan if how == "nan" else math.inf
    ekf.update(list(z), mask=mask)
    assert ekf.last.accepted == tuple(i != skip for i in range(k.nm))
    assert ekf.last.reason[skip] == "missing"
    rows = [i for i in range(k.nm) if i != skip]
    x_ref, P_ref = batch_update(x_pred, P_pred, m, H, z, R, rows)
    assert_update_close(ekf, x_pred, P_pred, x_ref, P_ref)
    # and not the full update: the skipped channel had an innovation that would have moved x̂
    x_all, _ = batch_update(x_pred, P_pred, m, H, m + nu, R)
    assert np.max(np.abs(x_all - x_ref)) > 1e3 * TOL * np.max(np.abs(x_ref - x_pred))


# ------------------------------------------------------------------ the Mahalanobis gate uses s = (H P Hᵀ + R)_ii
# The priors here are diagonal. For the quadruple tank A couples h1 only with h3 and h2 only
# with h4, so H P⁻ Hᵀ stays diagonal: the channels are independent, and the sequential gate
# (on the innovation of channel i given the channels before it) is exactly the gate on the
# batch innovation with sqrt(S_ii), S = H P⁻ Hᵀ + R.
GATE = 3.0


@pytest.mark.parametrize(
    "regime,P0,R",
    [
        ("P >> R", 1.0, [1e-6, 2e-6]),  # sqrt(s) ~ 0.5 V, sqrt(R) ~ 1e-3 V
        ("P << R", 1e-6, [1e-2, 2e-2]),  # sqrt(s) ~ sqrt(R) ~ 0.1 V
    ],
)
@pytest.mark.parametrize("order", [(0.9, 1.1), (1.1, 0.9)])
def test_gate_compares_the_innovation_with_sqrt_s(qt, regime, P0, R, order):
    """An innovation of 0.9·gate·sqrt(s) is accepted, one of 1.1·gate·sqrt(s) rejected, in both regimes."""
    Q = 1e-8
    ekf, pred, x_pred, P_pred, m, H = _filter_and_reference(qt, QT_X, QT_U, QT_THETA, P0 * np.eye(4), Q * np.eye(4), R, gate_sigma=GATE)
    S = H @ P_pred @ H.T + np.diag(R)
    assert S[0, 1] == 0.0  # independent channels (see above)
    sq = np.sqrt(np.diag(S))
    if regime == "P >> R":
        assert np.all(sq > 300 * np.sqrt(R))  # a gate on R would reject anything of the order of sqrt(s)
    else:
        assert np.all(sq < 1.001 * np.sqrt(R))
    nu = np.array(order) * GATE * sq * np.array([1.0, -1.0])
    z = m + nu
    ekf.update(list(z))
    accepted = tuple(bool(f < 1) for f in order)
    assert ekf.last.accepted == accepted
    assert ekf.last.reason == tuple("ok" if a else "gate" for a in accepted)
    rows = [i for i in range(2) if accepted[i]]
    x_ref, P_ref = batch_update(x_pred, P_pred, m, H, z, R, rows)
    assert_update_close(ekf, x_pred, P_pred, x_ref, P_ref)


@pytest.mark.parametrize("regime,P0,R", [("P >> R", 1.0, [1e-6, 2e-6]), ("P << R", 1e-6, [1e-2, 2e-2])])
def test_gate_threshold_is_sharp(qt, regime, P0, R):
    """Just inside (1 − 1e-9) and just outside (1 + 1e-9) gate·sqrt(s): accepted, rejected."""
    for f, ok in ((1 - 1e-9, True), (1 + 1e-9, False)):
        ekf, pred, x_pred, P_pred, m, H = _filter_and_reference(qt, QT_X, QT_U, QT_THETA, P0 * np.eye(4), 1e-8 * np.eye(4), R, gate_sigma=GATE)
        s0 = (H @ P_pred @ H.T)[0, 0] + R[0]
        ekf.update([m[0] + f * GATE * math.sqrt(s0), m[1]])
        assert ekf.last.accepted[0] is ok, (regime, f)


# ------------------------------------------------------------------ a nonlinear measurement: H at the predicted state
def _nonlinear_plant() -> Plant:
    """Two states, one input, two nonlinear measurements m1 = h², m2 = h·T + T."""

    def ode(x, u, p, sm):
        return [(u.q - p.a * sm.sqrt_abs(x.h)) / p.A, p.b * (x.h - x.T)]

    return Plant(
        name="nlmeas",
        states=[Signal("h", "m", 0.0, 1.0), Signal("T", "K", -5.0, 5.0)],
        inputs=[Signal("q", "m^3/s", 0.0, 2e-2)],
        parameters=[Parameter("a", 1e-2, "m^2.5/s", 1e-4, 1.0), Parameter("b", 0.05, "1/s", 0.0, 1.0), Parameter("A", 0.2, "m^2", 1e-3, 10.0)],
        ode=ode,
        outputs=[Signal("y", "m", 0.0, 1.0)],
        output=lambda x, u: [x.h],
        measurements=[Signal("z1", "m^2", 0.0, 1.0), Signal("z2", "K m", -20.0, 20.0)],
        measure=lambda x, u: [x.h * x.h, x.h * x.T + x.T],
        theta=["a"],
        Ts=1.0,
        eps=1e-3,
        x_nominal=[0.4, 0.2],
        u_nominal=[6e-3],
        settings={"lam": [1e4], "Q": 1e-6, "R": 1e-6, "P0": 1e-4, "theta0": [1e-2], "mu": 0.5, "delta": 1e-9, "horizon": 1},
    )


def _h_numpy(x):
    """The measurement of _nonlinear_plant and its Jacobian, in NumPy."""
    h, T = x
    return np.array([h * h, h * T + T]), np.array([[2 * h, 0.0], [T, h + 1.0]])


@pytest.fixture(scope="module")
def nl(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("nlmeas")
    return rkctl.load(generate(_nonlinear_plant(), tmp / "gen", kmax=1), cache_dir=tmp / "cache")


def test_nonlinear_measurement_linearised_at_the_prediction(nl):
    """h and H are taken at x⁻ = F(x̂, u, θ), not at x̂: the update equals the batch EKF update at x⁻."""
    x, u, th = [0.4, 0.2], [9e-3], [1e-2]
    P = correlated([0.05, 0.3], [[1.0, 0.6], [0.6, 1.0]])
    Q = np.diag([1e-5, 1e-4])
    R = [1e-4, 2e-3]
    ekf = RKEKF(nl, Q=Q, R=R, P0=P, x0=x)
    x_pred, P_pred = reference_prior(nl, np.array(x), P, Q, u, th)
    assert np.max(np.abs(x_pred - x)) > 1e-3  # the prediction moved: the two points differ
    pred = ekf.predict(u, th)
    m, H = _h_numpy(x_pred)
    np.testing.assert_allclose(pred.m_pred, m, rtol=1e-14)
    np.testing.assert_allclose(np.array(pred.H).reshape(2, 2).T, H, rtol=1e-14)  # column-major
    mk, Hk = nl.measure(x_pred, u)
    np.testing.assert_allclose(mk, m, rtol=1e-14)
    np.testing.assert_allclose(Hk, H, rtol=1e-14)
    z = m + np.array([0.02, -0.05])
    ekf.update(list(z))
    x_ref, P_ref = batch_update(x_pred, P_pred, m, H, z, R)
    assert_update_close(ekf, x_pred, P_pred, x_ref, P_ref)
