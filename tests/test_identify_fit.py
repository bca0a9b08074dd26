"""The identification fit against an independent reference, its intervals' coverage, and unidentifiable requests.

The reference (tests/identify_reference.py) is the test plant written again
in numpy, fitted by single-shooting Gauss-Newton with a finite-difference
Jacobian; the data come from the exact plant (ε = 0, 5 RK4 sub-steps per sample).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import identify_reference as ref
from rkctl.codegen import load_plant
from rkctl.identify.experiment import Experiment
from rkctl.identify.fit import fit
from rkctl.identify.problem import fit_model
from rkctl.identify.profile import profile_intervals
from rkctl.identify.uncertainty import gauss_newton, identifiability

SIGMA = np.array([0.002, 0.05])  # level [m], temperature [degC]
TRUE = {"a": 1.2e-4, "eta": 0.7, "k": 2.5}
NAMES = ["a", "eta", "k"]


@pytest.fixture(scope="module")
def plant():
    return load_plant(str(ref.PLANT_FILE))


@pytest.fixture(scope="module")
def model(plant, cache_dir):
    return fit_model(plant, NAMES, cache_dir=cache_dir)


def _experiment(seed: int, N: int = 400, true: dict = TRUE, P: float = 30.0) -> Experiment:
    U, M = ref.data(seed, N, true, SIGMA, P=P)
    return Experiment(f"seed{seed}", np.arange(N, dtype=float), U, M)


def test_fit_equals_the_finite_difference_reference(model):
    e = _experiment(1)
    start = np.array([1e-4, 0.8, 2.0])
    r = fit(model, [e], SIGMA, start)
    assert r.converged, r.message
    th, x0, cov = ref.gauss_newton(e.m, e.u, SIGMA, NAMES, start, e.m[0], model.eps)
    np.testing.assert_allclose(r.theta, th, rtol=2e-5)
    np.testing.assert_allclose(r.x0[0], x0, rtol=1e-6, atol=1e-7)
    gn = gauss_newton(r)
    np.testing.assert_allclose(gn.cov, cov, rtol=2e-3)  # the FD Jacobian's error, not the fit's


def test_jacobian_is_the_derivative_of_the_free_simulation(model):
    e = _experiment(2, N=200)
    r = fit(model, [e], SIGMA, np.array([1.1e-4, 0.75, 2.2]))
    v0 = np.concatenate([r.x0[0], r.theta])

    def resid(v):
        p = {**ref.NOMINAL, **dict(zip(NAMES, v[2:]))}
        return ((e.m - ref.simulate(v[:2], e.u, p, model.eps)) / SIGMA).ravel()

    J = np.empty_like(r.jacobian)
    for i in range(len(v0)):
        d = np.zeros_like(v0)
        d[i] = 1e-6 * abs(v0[i])
        J[:, i] = -(resid(v0 + d) - resid(v0 - d)) / (2 * d[i])
    np.testing.assert_allclose(r.jacobian, J, rtol=1e-5, atol=1e-6 * np.abs(J).max())


def test_far_starts_converge_to_the_same_estimate(model):
    e = _experiment(3)
    base = fit(model, [e], SIGMA, np.array([1e-4, 0.8, 2.0]))
    for start in ([2e-5, 0.16, 0.4], [5e-4, 1.5, 10.0], [1e-3, 0.1, 20.0]):  # 0.2x .. 5x nominal, and the bounds
        r = fit(model, [e], SIGMA, np.array(start))
        assert r.converged, (start, r.message)
        np.testing.assert_allclose(r.theta, base.theta, rtol=1e-4)


def test_two_experiments_share_theta_and_keep_their_initial_states(model):
    e1, e2 = _experiment(4, N=300), _experiment(5, N=250)
    r = fit(model, [e1, e2], SIGMA, np.array([1e-4, 0.8, 2.0]))
    assert r.converged and r.x0.shape == (2, 2) and r.jacobian.shape[1] == 2 * 2 + 3
    single = [fit(model, [e], SIGMA, np.array([1e-4, 0.8, 2.0])) for e in (e1, e2)]
    se_joint = gauss_newton(r).se
    assert np.all(se_joint < np.minimum(*[gauss_newton(s).se for s in single]))  # more data, smaller errors
    assert abs(r.cost - sum(s.cost for s in single)) < 0.05 * r.cost  # the same model explains both


def test_missing_measurements_are_left_out(model):
    e = _experiment(6)
    m = e.m.copy()
    m[100:160, 0] = np.nan  # a level sensor dropout
    r = fit(model, [Experiment("gaps", e.t, e.u, m)], SIGMA, np.array([1e-4, 0.8, 2.0]))
    assert r.converged and r.n_obs == m.size - 60
    assert np.all(np.abs(r.theta - np.array([TRUE[n] for n in NAMES])) < 5 * gauss_newton(r).se)


def test_parameters_stay_within_their_declared_bounds(plant, cache_dir):
    tight = replace(plant, parameters=[replace(q, lo=3.0, value=3.5) if q.name == "k" else q for q in plant.parameters])
    m = fit_model(tight, ["a", "k"], cache_dir=cache_dir)
    r = fit(m, [_experiment(7, true={"a": 1.2e-4, "k": 2.5})], SIGMA, np.array([1e-4, 4.0]))  # the true k lies below the bound
    assert r.converged and r.theta[1] == pytest.approx(3.0) and r.at_bound == (False, True)


def test_intervals_cover_the_true_values(model):
    """30 seeds: Gauss-Newton and profile intervals each contain the truth in >= 25 (expected 28.5; P(<= 24) = 0.2 %)."""
    true = np.array([TRUE[n] for n in NAMES])
    hit_gn, hit_pl, z = [], [], []
    for seed in range(30):
        e = _experiment(100 + seed, N=300)
        r = fit(model, [e], SIGMA, np.array([1e-4, 0.8, 2.0]))
        gn = gauss_newton(r)
        I = gn.interval
        hit_gn.append((I[:, 0] <= true) & (true <= I[:, 1]))
        z.append((r.theta - true) / gn.se)
        if seed < 10:
            P = profile_intervals(r, gn).interval
            hit_pl.append((P[:, 0] <= true) & (true <= P[:, 1]))
    assert np.all(np.sum(hit_gn, axis=0) >= 25), np.sum(hit_gn, axis=0)
    assert np.all(np.sum(hit_pl, axis=0) >= 8), np.sum(hit_pl, axis=0)  # 10 seeds: P(<= 7) = 1 %
    sd = np.std(z, axis=0)
    assert np.all((sd > 0.7) & (sd < 1.35)), sd  # errors in standard-error units: spread ~1


def test_a_parameter_the_data_do_not_excite_is_not_identifiable(plant, cache_dir):
    m = fit_model(plant, ["a", "eta"], cache_dir=cache_dir)
    e = _experiment(8, P=0.0)  # the Peltier element never runs: eta has no effect on these data
    r = fit(m, [e], SIGMA, np.array([1e-4, 0.8]))
    idf = identifiability(r)
    assert idf.unidentifiable == ("eta",) and idf.rank == idf.n - 1
    gn = gauss_newton(r)
    assert np.isnan(gn.se[1]) and np.isfinite(gn.se[0])
    assert abs(r.theta[0] - TRUE["a"]) < 5 * gn.se[0]  # the other parameter is still determined


def test_two_parameters_that_enter_as_a_product_are_reported_as_such(plant, cache_dir):
    m = fit_model(plant, ["eta", "gain"], cache_dir=cache_dir)
    e = _experiment(9, true={"eta": 0.7})
    r = fit(m, [e], SIGMA, np.array([0.8, 1.0]))
    idf = identifiability(r)
    assert set(idf.unidentifiable) == {"eta", "gain"}
    (d,) = [d for d in idf.directions if d["structural"]]
    w = dict(d["combination"])
    assert w["eta"] == pytest.approx(-w["gain"], rel=1e-3)  # equal and opposite relative changes: only the product counts
    assert r.theta[0] * r.theta[1] == pytest.approx(0.7, rel=5e-3)
    assert np.all(np.isnan(gauss_newton(r).cov))


def test_profile_ends_are_where_the_likelihood_ratio_is_3_84(model):
    """Each end, re-fitted with the parameter held there, lies at Δχ²/s² = 1.96² (within the search's 0.01 in ρ)."""
    U, M = ref.data(11, 300, TRUE, 8 * SIGMA)  # noisy: curved profiles, asymmetric intervals
    e = Experiment("noisy", np.arange(300.0), U, M)
    r = fit(model, [e], 8 * SIGMA, np.array([1e-4, 0.8, 2.0]))
    gn = gauss_newton(r)
    pi = profile_intervals(r, gn, tol=0.01)  # tight: the secant steps run on both sides
    assert np.all(pi.interval[:, 0] < r.theta) and np.all(r.theta < pi.interval[:, 1])
    for i, name in enumerate(NAMES):
        for k in range(2):
            if pi.at_bound[i, k]:
                continue
            t = pi.interval[i, k]
            th0 = r.theta.copy()
            th0[i] = t
            rt = fit(model, [e], 8 * SIGMA, th0, fixed={name: t})
            d = 2 * (rt.cost - r.cost) / gn.s2
            assert 1.95**2 < d < 1.97**2, (name, k, t, d)


def test_fisher_information_matches_finite_differences(plant):
    """The design's Fisher matrix (exact RK4 sensitivities, x0 as nuisance) against central differences of the numpy model."""
    from rkctl.identify.optimal import fisher_information

    U = ref.binary_input(200, np.random.default_rng(3))
    F = fisher_information(plant, NAMES, U, ref.X0, SIGMA, eps=1e-4)
    nom = np.array([ref.NOMINAL[n] for n in NAMES])
    v0 = np.concatenate([ref.X0, np.zeros(3)])

    def meas(v):
        p = {**ref.NOMINAL, **dict(zip(NAMES, nom * (1 + v[2:])))}
        return (ref.simulate(v[:2], U, p, 1e-4) / SIGMA).ravel()

    J = np.empty((400, 5))
    for i in range(5):
        d = np.zeros(5)
        d[i] = 1e-6 * max(1.0, abs(v0[i]))
        J[:, i] = (meas(v0 + d) - meas(v0 - d)) / (2 * d[i])
    Fa = J.T @ J
    schur = Fa[2:, 2:] - Fa[2:, :2] @ np.linalg.solve(Fa[:2, :2], Fa[:2, 2:])
    np.testing.assert_allclose(F, schur, rtol=1e-5)


def test_optimal_design_beats_its_prbs_and_predicts_the_widths(plant, model, cache_dir):
    from rkctl.identify.optimal import fisher_information, optimal
    from rkctl.identify.schedule import make_design

    d = make_design(plant, duration=300, band=(2e-3, 0.02), seed=1)
    s = optimal(plant, NAMES, d, ref.X0, SIGMA, cache_dir=cache_dir)
    assert np.all(s.u >= d.u0 - d.amplitude - 1e-12) and np.all(s.u <= d.u0 + d.amplitude + 1e-12)
    F_opt = fisher_information(plant, NAMES, s.u, ref.X0, SIGMA)
    from rkctl.identify.excite import prbs

    F_prbs = fisher_information(plant, NAMES, prbs(d).u, ref.X0, SIGMA)
    assert np.linalg.slogdet(F_opt)[1] > np.linalg.slogdet(F_prbs)[1] + 0.1
    widths = []
    for seed in range(5):  # data at the design point: the obtained widths are the predicted ones, up to s²
        rng = np.random.default_rng(seed)
        X = ref.simulate(ref.X0, s.u, ref.NOMINAL, 0.0, n_sub=5)
        M = X + SIGMA * rng.standard_normal(X.shape)
        r = fit(model, [Experiment("opt", np.arange(300.0), s.u, M)], SIGMA, np.array([1e-4, 0.8, 2.0]), x0=[ref.X0])
        widths.append(2 * 1.959963984540054 * gauss_newton(r).se)
    pred = np.array([s.info["predicted_width"][n] for n in NAMES])
    np.testing.assert_allclose(np.median(widths, axis=0), pred, rtol=0.15)
