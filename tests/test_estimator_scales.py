"""The scale-free estimator (eq. 29 in units of the declared ranges) and the estimator presets (rkctl.settings.presets).

The step is checked against a textbook form written here in numpy (weighted, Tikhonov-regularised least
squares), not against a re-arrangement of the code; a deliberately mis-scaled step must fail that check.
The presets are checked by hand on the three-tank, and on the belt drive (tests/data/belt_drive.py: Ts
0.01 s, states in m, m/s, rad, rad/s) the defaults keep θ̂ inside its bounds where the paper's raw-unit
step with a first guess sends it onto them.
"""

from __future__ import annotations

import numpy as np
import pytest

import rkctl
from rkctl.algebra.ops import FLOAT
from rkctl.algebra.parameter import estimator_update
from rkctl.cli import main
from rkctl.codegen import generate, load_plant
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.settings import FDI_OFF, Settings
from rkctl.settings.presets import FLOOR, SIGMA_THETA, estimator_preset
from rkctl.sim.scenario import scenario_from_manifest
from tests.conftest import REPO


def _textbook(theta, e, D, sx, sth, mu, delta):
    """argmin_d ||S_x⁻¹(e − D d)||² + δ ||S_θ⁻¹ d||², then θ + μ d (D = ∂F/∂θ, so −J0ᵀe = Dᵀe)."""
    W = np.diag(1.0 / np.asarray(sx) ** 2)
    reg = delta * np.diag(1.0 / np.asarray(sth) ** 2)
    return np.asarray(theta) + mu * np.linalg.solve(D.T @ W @ D + reg, D.T @ W @ e)


def _step(theta, e, D, w_x, s_th, mu, delta, lo=(-1e9, -1e9), hi=(1e9, 1e9)):
    n, nth = D.shape
    x_pred = np.linspace(0.1, 0.4, n)
    new, held = estimator_update(FLOAT, list(theta), list(x_pred + e), list(x_pred), list(D.ravel(order="F")), mu, delta, 0.0,
                                 list(lo), list(hi), n, nth, w_x, s_th)
    return np.array(new), held


def test_scaled_step_is_the_weighted_regularised_least_squares_step_and_a_mis_scaling_fails():
    rng = np.random.default_rng(7)
    D = rng.normal(size=(4, 2)) * np.array([[1e-3], [2e-1], [5e-2], [3.0]])  # rows in four units (m, m/s, rad, rad/s per θ unit)
    e = rng.normal(size=4) * np.array([1e-4, 1e-2, 1e-3, 1e-1])
    sx, sth, theta = [2.0, 10.0, 40.0, 200.0], [9.8, 0.5], [2.0, 0.3]
    ref = _textbook(theta, e, D, sx, sth, 0.5, 1e-3)
    got, held = _step(theta, e, D, [1 / s**2 for s in sx], sth, 0.5, 1e-3)
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    assert held == [False, False]
    # by hand, one state and one parameter: d = (D e/s_x²) / (D²/s_x² + δ/s_θ²)
    d = (0.2 * 0.01 / 4.0) / (0.2**2 / 4.0 + 0.1 / 3.0**2)
    assert _step([1.0], np.array([0.01]), np.array([[0.2]]), [0.25], [3.0], 1.0, 0.1)[0][0] == pytest.approx(1.0 + d, rel=1e-14)
    # mis-scaled: the weights 1/s_x instead of 1/s_x², or the parameter scale left out, give another step
    for w, s in (([1 / s for s in sx], sth), ([1 / s**2 for s in sx], None)):
        bad, _ = _step(theta, e, D, w, s, 0.5, 1e-3)
        assert not np.allclose(bad, ref, rtol=1e-6)
    # scales of 1 are the paper's raw step, to the last bit
    raw, _ = _step(theta, e, D, None, None, 0.5, 1e-3)
    assert np.array_equal(_step(theta, e, D, [1.0] * 4, [1.0, 1.0], 0.5, 1e-3)[0], raw)
    np.testing.assert_allclose(raw, _textbook(theta, e, D, [1.0] * 4, [1.0] * 2, 0.5, 1e-3), rtol=1e-12)


def test_presets_on_the_three_tank_by_hand(kernels):
    sc = scenario_from_manifest(kernels.manifest)
    noise = Settings.resolve(kernels.manifest, case=sc.case("noise"))
    assert noise.estimator == "derived"  # the users' default
    assert noise.x_scale == [0.6] * 3 and noise.theta_scale == [pytest.approx(1.45)]  # the declared ranges [0, 0.6] m, [0.05, 1.5]
    floor2 = (FLOOR * 0.6) ** 2  # the floor: a fraction of each channel's 0.6 m span
    # m3 is exact: the case's R (9e-4 m²) capped at the floor
    assert noise.R == pytest.approx([0.03**2, 0.03**2, floor2], rel=1e-12)
    assert noise.P0 == pytest.approx([0.03**2, 0, 0, 0, 0.03**2, 0, 0, 0, floor2], rel=1e-12)
    assert noise.delta == pytest.approx(5e-7 + (0.03 / 0.6) ** 2 / SIGMA_THETA**2, rel=1e-12)  # 0.0625 + δ₀
    nominal = Settings.resolve(kernels.manifest, case=sc.case("nominal"))
    assert nominal.delta == 5e-7 and nominal.R == [1e-8] * 3  # the plant's exact-channel R (1e-4 m)² is below the floor: kept
    loose = Settings.resolve(kernels.manifest, {"R": 1e-12}, case=sc.case("nominal"))  # a caller's R wins
    assert loose.R == [1e-12] * 3
    # a plant that declares an exact channel tighter than the floor keeps it; a looser one is capped at the floor
    signals = noise.signals
    assert estimator_preset("derived", signals, {"m1": 0.03}, 1e-12)["R"] == pytest.approx([9e-4, 1e-12, 1e-12], rel=1e-12)
    assert estimator_preset("derived", signals, None, [1.0, 1e-12, 1.0])["R"] == pytest.approx([floor2, 1e-12, floor2], rel=1e-12)
    paper = Settings.resolve(kernels.manifest, {"estimator": "paper"}, case=sc.case("noise"))
    assert paper.x_scale == [1.0] * 3 and paper.theta_scale == [1.0]  # raw units: the paper's eq. 29
    assert paper.R == [0.03**2] * 3 and paper.delta == 1e-7  # the case's and the plant's declared values, untouched
    assert paper.P0 == pytest.approx([1e-6, 0, 0, 0, 1e-6, 0, 0, 0, 1e-6], rel=1e-12)
    given = Settings.resolve(kernels.manifest, {"delta": 0.5, "R": [1e-6] * 3}, case=sc.case("noise"))
    assert given.delta == 0.5 and given.R == [1e-6] * 3  # an explicit value wins over the preset
    with pytest.raises(ValueError, match=r"estimator: expected one of derived, paper, got 'magic'"):
        Settings.resolve(kernels.manifest, {"estimator": "magic"})


def test_cli_estimator_flag_is_recorded_and_a_bad_value_is_one_line(tmp_path, capsys):
    assert main(["run", "--controller", "narma-l2", "--case", "noise", "--steps", "50", "--estimator", "paper", "--no-plots", "--quiet",
                 "--out", str(tmp_path / "p")]) == 0
    import json

    assert json.loads((tmp_path / "p" / "summary.json").read_text())["settings"]["estimator"] == "paper"
    for cmd in (["run", "--controller", "gpc", "--case", "noise"], ["sweep"], ["compare"]):
        capsys.readouterr()
        assert main([*cmd, "--estimator", "magic"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--estimator" in err[0] and "'derived', 'paper'" in err[0]


@pytest.fixture(scope="module")
def belt(tmp_path_factory, cache_dir):
    return rkctl.load(generate(load_plant(str(REPO / "tests" / "data" / "belt_drive.py")), tmp_path_factory.mktemp("belt")), cache_dir=cache_dir)


def _theta(belt, cache_dir, case, settings, fault=None):
    r = run_closed_loop(RunConfig(model=str(belt.manifest.directory), controller="narma-l2", case=case, settings=settings, fault=fault),
                        kernels=belt, cache_dir=cache_dir)
    return r.data["theta_hat"][:, 0], r


def test_belt_drive_theta_stays_inside_its_bounds_with_the_defaults(belt, cache_dir):
    """b ∈ [0.2, 10] N·s/m, true 2.0. The plant file declares no μ or δ: the scale-free defaults, no hand tuning."""
    assert "mu" not in belt.manifest.settings and "delta" not in belt.manifest.settings
    lo, hi = 0.2, 10.0
    th, run = _theta(belt, cache_dir, "noise", {})
    assert run.summary["settings"]["estimator"] == "derived" and run.summary["settings"]["mu"] == 0.5
    assert lo < th.min() and th.max() < hi and abs(th[-1] - 2.0) < 0.2  # within 10 %; measured: [1.990, 2.105], ends at 2.096
    # before: the paper's raw-unit step with the first guess (μ 0.5, δ 1e-9) sends θ̂ onto both bounds
    first, _ = _theta(belt, cache_dir, "noise", {"estimator": "paper", "delta": 1e-9})
    assert first.min() == lo and first.max() == hi
    # the cart friction doubles at 3 s (true 4.0): θ̂ moves towards it, inside its bounds (measured: [0.44, 3.13], ends at
    # 3.03 in the 5 s left). The sensor FDI is off here: this is the estimator's test, and today's FDI takes this
    # process fault for an offset on m_x at 6 s (docs/faults.md), which then holds θ̂ back (it touches 0.2, ends at 2.77)
    th, _ = _theta(belt, cache_dir, "nominal", dict(FDI_OFF), fault="friction")
    assert lo < th.min() and th.max() < hi and th[-1] > 3.0
    first, _ = _theta(belt, cache_dir, "nominal", {"estimator": "paper", "delta": 1e-9, **FDI_OFF}, fault="friction")
    assert first.min() == lo and first.max() == hi
