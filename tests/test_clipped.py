"""The true-plant simulator says when it held a state at a declared bound instead of hiding it.

The simulator clips every state to its declared bounds after each RK4 sub-step
(tank levels never below 0). The generated plant step counts, per state, the
sub-steps at which the clip changed the state; a run records it (signal
``clipped``), the summary gives the samples per state and ``rkctl run`` warns.
Checked against an independently written numpy RK4 of the three-tank
(tests/reference_tts.py) that clips and counts the same way.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from reference_tts import tts_rk4
from rkctl.cli import main
from rkctl.metrics.summary import clipped_samples
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.sim.simulator import PlantSimulator

#: Tank 3 cut off from tanks 1 and 2: it drains through its own outlet to empty, and the simulator holds it at 0.
ISOLATED_TANK3 = {"az13": 0.0, "az32": 0.0}


def _reference_step(x, u, lo, hi, n_sub, **kw):
    """n_sub numpy RK4 sub-steps of 1 s / n_sub, each clipped to [lo, hi]; counts the sub-steps each state was clipped."""
    count = np.zeros(len(x))
    for _ in range(n_sub):
        z = tts_rk4(x, u, eps=0.0, h=1.0 / n_sub, **kw)
        count += (z < lo) | (z > hi)
        x = np.minimum(np.maximum(z, lo), hi)
    return x, count


def test_simulator_counts_the_sub_steps_it_clips_like_a_numpy_rk4(kernels, cache_dir):
    """Tanks draining with both pumps off: they empty within one sample, are clipped then and rest at 0 afterwards
    (sqrt(0) = 0 outflow, nothing left to clip); the clipped samples match the reference sample by sample."""
    man = kernels.manifest
    lo, hi = np.array([s.lo for s in kernels.states]), np.array([s.hi for s in kernels.states])
    x0 = [0.012, 0.004, 0.008]
    sim = PlantSimulator(man, x0, cache_dir=cache_dir)
    assert sim.clipped == [0.0, 0.0, 0.0]  # before the first step
    x, seen = np.array(x0), np.zeros(3)
    for _ in range(120):
        sim.make_step([0.0, 0.0])
        x, count = _reference_step(x, [0.0, 0.0], lo, hi, man.n_sub_plant)
        np.testing.assert_allclose(sim.x, x, rtol=0, atol=1e-12)
        # per sample: clipped or not as the reference; the sub-step counts themselves differ near an empty tank,
        # where levels of 1e-9 m decide and the two implementations round differently
        assert [c > 0 for c in sim.clipped] == list(count > 0)
        assert all(0 <= c <= man.n_sub_plant for c in sim.clipped)
        seen += count > 0
    assert list(seen) == [1, 1, 1] and list(sim.x) == [0.0, 0.0, 0.0]


def test_a_run_reports_the_clipped_state_in_both_loops(kernels, cache_dir):
    """Tank 3 cut off: it empties once in closed loop (the controllers cannot refill it); the Python and the C
    loop record the same sample and the summary names the state; a healthy run reports zeros."""
    out = {}
    for mode in ("object", "fused"):
        cfg = RunConfig(model="tts", controller="narma-l2", case="nominal", mode=mode)
        r = run_closed_loop(cfg, kernels=kernels, plant_params=ISOLATED_TANK3, cache_dir=cache_dir)
        out[mode] = r
        assert r.summary["clipped"] == {"h1": 0, "h2": 0, "h3": 1}
        hit = np.nonzero(r.data["clipped"][:, 2])[0]
        assert len(hit) == 1 and r.data["x"][hit[0], 2] > 0.0 and r.data["x"][hit[0] + 1, 2] == 0.0  # emptied in that sample
    np.testing.assert_array_equal(out["object"].data["clipped"], out["fused"].data["clipped"])
    healthy = run_closed_loop(RunConfig(model="tts", controller="narma-l2", case="nominal", mode="fused"), kernels=kernels,
                              cache_dir=cache_dir)
    assert healthy.summary["clipped"] == {"h1": 0, "h2": 0, "h3": 0}


def test_clipped_samples_is_none_when_the_plant_does_not_say():
    """A rig or an FMU written elsewhere reports no clipping: NaN rows, summary None (not zeros)."""
    assert clipped_samples(np.full((5, 3), np.nan), ["a", "b", "c"]) is None
    c = np.zeros((4, 2))
    c[1, 0], c[2, 0], c[3, 1] = 3.0, 1.0, 40.0
    assert clipped_samples(c, ["a", "b"]) == {"a": 2, "b": 1}


def test_cli_run_warns_about_a_clipped_state(tmp_path, capsys, monkeypatch, cache_dir):
    """``rkctl run`` names the state and the count on one line, and summary.json keeps it."""
    monkeypatch.setenv("RKCTL_CACHE_DIR", str(cache_dir))
    code = main(["run", "--controller", "narma-l2", "--case", "nominal", "--mode", "fused", "--no-plots",
                 "--true-param", "az13=0", "--true-param", "az32=0", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 0
    assert "warning: the simulator clipped h3 in 1 samples" in err
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["clipped"] == {"h1": 0, "h2": 0, "h3": 1}
