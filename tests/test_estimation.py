"""RK-EKF, RK estimator and the true-plant simulator, open loop."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rkctl.estimation.ekf import RKEKF

from rkctl.algebra.kalman import predict_covariance, update_sequential
from rkctl.estimation.estimator import RKEstimator
from rkctl.algebra.parameter import estimator_update
from rkctl.algebra.ops import FLOAT
from rkctl.sim.sensors import Sensors
from rkctl.sim.simulator import PlantSimulator
from tests.reference_tts import AREA, AZ10, AZ20, AZ30, AZ32, GRAV, SN, UMAX, steady_input

X0 = [0.29, 0.14, 0.14285482378199055]
U0 = list(steady_input(*X0))


def _exact_cvodes(az13: float, dt: float = 1.0):
    """CVODES (rtol 1e-12) on eq. 43-44 written here, independently of codegen/plants/tts.py."""
    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u", 2)
    c = SN * math.sqrt(2 * GRAV)

    def r(d):
        return ca.sign(d) * ca.sqrt(ca.fabs(d))

    q13 = az13 * c * r(x[0] - x[2])
    q32 = AZ32 * c * r(x[2] - x[1])
    rhs = ca.vertcat(u[0] - q13 - AZ10 * c * ca.sqrt(ca.fabs(x[0])), u[1] + q32 - AZ20 * c * ca.sqrt(ca.fabs(x[1])), q13 - q32 - AZ30 * c * ca.sqrt(ca.fabs(x[2]))) / AREA
    return ca.integrator("F", "cvodes", {"x": x, "p": u, "ode": rhs}, 0.0, dt, {"reltol": 1e-12, "abstol": 1e-14})


def _exciting_input(n: int) -> list[float]:
    """TTS-A steady inputs plus steps (period 200 s) on both pumps."""
    s1 = 0.12 * UMAX * (1 if (n // 100) % 2 else -1)
    s2 = 0.08 * UMAX * (1 if (n // 70) % 2 else -1)
    return [min(max(U0[0] + s1, 0.0), UMAX), min(max(U0[1] + s2, 0.0), UMAX)]


# --------------------------------------------------------------------------- simulator
@pytest.mark.parametrize(
    "x,u",
    [
        (X0, U0),
        ([0.35, 0.12, 0.2], [UMAX, 0.0]),
        ([0.1, 0.3, 0.2], [0.0, UMAX]),
        ([0.2, 0.1, 0.2], [0.5 * UMAX, 0.2 * UMAX]),  # h1 = h3: the kink
    ],
)
def test_simulator_one_sample_error(x, u, cache_dir):
    sim = PlantSimulator("tts", x, cache_dir=cache_dir)
    got = np.array(sim.make_step(u))
    ref = _exact_cvodes(0.52)(x0=x, p=u)["xf"].full().ravel()
    assert np.max(np.abs(got - ref)) <= 1e-6
    assert sim.t == 1.0


def test_simulator_time_varying_parameter_uses_midpoint(cache_dir):
    f = lambda t: 0.52 + 0.28 * math.sin(0.0133 * math.pi * t)  # noqa: E731
    sim = PlantSimulator("tts", X0, params={"az13": f}, t0=40.0, cache_dir=cache_dir)
    got = np.array(sim.make_step(U0))
    ref = _exact_cvodes(f(40.5))(x0=X0, p=U0)["xf"].full().ravel()
    assert np.max(np.abs(got - ref)) <= 1e-6


def test_simulator_levels_never_negative(cache_dir):
    sim = PlantSimulator("tts", [0.01, 0.0005, 0.0], cache_dir=cache_dir)
    for _ in range(200):
        x = sim.make_step([0.0, 0.0])
        assert min(x) >= 0.0
    assert max(x) < 1e-3  # drained


def test_simulator_rejects_bad_input(cache_dir):
    sim = PlantSimulator("tts", X0, cache_dir=cache_dir)
    with pytest.raises(ValueError, match=r"u: non-finite actuator command nan for u1 \[m\^3/s\]"):
        sim.make_step([float("nan"), 0.0])
    with pytest.raises(ValueError, match="params: unknown parameter 'az99'"):
        PlantSimulator("tts", X0, params={"az99": 1.0}, cache_dir=cache_dir)
    # the actuator saturates: a command beyond the bound acts as the bound
    a = PlantSimulator("tts", X0, cache_dir=cache_dir).make_step([2 * UMAX, -1.0])
    b = PlantSimulator("tts", X0, cache_dir=cache_dir).make_step([UMAX, 0.0])
    assert a == b


# --------------------------------------------------------------------------- EKF
def _open_loop(kernels, cache_dir, *, n=600, sigma=0.0, az13=None, theta0=0.52, R=1e-8, seed=0):
    params = {"az13": az13} if az13 is not None else {}
    sim = PlantSimulator("tts", X0, params=params, cache_dir=cache_dir)
    sens = Sensors(kernels.measurements, {"m1": sigma, "m2": sigma} if sigma else {}, seed=seed)
    _, m_true = sim.outputs()
    m = sens.measure(0.0, m_true)
    ekf = RKEKF(kernels, Q=1e-8, R=R, P0=1e-6, x0=m)
    est = RKEstimator(kernels, theta0=theta0)
    rows = []
    u = _exciting_input(0)
    for i in range(1, n):
        sim.make_step(u)
        _, m_true = sim.outputs()
        m = sens.measure(float(i), m_true)
        pred = ekf.predict(u, est.theta)
        xh = ekf.update(m)
        th = est.update(xh, pred.x_pred, pred.dtheta)
        rows.append((float(i), list(sim.state), list(m), list(xh), th[0], sim.param("az13", float(i))))
        u = _exciting_input(i)
    return rows


def test_ekf_filters_measurement_noise(kernels, cache_dir):
    rows = _open_loop(kernels, cache_dir, sigma=0.03, R=0.03**2)
    x = np.array([r[1] for r in rows])
    m = np.array([r[2] for r in rows])
    xh = np.array([r[3] for r in rows])
    for j in (0, 1):
        raw = np.sqrt(np.mean((m[:, j] - x[:, j]) ** 2))
        est = np.sqrt(np.mean((xh[50:, j] - x[50:, j]) ** 2))
        assert raw == pytest.approx(0.03, rel=0.1)
        assert est <= raw / 3, (j, est, raw)


def test_estimator_tracks_time_varying_az13(kernels, cache_dir):
    f = lambda t: 0.52 + 0.28 * math.sin(0.0133 * math.pi * t)  # noqa: E731
    rows = _open_loop(kernels, cache_dir, n=1200, az13=f)
    err = np.array([r[4] - r[5] for r in rows if r[0] >= 100])
    assert np.sqrt(np.mean(err**2)) <= 0.03


def test_estimator_converges_from_wrong_start(kernels, cache_dir):
    rows = _open_loop(kernels, cache_dir, n=400, theta0=0.35)
    th = np.array([r[4] for r in rows])
    assert abs(th[0] - 0.35) < 0.1  # it really started wrong
    assert np.all(np.abs(th[-100:] - 0.52) <= 0.01)


def test_dropout_skips_update_and_keeps_predicting(kernels):
    ekf = RKEKF(kernels, Q=1e-8, R=1e-8, P0=1e-6, x0=X0)
    pred = ekf.predict(U0, [0.52])
    P_pred = ekf.P.copy()
    x = ekf.update([float("nan"), 0.14, float("inf")])
    assert ekf.last.accepted == (False, True, False)
    assert ekf.last.reason == ("missing", "ok", "missing")
    assert x[1] != pred.x_pred[1] or pred.x_pred[1] == 0.14  # the valid channel was used
    assert np.all(np.isfinite(ekf.x)) and np.all(np.isfinite(ekf.P))
    assert ekf.P[0, 0] < P_pred[0, 0] + 1e-18  # never grows in an update
    # a fully missing measurement leaves the prediction untouched
    pred = ekf.predict(U0, [0.52])
    P_pred = ekf.P.copy()
    x = ekf.update([float("nan")] * 3)
    assert x == pred.x_pred and np.array_equal(ekf.P, P_pred)
    assert not any(ekf.last.accepted)


def test_range_and_mahalanobis_gates(kernels):
    ekf = RKEKF(kernels, Q=1e-8, R=1e-8, P0=1e-6, x0=X0, gate_sigma=5.0)
    pred = ekf.predict(U0, [0.52])
    ekf.update([5.0, pred.x_pred[1] + 1e-2, pred.x_pred[2]])  # 5 m is outside [0, 0.6] +- 25 %
    assert ekf.last.reason[0] == "range"
    assert ekf.last.reason[1] == "gate"  # 1 cm is ~70 sigma of the innovation here
    assert ekf.last.reason[2] == "ok"


def test_traced_update_equals_loop_algebra(kernels):
    """The straight-line Python the EKF runs is the loop code of update_sequential, bit for bit."""
    rng = np.random.default_rng(3)
    ekf = RKEKF(kernels, Q=[1e-8, 2e-8, 3e-8], R=[1e-6, 2e-6, 3e-6], P0=1e-6, x0=X0)
    for _ in range(20):
        u = [float(v) for v in rng.uniform(0, UMAX, 2)]
        x_prev, P_prev = ekf.x.tolist(), ekf.P.ravel().tolist()
        pred = ekf.predict(u, [0.5])
        out = kernels.call("ekf_predict")(*x_prev, *u, 0.5)
        assert pred.x_pred == out[:3]
        s = ekf.settings
        P_loop = predict_covariance(out[3:12], P_prev, s.Q, 3)
        assert ekf.P.ravel().tolist() == P_loop == pred.P_pred
        z = [float(v) for v in np.array(pred.x_pred) + rng.normal(0, 1e-3, 3)]
        lo, hi = s.meas_range
        x_loop, Pu_loop, _ = update_sequential(FLOAT, pred.x_pred, P_loop, pred.m_pred, pred.H, z, [1, 1, 1], s.R, lo, hi, s.gate2, 3, 3)
        ekf.update(z)
        assert ekf.x.tolist() == x_loop and ekf.P.ravel().tolist() == Pu_loop


measurement = st.one_of(
    st.floats(min_value=-1.0, max_value=2.0, allow_nan=False),
    st.just(float("nan")),
    st.just(float("inf")),
    st.just(-float("inf")),
    st.floats(min_value=-1e6, max_value=1e6, allow_nan=False),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.lists(measurement, min_size=3, max_size=3), min_size=1, max_size=40), st.sampled_from([None, 3.0]))
def test_covariance_stays_symmetric_positive_definite(kernels, zs, gate):
    ekf = RKEKF(kernels, Q=1e-8, R=[1e-8, 9e-4, 1e-8], P0=1e-6, x0=X0, gate_sigma=gate)
    est = RKEstimator(kernels, theta0=0.52)
    u = U0
    for z in zs:
        pred = ekf.predict(u, est.theta)
        xh = ekf.update(z)
        th = est.update(xh, pred.x_pred, pred.dtheta)
        P = ekf.P
        assert np.array_equal(P, P.T)
        assert np.all(np.linalg.eigvalsh(P) > 0)
        assert np.all(np.isfinite(ekf.x))
        assert 0.05 <= th[0] <= 1.5


# --------------------------------------------------------------------------- estimator
def test_estimator_step_matches_eq29(kernels):
    """One step equals θ − μ J0ᵀe/(J0ᵀJ0 + δ) with J0 = −∂F/∂θ, computed with numpy."""
    est = RKEstimator(kernels, theta0=0.5, mu=0.5, delta=1e-7, estimator="paper", x_scale=1.0, theta_scale=1.0)
    s = kernels.step_jacobians(X0, U0, 0.5)
    x_hat = s.x_next + np.array([1e-5, -2e-5, 3e-5])
    J0 = -s.dtheta[:, 0]
    e = x_hat - s.x_next
    ref = 0.5 - 0.5 * (J0 @ e) / (J0 @ J0 + 1e-7)
    got = est.update(list(x_hat), list(s.x_next), list(s.dtheta[:, 0]))
    assert got[0] == pytest.approx(ref, rel=1e-12, abs=1e-15)


def test_estimator_holds_when_unobservable_and_respects_bounds(kernels):
    est = RKEstimator(kernels, theta0=0.5)
    th = est.update([0.3, 0.1, 0.2], [0.2, 0.1, 0.2], [1e-6, 0.0, -1e-6])  # (J0ᵀJ0) = 2e-12 < 1e-9
    assert th == [0.5] and est.last.held == (True,)
    th = est.update([1.0, 0.1, 0.2], [0.2, 0.1, 0.2], [-5e-3, 0.0, 5e-3])  # a huge error pushes down
    assert th == [0.05] and est.last.at_bound == (True,)


def test_estimator_multi_parameter_form(tmp_path):
    """With θ = (az13, az32): Δθ = μ (J0ᵀJ0 + δI)⁻¹ (∂F/∂θ)ᵀ e, checked against numpy."""
    import rkctl
    from rkctl.codegen import generate, load_plant

    out = generate(load_plant("tts"), tmp_path / "gen", theta=["az13", "az32"], kmax=1)
    k = rkctl.load(out, cache_dir=tmp_path / "cache")
    est = RKEstimator(k, theta0=[0.5, 0.5], mu=0.7, delta=1e-7, x_scale=1.0, theta_scale=1.0)  # the paper's raw units
    s = k.step_jacobians(X0, U0, [0.5, 0.5])
    e = np.array([2e-5, -1e-5, 1e-5])
    P = s.dtheta
    ref = np.array([0.5, 0.5]) + 0.7 * np.linalg.solve(P.T @ P + 1e-7 * np.eye(2), P.T @ e)
    got = est.update(list(s.x_next + e), list(s.x_next), list(P.ravel(order="F")))
    np.testing.assert_allclose(got, ref, rtol=1e-10)


def test_pure_estimator_update_is_the_class(kernels):
    est = RKEstimator(kernels, theta0=0.5)
    args = ([0.3, 0.14, 0.15], [0.29, 0.141, 0.149], [-5e-3, 2e-4, 5e-3])
    loop, held = estimator_update(FLOAT, [0.5], *args, 0.5, 1e-7, 1e-9, [0.05], [1.5], 3, 1)
    assert est.update(*args) == loop and held == [False]


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(Q=-1e-8), r"Q: covariance must be positive definite \[m\^2\]"),
        (dict(R=0.0), r"R: variances must be finite and > 0 \[m\^2\]"),
        (dict(R=np.ones((3, 3))), r"R: must be diagonal"),
        (dict(P0=np.diag([1.0, -1.0, 1.0])), r"P0: covariance must be positive definite"),
        (dict(P0=[[1, 2], [3, 4]]), r"P0: expected a scalar"),
        (dict(x0=[0.1, 0.2]), r"x0: expected shape \(3,\)"),
        (dict(gate_sigma=-1.0), r"gate_sigma: must be a finite number > 0"),
    ],
)
def test_ekf_bad_settings(kernels, kwargs, match):
    base = dict(Q=1e-8, R=1e-8, P0=1e-6, x0=X0)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        RKEKF(kernels, **base)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(mu=0.0), r"mu: step size must be in \(0, 1\]"),
        (dict(mu=1.5), r"mu: step size must be in \(0, 1\]"),
        (dict(delta=-1.0), r"delta: regularisation must be finite and >= 0"),
        (dict(theta_lo=1.0, theta_hi=0.5), r"theta_lo, theta_hi: for az13 theta_lo = 1.0 must be <= theta_hi = 0.5 \[-\]"),
        (dict(theta0=2.0), r"theta0: az13 = 2.0 \[-\] lies outside its bounds"),
        (dict(theta0=float("nan")), r"theta0: non-finite value nan in az13"),
    ],
)
def test_estimator_bad_settings(kernels, kwargs, match):
    base = dict(theta0=0.52)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        RKEstimator(kernels, **base)
