"""Soak runs: 10^6 samples of the noise case, streamed.

In ``make test`` (CI): RK-NARMA-L2 over 10^6 samples, once on the runner's
Python objects (~36 s on the 2-core machine) and once through the fused C
controller step (~17 s; skipped with a note while the model has none).
``make soak`` (RKCTL_SOAK=1) adds RK-GPC in both modes.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from rkctl.studies import soak as soak_mod
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.sim.sensors import Sensors
from rkctl.studies.soak import SoakReport, min_cholesky_pivot, soak

LONG = pytest.mark.skipif(not os.environ.get("RKCTL_SOAK"), reason="long soak: make soak (RKCTL_SOAK=1)")


def _assert_clean(rep: SoakReport, samples: int) -> None:
    assert rep.samples == samples
    assert rep.problems() == [], rep.problems()
    # the numbers behind the verdict, against independent expectations
    assert rep.nonfinite_samples == 0 and rep.first_nonfinite is None
    assert rep.not_pd_samples == 0 and rep.min_cholesky_pivot > 0
    assert rep.P_bound == pytest.approx(0.6**2) and rep.max_P_diagonal <= rep.P_bound  # levels span [0, 0.6] m
    assert 0 < rep.P_eig_min <= rep.P_eig_max <= 1e-6 + 1e-18  # P0 = (1 mm)^2 I is the largest P ever seen
    assert all(0.05 <= lo <= hi <= 1.5 for lo, hi in zip(rep.theta_min, rep.theta_max))
    assert rep.u_out_of_bounds == 0 and rep.fallback_samples == 0
    assert rep.sensor_alarms == 0 and rep.sensor_alarm_samples == 0  # sensor FDI: no false alarm
    assert rep.max_abs_error < 0.1  # true levels stay near the set points: a working loop, not just a finite one
    assert rep.traced_growth_bytes is not None and rep.traced_growth_bytes <= 16 * 1024
    assert rep.block_growth <= 200


def test_soak_narma_l2_one_million_samples(kernels):
    rep = soak(kernels=kernels, controller="narma-l2", case="noise", samples=10**6)
    _assert_clean(rep, 10**6)


@LONG
def test_soak_gpc_one_million_samples(kernels):
    rep = soak(kernels=kernels, controller="gpc", case="noise", samples=10**6)
    _assert_clean(rep, 10**6)


def _need_fused(kernels) -> None:
    pytest.importorskip("rkctl.control.fused", reason="rkctl/control/fused.py (the fused C controller step) is not in this tree")
    if not kernels.manifest.has_group("controller"):
        pytest.skip("generated/tts has no fused controller step (regenerate with make codegen)")


def test_soak_fused_narma_l2_one_million_samples(kernels):
    _need_fused(kernels)
    rep = soak(kernels=kernels, controller="narma-l2", case="noise", samples=10**6, mode="fused")
    _assert_clean(rep, 10**6)


@LONG
def test_soak_fused_gpc_one_million_samples(kernels):
    _need_fused(kernels)
    rep = soak(kernels=kernels, controller="gpc", case="noise", samples=10**6, mode="fused")
    _assert_clean(rep, 10**6)


@pytest.mark.parametrize("controller", ["narma-l2", "gpc"])
def test_fused_soak_equals_object_soak(kernels, controller):
    """The two modes see the same trajectory: same extrema to the last bit over 3000 samples."""
    _need_fused(kernels)
    a = soak(kernels=kernels, controller=controller, samples=3000, trace_window=0, eig_every=1)
    b = soak(kernels=kernels, controller=controller, samples=3000, trace_window=0, eig_every=1, mode="fused")
    for key in ("max_abs_error", "theta_min", "theta_max", "min_cholesky_pivot", "max_P_diagonal", "P_eig_min", "P_eig_max"):
        assert getattr(a, key) == getattr(b, key), key


def test_soak_matches_the_runner_over_one_period(kernels):
    """Same objects, same loop: over the scenario's length the soak sees the runner's trajectory."""
    res = run_closed_loop(RunConfig(controller="narma-l2", case="noise", settings={"estimator": "paper"}), kernels=kernels)
    rep = soak(kernels=kernels, controller="narma-l2", case="noise", samples=len(res.data["t"]), trace_window=0, eig_every=1)
    d = res.data
    assert rep.max_abs_error == pytest.approx(float(np.max(np.abs(d["r"] - d["y"]))), rel=0, abs=0)
    assert rep.theta_min[0] == pytest.approx(float(d["theta_hat"].min()), abs=0)
    assert rep.theta_max[0] == pytest.approx(float(d["theta_hat"].max()), abs=0)


def test_soak_detects_a_leak(kernels, monkeypatch):
    """The memory check can fail: a sensor model that keeps every reading is caught."""
    kept: list[list[float]] = []

    class LeakySensors(Sensors):
        def measure(self, t, m_true):
            m = super().measure(t, m_true)
            kept.append(list(m))
            return m

    monkeypatch.setattr(soak_mod, "Sensors", LeakySensors)
    rep = soak(kernels=kernels, samples=6000, warmup=500, trace_window=3000)
    assert len(kept) == 6000
    assert rep.traced_growth_bytes > 16 * 1024 and rep.block_growth > 200
    assert any("traced memory grew" in p for p in rep.problems())


def test_soak_detects_nonfinite_and_bounds():
    """The verdict lists each violated invariant."""
    rep = SoakReport("tts", "narma-l2", "noise", 10, 0, nonfinite_samples=2, first_nonfinite=7, not_pd_samples=1, max_P_diagonal=2.0, P_bound=1.0,
                     theta_out_of_bounds=3, u_out_of_bounds=1, fallback_samples=1)
    text = " | ".join(rep.problems())
    for word in ("non-finite value (first at n = 7)", "not positive definite", "P diagonal reached 2", "theta outside", "u outside", "replaced by the previous"):
        assert word in text


@pytest.mark.parametrize("P,positive", [
    ([4.0, 2.0, 0.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1e-12], True),
    ([1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0], False),  # eigenvalues 3, -1, 1
    ([1.0, 0.0, 0.0, 0.0, math.nan, 0.0, 0.0, 0.0, 1.0], False),
    ([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], False),  # semidefinite
])
def test_min_cholesky_pivot_against_eigenvalues(P, positive):
    piv = min_cholesky_pivot(P, 3)
    assert (piv > 0) == positive
    if positive:
        assert (np.linalg.eigvalsh(np.array(P).reshape(3, 3)) > 0).all()


@pytest.mark.parametrize("kwargs,match", [
    (dict(samples=0), r"samples: expected an integer >= 1 \[samples\]"),
    (dict(samples=10, trace_window=11), r"trace_window: expected an integer in 0..samples"),
    (dict(samples=10, warmup=-1), r"warmup: expected an integer >= 0"),
    (dict(samples=10, eig_every=0), r"eig_every: expected an integer >= 1"),
    (dict(samples=10, controller="pid"), r"controller: expected one of narma-l2, gpc"),
    (dict(samples=10, mode="turbo"), r"mode: expected 'object'"),
])
def test_soak_bad_arguments(kernels, kwargs, match):
    with pytest.raises(ValueError, match=match):
        soak(kernels=kernels, **kwargs)
