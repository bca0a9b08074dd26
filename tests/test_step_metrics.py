"""Step metrics of a run's summary against python-control's ``step_info`` on the same responses."""

from __future__ import annotations

import numpy as np
import pytest

from rkctl.analysis.step_response import step_info, step_windows
from rkctl.runner import RunConfig, run_closed_loop

ct = pytest.importorskip("control")


@pytest.fixture(scope="module")
def run(kernels):
    """RK-NARMA-L2 on TTS-A, 500 samples: steps of y1 at 100 s and 300 s, of y2 at 200 s and 400 s."""
    return run_closed_loop(RunConfig(controller="narma-l2", case="nominal", steps=500, mode="fused"), kernels=kernels)


def _reference(t: np.ndarray, y: np.ndarray, target: float, band: float, tail: float = 20.0) -> dict[str, float]:
    """python-control's step_info of one window, in deviation from y[0] (its convention: the response starts at 0)."""
    T, z = t - t[0], y - y[0]
    z_ss = float(np.mean(y[T >= T[-1] - tail])) - y[0]
    shape = ct.step_info(z, T, yfinal=z_ss)  # rise, peak, overshoot relative to where the response settles
    settle = ct.step_info(z, T, yfinal=target - y[0], SettlingTimeThreshold=band / abs(target - y[0]))  # to the band around r
    return {"rise_time_s": shape["RiseTime"], "peak_time_s": shape["PeakTime"], "overshoot_pct": shape["Overshoot"],
            "undershoot_pct": shape["Undershoot"], "settling_time_s": settle["SettlingTime"], "steady_state_value": z_ss + y[0]}


def test_summary_step_metrics_match_python_control(run):
    d, s = run.data, run.summary
    lead = s["preview_lead_s"]
    names = [o.name for o in run.kernels.outputs]
    windows = step_windows(d["t"], d["r"], lead=lead)
    assert sorted((q, i) for q, i, _ in windows) == [(0, 100), (0, 300), (1, 200), (1, 400)]
    for q, i, end in windows:
        out = s["outputs"][names[q]]
        (entry,) = [e for e in out["steps_info"] if e["t_step_s"] == d["t"][i]]
        ref = _reference(d["t"][i:end], d["y"][i:end, q], d["r"][i, q], out["band"])
        for key, want in ref.items():
            assert entry[key] == pytest.approx(want, rel=1e-12, abs=1e-12), (names[q], i, key)
        assert entry["steady_state_error"] == pytest.approx(abs(d["r"][i, q] - ref["steady_state_value"]), abs=1e-15)
        assert entry["from"] == d["r"][i - 1, q] and entry["to"] == d["r"][i, q]
        # this controller on TTS-A: a real rise (some seconds, not one sample) and the level settles in its band
        assert 2.0 <= entry["rise_time_s"] <= 60.0 and entry["settling_time_s"] is not None
    for name in names:
        out = s["outputs"][name]
        assert out["overshoot_pct"] == max(e["overshoot_pct"] for e in out["steps_info"])
        assert out["rise_time_s"] == max(e["rise_time_s"] for e in out["steps_info"])
        # the settling time of each step is the one output_metrics reports (the worst of them)
        assert out["settling_time_s"] == pytest.approx(max(e["settling_time_s"] for e in out["steps_info"]), abs=1e-12)


def test_step_info_of_a_second_order_response_against_python_control():
    """An underdamped second-order step (ζ = 0.3) sampled at 0.05 s: the textbook case with a clear overshoot."""
    sys = ct.tf([1.0], [1.0, 2 * 0.3 * 1.0, 1.0])
    T = np.arange(0.0, 60.0, 0.05)
    _, z = ct.step_response(sys, T)
    y = 2.0 + 0.5 * z  # a step from 2 to 2.5 [unit]
    mine = step_info(T, y, target=2.5, band=0.01, tail=5.0)
    ref = _reference(T, y, 2.5, 0.01, tail=5.0)
    for key, want in ref.items():
        assert mine[key] == pytest.approx(want, rel=1e-12, abs=1e-12), key
    assert mine["overshoot_pct"] == pytest.approx(100 * np.exp(-0.3 * np.pi / np.sqrt(1 - 0.3**2)), rel=1e-3)  # 37.2 %


def test_step_info_names_its_arguments():
    with pytest.raises(ValueError, match="band"):
        step_info(np.arange(3.0), np.ones(3), 1.0, 0.0)
    with pytest.raises(ValueError, match="t, y"):
        step_info(np.arange(3.0), np.ones(2), 1.0, 0.1)
