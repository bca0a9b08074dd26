"""Estimator settings derived from a case's sensor noise (rkctl.studies.remedy), by hand."""

from __future__ import annotations

import pytest

from rkctl.studies.remedy import SIGMA_THETA, derived_settings, remedy_table
from rkctl.studies.families import spread


def test_settings_from_the_noise_case_by_hand(kernels):
    s = derived_settings(kernels, "noise", "consistent, δ = δ₀ + σ²/σ_θ²")
    # m1, m2: σ = 0.03 m → 9e-4 m²; m3 exact → the floor (1e-4 m)² = 1e-8 m²
    assert s["R"] == pytest.approx([9e-4, 9e-4, 1e-8], rel=1e-12)
    assert s["P0"] == pytest.approx([9e-4, 0, 0, 0, 9e-4, 0, 0, 0, 1e-8], rel=1e-12)
    assert s["delta"] == pytest.approx(1e-7 + 9e-4 / SIGMA_THETA**2, rel=1e-12)  # the paper's δ plus the noise's
    assert derived_settings(kernels, "param", "consistent, δ = δ₀ + σ²/σ_θ²")["delta"] == 1e-7  # no noise: the paper's δ
    assert derived_settings(kernels, "param", "consistent")["R"] == pytest.approx([1e-8] * 3)
    assert derived_settings(kernels, "noise", "consistent, θ held")["hold_tol"] > 1e20
    assert derived_settings(kernels, "noise", "paper") == {"estimator": "paper"}  # the candidates sit on the paper's estimator
    assert s["estimator"] == "paper" and derived_settings(kernels, "noise", "derived") == {"estimator": "derived"}
    with pytest.raises(ValueError, match="candidate"):
        derived_settings(kernels, "noise", "magic")


def test_remedy_table_compares_with_the_paper_on_the_same_seeds():
    res = {("paper", "noise"): {"worst": spread([0.010, 0.020]), "J": spread([2.0, 4.0]), "share": 1.0},
           ("x", "noise"): {"worst": spread([0.005, 0.010]), "J": spread([1.0, 1.0]), "share": 0.5}}
    row = remedy_table(res).splitlines()[3]
    # median 7.5 mm vs 15 mm: −50 %; p90 9.5 vs 19: −50 %; J p90/median 1; one run of two above 5 mm
    assert row == "| x | noise | 7.50 | -50 % | 9.50 | -50 % | 1.0000 | 1.0000 | 1.00 | 50 % |"


def test_decision_names_a_statistic_the_derived_preset_makes_worse():
    from rkctl.studies.remedy import decision

    p = {"worst": spread([0.010, 0.020]), "J": spread([2.0, 4.0]), "share": 1.0}
    better = {"worst": spread([0.005, 0.010]), "J": spread([1.0, 1.0]), "share": 0.5}
    same = {"worst": spread([0.010, 0.020]), "J": spread([2.0, 4.0 * (1 + 1e-7)]), "share": 1.0}  # alike to five digits
    worse = {"worst": spread([0.010, 0.030]), "J": spread([2.0, 4.0]), "share": 1.0}
    text = decision({"narma-l2": {("paper", "noise"): p, ("derived", "noise"): better, ("paper", "nominal"): p, ("derived", "nominal"): same}})
    assert text.startswith("**The derived preset is the users' default**") and "share above 5 mm 100 % → 50 %" in text
    text = decision({"gpc": {("paper", "noise"): p, ("derived", "noise"): worse}})
    assert text.startswith("**The derived preset does not win") and "(worse: worst median, worst p90)" in text  # median 20 vs 15 mm, p90 28 vs 19 mm
