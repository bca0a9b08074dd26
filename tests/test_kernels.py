"""Loaded kernels against independent references."""

from __future__ import annotations


import casadi as ca
import numpy as np
import pytest

from rkctl.codegen import load_plant
from rkctl.codegen.kernel_specs import controller_kernels, model_symbols
from tests.reference_tts import UMAX, tts_rk4

RNG = np.random.default_rng(12345)
POINTS = [
    (np.array([0.29, 0.14, 0.1429]), np.array([0.752, 0.167]) * UMAX, 0.52),
    *[
        (RNG.uniform(0.05, 0.55, 3), RNG.uniform(0.0, UMAX, 2), float(RNG.uniform(0.3, 0.8)))
        for _ in range(8)
    ],
]


@pytest.fixture(scope="module")
def symbolic():
    plant = load_plant("tts")
    return {k.key: k.function for k in controller_kernels(model_symbols(plant, ["az13"], 1e-3), 5)}


def _flat(dm_list):
    return np.concatenate([np.asarray(ca.DM(v).full(), float).ravel(order="F") for v in dm_list])


@pytest.mark.parametrize("x,u,th", POINTS)
def test_compiled_equals_symbolic(kernels, symbolic, x, u, th):
    for key, fn in symbolic.items():
        args = [x, u, [th]] if fn.n_in() == 3 else [x, u]
        ref = _flat(fn(*args))
        got = np.array(kernels.call(key)(*np.concatenate([np.ravel(a) for a in args]).tolist()))
        assert got.shape == ref.shape, key
        err = np.abs(got - ref) / np.maximum(1.0, np.abs(ref))
        assert err.max() <= 1e-13, (key, err.max())


@pytest.mark.parametrize("x,u,th", POINTS)
def test_step_equals_numpy_rk4(kernels, x, u, th):
    x_next, y_next = kernels.step(x, u, th)
    ref = tts_rk4(x, u, az13=th, eps=1e-3)
    assert np.max(np.abs(x_next - ref)) <= 1e-12
    np.testing.assert_array_equal(y_next, x_next[:2])


def _fd(fun, z, h):
    cols = []
    for i in range(len(z)):
        dz = np.zeros_like(z)
        dz[i] = h[i]
        cols.append((fun(z + dz) - fun(z - dz)) / (2 * h[i]))
    return np.column_stack(cols)


def _assert_jac_close(J, Jfd, rel=1e-6):
    for j in range(J.shape[1]):
        scale = max(np.max(np.abs(J[:, j])), 1e-300)
        assert np.max(np.abs(J[:, j] - Jfd[:, j])) <= rel * scale, (j, J[:, j], Jfd[:, j])


@pytest.mark.parametrize("x,u,th", POINTS)
def test_step_jacobians_match_central_differences(kernels, x, u, th):
    xn, A, B, P = kernels.step_jacobians(x, u, th)
    np.testing.assert_allclose(xn, kernels.step(x, u, th)[0], rtol=0, atol=0)
    _assert_jac_close(A, _fd(lambda z: tts_rk4(z, u, th), x, [1e-6] * 3))
    _assert_jac_close(B, _fd(lambda z: tts_rk4(x, z, th), u, [1e-6 * UMAX] * 2))
    _assert_jac_close(P, _fd(lambda z: tts_rk4(x, u, z[0]), np.array([th]), [1e-6]))


@pytest.mark.parametrize("K", [1, 2, 5])
@pytest.mark.parametrize("x,u,th", POINTS[:4])
def test_prediction_and_input_jacobian(kernels, x, u, th, K):
    def ref_Y(uu):
        xs, ys = np.array(x), []
        for _ in range(K):
            xs = tts_rk4(xs, uu, th)
            ys.append(xs[:2])
        return np.concatenate(ys)

    Y, dY = kernels.predict(x, u, th, K)
    assert Y.shape == (K, 2) and dY.shape == (K, 2, 2)
    assert np.max(np.abs(Y.ravel() - ref_Y(u))) <= 1e-12
    _assert_jac_close(dY.reshape(K * 2, 2), _fd(ref_Y, u, [1e-6 * UMAX] * 2))


def test_prediction_returns_fresh_arrays_and_checks_K_every_call(kernels):
    """The per-K fast path: each call's arrays are its own (a later call does not change them); a bad K is refused every time."""
    x, u, th = (np.array(v, dtype=float) for v in POINTS[1])
    Y, dY = kernels.predict(x, u, th, 3)
    Y0, dY0 = Y.copy(), dY.copy()
    Y2, dY2 = kernels.predict(x * 0.5, u, th, 3)
    np.testing.assert_array_equal(Y, Y0)
    np.testing.assert_array_equal(dY, dY0)
    assert not np.array_equal(Y2, Y0) and Y.flags.c_contiguous and dY.flags.c_contiguous
    np.testing.assert_array_equal(kernels.predict(x, u, th, np.int64(3))[1], dY0)
    for bad in (3.0, True, 0, kernels.kmax + 1):
        with pytest.raises(ValueError, match="K: prediction horizon"):
            kernels.predict(x, u, th, bad)
    with pytest.raises(ValueError, match="x"):
        kernels.predict([np.nan, 0.1, 0.1], u, th, 3)


def test_ekf_predict_is_step_jac_plus_measurement(kernels):
    x, u, th = POINTS[3]
    e = kernels.ekf_predict(x, u, th)
    s = kernels.step_jacobians(x, u, th)
    np.testing.assert_array_equal(e.x_next, s.x_next)
    np.testing.assert_array_equal(e.A, s.A)
    np.testing.assert_array_equal(e.dtheta, s.dtheta)
    np.testing.assert_array_equal(e.m_next, s.x_next)  # all three levels measured
    np.testing.assert_array_equal(e.H_next, np.eye(3))
    m, H = kernels.measure(x, u)
    np.testing.assert_array_equal(m, x)
    np.testing.assert_array_equal(H, np.eye(3))


def test_rk4_step_within_rk4_error_of_cvodes():
    """One RK4 step of length Ts vs CVODES at rtol = 1e-12 on the same ODE."""
    plant = load_plant("tts")
    ms = model_symbols(plant, ["az13"], 1e-3)
    x0 = np.array([0.29, 0.14, 0.1429])
    u0 = np.array([0.752, 0.167]) * UMAX
    ode = {"x": ms.x, "p": ca.vertcat(ms.u, ms.theta), "ode": ms.rhs(ms.x, ms.u, ms.theta)}
    sim = ca.integrator("F", "cvodes", ode, 0.0, plant.Ts, {"reltol": 1e-12, "abstol": 1e-14})
    ref = sim(x0=x0, p=np.r_[u0, 0.52])["xf"].full().ravel()
    rk = tts_rk4(x0, u0, 0.52)
    assert np.max(np.abs(rk - ref)) <= 1e-6
    # and away from steady state, after a step in u
    u1 = np.array([1.0, 0.0]) * UMAX
    ref = sim(x0=x0, p=np.r_[u1, 0.52])["xf"].full().ravel()
    assert np.max(np.abs(tts_rk4(x0, u1, 0.52) - ref)) <= 1e-6


@pytest.mark.parametrize(
    "x",
    [
        [0.3, 0.1, 0.3],  # h1 = h3
        [0.2, 0.2, 0.2],  # all equal
        [0.0, 0.0, 0.0],  # empty tanks
        [0.0, 0.1, 0.0],
    ],
)
def test_smoothed_jacobians_finite_at_kinks(kernels, x):
    for u in ([0.0, 0.0], [UMAX, UMAX]):
        s = kernels.step_jacobians(x, u, 0.52)
        assert all(np.all(np.isfinite(a)) for a in s)
        Y, dY = kernels.predict(x, u, 0.52, 5)
        assert np.all(np.isfinite(Y)) and np.all(np.isfinite(dY))


def test_exact_model_jacobian_is_nan_at_kink():
    """Why the controller model is smoothed: with eps = 0 the Jacobian is 0·inf at h1 = h3."""
    plant = load_plant("tts")
    ks = {k.key: k.function for k in controller_kernels(model_symbols(plant, ["az13"], 0.0), 1)}
    A = ks["step_jac"]([0.3, 0.1, 0.3], [0, 0], [0.52])[1].full()
    assert not np.all(np.isfinite(A))


def test_subnormals_survive_loading(kernels):
    """No -ffast-math: loading the library must not switch on flush-to-zero."""
    tiny = 2.2250738585072014e-308
    assert tiny / 4.0 > 0.0
    assert np.float64(tiny) / 4.0 > 0.0
    kernels.step([0.29, 0.14, 0.14], [5e-5, 1e-5], 0.52)
    assert tiny / 4.0 > 0.0


def test_stagewise_sensitivity_equals_ad_through_the_step(symbolic):
    """Eq. (24)-(28), (33), (36) written out stage by stage == CasADi AD of the whole RK4 step."""
    plant = load_plant("tts")
    ms = model_symbols(plant, ["az13"], 1e-3)
    xn = ms.step(ms.x, ms.u)
    ad = ca.Function("ad", [ms.x, ms.u, ms.theta], [xn, *(ca.jacobian(xn, v) for v in (ms.x, ms.u, ms.theta))])
    K = 3
    xk, Y = ms.x, []
    for _ in range(K):
        xk = ms.step(xk, ms.u)
        Y.append(plant.g(xk, ms.u))
    adY = ca.Function("adY", [ms.x, ms.u, ms.theta], [ca.jacobian(ca.vertcat(*Y), ms.u)])
    for x, u, th in POINTS:
        ref = [np.asarray(v.full()) for v in ad(x, u, th)]
        got = [np.asarray(v.full()) for v in symbolic["step_jac"](x, u, th)]
        for r, g in zip(ref, got):
            assert np.max(np.abs(r - g)) <= 1e-13 * max(1.0, np.max(np.abs(r)))
        r = adY(x, u, th).full()
        g = symbolic[f"predict_{K}"](x, u, th)[1].full()
        assert np.max(np.abs(r - g)) <= 1e-13 * np.max(np.abs(r))
