"""RK-NARMA-L2 and RK-GPC in closed loop on TTS-A."""

from __future__ import annotations

import numpy as np
import pytest

from rkctl.control.base import ControlStep
from rkctl.algebra.correction import gauss_newton_step, objective
from rkctl.control.gpc import GPCController
from rkctl.metrics import performance_index, task_share, tracking_after_steps
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.algebra.narma import narma_candidate
from rkctl.algebra.ops import FLOAT
from rkctl.runner import RunConfig, run_closed_loop
from tests.reference_tts import UMAX

CASES = ("nominal", "noise", "param")
LAM = 10 * (1 / 0.0154) ** 2
X0 = [0.29, 0.14, 0.14285482378199055]
U0 = [0.751862559445808e-4, 0.1669449768027751e-4]


PAPER = {"estimator": "paper"}


@pytest.fixture(scope="module")
def runs(kernels):
    """The paper's cases under the paper's estimator (the reproduction's preset)."""
    return {(c, case): run_closed_loop(RunConfig(controller=c, case=case, settings=PAPER), kernels=kernels) for c in ("narma-l2", "gpc")
            for case in CASES}


@pytest.mark.parametrize("ctrl", ["narma-l2", "gpc"])
def test_nominal_tracking(runs, ctrl):
    res = runs[(ctrl, "nominal")]
    e = tracking_after_steps(res.data["t"], res.data["r"], res.data["y"], res.scenario.changes)
    assert e["worst_error_after_settle"] <= 2e-3
    assert e["steady_state_error"] <= 0.5e-3


@pytest.mark.parametrize("ctrl", ["narma-l2", "gpc"])
def test_noise_tracking(runs, ctrl):
    res = runs[(ctrl, "noise")]
    e = tracking_after_steps(res.data["t"], res.data["r"], res.data["y"], res.scenario.changes)
    assert e["worst_error_after_settle"] <= 8e-3


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("ctrl", ["narma-l2", "gpc"])
def test_finite_and_within_bounds(runs, ctrl, case):
    d = runs[(ctrl, case)].data
    for key in ("y", "u", "ustar", "du", "x_hat", "theta_hat"):
        assert np.all(np.isfinite(d[key])), key
    assert np.all(d["u"] >= 0.0) and np.all(d["u"] <= UMAX)
    assert np.all(d["y"] >= 0.0) and np.all(d["y"] <= 0.6)
    assert not d["fallback"].any()


def test_summary_keys_and_consistency(runs):
    res = runs[("narma-l2", "param")]
    s = res.summary
    for key in ("J", "J_track", "J_du", "J_theta", "share", "t_ctrl_median_us", "t_ctrl_p99_us", "t_ctrl_max_us", "settings"):
        assert key in s
    assert s["J"] == pytest.approx(s["J_track"] + s["J_du"] + s["J_theta"], rel=1e-12)
    assert s["settings"]["lam"] == [pytest.approx(LAM)] * 2
    assert s["t_ctrl_median_us"] <= s["t_ctrl_p99_us"] <= s["t_ctrl_max_us"]
    # the parametric case really varied az13 in the plant, and the estimate follows it
    d = res.data
    assert np.ptp(d["theta_true"]) > 0.5
    assert np.sqrt(np.mean((d["theta_hat"][100:] - d["theta_true"][100:]) ** 2)) < 0.03


def test_j_near_independent_prototype(runs):
    """docs/assumptions.md: an independent prototype measured J = 2.249/2.254, 2.632/2.636, 3.530/3.528."""
    ref = {("narma-l2", "nominal"): 2.249, ("gpc", "nominal"): 2.254, ("narma-l2", "noise"): 2.632, ("gpc", "noise"): 2.636,
           ("narma-l2", "param"): 3.530, ("gpc", "param"): 3.528}
    for key, value in ref.items():
        assert runs[key].summary["J"] == pytest.approx(value, rel=0.01), key


def test_performance_index_by_hand():
    r = np.array([[1.0, 2.0], [1.0, 2.0], [2.0, 2.0], [2.0, 4.0]])
    y = np.array([[0.0, 0.0], [0.5, 1.0], [1.0, 1.0], [2.0, 3.0]])
    u = np.array([[0.0], [1.0], [3.0], [2.0]])
    tt = np.array([[1.0], [1.0], [2.0], [2.0]])
    th = np.array([[0.0], [0.5], [1.0], [1.5]])
    J = performance_index(r, y, u, [2.0], tt, th, start=2)
    # n = 2: ((2-1)/2)^2 + ((2-1)/2)^2 = 0.5 ; n = 3: 0 + (1/4)^2 = 0.0625
    assert J["J_track"] == pytest.approx(0.5 + 0.0625)
    # n = 2: ((3-1)/2)^2 = 1 ; n = 3: ((2-3)/2)^2 = 0.25
    assert J["J_du"] == pytest.approx(1.25)
    # n = 2: ((2-1)/2)^2 = 0.25 ; n = 3: ((2-1.5)/2)^2 = 0.0625
    assert J["J_theta"] == pytest.approx(0.3125)
    assert J["J"] == pytest.approx(0.5625 + 1.25 + 0.3125)


def test_task_share_definition():
    s = task_share(np.array([[3.0, 0.0], [1.0, 0.0]]), np.array([[1.0, 0.0], [-1.0, 2.0]]))
    np.testing.assert_allclose(s, [[75.0, 100.0], [50.0, 0.0]])


def test_narma_candidate_is_g_inverse(kernels):
    x, th, r = X0, [0.52], [0.30, 0.145]
    Y, dY = kernels.predict(x, [0.0, 0.0], th, 1)
    ref = np.linalg.solve(dY[0], np.array(r) - Y[0])
    got, ok = narma_candidate(FLOAT, kernels.call("predict_1").fast, x, th, [0.0, 0.0], r, [-1.0, -1.0], [1.0, 1.0], 2, 2)
    assert ok
    np.testing.assert_allclose(got, ref, rtol=1e-10)


def test_singular_g_is_regularised_and_flagged():
    def fake_predict_1(*args):
        return [0.1, 0.1, 1.0, 1.0, 1.0, 1.0]  # f, then G = [[1, 1], [1, 1]] column-major: singular

    u, ok = narma_candidate(FLOAT, fake_predict_1, [0.0] * 3, [0.5], [0.0, 0.0], [0.3, 0.3], [-10.0, -10.0], [10.0, 10.0], 2, 2)
    assert not ok
    assert all(np.isfinite(u))
    assert u[0] + u[1] == pytest.approx(0.2, rel=1e-6)  # still solves the consistent part


def test_gauss_newton_step_is_least_squares(kernels):
    """δu of eq. (41) equals numpy's least-squares solution of Jm δ = −ê (eq. 42), K = 3."""
    K = 3
    x, th, u, up = X0, [0.52], [0.8e-4, 0.2e-4], U0
    r = [0.30, 0.145] * K
    pred = kernels.predict_call(K).fast(*x, *u, *th)
    du = gauss_newton_step(FLOAT, pred, u, up, r, [LAM, LAM], K, 2, 2)
    Y, dY = kernels.predict(x, u, th, K)
    e_hat = np.concatenate([np.array(r) - Y.ravel(), np.sqrt(LAM) * (np.array(u) - up)])
    Jm = np.vstack([-dY.reshape(K * 2, 2), np.sqrt(LAM) * np.eye(2)])
    ref = np.linalg.lstsq(Jm, -e_hat, rcond=None)[0]
    np.testing.assert_allclose(du, ref, rtol=1e-9)
    # and it lowers objective (37)
    u_new = [u[0] + du[0], u[1] + du[1]]
    f0 = objective(pred, u, up, r, [LAM, LAM], K, 2)
    f1 = objective(kernels.predict_call(K).fast(*x, *u_new, *th), u_new, up, r, [LAM, LAM], K, 2)
    assert f1 < f0


def test_gpc_is_the_correction_from_previous_input(kernels):
    g = GPCController(kernels, u_init=U0, lam=LAM)
    r = [0.30, 0.145]
    u = g.make_step(X0, [0.52], r)
    pred = kernels.predict_call(1).fast(*X0, *U0, 0.52)
    du = gauss_newton_step(FLOAT, pred, U0, U0, r, [LAM, LAM], 1, 2, 2)
    np.testing.assert_allclose(u, np.clip(np.array(U0) + du, 0, UMAX), rtol=1e-12)
    assert g.last.ustar == tuple(U0)


def test_more_iterations_and_horizons_work(kernels):
    for K, it in ((1, 3), (5, 1), (5, 3)):
        res = run_closed_loop(RunConfig(controller="narma-l2", case="nominal", steps=300, settings={"horizon": K, "iterations": it}), kernels=kernels)
        # with a preview of K samples the controller moves K - 1 samples before a step: not an error
        e = tracking_after_steps(res.data["t"], res.data["r"], res.data["y"], res.scenario.changes, lead=K - 1)
        assert e["worst_error_after_settle"] <= 2e-3, (K, it)
        assert res.summary["settings"]["horizon"] == K


def test_expand_about_previous_is_close(kernels):
    a = run_closed_loop(RunConfig(case="nominal", steps=400), kernels=kernels)
    b = run_closed_loop(RunConfig(case="nominal", steps=400, settings={"expand_about": "previous"}), kernels=kernels)
    assert not np.array_equal(a.data["ustar"], b.data["ustar"])
    assert np.max(np.abs(a.data["u"] - b.data["u"])) < 1e-4 * UMAX  # docs/assumptions.md's prototype observation


def test_saturation_is_reported(kernels):
    n = NarmaL2Controller(kernels, u_init=U0, lam=LAM)
    u = n.make_step(X0, [0.52], [0.6, 0.001])  # far above: pump 1 to max, pump 2 to zero
    assert u == [UMAX, 0.0]
    assert n.last.saturated == (True, True)
    assert isinstance(n.last, ControlStep)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(horizon=0), "horizon: prediction horizon"),
        (dict(horizon=6), "horizon: prediction horizon"),
        (dict(iterations=0), "iterations: Gauss-Newton iterations"),
        (dict(lam=-1.0), r"lam: move penalty for u1 must be > 0"),
        (dict(u_init=[2e-4, 0.0]), r"u_init: u1 = 0.0002 \[m\^3/s\] outside its bounds"),
        (dict(expand_about="one"), "expand_about: expected 'zero' or 'previous'"),
    ],
)
def test_controller_bad_settings(kernels, kwargs, match):
    base = dict(u_init=U0, lam=LAM)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        NarmaL2Controller(kernels, **base)


def test_unknown_controller_and_case(kernels):
    with pytest.raises(ValueError, match="controller: expected one of"):
        run_closed_loop(RunConfig(controller="pid"), kernels=kernels)
    with pytest.raises(ValueError, match="case: unknown case 'windy'"):
        run_closed_loop(RunConfig(case="windy"), kernels=kernels)
    with pytest.raises(ValueError, match="settings: unknown setting 'lamda'"):
        run_closed_loop(RunConfig(settings={"lamda": 1.0}), kernels=kernels)
