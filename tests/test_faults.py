"""Faults: generic kinds, the three-tank declarations, the benchmark and its report."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rkctl.cli import main
from rkctl.studies.fault_report import BEGIN, END, extended_theta_runs, fault_response, run_fault_benchmark, write_fault_report
from rkctl.sim.faults import Fault, SensorBias, SensorDropout, SensorStuck, declared_faults, fault_from_manifest, parse_fault
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.sim.simulator import PlantSimulator
from rkctl.settings import FDI_OFF
from tests.reference_tts import AREA, GRAV, tts_rhs

X0 = [0.29, 0.14, 0.14285482378199055]
U0 = [0.751862559445808e-4, 0.1669449768027751e-4]
NOMINAL = {"az13": 0.52, "S_leak": 0.0, "k_p1": 1.0}


# --------------------------------------------------------------------------- kinds
def test_parameter_fault_step_ramp_and_composition():
    f = Fault("f", "parameter", "az13", "-", time=100.0, fraction=0.5)
    p = f.plant_params({}, NOMINAL)["az13"]
    assert [p(99.5), p(100.0), p(500.0)] == [0.52, 0.26, 0.26]
    ramp = Fault("f", "parameter", "az13", "-", time=100.0, value=0.2, ramp=40.0).plant_params({}, NOMINAL)["az13"]
    assert ramp(99.0) == 0.52 and ramp(120.0) == pytest.approx(0.36, abs=1e-15) and ramp(140.0) == 0.2 and ramp(1e4) == 0.2
    # a fraction of a time-varying base (the param case's sine) keeps its shape after the fault
    base = {"az13": lambda t: 0.52 + 0.28 * math.sin(0.01 * t), "k_p1": 0.9}
    out = Fault("f", "parameter", "az13", "-", time=10.0, fraction=0.4).plant_params(base, NOMINAL)
    for t in (0.0, 5.0, 10.0, 77.7):
        assert out["az13"](t) == pytest.approx(base["az13"](t) * (0.4 if t >= 10 else 1.0), rel=1e-15)
    assert out["k_p1"] == 0.9  # other parameters untouched
    assert Fault("s", "sensor_bias", "m2", "m", 0.0, bias=0.1).plant_params(base, NOMINAL) == base


def test_sensor_fault_kinds():
    m = [0.3, 0.15, 0.2]
    bias = SensorBias(1, 0.02, 10.0, 20.0)
    assert bias(9.0, m) == m and bias(10.0, m) == [0.3, 0.15 + 0.02, 0.2] and bias(20.0, m) == m
    drop = SensorDropout(0, 10.0, 40.0)
    assert drop(9.0, m) == m and math.isnan(drop(10.0, m)[0]) and drop(10.0, m)[1:] == m[1:] and drop(40.0, m) == m
    stuck = SensorStuck(1, 10.0, math.inf)
    seen = [stuck(t, [0.3, 0.1 + 0.01 * t, 0.2])[1] for t in range(0, 15)]
    assert seen[:10] == [0.1 + 0.01 * t for t in range(10)] and seen[10:] == [seen[9]] * 5
    late = SensorStuck(1, 0.0, 5.0)  # onset before the first reading: the first reading is held, then released
    assert [late(t, [0.0, float(t), 0.0])[1] for t in range(7)] == [0, 0, 0, 0, 0, 5, 6]
    assert m == [0.3, 0.15, 0.2]  # inputs are never modified in place


# --------------------------------------------------------------------------- declarations
def test_tts_declares_the_issue_faults(kernels):
    faults = declared_faults(kernels.manifest)
    assert set(faults) >= {"leak1", "clog13", "pump1", "bias_h2", "dropout_h1", "stuck_h2"}
    leak, clog, pump = faults["leak1"], faults["clog13"], faults["pump1"]
    assert (leak.kind, leak.target, leak.value) == ("parameter", "S_leak", pytest.approx(math.pi * 1e-6, rel=1e-12))
    assert (clog.kind, clog.target, clog.fraction) == ("parameter", "az13", 0.4)
    assert (pump.kind, pump.target, pump.value) == ("actuator", "k_p1", 0.7)
    assert (faults["bias_h2"].kind, faults["bias_h2"].target, faults["bias_h2"].bias, faults["bias_h2"].unit) == ("sensor_bias", "m2", 0.02, "m")
    assert (faults["dropout_h1"].target, faults["dropout_h1"].duration) == ("m1", 30.0)
    assert (faults["stuck_h2"].target, faults["stuck_h2"].duration) == ("m2", math.inf)
    assert all(f.description and f.time == 150.0 for f in faults.values())
    assert fault_from_manifest(kernels.manifest, "leak1", time=400).time == 400.0


TTS_A_SET_POINTS = [(0.29, 0.14), (0.32, 0.14), (0.32, 0.155), (0.35, 0.155), (0.35, 0.17), (0.33, 0.17), (0.33, 0.15),
                    (0.30, 0.15), (0.30, 0.135), (0.27, 0.135), (0.27, 0.125)]


def _steady_u(h1: float, h2: float) -> np.ndarray:
    """Pump flows holding (h1, h2) on the exact nominal plant; h3 by bisection on Q13 = Q32 + Q30."""
    from tests.reference_tts import steady_input

    lo, hi = h2, h1
    for _ in range(100):
        h3 = 0.5 * (lo + hi)
        bal = 0.52 * math.sqrt(h1 - h3) - 0.55 * math.sqrt(h3 - h2) - 0.45 * math.sqrt(h3)
        lo, hi = (h3, hi) if bal > 0 else (lo, h3)
    return steady_input(h1, h2, 0.5 * (lo + hi))


def test_leak_is_a_sensible_hole(kernels):
    """2 mm hole: about 10 % of pump 1's nominal flow at h1 = 0.29 m, and still feasible on all of TTS-A (docs/faults.md)."""
    s = declared_faults(kernels.manifest)["leak1"].value
    assert 0.08 < s * math.sqrt(2 * GRAV * 0.29) / U0[0] < 0.12
    worst = max(_steady_u(h1, h2)[0] + s * math.sqrt(2 * GRAV * h1) for h1, h2 in TTS_A_SET_POINTS)
    assert 0.9e-4 < worst < 0.93e-4  # docs/faults.md: at most 0.92 umax


def test_pump_fault_is_infeasible_on_tts_a(kernels):
    """docs/faults.md: at 70 % efficiency every TTS-A set point needs 1.03-1.20 umax from pump 1."""
    k = declared_faults(kernels.manifest)["pump1"].value
    need = [_steady_u(h1, h2)[0] / k / 1e-4 for h1, h2 in TTS_A_SET_POINTS]
    assert min(need) == pytest.approx(1.03, abs=0.005) and max(need) == pytest.approx(1.20, abs=0.005)
    assert _steady_u(0.29, 0.14)[0] / k / 1e-4 == pytest.approx(1.07, abs=0.005)


def _fine_rk4(x, u, *, S_leak=0.0, k_p1=1.0, az13=0.52, n=400):
    def f(z):
        d = tts_rhs(np.maximum(z, 0.0), [k_p1 * u[0], u[1]], az13, eps=0.0)
        d[0] -= S_leak * math.sqrt(2 * GRAV * max(z[0], 0.0)) / AREA
        return d
    z, h = np.array(x, float), 1.0 / n
    for _ in range(n):
        k1 = f(z); k2 = f(z + h / 2 * k1); k3 = f(z + h / 2 * k2); k4 = f(z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return z


@pytest.mark.parametrize("name,kw", [("leak1", dict(S_leak=math.pi * 1e-6)), ("clog13", dict(az13=0.208)), ("pump1", dict(k_p1=0.7))])
def test_plant_faults_change_the_true_plant_as_declared(kernels, cache_dir, name, kw):
    """One sample after the onset, the simulator matches an independent integration of eq. 43-44 with the fault."""
    f = declared_faults(kernels.manifest)[name]
    sim = PlantSimulator("tts", X0, params=f.plant_params({}, NOMINAL), t0=f.time, cache_dir=cache_dir)
    x1 = sim.make_step(U0)
    assert np.max(np.abs(np.array(x1) - _fine_rk4(X0, U0, **kw))) < 1e-9
    sim0 = PlantSimulator("tts", X0, params=f.plant_params({}, NOMINAL), t0=f.time - 1.0, cache_dir=cache_dir)
    assert np.max(np.abs(np.array(sim0.make_step(U0)) - _fine_rk4(X0, U0))) < 1e-9  # the sample before: nominal


@pytest.mark.parametrize("spec,match", [
    ([1, 2], r"^fault 'f': expected a mapping with a 'kind'"),
    ({"kind": "explosion"}, r"^fault 'f': kind must be one of parameter, actuator, sensor_bias, sensor_dropout, sensor_stuck"),
    ({"kind": "parameter", "parameter": "az99", "value": 0.1}, r"^fault 'f': parameter must be one of az13, "),
    ({"kind": "parameter", "parameter": "az13"}, r"^fault 'f': give exactly one of 'value' \[-\] or 'fraction' \[-\] for az13"),
    ({"kind": "parameter", "parameter": "az13", "value": 0.1, "fraction": 0.5}, r"^fault 'f': give exactly one of 'value'"),
    ({"kind": "parameter", "parameter": "S_leak", "value": -1e-6}, r"^fault 'f': S_leak = -1e-06 \[m\^2\] after the fault lies outside its declared range \[0.0, 0.0001\]"),
    ({"kind": "parameter", "parameter": "az13", "fraction": -0.4}, r"^fault 'f': fraction: must be >= 0.0 \[-\]"),
    ({"kind": "parameter", "parameter": "az13", "fraction": 0.5, "ramp": -1}, r"^fault 'f': ramp: must be >= 0.0 \[s\]"),
    ({"kind": "actuator", "parameter": "k_p1", "value": math.nan}, r"^fault 'f': value: must be finite \[-\]"),
    ({"kind": "parameter", "parameter": "az13", "value": 0.3, "time": -5}, r"^fault 'f': time: must be >= 0.0 \[s\]"),
    ({"kind": "parameter", "parameter": "az13", "value": 0.3, "size": 3}, r"^fault 'f': unknown key\(s\) size for kind 'parameter'"),
    ({"kind": "sensor_bias", "channel": "m7", "bias": 0.1}, r"^fault 'f': channel must be one of the measurements m1, m2, m3"),
    ({"kind": "sensor_bias", "channel": "m2"}, r"^fault 'f': sensor_bias needs 'bias' \[m\]"),
    ({"kind": "sensor_bias", "channel": "m2", "bias": "2 cm"}, r"^fault 'f': bias: expected a number \[m\]"),
    ({"kind": "sensor_dropout", "channel": "m1", "duration": 0}, r"^fault 'f': duration: must be > 0.0 \[s\]"),
    ({"kind": "sensor_stuck", "channel": "m1", "bias": 0.1}, r"^fault 'f': unknown key\(s\) bias for kind 'sensor_stuck'"),
])
def test_bad_fault_declarations(kernels, spec, match):
    with pytest.raises(ValueError, match=match):
        parse_fault("f", spec, kernels.manifest)


def test_unknown_fault_and_bad_onset(kernels):
    with pytest.raises(ValueError, match=r"^fault: unknown fault 'meteor' for model 'tts' \(known: bias_h2, clog13, dropout_h1, leak1, pump1, stuck_h2"):
        fault_from_manifest(kernels.manifest, "meteor")
    with pytest.raises(ValueError, match=r"^fault time of 'leak1': must be finite \[s\]"):
        fault_from_manifest(kernels.manifest, "leak1", time=math.inf)


# --------------------------------------------------------------------------- faults in the closed loop
@pytest.fixture(scope="module")
def runs(kernels):
    """Every declared fault and the baseline, both controllers, nominal case (the benchmark itself)."""
    return {(fr.fault.name if fr.fault else None, fr.controller) + (() if fr.fdi else ("FDI off",)): fr
            for fr in run_fault_benchmark(kernels=kernels)}


def test_faults_act_in_the_loop_from_their_onset(runs):
    d = runs[("clog13", "narma-l2")].result.data
    n0 = 150
    assert np.all(d["theta_true"][:n0, 0] == 0.52) and np.all(d["theta_true"][n0:, 0] == pytest.approx(0.208, rel=1e-15))
    d = runs[("bias_h2", "gpc")].result.data
    np.testing.assert_array_equal(d["m"][:n0, 1], d["m_true"][:n0, 1])
    np.testing.assert_allclose(d["m"][n0:, 1] - d["m_true"][n0:, 1], 0.02, rtol=0, atol=1e-15)
    d = runs[("dropout_h1", "narma-l2", "FDI off")].result.data
    assert np.all(np.isnan(d["m"][150:180, 0])) and np.all(np.isfinite(d["m"][:150, 0])) and np.all(np.isfinite(d["m"][180:, 0]))
    assert not d["accepted"][150:180, 0].any() and d["accepted"][181:, 0].all()
    d = runs[("dropout_h1", "narma-l2")].result.data  # with the FDI: used again after fdi_dropout (3) consistent readings
    assert not d["accepted"][150:182, 0].any() and d["accepted"][182:, 0].all()  # finite from 180: 180, 181, 182
    d = runs[("stuck_h2", "narma-l2")].result.data
    assert np.all(d["m"][n0:, 1] == d["m"][n0 - 1, 1]) and np.ptp(d["y"][n0:, 1]) > 0.05  # the sensor froze, the level did not


def test_no_fault_ever_breaks_the_safety_guarantees(runs, kernels):
    for fr in runs.values():
        d = fr.result.data
        assert np.all(np.isfinite(d["u"])) and np.all(d["u"] >= 0) and np.all(d["u"] <= 1e-4)
        assert np.all(np.isfinite(d["x_hat"])) and np.all((d["theta_hat"] >= 0.05) & (d["theta_hat"] <= 1.5))
        assert not d["fallback"].any()


def test_what_the_estimator_accommodates(runs):
    """The claims of docs/faults.md, measured: parametric az13 fault accommodated; sensor faults not by the estimator, by the FDI."""
    for ctrl in ("narma-l2", "gpc"):
        base = runs[(None, ctrl)].response
        assert base["never_left"] and base["max_error"] < 1e-3
        clog = runs[("clog13", ctrl)]
        assert clog.response["recovery_s"] is not None and clog.response["end_error"] < 1e-3
        assert clog.result.data["theta_hat"][-1, 0] == pytest.approx(0.208, rel=0.01)  # θ̂ found the clogged pipe
        bias = runs[("bias_h2", ctrl, "FDI off")]
        assert bias.response["recovery_s"] is None and bias.response["end_error"] > 0.01  # tracks the wrong level
        stuck = runs[("stuck_h2", ctrl, "FDI off")]
        assert stuck.response["recovery_s"] is None and stuck.response["max_error"] > 0.1
        for name in ("bias_h2", "stuck_h2"):  # with the sensor FDI
            assert runs[(name, ctrl)].response["never_left"] and runs[(name, ctrl)].J < 1.01 * runs[(None, ctrl)].J
        pump = runs[("pump1", ctrl)]
        assert pump.response["recovery_s"] is None and pump.result.data["saturated"][200:, 0].mean() > 0.8  # u1 at umax: infeasible
        assert runs[("dropout_h1", ctrl)].response["never_left"]  # the EKF predicts through 30 s without h1
        assert runs[("leak1", ctrl)].response["max_error"] < 5e-3


@pytest.mark.parametrize("name", ["clog13", "stuck_h2", "dropout_h1"])
def test_faults_act_the_same_in_the_fused_mode(kernels, name):
    if not kernels.manifest.has_group("controller"):
        pytest.skip("generated/tts has no fused controller step (regenerate with make codegen)")
    a = run_closed_loop(RunConfig(controller="narma-l2", case="noise", fault=name, steps=400), kernels=kernels)
    b = run_closed_loop(RunConfig(controller="narma-l2", case="noise", fault=name, steps=400, mode="fused"), kernels=kernels)
    np.testing.assert_array_equal(a.data["u"], b.data["u"])
    assert b.summary["fault"]["name"] == name


def test_the_benchmark_runs_on_the_sweep_engine_as_single_runs(kernels, runs):
    """run_fault_benchmark goes through rkctl.studies.sweep: the same arrays as rkctl run's run_closed_loop."""
    for key, cfg in ((("bias_h2", "gpc"), RunConfig(controller="gpc", fault="bias_h2")),
                     (("stuck_h2", "narma-l2", "FDI off"), RunConfig(fault="stuck_h2", settings=dict(FDI_OFF)))):
        ref = run_closed_loop(cfg, kernels=kernels)
        got = runs[key].result
        for name in ("y", "u", "theta_hat", "m", "sensor_state"):
            np.testing.assert_array_equal(got.data[name], ref.data[name], err_msg=f"{key} {name}")
        assert got.summary["sensor_faults"] == ref.summary["sensor_faults"]


def test_extended_theta_identifies_the_fault_parameter(kernels, tmp_path, cache_dir):
    ext = extended_theta_runs(kernels=kernels, faults=["leak1", "pump1"], controllers=["narma-l2"], work_dir=tmp_path, cache_dir=cache_dir)
    by = {fr.fault.name: fr for fr in ext}
    assert by["leak1"].theta == "az13, S_leak" and by["pump1"].theta == "az13, k_p1"
    th = by["leak1"].result.data["theta_hat"]
    assert th[-1, 1] == pytest.approx(math.pi * 1e-6, rel=0.05) and th[-1, 0] == pytest.approx(0.52, abs=0.01)
    th = by["pump1"].result.data["theta_hat"]
    assert th[-1, 1] == pytest.approx(0.7, abs=0.01) and th[-1, 0] == pytest.approx(0.52, abs=0.01)
    assert all((tmp_path / d).is_dir() for d in ("theta-az13-S_leak", "theta-az13-k_p1"))


# --------------------------------------------------------------------------- metrics and report
def test_fault_response_by_hand():
    t = np.arange(20.0)
    r = np.full((20, 1), 1.0)
    e = np.zeros(20)
    e[[5, 6, 9, 12, 16]] = [0.01, 0.02, 0.006, 0.03, 0.001]  # 12 lies in the set-point window [11, 14)
    y = r - e[:, None]
    out = fault_response(t, r, y, 5.0, [11.0], tol=5e-3, settle=3.0)
    assert out["max_error"] == pytest.approx(0.02, abs=1e-12) and out["recovery_s"] == 5.0 and not out["never_left"]  # last excursion at 9, next checked 10
    e[19] = 0.008
    out = fault_response(t, r, r - e[:, None], 5.0, [11.0], tol=5e-3, settle=3.0)
    assert out["recovery_s"] is None and out["end_error"] == pytest.approx(0.008, abs=1e-12)
    out = fault_response(t, r, r, 5.0, [], tol=5e-3, settle=3.0)
    assert out["never_left"] and out["recovery_s"] == 0.0 and out["max_error"] == 0.0
    e[:] = 0
    e[10] = 0.01  # just before the window: next checked sample is 14 (upper bound)
    assert fault_response(t, r, r - e[:, None], 5.0, [11.0], tol=5e-3, settle=3.0)["recovery_s"] == 9.0


def test_fault_response_bands_per_output_in_their_units():
    """Two outputs in different units, each with its own band: an error of 0.5 (rad) inside a 1-rad band is no
    excursion while 0.002 (m) outside a 1-mm band is; the maxima are reported per output."""
    t = np.arange(10.0) * 0.01  # Ts = 0.01 s
    r = np.zeros((10, 2))
    y = np.zeros((10, 2))
    y[:, 1] = 0.5  # rad, within ±1 rad throughout
    y[4, 0] = 0.002  # m, outside ±1 mm at sample 4 only
    out = fault_response(t, r, y, 0.02, [], tol=[1e-3, 1.0], settle=0.05)
    assert out["recovery_s"] == pytest.approx(0.03) and not out["never_left"]  # back at sample 5: 0.05 - 0.02 s
    assert out["max_error_by_output"] == [0.002, 0.5] and out["end_error_by_output"] == [0.0, 0.5]
    assert fault_response(t, r, y, 0.02, [], tol=[1e-3, 0.4], settle=0.05)["recovery_s"] is None  # the rad band now binds
    with pytest.raises(ValueError, match=r"no checked sample after the fault at 0.02 s \(each set-point change is followed by a 0.1 s settling window"):
        fault_response(t, r, y, 0.02, [0.0], tol=[1e-3, 1.0], settle=0.1)


def test_report_writes_table_figures_and_json(kernels, tmp_path, cache_dir):
    doc = tmp_path / "faults.md"
    doc.write_text(f"# Faults\n\nprose above\n\n{BEGIN}\nold table\n{END}\n\nprose below\n")
    runs = write_fault_report(doc, cases=("nominal",), extended=False, cache_dir=cache_dir)
    text = doc.read_text()
    assert "prose above" in text and "prose below" in text and "old table" not in text
    for fr in runs:
        assert f"| {fr.label} |" in text
        assert f"| {fr.J:.3f} |" in text  # the table's numbers are the run's numbers
    for name in declared_faults(kernels.manifest):
        assert (tmp_path / "faults" / f"nominal-{name}.png").stat().st_size > 10_000
    data = json.loads((tmp_path / "faults" / "faults.json").read_text())
    assert len(data["runs"]) == len(runs) and {r["case"] for r in data["runs"]} == {"nominal"}
    clog = next(r for r in data["runs"] if r["fault"] and r["fault"]["name"] == "clog13" and r["controller"] == "gpc")
    assert clog["J"] == next(fr.J for fr in runs if fr.fault and fr.fault.name == "clog13" and fr.controller == "gpc")


def test_report_needs_markers(tmp_path):
    doc = tmp_path / "faults.md"
    doc.write_text("# no markers\n")
    with pytest.raises(ValueError, match=r"^doc: needs the markers"):
        write_fault_report(doc, cases=("nominal",), extended=False)


# --------------------------------------------------------------------------- command line
def test_cli_run_with_fault(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--controller", "gpc", "--case", "nominal", "--fault", "clog13", "--fault-time", "60", "--steps", "200",
                 "--out", str(out), "--no-plots", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["fault"]["name"] == "clog13" and summary["fault"]["time"] == 60.0


@pytest.mark.parametrize("argv,message", [
    (["run", "--controller", "gpc", "--case", "nominal", "--fault", "meteor"], "fault: unknown fault 'meteor'"),
    (["run", "--controller", "gpc", "--case", "nominal", "--fault-time", "10"], "fault_time: an onset [s] was given without a fault"),
    (["run", "--controller", "gpc", "--case", "nominal", "--fault", "leak1", "--fault-time", "-1"], "--fault-time: expected a finite number >= 0"),
    (["run", "--controller", "gpc", "--case", "nominal", "--fault", "leak1", "--fault-time", "nan"], "--fault-time: expected a finite number >= 0"),
])
def test_cli_fault_errors_one_line_exit_2(tmp_path, argv, message, capsys):
    assert main([*argv, "--out", str(tmp_path / "o"), "--quiet", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_cli_lists_faults(capsys):
    assert main(["faults", "--list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 6 and any(line.startswith("clog13") and "az13" in line for line in lines)
