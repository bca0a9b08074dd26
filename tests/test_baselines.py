"""PI and nonlinear-MPC baselines: tracking, optimality, tuning rule, anti-windup."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from rkctl.algebra.correction import objective
from rkctl.control.gpc import GPCController
from rkctl.metrics import tracking_after_steps
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.baselines.nmpc import NMPCController
from rkctl.baselines.pi import PIController, PIGains, fit_fopdt, simc_tuning
from rkctl.baselines.symbolic import symbolic_model
from rkctl.runner import RunConfig, run_closed_loop

X0 = [0.29, 0.14, 0.14285482378199055]
U0 = [0.751862559445808e-4, 0.1669449768027751e-4]


@pytest.fixture(scope="module")
def nominal_runs(kernels):
    return {c: run_closed_loop(RunConfig(controller=c, case="nominal"), kernels=kernels) for c in ("pi", "nmpc")}


@pytest.mark.parametrize("ctrl", ["pi", "nmpc"])
def test_baselines_track_nominal_within_2mm(nominal_runs, ctrl):
    res = nominal_runs[ctrl]
    d = res.data
    err = tracking_after_steps(d["t"], d["r"], d["y"], res.scenario.changes, settle=60.0)
    assert err["worst_error_after_settle"] <= 2e-3
    lo, hi = np.asarray(res.kernels.u_lo), np.asarray(res.kernels.u_hi)
    assert np.all(np.isfinite(d["u"])) and np.all(d["u"] >= lo) and np.all(d["u"] <= hi)


def _rounding_allowance(pred: list[float], u: list[float], up: list[float], lam: list[float], F: float, rows: int) -> float:
    """Bound on the rounding error of evaluating F (eq. 37) in double precision.

    Each predicted output carries a rounding error of at most ~64 ulps of its
    size (one RK4 step chain, C and CasADi evaluating in different orders);
    F = Σe² then moves by ≤ 2·Σ|e|·δy + rows·δy², and the move term by
    ≤ 2·Σλ|Δu|·4 ulp(u). This is the only slack: the optimum may tie the
    Gauss-Newton point, it may never be worse by more than rounding.
    """
    dy = 64 * np.finfo(float).eps * max(abs(v) for v in pred[:rows])
    du_round = sum(2 * l * abs(a - b) * 4 * np.spacing(max(abs(a), abs(b), 1e-300)) for l, a, b in zip(lam, u, up))
    return 2 * math.sqrt(rows * F) * dy + rows * dy * dy + du_round


def test_nmpc_objective_never_above_one_step_gauss_newton(kernels, nominal_runs):
    """At every sample of the nominal NMPC run: F(u_NMPC) <= F(u_GN) from the same x̂, θ̂, u[n−1], r."""
    res = nominal_runs["nmpc"]
    d, sc, st = res.data, res.scenario, res.settings
    K, lam = int(st["horizon"]), st["lam"]
    nar = NarmaL2Controller(kernels, u_init=sc.u_init, lam=lam, horizon=K)
    gpc = GPCController(kernels, u_init=sc.u_init, lam=lam, horizon=K)
    pk = kernels.predict_call(K)
    strictly_better = 0
    for n in range(len(d["t"])):
        up = list(sc.u_init) if n == 0 else [float(v) for v in d["u"][n - 1]]
        x, th, rp = [float(v) for v in d["x_hat"][n]], [float(v) for v in d["theta_hat"][n]], sc.preview(n, K)
        nar.u_prev = gpc.u_prev = up
        um = [float(v) for v in d["u"][n]]
        pm = pk(*x, *um, *th)
        fm = objective(pm, um, up, rp, lam, K, kernels.ny)
        for ctrl in (nar, gpc):
            ug = ctrl.make_step(x, th, rp)
            pg = pk(*x, *ug, *th)
            fg = objective(pg, ug, up, rp, lam, K, kernels.ny)
            assert fm <= fg + _rounding_allowance(pg, ug, up, lam, fg, K * kernels.ny), (n, ctrl.name, fm, fg)
            strictly_better += fm < fg * (1 - 1e-9)
    assert strictly_better > 0  # the optimum does differ somewhere: the comparison is not vacuous


def test_nmpc_step_is_box_constrained_minimum(kernels):
    """Independent check of the optimum at a transient: no point of a fine grid around it is lower,
    and the projected gradient (CasADi AD of an independently written F) vanishes."""
    lam = kernels.manifest.settings["lam"]
    ctrl = NMPCController(kernels, u_init=U0, lam=lam, horizon=3)
    x = [0.30, 0.15, 0.14]
    r = [0.35, 0.17] * 3
    u = ctrl.make_step(x, [0.52], r)
    sm = symbolic_model(kernels)
    us = ca.SX.sym("u", 2)
    Y = sm.predict_expr(ca.DM(x), us, ca.DM([0.52]), 3)
    F = ca.sumsqr(ca.DM(r) - Y) + sum(lam[j] * (us[j] - U0[j]) ** 2 for j in range(2))
    Ff = ca.Function("F", [us], [F, ca.gradient(F, us)])
    f0, g0 = (np.asarray(v).ravel() for v in Ff(u))
    hi = kernels.u_hi
    for j in range(2):
        at_hi, at_lo = u[j] >= hi[j], u[j] <= 0.0
        if at_hi:
            assert g0[j] <= 0
        elif at_lo:
            assert g0[j] >= 0
        else:
            assert abs(g0[j]) * hi[j] <= 1e-9 * max(float(f0[0]), 1e-12)
    grid = np.linspace(-1, 1, 41)
    for a in grid:
        for b in grid:
            cand = [min(max(u[0] + a * 1e-6, 0.0), hi[0]), min(max(u[1] + b * 1e-6, 0.0), hi[1])]
            assert float(Ff(cand)[0]) >= float(f0[0]) * (1 - 1e-12)


def test_nmpc_horizon_beyond_kmax_runs_in_the_loop(kernels):
    K = kernels.kmax + 3
    res = run_closed_loop(RunConfig(controller="nmpc", case="nominal", steps=120, settings={"horizon": K}), kernels=kernels)
    assert res.settings["horizon"] == K
    assert np.all(np.isfinite(res.data["u"]))
    assert res.summary["ill_conditioned_samples"] == 0  # IPOPT reported success at every sample


def test_symbolic_model_matches_generated_predictions(kernels):
    """The CasADi rebuild used by NMPC reproduces predict_K of the compiled C, K = 1..kmax."""
    sm = symbolic_model(kernels)
    rng = np.random.default_rng(3)
    x, u, th = ca.SX.sym("x", 3), ca.SX.sym("u", 2), ca.SX.sym("t", 1)
    for K in range(1, kernels.kmax + 1):
        f = ca.Function("p", [x, u, th], [sm.predict_expr(x, u, th, K)])
        for _ in range(3):
            xs = list(rng.uniform(0.05, 0.5, 3))
            us = list(rng.uniform(0, 1e-4, 2))
            ts = [float(rng.uniform(0.3, 0.8))]
            Y, _ = kernels.predict(xs, us, ts, K)
            np.testing.assert_allclose(np.asarray(f(xs, us, ts)).ravel(), Y.ravel(), rtol=1e-12, atol=1e-14)


def test_fopdt_fit_recovers_a_first_order_system():
    """Two-point fit on an exact ZOH-sampled first-order lag k/(τs+1): τ within 1 %, θ ≈ 0."""
    k_true, tau_true, Ts = 3.5, 40.0, 1.0
    a = math.exp(-Ts / tau_true)
    A, B, C, D = np.array([[a]]), np.array([[k_true * (1 - a)]]), np.array([[1.0]]), np.array([[0.0]])
    m = fit_fopdt(A, B, C, D, 0, 0, Ts)
    assert m.gain == pytest.approx(k_true, rel=1e-12)
    assert m.tau == pytest.approx(tau_true, rel=0.01)
    assert 0 <= m.delay <= 0.02 * tau_true


def test_fopdt_fit_rejects_an_unstable_linearisation():
    with pytest.raises(ValueError, match="not stable"):
        fit_fopdt(np.array([[1.01]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]]), 0, 0, 1.0)


def test_simc_rule_on_the_tts(kernels):
    """SIMC formulas applied to the fitted models; gains positive; RGA rows sum to one."""
    t = simc_tuning(kernels, X0, U0, [0.52], tau_c=[12.0, 9.0])
    for i, m in enumerate(t.models):
        theta_e = m.delay + 0.5 * kernels.Ts
        assert t.Kc[i] == pytest.approx(m.tau / (m.gain * (t.tau_c[i] + theta_e)))
        assert t.tau_i[i] == pytest.approx(min(m.tau, 4 * (t.tau_c[i] + theta_e)))
        assert m.gain > 0 and m.tau > 0
    np.testing.assert_allclose(t.rga.sum(axis=1), 1.0, rtol=1e-12)
    # independent reference: implicit-function gain of the continuous smoothed ODE at the operating
    # point, dx_ss/du = −f_x⁻¹ f_u (a fixed point of RK4 is a zero of f, and its gain is the ODE's).
    # x0 is the exact plant's steady state; the ε-smoothed model drifts there (ḣ2 ≈ −1.1e-5 m/s, as
    # h3 − h2 = 2.9 mm is comparable to ε = 1 mm), so the two gains agree to 1e-3, not to rounding.
    from rkctl.codegen.kernel_specs import model_symbols
    from rkctl.baselines.symbolic import load_declared_plant

    ms = model_symbols(load_declared_plant(kernels), tuple(kernels.theta_names), kernels.eps)
    f = ms.rhs(ms.x, ms.u, ms.theta)
    jac = ca.Function("j", [ms.x, ms.u, ms.theta], [ca.jacobian(f, ms.x), ca.jacobian(f, ms.u)])
    fx, fu = (np.asarray(v) for v in jac(X0, U0, [0.52]))
    G = (-np.linalg.solve(fx, fu))[:2]  # outputs are h1, h2
    assert t.models[0].gain == pytest.approx(G[0, 0], rel=1e-3)
    assert t.models[1].gain == pytest.approx(G[1, 1], rel=1e-3)
    np.testing.assert_allclose(t.rga, G * np.linalg.inv(G).T, rtol=1e-3)
    with pytest.raises(ValueError, match="tau_c"):
        simc_tuning(kernels, X0, U0, [0.52], tau_c=-1.0)


def _pi(kernels, Kc=1e-3, ti=50.0, tt=50.0) -> PIController:
    from rkctl.baselines.pi import FOPDT

    tun = PIGains((Kc, Kc), (ti, ti), (tt, tt), (10.0, 10.0), (FOPDT(1.0, 1.0, 0.0),) * 2, np.eye(2))
    return PIController(kernels, u_init=U0, gains=tun)


def test_pi_bumpless_start_and_discrete_law(kernels):
    pi = _pi(kernels)
    u0 = pi.make_step(X0, [0.52], [0.30, 0.14])  # error of 1 cm on y1 at the first sample
    assert u0 == pytest.approx(U0, rel=1e-12)  # bumpless: the first command is u[−1]
    u1 = pi.make_step(X0, [0.52], [0.30, 0.14])  # same error: integral grew by Kc·Ts/τI·e
    assert u1[0] - u0[0] == pytest.approx(1e-3 * 1.0 / 50.0 * 0.01, rel=1e-9)
    assert u1[1] == pytest.approx(U0[1], rel=1e-12)


def test_pi_back_calculation_leaves_saturation_at_once(kernels):
    """After a long unreachable demand, the command leaves the bound as soon as the error reverses."""
    pi = _pi(kernels, Kc=1e-3, ti=20.0, tt=20.0)
    for _ in range(500):
        u = pi.make_step([0.1, 0.14, 0.12], [0.52], [0.5, 0.14])  # 40 cm error: u1 pinned at umax
    assert u[0] == kernels.u_hi[0]
    u = pi.make_step([0.6, 0.14, 0.12], [0.52], [0.5, 0.14])  # now 10 cm above the reference
    assert u[0] < kernels.u_hi[0]
    # without anti-windup the integral would have grown by 500·Kc·Ts/τI·0.4 = 1e-2 (100x umax)
    assert pi.integral[0] < 2 * kernels.u_hi[0]


def test_pi_and_nmpc_reject_bad_settings(kernels):
    lam = kernels.manifest.settings["lam"]
    with pytest.raises(ValueError, match="horizon"):
        NMPCController(kernels, u_init=U0, lam=lam, horizon=0)
    with pytest.raises(ValueError, match="nmpc_tol"):
        NMPCController(kernels, u_init=U0, lam=lam, nmpc_tol=0.0)
    with pytest.raises(ValueError, match="u_init"):
        NMPCController(kernels, u_init=[2e-4, 0.0], lam=lam)
    with pytest.raises(ValueError, match="r_preview"):
        NMPCController(kernels, u_init=U0, lam=lam, horizon=2).make_step(X0, [0.52], [0.3, 0.14])
    with pytest.raises(ValueError, match="r_preview"):
        _pi(kernels).make_step(X0, [0.52], [0.3])
    with pytest.raises(ValueError, match="controller"):
        RunConfig(controller="pid", case="nominal", steps=10)
