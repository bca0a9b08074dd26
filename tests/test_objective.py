"""Objective (37) with output weights and input rate limits, in every controller that has them."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rkctl
from rkctl.algebra.correction import gauss_newton_step, objective
from rkctl.algebra.ops import FLOAT
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.settings import Settings

X = [0.30, 0.15, 0.20]
U = [6.0e-5, 2.0e-5]
UP = [5.0e-5, 3.0e-5]
TH = [0.5]


@pytest.fixture(scope="module")
def kernels():
    return rkctl.load("tts")


@pytest.mark.parametrize("K", [1, 3])
def test_weighted_gauss_newton_step_is_the_weighted_least_squares_solution(kernels, K):
    """δu = (JᵀWJ + Λ)⁻¹ (JᵀW(R − Ŷ) − Λ(u − u[n−1])), written here with numpy."""
    Y, dY = kernels.predict(X, U, TH, K)  # (K, ny), (K, ny, nu)
    r = np.tile([0.33, 0.12], K)
    lam = np.array([4e4, 9e4])
    w_y = [2.0, 0.25]
    pred = [*Y.ravel(), *np.transpose(dY.reshape(K * 2, 2)).ravel()]  # Ŷ k-major, then ∂Ŷ/∂u column-major
    du = gauss_newton_step(FLOAT, pred, U, UP, list(r), list(lam), K, 2, 2, w_y)
    J = dY.reshape(K * 2, 2)
    W = np.diag(np.tile(w_y, K))
    ref = np.linalg.solve(J.T @ W @ J + np.diag(lam), J.T @ W @ (r - Y.ravel()) - lam * (np.array(U) - UP))
    np.testing.assert_allclose(du, ref, rtol=1e-10)
    # and it minimises the linearised weighted objective: a flipped weight gives another step
    du_flip = gauss_newton_step(FLOAT, pred, U, UP, list(r), list(lam), K, 2, 2, w_y[::-1])
    assert not np.allclose(du_flip, ref, rtol=1e-3)


def test_unit_weights_are_the_paper_objective_to_the_bit(kernels):
    Y, dY = kernels.predict(X, U, TH, 2)
    pred = [*Y.ravel(), *np.transpose(dY.reshape(4, 2)).ravel()]
    r = [0.33, 0.12, 0.33, 0.12]
    assert gauss_newton_step(FLOAT, pred, U, UP, r, [4e4, 4e4], 2, 2, 2, [1.0, 1.0]) == gauss_newton_step(FLOAT, pred, U, UP, r, [4e4, 4e4], 2, 2, 2)
    assert objective(pred, U, UP, r, [4e4, 4e4], 2, 2, [1.0, 1.0]) == objective(pred, U, UP, r, [4e4, 4e4], 2, 2)
    w = objective(pred, U, UP, r, [4e4, 4e4], 2, 2, [4.0, 1.0])
    e = np.array(r) - Y.ravel()
    assert w == pytest.approx(4 * (e[0] ** 2 + e[2] ** 2) + e[1] ** 2 + e[3] ** 2 + 4e4 * sum((a - b) ** 2 for a, b in zip(U, UP)), rel=1e-12)


def test_default_output_scales(kernels):
    t = Settings.resolve(kernels.manifest)
    assert t.y_scale == [1.0, 1.0] and t.output_weights == [1.0, 1.0]  # the tanks' outputs share a unit
    assert t.du_max == [math.inf, math.inf]
    with pytest.raises(ValueError, match=r"y_scale: scale of output y2 must be finite and > 0 \[m\]"):
        t.y_scale = [1.0, 0.0]
    with pytest.raises(ValueError, match="du_max: rate limit of input u1"):
        t.du_max = [-1.0, 1.0]
    t.du_max = [None, 1e-6]
    assert t.du_max == [math.inf, 1e-6]


DU = 2.0e-6  # [m^3/s per sample]: a fifth of the full pump range over 10 samples


@pytest.mark.parametrize("controller", ["narma-l2", "gpc"])
def test_rate_limited_run_respects_the_limit_and_fused_equals_object(kernels, controller):
    tun = {"du_max": [DU, DU], "y_scale": [1.0, 2.0]}
    runs = {mode: run_closed_loop(RunConfig(controller=controller, case="nominal", steps=400, settings=tun, mode=mode), kernels=kernels)
            for mode in ("object", "fused")}
    u = runs["object"].data["u"]
    du = np.abs(np.diff(np.vstack([kernels.manifest.scenarios["TTS-A"]["u_init"], u]), axis=0))
    assert du.max() <= DU * (1 + 1e-12)
    assert du.max() >= 0.999 * DU  # the limit is active after the set-point steps: the test can fail
    for key in ("u", "y", "theta_hat", "x_hat"):
        assert np.array_equal(runs["object"].data[key], runs["fused"].data[key]), key
    free = run_closed_loop(RunConfig(controller=controller, case="nominal", steps=400), kernels=kernels)
    assert np.abs(np.diff(free.data["u"], axis=0)).max() > 2 * DU  # without it, the moves are larger


def test_output_weight_shifts_tracking_towards_the_weighted_output(kernels):
    """A small scale on h2 (large weight) tracks h2 better and h1 worse than the unweighted loop."""
    base = run_closed_loop(RunConfig(controller="gpc", case="nominal", steps=400), kernels=kernels)
    heavy = run_closed_loop(RunConfig(controller="gpc", case="nominal", steps=400, settings={"y_scale": [1.0, 0.1]}), kernels=kernels)
    e = lambda res, j: float(np.sum((res.data["r"][2:, j] - res.data["y"][2:, j]) ** 2))  # noqa: E731
    assert e(heavy, 1) < e(base, 1)
    assert e(heavy, 0) > e(base, 0)


def test_pi_and_nmpc_honour_the_rate_limit(kernels):
    for controller in ("pi", "nmpc"):
        res = run_closed_loop(RunConfig(controller=controller, case="nominal", steps=160, settings={"du_max": [DU, DU]}), kernels=kernels)
        u = res.data["u"]
        du = np.abs(np.diff(np.vstack([kernels.manifest.scenarios["TTS-A"]["u_init"], u]), axis=0))
        assert du.max() <= DU * (1 + 1e-9), controller
