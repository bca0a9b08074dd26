"""rkctl.metrics against hand-worked examples and the formulas written out here, not against rkctl's own helpers.

Every expected number below is worked out by hand from the definitions in the
docstrings (eq. 45 for J, the settling band, the preview lead K·Ts) or by a
plain loop over the samples; none is computed by the function under test.
"""

from __future__ import annotations

import math
import re
from types import SimpleNamespace

import numpy as np
import pytest

from rkctl.metrics import performance_index
from rkctl.metrics.index import IndexScales, index_scales
from rkctl.metrics.summary import run_index_scales
from rkctl.metrics.tracking import output_metrics, timing_stats, tracking_after_steps

# ------------------------------------------------------------------ a hand-worked step response
# Ts = 1 s, 30 samples. r: 1 until t = 10, 2 until t = 20, then 1.5. Band 0.05, settle 5 s, tail 3 s, lead 2 s.
T = np.arange(30.0)
R = np.r_[np.full(10, 1.0), np.full(10, 2.0), np.full(10, 1.5)][:, None]
Y = np.r_[np.full(10, 1.0),
          [1.0, 1.5, 1.9, 2.2, 2.04, 1.97, 2.01, 2.0, 2.0, 2.0],  # e = r - y: 1, .5, .1, -.2 outside the band; then inside
          [2.0, 1.8, 1.6, 1.46, 1.52, 1.5, 1.5, 1.5, 1.5, 1.5]][:, None]  # e: -.5, -.3, -.1 outside; .04 inside


def _metrics(y=Y, lead=2.0):
    return output_metrics(T, R, y, ["h"], [0.05], settle=5.0, lead=lead, tail=3.0)["h"]


def test_settling_time_is_the_first_sample_after_the_last_one_outside_the_band():
    """Step 1 (at t = 10): outside the band at t = 10..13, inside from 14 on: 4 s (not 3 s, the last sample outside).
    Step 2 (at t = 20): outside at 20..22: 3 s. The worst over the steps: 4 s."""
    m = _metrics()
    assert m["settling_time_s"] == 4.0
    assert m["steps"] == 2
    y = Y.copy()
    y[10:14] = 2.0  # step 1 inside at once: 0 s; step 2 still 3 s
    assert _metrics(y)["settling_time_s"] == 3.0
    y = Y.copy()
    y[27, 0] = 1.4  # step 2 outside again at t = 27, the last sample of its window [20, 28): it never settles
    assert _metrics(y)["settling_time_s"] is None


def test_a_response_on_the_band_is_inside_and_a_perfect_one_settles_at_once():
    """y = r: every step settles at once (0 s, the worst too). An error of exactly the band (0.25 = 2 - 1.75, exact in
    binary) is inside it; with half the band the same samples t = 10..12 are outside: 3 s."""
    def ts(y, band):
        return output_metrics(T, R, y, ["h"], [band], settle=5.0, lead=2.0, tail=3.0)["h"]["settling_time_s"]

    assert ts(R.copy(), 0.05) == 0.0
    y = R.copy()
    y[10:13, 0] = 1.75
    assert ts(y, 0.25) == 0.0
    assert ts(y, 0.125) == 3.0


def test_the_overshoot_of_a_step_right_after_another_is_relative_to_its_own_size():
    """r: 1, then 2 at t = 10, then 3 at t = 11 (no lead): the second step is 3 - 2 = 1, not 3 - 1; y overshoots it by 0.2
    at t = 12, so the worst overshoot is 0.2 (0.1 if divided by the two steps together)."""
    r = np.r_[np.full(10, 1.0), [2.0], np.full(19, 3.0)][:, None]
    y = r.copy()
    y[12, 0] = 3.2
    m = output_metrics(T, r, y, ["h"], [0.05], settle=5.0, lead=0.0, tail=3.0)["h"]
    assert m["steps"] == 2 and m["overshoot"] == pytest.approx(0.2, abs=1e-12)


def test_a_runs_index_scales_use_the_models_declared_output_scales():
    """run_index_scales: the scenario's kind, the model's outputs and inputs, and the y_scale its manifest declares (the
    scaled index then divides by it, not by the outputs' ranges); without one, the ranges."""
    sig = lambda name, lo, hi: SimpleNamespace(name=name, unit="m", lo=lo, hi=hi)  # noqa: E731
    def kernels(settings):
        return SimpleNamespace(outputs=[sig("y1", 0.0, 0.6), sig("y2", -1.0, 1.0)], inputs=[sig("u1", 0.0, 1e-4)],
                               theta_info=[sig("a", 0.1, 0.9)], manifest=SimpleNamespace(settings=settings))
    sc = run_index_scales(kernels({"y_scale": [0.1, 0.2]}), SimpleNamespace(index="scaled"))
    assert sc.kind == "scaled" and sc.y == (0.1, 0.2) and sc.u == pytest.approx((1e-4,)) and sc.theta == pytest.approx((0.8,))
    assert run_index_scales(kernels({}), SimpleNamespace(index="scaled")).y == (0.6, 2.0)
    eq = run_index_scales(kernels({"y_scale": [0.1, 0.2]}), SimpleNamespace(index="eq45"))
    assert eq.kind == "eq45" and eq.u == (1e-4,) and eq.y is None


def test_overshoot_steady_state_and_worst_error_by_hand():
    """Step 1: overshoot (2.2 - 2)/1 = 0.2; steady state over [15, 18): |mean(.03, -.01, 0)| = 0.02/3; worst after
    t = 15: 0.03. Step 2 (down by 0.5): overshoot (1.5 - 1.46)/0.5 = 0.08, steady state 0. The worst of both."""
    m = _metrics()
    assert m["overshoot"] == pytest.approx(0.2, abs=1e-12)
    assert m["steady_state_error"] == pytest.approx(0.02 / 3, abs=1e-12)
    assert m["steady_state_error_rel"] == pytest.approx(0.02 / 3, abs=1e-12)  # relative to the step of 1
    assert m["worst_error_after_settle"] == pytest.approx(0.03, abs=1e-12)
    assert m["worst_error_after_settle_rel"] == pytest.approx(0.03, abs=1e-12)
    y = Y.copy()
    y[10:20] = 2.0  # step 1 perfect: step 2's overshoot and errors are the worst
    y[25:28, 0] = [1.49, 1.52, 1.5]
    m = _metrics(y)
    assert m["overshoot"] == pytest.approx(0.04 / 0.5, abs=1e-12)
    assert m["steady_state_error"] == pytest.approx(0.01 / 3, abs=1e-12)
    assert m["steady_state_error_rel"] == pytest.approx(0.01 / 3 / 0.5, abs=1e-12)
    assert m["worst_error_after_settle"] == pytest.approx(0.02, abs=1e-12)
    assert m["worst_error_after_settle_rel"] == pytest.approx(0.04, abs=1e-12)


def test_the_preview_lead_cuts_each_window_before_the_next_step():
    """Window of step 1: [10, 20 - lead). A deviation outside the band at t = 19, 18 or 17 (a controller with preview
    moving early) is seen only where the window reaches it; at the window's last sample the step never settles."""
    y = Y.copy()
    y[19, 0] = 2.3
    assert [_metrics(y, lead)["settling_time_s"] for lead in (2.0, 1.0, 0.0)] == [4.0, 4.0, None]
    y = Y.copy()
    y[18, 0] = 2.3
    assert [_metrics(y, lead)["settling_time_s"] for lead in (2.0, 1.0, 0.0)] == [4.0, None, 9.0]  # lead 0: settled from t = 19
    y = Y.copy()
    y[17, 0] = 2.3
    assert [_metrics(y, lead)["settling_time_s"] for lead in (3.0, 2.0, 0.0)] == [4.0, None, 8.0]


def test_tracking_after_steps_by_hand():
    """Windows [settle, first change - lead), [c + settle, next change - lead): [5, 8), [15, 18), [25, 28).
    Worst |e| = 0.03 (t = 15); steady state = the largest |mean e| over each window's last 3 s = 0.02/3 (t = 15..17),
    relative to |mean r| = 2 there."""
    got = tracking_after_steps(T, R, Y, [10.0, 20.0], settle=5.0, tail=3.0, lead=2.0)
    assert got["worst_error_after_settle"] == pytest.approx(0.03, abs=1e-12)
    assert got["steady_state_error"] == pytest.approx(0.02 / 3, abs=1e-12)
    assert got["steady_state_error_rel"] == pytest.approx(0.02 / 3 / 2.0, abs=1e-12)
    y = Y.copy()
    y[18, 0] = 5.0  # inside [c + settle, next - lead) only without the lead
    assert tracking_after_steps(T, R, y, [10.0, 20.0], settle=5.0, tail=3.0, lead=2.0)["worst_error_after_settle"] == pytest.approx(0.03)
    assert tracking_after_steps(T, R, y, [10.0, 20.0], settle=5.0, tail=3.0, lead=1.0)["worst_error_after_settle"] == pytest.approx(3.0)
    y = Y.copy()
    y[14, 0] = 5.0  # t = 14 < 10 + settle: not counted
    assert tracking_after_steps(T, R, y, [10.0, 20.0], settle=5.0, tail=3.0, lead=2.0)["worst_error_after_settle"] == pytest.approx(0.03)
    y[29, 0] = 1.6  # the last window [25, 30 - 2) ends before t = 29
    assert tracking_after_steps(T, R, y, [10.0, 20.0], settle=5.0, tail=3.0, lead=2.0)["worst_error_after_settle"] == pytest.approx(0.03)
    assert tracking_after_steps(T, R, y, [10.0, 20.0], settle=5.0, tail=3.0, lead=0.0)["worst_error_after_settle"] == pytest.approx(0.1)


def test_timing_stats_by_hand():
    """Median, 99th percentile (linear between order statistics), max, and max after the first sample [µs]."""
    t = np.r_[500.0, np.arange(1.0, 100.0)]  # the first sample is slow (the library loads), then 1..99
    got = timing_stats(t)
    s = np.sort(t)
    pos = 0.99 * (len(s) - 1)  # 98.01: between the 99th and 100th order statistics
    assert got["t_ctrl_median_us"] == 50.5
    assert got["t_ctrl_p99_us"] == pytest.approx(s[98] + (pos - 98) * (s[99] - s[98]), rel=1e-12)
    assert got["t_ctrl_max_us"] == 500.0 and got["t_ctrl_max_after_first_us"] == 99.0
    assert timing_stats(np.array([7.0]))["t_ctrl_max_after_first_us"] == 7.0


# ------------------------------------------------------------------ index J, eq. (45), written out as loops
def _eq45(r, y, u, u_max, tt, th, start=2, known=None, scales=None):
    """J of eq. (45) by plain loops (the docstring's definition): tracking and θ terms over the known samples n >= start,
    the move term over all n >= start; a true θ of 0 relative to its range; ``scales`` = (y, u, theta) of the scaled index."""
    N, ny = r.shape
    track = du = theta = 0.0
    n_track = n_theta = 0
    for n in range(start, N):
        for j in range(u.shape[1]):
            du += ((u[n, j] - u[n - 1, j]) / (u_max[j] if scales is None else scales[1][j])) ** 2
        if known is not None and not known[n]:
            continue
        n_track += 1
        for q in range(ny):
            d = r[n, q] if scales is None else scales[0][q]
            track += ((r[n, q] - y[n, q]) / d) ** 2
        if known is not None and not np.all(np.isfinite(tt[n])):
            continue
        n_theta += 1
        for j in range(tt.shape[1]):
            d = tt[n, j] if scales is None else scales[2][j]
            if scales is None and d == 0:
                d = 0.5  # the declared range used below
            theta += ((tt[n, j] - th[n, j]) / d) ** 2
    if known is not None:
        track = track if n_track else math.nan
        theta = theta if n_theta else math.nan
    return {"J_track": track, "J_du": du, "J_theta": theta}


@pytest.fixture(scope="module")
def run_arrays():
    rng = np.random.default_rng(11)
    N = 40
    r = 0.2 + 0.1 * rng.random((N, 2))
    y = r + 0.01 * rng.normal(size=(N, 2))
    u = 1e-4 * rng.random((N, 2))
    tt = np.c_[np.full(N, 0.5), np.r_[np.zeros(10), np.full(N - 10, 0.2)]]  # the second parameter is 0 at first (a leak)
    th = tt + 0.05 * rng.normal(size=(N, 2))
    return r, y, u, tt, th


def test_J_is_eq45_written_out(run_arrays):
    r, y, u, tt, th = run_arrays
    u_max = (1e-4, 2e-4)
    sc = IndexScales("eq45", u_max, theta_range=(1.0, 0.5))
    for start in (1, 2, 5):
        want = _eq45(r, y, u, u_max, tt, th, start)
        got = performance_index(r, y, u, sc, tt, th, start=start)
        for key, v in want.items():
            assert got[key] == pytest.approx(v, rel=1e-12), (start, key)
        assert got["J"] == pytest.approx(sum(want.values()), rel=1e-12)
    # the plain u_max form (no parameter of true value 0)
    tt1 = np.full_like(tt, 0.5)
    want = _eq45(r, y, u, u_max, tt1, th)
    assert performance_index(r, y, u, u_max, tt1, th)["J"] == pytest.approx(sum(want.values()), rel=1e-12)


def test_the_scaled_J_divides_by_the_declared_scales(run_arrays):
    r, y, u, tt, th = run_arrays
    scales = ((0.5, 2.0), (1e-3, 4e-3), (1.5, 0.75))
    sc = IndexScales("scaled", scales[1], scales[0], scales[2])
    want = _eq45(r, y, u, None, tt, th, 2, scales=scales)
    got = performance_index(r, y, u, sc, tt, th)
    for key, v in want.items():
        assert got[key] == pytest.approx(v, rel=1e-12), key


def test_J_over_the_known_samples_of_a_rig(run_arrays):
    """Known truth at every sample but 3, 7..9 and 30 (a gap): the tracking and θ terms over the known samples n >= 2
    only, the moves over all. Samples 0 and 1 are known and still not counted (the sum starts at n = 2), sample 2 is
    counted; θ unknown (NaN) at 12 leaves that sample out of the θ term only."""
    r, y, u, tt, th = run_arrays
    sc = IndexScales("eq45", (1e-4, 2e-4), theta_range=(1.0, 0.5))
    known = np.ones(len(r), bool)
    known[[3, 7, 8, 9, 30]] = False
    y = y.copy()
    y[~known] = np.nan
    tt = tt.copy()
    tt[12] = np.nan
    want = _eq45(r, y, u, (1e-4, 2e-4), tt, th, 2, known)
    got = performance_index(r, y, u, sc, tt, th, start=2, known=known)
    for key, v in want.items():
        assert got[key] == pytest.approx(v, rel=1e-12), key
    assert got["J"] == pytest.approx(sum(want.values()), rel=1e-12)
    # by hand, the tracking term of the first counted samples: sample 2 counts, 0 and 1 do not
    only = np.zeros(len(r), bool)
    only[2] = True
    one = performance_index(r, np.where(only[:, None], y, np.nan), u, sc, tt, th, start=2, known=only)
    assert one["J_track"] == pytest.approx(float(np.sum(((r[2] - y[2]) / r[2]) ** 2)), rel=1e-12)
    first = np.zeros(len(r), bool)
    first[:2] = True  # known only before the sum starts: nothing counted
    none = performance_index(r, y, u, sc, tt, th, start=2, known=first)
    assert math.isnan(none["J_track"]) and math.isnan(none["J_theta"]) and none["J"] == pytest.approx(want["J_du"], rel=1e-12)


def test_J_refuses_a_zero_divisor_and_a_non_finite_result(run_arrays):
    r, y, u, tt, th = run_arrays
    with pytest.raises(ValueError, match="^r: eq. \\(45\\) divides by the reference"):
        performance_index(np.zeros_like(r), y, u, (1e-4, 1e-4), np.full_like(tt, 0.5), th)
    with pytest.raises(ValueError, match="^theta: eq. \\(45\\) divides by the true parameter"):
        performance_index(r, y, u, (1e-4, 1e-4), np.zeros_like(tt), th)
    y = y.copy()
    y[5, 0] = np.nan
    with pytest.raises(ValueError, match="^J: the index is not finite"):
        performance_index(r, y, u, (1e-4, 1e-4), np.full_like(tt, 0.5), th)


def test_index_scales_by_hand():
    sig = lambda name, lo, hi: SimpleNamespace(name=name, unit="m", lo=lo, hi=hi)  # noqa: E731
    outs, ins = [sig("y1", 0.0, 0.6), sig("y2", -1.0, 1.0)], [sig("u1", 0.0, 1e-4), sig("u2", 1e-5, 3e-4)]
    th = [sig("a", 0.1, 0.9), sig("b", 0.0, math.inf)]
    eq = index_scales("eq45", outs, ins, th)
    assert eq.kind == "eq45" and eq.u == (1e-4, 3e-4) and eq.y is None and eq.theta is None
    assert eq.theta_range[0] == pytest.approx(0.8) and math.isnan(eq.theta_range[1])  # an unbounded range: none
    sc = index_scales("scaled", outs, ins, [sig("a", 0.1, 0.9)])
    assert sc.kind == "scaled" and sc.y == (0.6, 2.0) and sc.u == pytest.approx((1e-4, 2.9e-4)) and sc.theta == pytest.approx((0.8,))
    assert index_scales("scaled", outs, ins, [sig("a", 0.1, 0.9)], y_scale=[0.1, 0.2]).y == (0.1, 0.2)
    with pytest.raises(ValueError, match="u_max = 0.0"):
        index_scales("eq45", outs, [sig("u1", -1.0, 0.0)], th)
    with pytest.raises(ValueError, match="finite range of output y1"):
        index_scales("scaled", [sig("y1", 0.0, math.inf)], ins, [])
    with pytest.raises(ValueError, match="finite range of parameter b"):
        index_scales("scaled", outs, ins, th)
    with pytest.raises(ValueError, match="index must be 'eq45' or 'scaled'"):
        index_scales("eq44", outs, ins, th)


# ------------------------------------------------------------------ the summary of a run
@pytest.fixture(scope="module")
def noisy(kernels):
    """One recorded closed loop for the summary's tests: noise, a dropout of m1 from 100 s, 300 samples, the C loop."""
    from rkctl.runner import RunConfig, run_closed_loop

    return run_closed_loop(RunConfig(case="noise", fault="dropout_h1", fault_time=100.0, steps=300, seed=5, mode="fused"), kernels=kernels)


def test_the_summary_lead_is_K_samples(kernels, noisy):
    """A controller with preview K moves K samples before a step: the lead is K·Ts (here K = 3), the summary of the
    recorded run under settings with horizon 3."""
    from rkctl.metrics.summary import summarize
    from rkctl.settings import Settings

    st = Settings.resolve(kernels.manifest, {"horizon": 3})
    s = summarize(noisy.data, kernels, noisy.scenario, st, controller="narma-l2", case="noise", seed=5)
    assert s["preview_lead_s"] == 3 * kernels.Ts
    assert s["settings"]["horizon"] == 3
    # the same records read as of a plant sampled every 2 s: K = 3 samples lead by 6 s (not 3 / 2)
    slow = SimpleNamespace(**{a: getattr(kernels, a) for a in ("model", "eps", "inputs", "outputs", "theta_info", "theta_names", "measurements",
                                                                 "states", "manifest")}, Ts=2.0)
    assert summarize(noisy.data, slow, noisy.scenario, st, controller="narma-l2", case="noise", seed=5)["preview_lead_s"] == 6.0


def test_the_summary_uses_its_scenarios_windows(kernels, noisy):
    """A scenario declaring a 30 s settling window (its steady-state window then 10 s, not the 60 s and 20 s of TTS-A):
    the summary's figures over all outputs and per output are those of that window."""
    from dataclasses import replace

    from rkctl.metrics.summary import summarize

    d, sc = noisy.data, replace(noisy.scenario, settle_s=30.0)
    assert (sc.settle_window_s, sc.steady_window_s) == (30.0, 10.0)
    s = summarize(d, kernels, sc, noisy.settings, controller="narma-l2", case="noise", seed=5)
    err = tracking_after_steps(d["t"], d["r"], d["y"], sc.changes, settle=30.0, tail=10.0, lead=kernels.Ts)
    assert (s["settle_window_s"], s["steady_window_s"]) == (30.0, 10.0)
    assert (s["worst_error_after_settle"], s["steady_state_error"], s["steady_state_error_rel"]) == (
        err["worst_error_after_settle"], err["steady_state_error"], err["steady_state_error_rel"])
    names = [o.name for o in kernels.outputs]
    per = output_metrics(d["t"], d["r"], d["y"], names, [sc.bands[n] for n in names], settle=30.0, tail=10.0, lead=kernels.Ts)
    for n in names:
        assert {k: s["outputs"][n][k] for k in per[n]} == per[n], n
    # and they differ from the 60 s / 20 s ones, so the window is what is checked here
    assert s["steady_state_error"] != noisy.summary["steady_state_error"]


def test_known_J_of_a_rig_run_over_the_known_samples(kernels, noisy):
    """rkctl.rig.connect.known_J: a run whose true outputs are missing (NaN) at some samples; J over the others (n >= 2)."""
    from rkctl.rig.connect import known_J

    d = {k: np.array(v, copy=True) for k, v in noisy.data.items()}
    gone = [1, 2, 17, 18, 299]
    d["y"][gone] = np.nan
    got = known_J(SimpleNamespace(data=d, kernels=noisy.kernels, scenario=noisy.scenario))
    known = np.all(np.isfinite(d["y"]), axis=1)
    u_max = [s.hi for s in kernels.inputs]
    want = _eq45(d["r"], d["y"], d["u"], u_max, d["theta_true"], d["theta_hat"], 2, known)
    assert got["samples"] == 300 - 2 - 4  # samples 2..299 but 2, 17, 18, 299
    for key, v in want.items():
        assert got[key] == pytest.approx(v, rel=1e-12), key
    d["y"][2:] = np.nan
    assert known_J(SimpleNamespace(data=d, kernels=noisy.kernels, scenario=noisy.scenario)) is None


def test_every_field_of_a_run_summary_from_its_records(kernels, noisy):
    """A noisy run with a dropout of m1: each field of the summary recomputed here from the recorded signals."""
    from rkctl.algebra.decode import MEAS_REASONS
    from rkctl.metrics.summary import summarize

    res = noisy
    d, s = res.data, res.summary
    want = _eq45(d["r"], d["y"], d["u"], [i.hi for i in kernels.inputs], d["theta_true"], d["theta_hat"])
    for key, v in want.items():
        assert s[key] == pytest.approx(v, rel=1e-12), key
    assert s["J"] == pytest.approx(sum(want.values()), rel=1e-12) and s["index"] == "eq45"
    assert s["share"] == [pytest.approx(float(np.mean(d["share"][:, j])), rel=1e-12) for j in range(2)]
    assert s["share_mean"] == pytest.approx(float(np.mean(d["share"])), rel=1e-12)
    assert s["t_ctrl_median_us"] == float(np.median(d["t_ctrl_us"])) and s["t_ctrl_max_us"] == float(np.max(d["t_ctrl_us"]))
    assert s["theta_rmse"] == [pytest.approx(float(np.sqrt(np.mean((d["theta_hat"][:, 0] - d["theta_true"][:, 0]) ** 2))), rel=1e-12)]
    assert s["saturated_fraction"] == [float(np.mean(d["saturated"][:, j])) for j in range(2)] and s["saturated_fraction"][0] > 0
    assert s["ill_conditioned_samples"] == int(d["ill_conditioned"].sum()) and s["fallback_samples"] == int(d["fallback"].sum())
    assert s["rejected_measurements"] == int((~d["accepted"]).sum()) == 32  # 30 missing, then 2 until fdi_dropout = 3 consistent readings
    assert s["rejected_by_reason"] == {why: int((d["meas_reason"] == i).sum()) for i, why in enumerate(MEAS_REASONS) if i}
    assert s["rejected_by_reason"]["missing"] == 30 and "ok" not in s["rejected_by_reason"]
    (ev,) = s["sensor_faults"]
    assert (ev["channel"], ev["state"], ev["detected_s"]) == ("m1", "dropout", 102.0)  # onset at 100 s, the third missing value
    names = [o.name for o in kernels.outputs]
    assert list(s["outputs"]) == names
    for q, n in enumerate(names):
        o = s["outputs"][n]
        assert o["unit"] == kernels.outputs[q].unit and o["band"] == res.scenario.bands[n] and "rise_time_s" in o and o["steps"] >= 1
    assert s["settle_window_s"] == res.scenario.settle_s and s["preview_lead_s"] == kernels.Ts and s["output_units"] == ["m", "m"]
    err = tracking_after_steps(d["t"], d["r"], d["y"], res.scenario.changes, settle=res.scenario.settle_s, lead=kernels.Ts)
    assert (s["worst_error_after_settle"], s["steady_state_error"], s["steady_state_error_rel"]) == (
        err["worst_error_after_settle"], err["steady_state_error"], err["steady_state_error_rel"])
    assert (s["model"], s["controller"], s["case"], s["scenario"], s["steps"], s["seed"]) == ("tts", "narma-l2", "noise", "TTS-A", 300, 5)
    assert (s["Ts"], s["eps"], s["theta_names"]) == (kernels.Ts, kernels.eps, ["az13"])
    assert s["settings"] == res.settings.as_dict()
    states = [x.name for x in kernels.states]
    assert s["clipped"] == {n: sum(1 for c in d["clipped"][:, i] if c > 0) for i, n in enumerate(states)}
    # a rig that reported its truth at some samples only: J undefined, and said so
    rec = dict(d)
    rec["truth"] = np.arange(300) % 2 == 0
    u = summarize(rec, kernels, res.scenario, res.settings, controller="narma-l2", case="noise", seed=5)
    assert (u["J"], u["J_track"], u["J_du"], u["J_theta"]) == (None, None, None, None)
    assert u["J_undefined"] == "the plant reported its true outputs and parameters at 150 of 300 samples"
    # outputs in different units: no figure over all outputs
    mixed = SimpleNamespace(**{a: getattr(kernels, a) for a in ("model", "Ts", "eps", "inputs", "theta_info", "theta_names", "measurements",
                                                                  "states", "manifest")},
                            outputs=[kernels.outputs[0], SimpleNamespace(name=kernels.outputs[1].name, unit="cm", lo=0.0, hi=60.0)])
    m = summarize(d, mixed, res.scenario, res.settings, controller="narma-l2", case="noise", seed=5)
    assert m["worst_error_after_settle"] is None and m["steady_state_error"] is None and m["steady_state_error_rel"] is None
    assert m["output_units"] == ["m", "cm"]


def test_clipped_samples_by_hand():
    """Samples with at least one clipped sub-step, per state; None when the plant reports nothing (all NaN) or no samples."""
    from rkctl.metrics.summary import clipped_samples

    c = np.array([[0.0, 4.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.5, 0.0], [2.0, 3.0, 0.0]])
    assert clipped_samples(c, ["a", "b", "c"]) == {"a": 2, "b": 3, "c": 0}
    assert clipped_samples(np.full((5, 2), np.nan), ["a", "b"]) is None
    assert clipped_samples(np.zeros((0, 2)), ["a", "b"]) is None
    assert clipped_samples([[np.nan, 1.0], [np.nan, 0.0]], ["a", "b"]) == {"a": 0, "b": 1}  # a list, NaN in one state only
    assert clipped_samples([[2.0]], ["a"]) == {"a": 1}  # one sample of one state


# ------------------------------------------------------------------ the windows' ends and defaults, by hand
def _step_at_100():
    """Ts = 1 s, 200 samples, r: 1 then 2 from t = 100. y = r but for e = r − y of −0.5 at t = 60 (just settled after
    t = 0), −0.3 at t = 160 (just settled after the step), −0.02 at t = 179 and −0.04 at t = 180 (the last 20 s start
    at 180: the end of the run is t[-1] + Ts = 200)."""
    t = np.arange(200.0)
    r = np.where(t < 100, 1.0, 2.0)[:, None]
    y = r.copy()
    y[60], y[160], y[179], y[180] = 1.5, 2.3, 2.02, 2.04
    return t, r, y


def test_tracking_after_steps_defaults_and_the_ends_of_its_windows_by_hand():
    """Defaults settle 60 s, tail 20 s. Worst: 0.5 (t = 60). Steady: over t = 180..199, |mean e| = 0.04 / 20 = 0.002,
    relative to |mean r| = 2: 0.001. The first window starts at t = 0 + 60."""
    t, r, y = _step_at_100()
    got = tracking_after_steps(t, r, y, [100.0])
    assert got == pytest.approx({"worst_error_after_settle": 0.5, "steady_state_error": 0.002, "steady_state_error_rel": 0.001}, rel=1e-12)
    # Ts = 0.5 s, 8 samples, no change, settle 0, tail 1 s: the run ends at 3.5 + 0.5 = 4 s, the tail is t = 3.0 and 3.5
    t = np.arange(8) * 0.5
    r, y = np.ones((8, 1)), np.ones((8, 1))
    y[6] = 0.9
    got = tracking_after_steps(t, r, y, [], settle=0.0, tail=1.0)
    assert got == pytest.approx({"worst_error_after_settle": 0.1, "steady_state_error": 0.05, "steady_state_error_rel": 0.05}, rel=1e-12)
    # two samples 0.5 s apart, tail 0.5 s: the run ends at 1.0 s, the tail is the second sample
    got = tracking_after_steps(np.array([0.0, 0.5]), np.ones((2, 1)), np.array([[1.0], [0.9]]), [], settle=0.0, tail=0.5)
    assert got["steady_state_error"] == pytest.approx(0.1, rel=1e-12)
    # one sample: the run is taken to last 1 s, so the tail of 1 s holds it
    got = tracking_after_steps(np.array([0.0]), np.array([[1.0]]), np.array([[0.8]]), [], settle=0.0, tail=1.0)
    assert got == pytest.approx({"worst_error_after_settle": 0.2, "steady_state_error": 0.2, "steady_state_error_rel": 0.2}, rel=1e-12)


def test_a_zero_reference_gives_an_infinite_or_no_relative_error_without_a_warning():
    import warnings

    t = np.arange(5.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        off = tracking_after_steps(t, np.zeros((5, 1)), np.full((5, 1), 0.1), [], settle=0.0, tail=2.0)
        on = tracking_after_steps(t, np.zeros((5, 1)), np.zeros((5, 1)), [], settle=0.0, tail=2.0)
    assert off["steady_state_error"] == pytest.approx(0.1) and off["steady_state_error_rel"] == math.inf
    assert on == {"worst_error_after_settle": 0.0, "steady_state_error": 0.0, "steady_state_error_rel": 0.0}  # 0 / 0: not counted


def test_single_precision_records_are_measured_in_double():
    """float32 records give exactly the figures of the same values in float64 (not float32 sums)."""
    rng = np.random.default_rng(3)
    t, r, y = _step_at_100()
    y32 = (y + 0.01 * rng.normal(size=y.shape)).astype(np.float32)
    r32 = (r * (1 + 0.001 * rng.normal(size=r.shape))).astype(np.float32)
    want = tracking_after_steps(t, r32.astype(float), y32.astype(float), [100.0])
    assert tracking_after_steps(t, r32, y32, [100.0]) == want
    for a, b in ((r32, y32.astype(float)), (r32.astype(float), y32)):
        assert tracking_after_steps(t, a, b, [100.0]) == want
    m = output_metrics(t, r32.astype(float), y32.astype(float), ["h"], [0.05], settle=60.0, lead=0.0)
    assert output_metrics(t, r32, y32, ["h"], [0.05], settle=60.0, lead=0.0) == m
    assert output_metrics(t, r32, y32.astype(float), ["h"], [0.05], settle=60.0, lead=0.0) == m
    assert output_metrics(t, r32.astype(float), y32, ["h"], [0.05], settle=60.0, lead=0.0) == m


def test_output_metrics_default_tail_and_the_end_of_the_last_window_by_hand():
    """The step at t = 100 (1 -> 2): the default tail 20 s averages t = 180..199: |mean e| = 0.04 / 20 = 0.002 of a
    step of 1. Ts = 0.5 s: the last window ends at t[-1] + 0.5; one sample: no step at all."""
    t, r, y = _step_at_100()
    y[60] = 1.0  # before the step: not part of it
    m = output_metrics(t, r, y, ["h"], [0.05], settle=60.0, lead=0.0)["h"]
    assert m["steady_state_error"] == pytest.approx(0.002, rel=1e-12) and m["steady_state_error_rel"] == pytest.approx(0.002, rel=1e-12)
    assert m["worst_error_after_settle"] == pytest.approx(0.3, rel=1e-12) and m["steps"] == 1
    # Ts = 0.5 s: a step at t = 1.0, e = 0.1 at t = 4.0; the window ends at 4.5 + 0.5 = 5.0, its last 1 s is t = 4.0, 4.5
    t = np.arange(10) * 0.5
    r = np.where(t < 1.0, 0.0, 1.0)[:, None]
    y = r.copy()
    y[8] = 0.9
    m = output_metrics(t, r, y, ["h"], [0.05], settle=0.0, lead=0.0, tail=1.0)["h"]
    assert m["steady_state_error"] == pytest.approx(0.05, rel=1e-12)
    # two samples 0.5 s apart, a step at the second: its window ends at 1.0 s, the last 0.5 s holds it
    m = output_metrics(np.array([0.0, 0.5]), np.array([[0.0], [1.0]]), np.array([[0.0], [0.9]]), ["h"], [0.05], settle=0.0, lead=0.0,
                       tail=0.5)["h"]
    assert m["steady_state_error"] == pytest.approx(0.1, rel=1e-12) and m["steps"] == 1
    none = output_metrics(np.array([0.0]), np.array([[1.0]]), np.array([[1.0]]), ["h"], [0.05], settle=0.0, lead=0.0)
    assert none == {"h": {"steps": 0, "settling_time_s": 0.0, "overshoot": 0.0, "steady_state_error": 0.0, "steady_state_error_rel": 0.0,
                          "worst_error_after_settle": 0.0, "worst_error_after_settle_rel": 0.0}}


def test_steps_are_counted_per_output_and_a_repeated_time_stamp_keeps_its_samples():
    """h1 steps at t = 10; h2 makes a one-sample pulse at t = 20 (up, and down again at 21): h1 has 1 step, h2 has 2
    (the change of one output is no step of the other). Then a time axis with t = 3 twice (a rig's repeated stamp):
    the step at t = 2, settle 3 s: e = 0.2 at t = 5 is the first error counted after settling."""
    t = np.arange(30.0)
    r = np.ones((30, 2))
    r[10:, 0] = 2.0
    r[20, 1] = 2.0
    m = output_metrics(t, r, r.copy(), ["h1", "h2"], [0.05, 0.05], settle=5.0, lead=0.0)
    assert (m["h1"]["steps"], m["h2"]["steps"]) == (1, 2)
    t = np.array([0.0, 1.0, 2.0, 3.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
    r = np.where(np.arange(10) < 2, 0.0, 1.0)[:, None]
    y = r.copy()
    y[6] = 0.8
    m = output_metrics(t, r, y, ["h"], [0.05], settle=3.0, lead=0.0, tail=2.0)["h"]
    assert m["worst_error_after_settle"] == pytest.approx(0.2, rel=1e-12) and m["steps"] == 1


def test_a_repeated_time_stamp_leaves_the_windows_by_hand():
    """The run of _step_at_100 with the sample at t = 50 logged twice (a rig's repeated stamp: the axis no longer
    strictly increases, the windows are masks of lo <= t < hi): every figure is the hand-worked one."""
    t, r, y = _step_at_100()
    t, r, y = np.insert(t, 51, 50.0), np.insert(r, 51, r[50], axis=0), np.insert(y, 51, y[50], axis=0)
    got = tracking_after_steps(t, r, y, [100.0])
    assert got == pytest.approx({"worst_error_after_settle": 0.5, "steady_state_error": 0.002, "steady_state_error_rel": 0.001}, rel=1e-12)
    y[101] = 1.0  # the step's first sample (e = 1): in the second interval's settling, not the end of the first window
    assert tracking_after_steps(t, r, y, [100.0]) == got
    # a second change declared at 150: the intervals after 100 are shorter than the settling: no window, nothing counted
    assert tracking_after_steps(t, r, y, [100.0, 150.0]) == {"worst_error_after_settle": 0.5, "steady_state_error": 0.0,
                                                             "steady_state_error_rel": 0.0}


def test_a_run_that_does_not_start_at_zero_and_a_short_interval_by_hand():
    """_step_at_100 1000 s later (t = 1000..1199, the change at 1100): the same figures (Ts from t[1] − t[0]). A next
    change at 170 (70 s after the step, settle 60 s): the steady window is t = 160..169 only, not 20 s before 170."""
    t, r, y = _step_at_100()
    want = {"worst_error_after_settle": 0.5, "steady_state_error": 0.002, "steady_state_error_rel": 0.001}
    assert tracking_after_steps(t + 1000.0, r, y, [1100.0], settle=60.0, tail=20.0) == pytest.approx(want, rel=1e-12)
    m = output_metrics(t + 1000.0, r, y, ["h"], [0.05], settle=60.0, lead=0.0)["h"]
    assert m["steady_state_error"] == pytest.approx(0.002, rel=1e-12)
    y = r.copy()
    y[155] = 2.04  # 55 s after the step: before the window
    got = tracking_after_steps(t, r, y, [100.0, 170.0], settle=60.0, tail=20.0)
    assert got["steady_state_error"] == 0.0 and got["worst_error_after_settle"] == 0.0


def test_index_scales_edges_and_messages_by_hand():
    sig = lambda name, lo, hi: SimpleNamespace(name=name, unit="m", lo=lo, hi=hi)  # noqa: E731
    outs, ins = [sig("y1", 0.0, 0.6)], [sig("u1", 0.0, 1e-4)]
    for args, msg in ((("scaled", [sig("y1", 0.0, math.inf)], ins, []), "output y1 [m] (declare its bounds or tuning y_scale)"),
                      (("scaled", [sig("y1", 0.5, 0.5)], ins, []), "output y1 [m] (declare its bounds or tuning y_scale)"),  # no range
                      (("scaled", outs, [sig("u1", 0.0, math.inf)], []), "input u1 [m] (declare its bounds)"),
                      (("scaled", outs, ins, [sig("b", 0.0, math.inf)]), "parameter b [m] (declare its bounds)")):
        with pytest.raises(ValueError, match=r"^J: the scaled index needs a finite range of " + re.escape(msg) + "$"):
            index_scales(*args)
    # eq. 45's θ ranges (for a true θ of 0): none for a point range or one past the largest float
    eq = index_scales("eq45", outs, ins, [sig("a", 0.3, 0.3), sig("b", -1.5e308, 1.5e308), sig("c", 0.1, 0.5)])
    assert math.isnan(eq.theta_range[0]) and math.isnan(eq.theta_range[1]) and eq.theta_range[2] == pytest.approx(0.4)


def test_J_of_single_precision_records_is_computed_in_double(run_arrays):
    r, y, u, tt, th = run_arrays
    sc = IndexScales("eq45", (1e-4, 2e-4), theta_range=(1.0, 0.5))
    args = [a.astype(np.float32) for a in (r, y, u, tt, th)]
    d = [a.astype(float) for a in args]
    want = performance_index(d[0], d[1], d[2], sc, d[3], d[4])
    for i in range(5):  # each record alone in single precision
        m = [a if j == i else a.astype(float) for j, a in enumerate(args)]
        assert performance_index(m[0], m[1], m[2], sc, m[3], m[4]) == want, i


def test_timing_stats_after_the_first_sample_and_in_double_by_hand():
    assert timing_stats([100.0, 7.0, 3.0])["t_ctrl_max_after_first_us"] == 7.0  # the second sample counts
    assert timing_stats([100.0, 7.0])["t_ctrl_max_after_first_us"] == 7.0
    assert timing_stats([5.0])["t_ctrl_max_after_first_us"] == 5.0
    t32 = np.array([10.1, 50.0, 9.0, 10.2], dtype=np.float32)  # float32 records: the median (10.1 + 10.2) / 2 in double
    assert timing_stats(t32) == timing_stats(t32.astype(float))
    assert timing_stats(t32)["t_ctrl_median_us"] == (float(np.float32(10.1)) + float(np.float32(10.2))) / 2
