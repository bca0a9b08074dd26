"""rkctl.sim.scenario and rkctl.sim.faults on small hand-made models: every rule and every refusal, by hand.

A stand-in manifest (the few attributes these modules read) declares two
outputs, three measurements and two parameters, so each expected value below is
worked out from the documented rules (a CSV row applies from its t until the
next one; a fault acts on [time, time + duration); a ramp is linear over
[time, time + ramp]) without running a closed loop.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from rkctl.sim.faults import Fault, SensorBias, SensorDropout, SensorStuck, declared_faults, fault_from_manifest, parse_fault
from rkctl.sim.scenario import Case, Scenario, param_function, reference_from_csv, scenario_from_manifest


def _sig(name, unit, lo, hi, value=None):
    return SimpleNamespace(name=name, unit=unit, lo=lo, hi=hi, value=value)


OUTPUTS = (_sig("y1", "m", 0.0, 0.6), _sig("y2", "m", 0.0, 0.6))
MEAS = (_sig("m1", "m", 0.0, 0.6), _sig("m2", "m", 0.0, 0.6), _sig("m3", "bar", 0.0, 2.0))
PARAMS = (_sig("az13", "-", 0.1, 1.0, value=0.5), _sig("k1", "m^3/s", 0.0, 2.0, value=1.0))


def _manifest(scenarios=None, faults=None, default=None):
    groups = {"outputs": OUTPUTS, "measurements": MEAS}
    return SimpleNamespace(model="toy", Ts=2.0, scenarios=scenarios or {}, default_scenario=default, faults=faults or {},
                           parameters=PARAMS, signals=lambda g: groups[g])


SC = {"steps": 10, "x0": [0.1, 0.2], "u_init": [0.0, 1e-5], "reference": {"initial": [0.2, 0.3], "changes": [[8.0, "y2", 0.4], [4.0, "y1", 0.25]]},
      "cases": [{"name": "nominal"}, {"name": "noise", "description": "d", "noise_std": {"m1": 0.01}, "settings": {"mu": 0.3},
                                      "true_params": {"az13": 0.4}}]}


# ------------------------------------------------------------------ true-parameter functions
def test_param_functions_by_hand():
    assert param_function("a", 3) == 3.0 and param_function("a", {"constant": 0.7}) == 0.7
    sine = param_function("a", {"sine": {"offset": 0.5, "amplitude": 0.2, "omega": 0.1}})
    assert sine(0.0) == 0.5 and sine(5 * math.pi) == pytest.approx(0.7, rel=1e-15)
    step = param_function("a", {"step": {"before": 1.0, "after": 2.0, "time": 10.0}})
    assert (step(9.999), step(10.0), step(11.0)) == (1.0, 2.0, 2.0)
    ramp = param_function("a", {"ramp": {"from": 1.0, "to": 3.0, "start": 10.0, "end": 20.0}})
    assert (ramp(0.0), ramp(10.0), ramp(12.5), ramp(20.0), ramp(30.0)) == (1.0, 1.0, 1.5, 3.0, 3.0)
    flat = param_function("a", {"ramp": {"from": 1.0, "to": 3.0, "start": 10.0, "end": 10.0}})
    assert (flat(9.0), flat(10.0), flat(10.5)) == (1.0, 1.0, 3.0)


@pytest.mark.parametrize("spec,msg", [
    ("x", r"^true_params.a: expected a number or one of \{'constant', 'sine', 'step', 'ramp'\}, got 'x'$"),
    ({"constant": 1, "step": 2}, r"^true_params.a: expected a number or one of"),
    ({"wave": 1.0}, r"^true_params.a: unknown kind 'wave' \(constant, sine, step, ramp\)$"),
    ({"constant": True}, r"^true_params.a: malformed 'constant' specification \(constant must be a finite number \[parameter unit\], got True\)$"),
    ({"constant": math.inf}, r"^true_params.a: malformed 'constant' specification \(constant must be a finite number \[parameter unit\], got inf\)$"),
    ({"sine": {"offset": 0.5, "amplitude": 0.2}}, r"^true_params.a: malformed 'sine' specification \('omega'\)$"),
    ({"sine": {"offset": 0.5, "amplitude": 0.2, "omega": "fast"}}, r"^true_params.a: malformed 'sine' specification \(omega must be a finite number \[rad/s\], got 'fast'\)$"),
    ({"step": {"before": 1, "after": 2, "time": math.nan}}, r"^true_params.a: malformed 'step' specification \(time must be a finite number \[s\], got nan\)$"),
    ({"ramp": {"from": 1, "to": 2, "start": 5.0, "end": 4.0}}, r"^true_params.a: malformed 'ramp' specification \(end = 4.0 \[s\] must be >= start = 5.0 \[s\]\)$"),
    ({"step": [1, 2]}, r"^true_params.a: malformed 'step' specification"),
])
def test_param_function_refusals(spec, msg):
    with pytest.raises(ValueError, match=msg):
        param_function("a", spec)


def test_a_case_and_its_functions():
    c = Case.from_dict("noise", SC["cases"][1])
    assert (c.name, c.description, dict(c.noise_std), dict(c.settings)) == ("noise", "d", {"m1": 0.01}, {"mu": 0.3})
    assert c.param_functions() == {"az13": 0.4}
    assert Case.from_dict("n", {}) == Case("n", "", {}, {}, {})


# ------------------------------------------------------------------ a declared scenario
def test_a_declared_scenario_by_hand():
    sc = scenario_from_manifest(_manifest({"A": SC, "B": {**SC, "index": "eq45", "settle_s": 30, "bands": {"y2": 0.02}, "description": "b"}}))
    assert sc.name == "A" and sc.steps == 10 and sc.x0 == [0.1, 0.2] and sc.u_init == [0.0, 1e-5]
    # y1 -> 0.25 from t = 4 s (n = 2), y2 -> 0.4 from t = 8 s (n = 4); changes sorted by time
    want = np.array([[0.2, 0.3], [0.2, 0.3], [0.25, 0.3], [0.25, 0.3]] + [[0.25, 0.4]] * 6)
    np.testing.assert_array_equal(sc.reference, want)
    assert sc.changes == [4.0, 8.0] and list(sc.cases) == ["nominal", "noise"]
    assert sc.index == "scaled" and sc.bands == {"y1": pytest.approx(0.006), "y2": pytest.approx(0.006)}
    # no settle_s declared: half the shortest interval of 0, 4, 8 s and the end at 10 samples x 2 s = 20 s
    assert sc.settle_s is None and sc.settle_window_s == 2.0 and sc.steady_window_s == pytest.approx(2.0 / 3.0)
    assert sc.description == ""
    b = scenario_from_manifest(_manifest({"A": SC, "B": {**SC, "index": "eq45", "settle_s": 30, "bands": {"y2": 0.02}, "description": "b"}}), "B")
    assert (b.index, b.settle_s, b.bands["y2"], b.bands["y1"], b.description) == ("eq45", 30.0, 0.02, pytest.approx(0.006), "b")
    assert b.settle_window_s == 30.0 and b.recovery_band("y2") == 0.02  # declared; the recovery band defaults to the band
    assert scenario_from_manifest(_manifest({"A": SC, "P": {**SC, "paper": True}}), "P").index == "eq45"
    assert scenario_from_manifest(_manifest({"A": SC, "B": SC}, default="B")).name == "B"
    only = scenario_from_manifest(_manifest({"A": {k: v for k, v in SC.items() if k != "cases"}}))
    assert list(only.cases) == ["nominal"]


def test_preview_steps_and_cases():
    sc = scenario_from_manifest(_manifest({"A": SC}))
    assert sc.preview(0, 2) == [0.2, 0.3, 0.25, 0.3]  # r[1], r[2], k-major
    assert sc.preview(8, 3) == [0.25, 0.4] * 3  # held after the last sample
    assert sc.case("noise").noise_std == {"m1": 0.01}
    with pytest.raises(ValueError, match=r"^case: unknown case 'windy' for scenario A \(known: nominal, noise\)$"):
        sc.case("windy")
    short, longer = sc.with_steps(3), sc.with_steps(12)
    assert short.steps == 3 and short.reference.shape == (3, 2) and longer.reference.shape == (12, 2)
    np.testing.assert_array_equal(longer.reference[10:], [[0.25, 0.4]] * 2)
    assert sc.reference.shape == (10, 2)  # unchanged
    for bad in (2, True, 3.0):
        with pytest.raises(ValueError, match=r"^steps: number of samples must be an integer >= 3, got"):
            sc.with_steps(bad)
    ref = np.ones((5, 2)) * 0.3
    other = sc.with_reference(ref, [2.0], "A:f.csv")
    assert (other.name, other.steps, other.changes, other.x0) == ("A:f.csv", 5, [2.0], sc.x0)



def test_a_reference_whose_last_rows_differ_is_held_from_its_last_row():
    """with_reference keeps the given array; past its end the preview and with_steps hold the last row, not the one
    before it."""
    sc = scenario_from_manifest(_manifest({"A": SC}))
    ref = np.array([[0.2, 0.3], [0.25, 0.3], [0.3, 0.35]])
    other = sc.with_reference(ref, [2.0], "A:f.csv")
    np.testing.assert_array_equal(other.reference, ref)
    assert other.preview(1, 3) == [0.3, 0.35] * 3 and other.preview(0, 2) == [0.25, 0.3, 0.3, 0.35]
    np.testing.assert_array_equal(other.with_steps(5).reference, np.r_[ref, [[0.3, 0.35]] * 2])


@pytest.mark.parametrize("spec,msg", [
    ({"sine": {"offset": "x", "amplitude": 1, "omega": 1}}, r"\(offset must be a finite number \[parameter unit\], got 'x'\)$"),
    ({"sine": {"offset": 1, "amplitude": "x", "omega": 1}}, r"\(amplitude must be a finite number \[parameter unit\], got 'x'\)$"),
    ({"sine": {"offset": 1, "amplitude": 1, "omega": "x"}}, r"\(omega must be a finite number \[rad/s\], got 'x'\)$"),
    ({"step": {"before": "x", "after": 1, "time": 1}}, r"\(before must be a finite number \[parameter unit\], got 'x'\)$"),
    ({"step": {"before": 1, "after": "x", "time": 1}}, r"\(after must be a finite number \[parameter unit\], got 'x'\)$"),
    ({"step": {"before": 1, "after": 1, "time": "x"}}, r"\(time must be a finite number \[s\], got 'x'\)$"),
    ({"ramp": {"from": "x", "to": 1, "start": 0, "end": 1}}, r"\(from must be a finite number \[parameter unit\], got 'x'\)$"),
    ({"ramp": {"from": 1, "to": "x", "start": 0, "end": 1}}, r"\(to must be a finite number \[parameter unit\], got 'x'\)$"),
    ({"ramp": {"from": 1, "to": 1, "start": "x", "end": 1}}, r"\(start must be a finite number \[s\], got 'x'\)$"),
    ({"ramp": {"from": 1, "to": 1, "start": 0, "end": "x"}}, r"\(end must be a finite number \[s\], got 'x'\)$"),
])
def test_each_field_of_a_parameter_function_is_refused_with_its_unit(spec, msg):
    with pytest.raises(ValueError, match=r"^true_params.az13: malformed '" + next(iter(spec)) + "' specification " + msg):
        param_function("az13", spec)
    with pytest.raises(ValueError, match=r"^true_params.az13: malformed"):  # a case names the parameter too
        Case("c", true_params={"az13": spec}).param_functions()

@pytest.mark.parametrize("change,msg", [
    ({"steps": 2}, r"^scenario A: steps must be an integer >= 3 \[samples\], got 2$"),
    ({"steps": True}, r"^scenario A: steps must be an integer >= 3 \[samples\], got True$"),
    ({"reference": {"initial": [0.2]}}, r"^scenario A: reference.initial needs 2 values \(y1, y2\), got \[0.2\]$"),
    ({"reference": {"initial": [0.2, 0.3], "changes": [[4.0, "y9", 0.1]]}}, r"^scenario A: reference change at t = 4.0 s names unknown output 'y9' \(outputs: y1, y2\)$"),
    ({"reference": {"initial": [0.2, 0.3], "changes": [[-2.0, "y1", 0.1]]}}, r"^scenario A: reference change time must be finite and >= 0 \[s\], got -2.0$"),
    ({"reference": {"initial": [0.2, 0.3], "changes": [[math.inf, "y1", 0.1]]}}, r"^scenario A: reference change time must be finite and >= 0"),
    ({"index": "eq44"}, r"^scenario A: index must be one of eq45, scaled, got 'eq44'$"),
    ({"reference": {"initial": [0.2, 0.7]}}, r"^scenario A: reference y2 = 0.7 \[m\] at sample 0 lies outside the output's range \[0.0, 0.6\]$"),
    ({"reference": {"initial": [0.2, -0.1]}}, r"^scenario A: reference y2 = -0.1 \[m\] at sample 0 lies outside"),
    ({"index": "eq45", "reference": {"initial": [0.2, 0.3], "changes": [[6.0, "y1", 0.0]]}},
     r"^scenario A: reference y1 = 0.0 \[m\] at sample 3 must be > 0 and >= 6e-07 m, a millionth of the output's range "
     r"\(the index J of eq. 45 divides by r\)$"),
    ({"reference": {"initial": [0.2, math.nan]}}, r"^scenario A: reference values must be finite$"),
])
def test_scenario_refusals(change, msg):
    with pytest.raises(ValueError, match=msg):
        scenario_from_manifest(_manifest({"A": {**SC, **change}}))


def test_scenario_lookup_refusals():
    with pytest.raises(ValueError, match=r"^scenario: model 'toy' declares no scenarios; give a reference CSV file$"):
        scenario_from_manifest(_manifest({}))
    with pytest.raises(ValueError, match=r"^scenario: unknown scenario 'C' \(model 'toy' has A, B\)$"):
        scenario_from_manifest(_manifest({"A": SC, "B": SC}), "C")
    assert scenario_from_manifest(_manifest({"A": {**SC, "index": "scaled", "reference": {"initial": [0.0, 0.3]}}})).reference[0, 0] == 0.0


# ------------------------------------------------------------------ a reference file
def _csv(tmp_path, text, name="r.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_reference_file_holds_each_row_until_the_next(tmp_path):
    man = _manifest()
    p = _csv(tmp_path, "t,r1,r2\n0,0.1,0.2\n3,0.3,0.2\n6,0.3,0.5\n")  # Ts = 2: rows at 0, 3 and 6 s
    ref, changes = reference_from_csv(p, man)
    # samples at 0, 2, 4, 6 s: the last row at 6 s gives floor(6/2) + 1 = 4 samples
    np.testing.assert_array_equal(ref, [[0.1, 0.2], [0.1, 0.2], [0.3, 0.2], [0.3, 0.5]])
    assert changes == [3.0, 6.0]
    ref, changes = reference_from_csv(p, man, steps=6)
    assert ref.shape == (6, 2) and (ref[5] == [0.3, 0.5]).all() and changes == [3.0, 6.0]
    ref, changes = reference_from_csv(p, man, steps=3)
    assert ref.shape == (3, 2) and changes == [3.0]  # the change at 6 s lies after the run
    ref, _ = reference_from_csv(p, man, default_steps=8)
    assert ref.shape == (8, 2)
    ref, _ = reference_from_csv(_csv(tmp_path, "t,r1,r2\n0,0.1,0.2\n4,0.3,0.2\n10,,\n"), man)  # an end marker at 10 s
    assert ref.shape == (5, 2) and (ref[2] == [0.3, 0.2]).all() and (ref[1] == [0.1, 0.2]).all()
    ref, _ = reference_from_csv(_csv(tmp_path, "t,r1,r2\n0,0.1,0.2\n"), man)
    assert ref.shape == (3, 2)  # never fewer than 3 samples
    ref, _ = reference_from_csv(_csv(tmp_path, "t,r1,r2,extra\n0,0.1,0.2,x\n 2 , 0.3 ,0.2,y\n"), man)
    assert ref[1].tolist() == [0.3, 0.2]  # spaces around numbers, extra columns ignored
    ref, _ = reference_from_csv(_csv(tmp_path, "t,r1,r2\n0,0.1,0.2\n1.9999999999,0.3,0.2\n"), man)
    assert ref[1].tolist() == [0.3, 0.2]  # a row a hair before a sample applies from it


@pytest.mark.parametrize("text,msg", [
    ("t,r1\n0,0.1\n", r"needs columns t, r1, r2 and at least one row \(missing: r2\)$"),
    ("t,r1,r2\n", r"needs columns t, r1, r2 and at least one row$"),
    ("t,r1,r2\n-1,0.1,0.2\n", r"row 2, column t: time -1.0 s is negative$"),
    ("t,r1,r2\n0,0.1,0.2\n4,0.1,0.2\n4,0.2,0.2\n", r"row 4, column t: time 4.0 s repeats the time 4.0 s of row 3 \(times must be strictly increasing\)$"),
    ("t,r1,r2\n0,0.1,0.2\n4,0.1,0.2\n3,0.2,0.2\n", r"row 4, column t: time 3.0 s is before the time 4.0 s of row 3"),
    ("t,r1,r2\n2,0.1,0.2\n", r"row 2, column t: the first row must be at t = 0 s \(got 2.0 s\)$"),
    ("t,r1,r2\n0,0.1,0.2\n4,0.1,0.2\n4,,\n", r"row 4, column t: the end time 4.0 s must come after the last row's 4.0 s$"),
    ("t,r1,r2\n0,0.1,high\n", r"row 2, column r2: 'high' is not a number$"),
    ("t,r1,r2\n0,0.1,inf\n", r"row 2, column r2: 'inf' is not finite$"),
    ("t,r1,r2\n0,0.1,0.9\n", r"reference y2 = 0.9 \[m\] at sample 0 lies outside the output's range \[0.0, 0.6\]$"),
])
def test_reference_file_refusals(tmp_path, text, msg):
    p = _csv(tmp_path, text)
    with pytest.raises(ValueError, match=f"^reference '{p}': " + msg):
        reference_from_csv(p, _manifest())


def test_a_reference_file_for_eq45_must_be_positive_and_readable(tmp_path):
    p = _csv(tmp_path, "t,r1,r2\n0,0.1,0.0\n")
    assert reference_from_csv(p, _manifest())[0][0].tolist() == [0.1, 0.0]
    with pytest.raises(ValueError, match=r"reference y2 = 0.0 \[m\] at sample 0 must be > 0"):
        reference_from_csv(p, _manifest(), index="eq45")
    with pytest.raises(ValueError, match=r"^reference: cannot read '.*nope.csv' \(No such file or directory\)$"):
        reference_from_csv(tmp_path / "nope.csv", _manifest())


# ------------------------------------------------------------------ faults
FAULTS = {
    "clog": {"kind": "parameter", "parameter": "az13", "fraction": 0.4, "time": 10.0, "description": "clogged"},
    "pump": {"kind": "actuator", "parameter": "k1", "value": 0.5, "ramp": 4.0, "time": 20.0},
    "bias": {"kind": "sensor_bias", "channel": "m2", "bias": 0.02, "time": 5.0, "duration": 10.0},
    "drop": {"kind": "sensor_dropout", "channel": "m1", "time": 5.0},
    "stuck": {"kind": "sensor_stuck", "channel": "m3", "time": 4.0, "duration": 4.0},
}


def test_declared_faults_by_hand():
    f = declared_faults(_manifest(faults=FAULTS))
    assert list(f) == list(FAULTS)
    assert f["clog"] == Fault("clog", "parameter", "az13", "-", 10.0, fraction=0.4, description="clogged")
    assert f["pump"] == Fault("pump", "actuator", "k1", "m^3/s", 20.0, value=0.5, ramp=4.0)
    assert f["bias"] == Fault("bias", "sensor_bias", "m2", "m", 5.0, bias=0.02, duration=10.0)
    assert f["drop"].duration == math.inf and f["drop"].to_dict()["duration"] is None and f["bias"].to_dict()["duration"] == 10.0
    assert [x.is_sensor_fault for x in f.values()] == [False, False, True, True, True]
    assert f["clog"].to_dict() == {"name": "clog", "kind": "parameter", "target": "az13", "unit": "-", "time": 10.0, "value": None,
                                   "fraction": 0.4, "ramp": 0.0, "bias": 0.0, "duration": None, "description": "clogged"}
    assert fault_from_manifest(_manifest(faults=FAULTS), "clog", time=3.0).time == 3.0
    assert fault_from_manifest(_manifest(faults=FAULTS), "clog").time == 10.0
    assert parse_fault("z", {"kind": "sensor_dropout", "channel": "m1"}, _manifest()).time == 0.0


def test_parameter_faults_act_on_the_true_plant_only_from_their_onset():
    f = declared_faults(_manifest(faults=FAULTS))
    nominal = {"az13": 0.5, "k1": 1.0}
    p = f["clog"].plant_params({}, nominal)["az13"]
    assert (p(9.99), p(10.0), p(50.0)) == (0.5, pytest.approx(0.2), pytest.approx(0.2))
    # a fraction of a case's varying value: it composes with the case
    p = f["clog"].plant_params({"az13": lambda t: 0.5 + 0.01 * t}, nominal)["az13"]
    assert p(5.0) == pytest.approx(0.55) and p(20.0) == pytest.approx(0.4 * 0.7)
    p = f["clog"].plant_params({"az13": 0.6}, nominal)["az13"]
    assert p(11.0) == pytest.approx(0.24)
    q = f["pump"].plant_params({}, nominal)
    assert "az13" not in q  # only the target
    k = q["k1"]
    assert (k(19.0), k(20.0), k(22.0), k(24.0), k(30.0)) == (1.0, 1.0, pytest.approx(0.75), 0.5, 0.5)  # linear over [20, 24]
    assert f["bias"].plant_params({"az13": 0.5}, nominal) == {"az13": 0.5} and f["clog"].sensor_faults(MEAS) == []


def test_sensor_faults_act_on_their_channel_over_their_interval():
    f = declared_faults(_manifest(faults=FAULTS))
    (b,) = f["bias"].sensor_faults(MEAS)
    assert isinstance(b, SensorBias) and (b.index, b.start, b.end) == (1, 5.0, 15.0)
    v = [0.1, 0.2, 0.3]
    assert b(4.9, v) == v and b(5.0, v) == [0.1, pytest.approx(0.22), 0.3] and b(14.9, v)[1] == pytest.approx(0.22) and b(15.0, v) == v
    assert v == [0.1, 0.2, 0.3]  # the caller's list is not changed
    (d,) = f["drop"].sensor_faults(MEAS)
    assert isinstance(d, SensorDropout) and d(4.0, v) == v and math.isnan(d(5.0, v)[0]) and d(5.0, v)[1:] == [0.2, 0.3] and math.isnan(d(1e9, v)[0])
    (s,) = f["stuck"].sensor_faults(MEAS)
    assert isinstance(s, SensorStuck) and (s.index, s.start, s.end) == (2, 4.0, 8.0)
    out = [s(t, [0.0, 0.0, x])[2] for t, x in [(0.0, 1.0), (2.0, 1.5), (4.0, 1.7), (6.0, 1.9), (8.0, 1.2), (10.0, 1.1)]]
    assert out == [1.0, 1.5, 1.5, 1.5, 1.2, 1.1]  # holds the last reading before t = 4 over [4, 8)
    (late,) = f["stuck"].sensor_faults(MEAS)  # a fresh one per run; first seen inside the interval: that reading is held
    assert [late(t, [0.0, 0.0, x])[2] for t, x in [(5.0, 1.3), (6.0, 1.8)]] == [1.3, 1.3]
    g = SensorStuck(0, 0.0, math.inf)
    assert g(0.0, [4.0]) == [4.0] and g(1.0, [5.0]) == [4.0]


@pytest.mark.parametrize("name,spec,msg", [
    ("a", "x", r"^fault 'a': expected a mapping with a 'kind', got 'x'$"),
    ("a", {"kind": "leak"}, r"^fault 'a': kind must be one of parameter, actuator, sensor_bias, sensor_dropout, sensor_stuck, got 'leak'$"),
    ("a", {"kind": "sensor_dropout", "channel": "m1", "bias": 1.0},
     r"^fault 'a': unknown key\(s\) bias for kind 'sensor_dropout' \(allowed: channel, description, duration, kind, time\)$"),
    ("a", {"kind": "parameter", "parameter": "zz", "value": 1}, r"^fault 'a': parameter must be one of az13, k1, got 'zz'$"),
    ("a", {"kind": "parameter", "parameter": "az13"}, r"^fault 'a': give exactly one of 'value' \[-\] or 'fraction' \[-\] for az13$"),
    ("a", {"kind": "parameter", "parameter": "k1", "value": 1, "fraction": 0.5},
     r"^fault 'a': give exactly one of 'value' \[m\^3/s\] or 'fraction' \[-\] for k1$"),
    ("a", {"kind": "parameter", "parameter": "az13", "value": 2.0},
     r"^fault 'a': az13 = 2.0 \[-\] after the fault lies outside its declared range \[0.1, 1.0\]$"),
    ("a", {"kind": "parameter", "parameter": "az13", "fraction": 0.1},
     r"^fault 'a': az13 = 0.05 \[-\] after the fault lies outside its declared range"),
    ("a", {"kind": "parameter", "parameter": "az13", "fraction": -0.1}, r"^fault 'a': fraction: must be >= 0.0 \[-\], got -0.1$"),
    ("a", {"kind": "parameter", "parameter": "az13", "value": "big"}, r"^fault 'a': value: expected a number \[-\], got 'big'$"),
    ("a", {"kind": "parameter", "parameter": "az13", "value": 0.5, "ramp": -1}, r"^fault 'a': ramp: must be >= 0.0 \[s\], got -1.0$"),
    ("a", {"kind": "parameter", "parameter": "az13", "value": 0.5, "time": math.inf}, r"^fault 'a': time: must be finite \[s\], got inf$"),
    ("a", {"kind": "parameter", "parameter": "az13", "value": 0.5, "time": True}, r"^fault 'a': time: expected a number \[s\], got True$"),
    ("a", {"kind": "sensor_bias", "channel": "m9", "bias": 1}, r"^fault 'a': channel must be one of the measurements m1, m2, m3, got 'm9'$"),
    ("a", {"kind": "sensor_bias", "channel": "m3"}, r"^fault 'a': sensor_bias needs 'bias' \[bar\]$"),
    ("a", {"kind": "sensor_bias", "channel": "m3", "bias": math.nan}, r"^fault 'a': bias: must be finite \[bar\], got nan$"),
    ("a", {"kind": "sensor_stuck", "channel": "m1", "duration": 0}, r"^fault 'a': duration: must be > 0.0 \[s\], got 0.0$"),
    ("a", {"kind": "sensor_stuck", "channel": "m1", "duration": -math.inf}, r"^fault 'a': duration: must be finite \[s\], got -inf$"),
])
def test_fault_refusals(name, spec, msg):
    with pytest.raises(ValueError, match=msg):
        parse_fault(name, spec, _manifest())


def test_fault_lookup_and_onset_refusals():
    with pytest.raises(ValueError, match=r"^fault: unknown fault 'x' for model 'toy' \(known: clog, pump, bias, drop, stuck\)$"):
        fault_from_manifest(_manifest(faults=FAULTS), "x")
    with pytest.raises(ValueError, match=r"^fault: unknown fault 'x' for model 'toy' \(known: none declared\)$"):
        fault_from_manifest(_manifest(), "x")
    f = declared_faults(_manifest(faults=FAULTS))["clog"]
    with pytest.raises(ValueError, match=r"^fault time of 'clog': must be >= 0.0 \[s\], got -1.0$"):
        f.with_time(-1.0)
    assert f.with_time(0).time == 0.0 and f.with_time(7).fraction == 0.4
    assert parse_fault("ok", {"kind": "sensor_stuck", "channel": "m1", "duration": math.inf}, _manifest()).duration == math.inf


def test_fault_edges_by_hand():
    """The ends of each rule: a parameter's value may sit on either end of its declared range; the onset may not be
    negative; a dropout ends at time + duration (exclusive); a ramp shorter than a second is still a ramp, and it ends
    exactly on the target (1.0 + (0.1 - 1.0) * 1 is not 0.1 in binary); a sensor fault keeps its description and has no
    bias; a declared fault keeps its name; every unknown key is named."""
    m = _manifest()
    for v in (0.1, 1.0):
        assert parse_fault("a", {"kind": "parameter", "parameter": "az13", "value": v}, m).value == v
    with pytest.raises(ValueError, match=r"^fault 'a': time: must be >= 0.0 \[s\], got -1.0$"):
        parse_fault("a", {"kind": "sensor_dropout", "channel": "m1", "time": -1}, m)
    d = parse_fault("d", {"kind": "sensor_dropout", "channel": "m1", "time": 5.0, "duration": 2.0, "description": "cable"}, m)
    assert d.description == "cable" and d.bias == 0.0 and d.to_dict()["bias"] == 0.0
    (drop,) = d.sensor_faults(MEAS)
    v = [0.1, 0.2, 0.3]
    assert math.isnan(drop(6.9, v)[0]) and drop(7.0, v) == v
    nominal = {"az13": 0.5, "k1": 1.0}
    short = parse_fault("p", {"kind": "actuator", "parameter": "k1", "value": 0.5, "time": 10.0, "ramp": 0.5}, m)
    k = short.plant_params({}, nominal)["k1"]
    assert (k(10.0), k(10.25), k(10.5)) == (1.0, 0.75, 0.5)
    long = parse_fault("p", {"kind": "actuator", "parameter": "k1", "value": 0.1, "time": 10.0, "ramp": 4.0}, m)
    assert long.plant_params({}, nominal)["k1"](14.0) == 0.1
    assert fault_from_manifest(_manifest(faults=FAULTS), "clog").name == "clog"
    with pytest.raises(ValueError, match=r"^fault 'a': unknown key\(s\) bias, ramp for kind 'sensor_dropout'"):
        parse_fault("a", {"kind": "sensor_dropout", "channel": "m1", "bias": 1.0, "ramp": 2.0}, m)
