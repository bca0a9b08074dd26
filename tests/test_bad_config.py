"""Bad configuration: every public constructor checks its arguments.

One case per rule: shapes, signs, bounds and finite values, each raising a
``ValueError`` whose message starts with the offending argument and carries
its unit (TTS: levels [m], pump flows [m^3/s], az13 [-], times [s]).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from rkctl.estimation.ekf import RKEKF
from rkctl.estimation.estimator import RKEstimator
from rkctl.control.gpc import GPCController
from rkctl.model.manifest import Manifest
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.sim.scenario import Scenario, param_function, reference_from_csv, scenario_from_manifest
from rkctl.sim.sensors import Sensors
from rkctl.sim.simulator import PlantSimulator

X0 = [0.29, 0.14, 0.14285482378199055]
U0 = [0.751862559445808e-4, 0.1669449768027751e-4]
LAM = 10 * (1 / 0.0154) ** 2
nan, inf = math.nan, math.inf


# --------------------------------------------------------------------------- RKEKF
EKF_OK = dict(Q=1e-8, R=1e-8, P0=1e-6, x0=X0)


@pytest.mark.parametrize("kwargs,match", [
    (dict(Q=np.ones((2, 2))), r"^Q: expected a scalar, \(3,\) variances or an \(3, 3\) matrix \[m\^2\]"),
    (dict(Q=nan), r"^Q: entries must be finite \[m\^2\]"),
    (dict(Q=[[1e-8, 1e-9, 0], [0, 1e-8, 0], [0, 0, 1e-8]]), r"^Q: covariance must be symmetric \[m\^2\]"),
    (dict(Q=-1e-8), r"^Q: covariance must be positive definite \[m\^2\]"),
    (dict(Q=1e300), r"^Q: variance 1e\+300 \[m\^2\] outside the numerically safe range"),
    (dict(Q=1e-300), r"^Q: variance 1e-300 \[m\^2\] outside the numerically safe range"),
    (dict(R=[1e-8, 1e-8]), r"^R: expected a scalar, \(3,\) variances or a diagonal \(3, 3\) matrix \[m\^2\]"),
    (dict(R=np.ones((3, 3))), r"^R: must be diagonal \[m\^2\]"),
    (dict(R=0.0), r"^R: variances must be finite and > 0 \[m\^2\]"),
    (dict(R=[1e-8, inf, 1e-8]), r"^R: variances must be finite and > 0 \[m\^2\]"),
    (dict(R=[1e-8, 1e9, 1e-8]), r"^R\[m2\]: variance 1e\+09 \[m\^2\] outside the numerically safe range"),
    (dict(P0=np.diag([1.0, -1.0, 1.0])), r"^P0: covariance must be positive definite \[m\^2\]"),
    (dict(P0=1.7e308), r"^P0: variance 1.7e\+308 \[m\^2\] outside the numerically safe range"),
    (dict(x0=[0.29, 0.14]), r"^x0: expected shape \(3,\) \(h1, h2, h3 \[m\]\)"),
    (dict(x0=[0.29, nan, 0.14]), r"^x0: non-finite value nan in h2 \[m\]"),
    (dict(x0=[0.29, 0.14, 5.0]), r"^x0: h3 = 5.0 \[m\] lies outside its plausible range \[-0.15, 0.75\]"),
    (dict(x0=[-1e300, 0.14, 0.1]), r"^x0: h1 = -1e\+300 \[m\] lies outside its plausible range"),
    (dict(gate_sigma=0.0), r"^gate_sigma: must be a finite number > 0 \[innovation standard deviations\]"),
    (dict(gate_sigma=inf), r"^gate_sigma: must be a finite number > 0 \[innovation standard deviations\]"),
    (dict(gate_sigma="wide"), r"^gate_sigma: must be a finite number > 0 \[innovation standard deviations\]"),
    (dict(range_margin=-0.1), r"^range_margin: must be finite and >= 0 \[fraction of the range\]"),
    (dict(range_margin="big"), r"^range_margin: must be finite and >= 0 \[fraction of the range\]"),
])
def test_ekf_rules(kernels, kwargs, match):
    with pytest.raises(ValueError, match=match):
        RKEKF(kernels, **{**EKF_OK, **kwargs})


@pytest.mark.parametrize("cls,kwargs", [
    (RKEKF, EKF_OK), (RKEstimator, dict(theta0=0.52)),
    (NarmaL2Controller, dict(u_init=U0, lam=LAM)), (GPCController, dict(u_init=U0, lam=LAM)),
])
def test_constructors_need_loaded_kernels(cls, kwargs):
    with pytest.raises(ValueError, match=r"^kernels: expected the loaded kernels of a model \(rkctl.load\)"):
        cls("tts", **kwargs)


# --------------------------------------------------------------------------- RKEstimator
@pytest.mark.parametrize("kwargs,match", [
    (dict(theta0=[0.5, 0.5]), r"^theta0: expected shape \(1,\) \(az13 \[-\]\)"),
    (dict(theta0=nan), r"^theta0: non-finite value nan in az13 \[-\]"),
    (dict(theta0=2.0), r"^theta0: az13 = 2.0 \[-\] lies outside its bounds \[0.05, 1.5\]"),
    (dict(theta0=0.52, mu=0.0), r"^mu: step size must be in \(0, 1\] \[-\]"),
    (dict(theta0=0.52, mu=1.5), r"^mu: step size must be in \(0, 1\] \[-\]"),
    (dict(theta0=0.52, mu=nan), r"^mu: step size must be in \(0, 1\] \[-\]"),
    (dict(theta0=0.52, mu=True), r"^mu: step size must be in \(0, 1\] \[-\]"),
    (dict(theta0=0.52, mu="half"), r"^mu: step size must be in \(0, 1\] \[-\]"),
    (dict(theta0=0.52, delta=-1e-7), r"^delta: regularisation must be finite and >= 0 \[-\]"),
    (dict(theta0=0.52, delta=inf), r"^delta: regularisation must be finite and >= 0"),
    (dict(theta0=0.52, hold_tol=-1.0), r"^hold_tol: must be finite and >= 0 \[-\]"),
    (dict(theta0=0.52, hold_tol=nan), r"^hold_tol: must be finite and >= 0"),
    (dict(theta0=0.52, theta_hi=0.01), r"^theta_lo, theta_hi: for az13 theta_lo = 0.05 must be <= theta_hi = 0.01 \[-\]"),
    (dict(theta0=0.52, theta_lo=nan), r"^theta_lo, theta_hi: for az13 theta_lo = nan must be <= theta_hi = 1.5 \[-\]"),
    (dict(theta0=0.52, theta_lo=[0.1, 0.2]), r"^theta_lo: expected shape \(1,\) \(az13 \[-\]\)"),
    (dict(theta0=0.52, theta_lo=0.6), r"^theta0: az13 = 0.52 \[-\] lies outside its bounds \[0.6, 1.5\]"),
    (dict(theta0=0.52, bounds=(0.6, 1.0)), r"^settings: unknown setting 'bounds'"),
])
def test_estimator_rules(kernels, kwargs, match):
    with pytest.raises(ValueError, match=match):
        RKEstimator(kernels, **kwargs)


# --------------------------------------------------------------------------- controllers
@pytest.mark.parametrize("cls", [NarmaL2Controller, GPCController])
@pytest.mark.parametrize("kwargs,match", [
    (dict(u_init=[1e-5]), r"^u_init: expected shape \(2,\) \(u1, u2 \[m\^3/s\]\)"),
    (dict(u_init=[nan, 1e-5]), r"^u_init: non-finite value nan in u1 \[m\^3/s\]"),
    (dict(u_init=[2e-4, 1e-5]), r"^u_init: u1 = 0.0002 \[m\^3/s\] outside its bounds \[0.0, 0.0001\]"),
    (dict(u_init=[1e-5, -1e-5]), r"^u_init: u2 = -1e-05 \[m\^3/s\] outside its bounds"),
    (dict(lam=0.0), r"^lam: move penalty for u1 must be > 0 and finite \[\(output unit/m\^3/s\)\^2\]"),
    (dict(lam=[LAM, -1.0]), r"^lam: move penalty for u2 must be > 0 and finite \[\(output unit/m\^3/s\)\^2\]"),
    (dict(lam=inf), r"^lam: move penalty for u1 must be > 0 and finite"),
    (dict(lam=[1.0, 2.0, 3.0]), r"^lam: expected a scalar or 2 move penalties, one per input \[\(output unit/m\^3/s\)\^2\]"),
    (dict(lam="high"), r"^lam: expected a number or 2 numbers, one per input \[\(output unit/m\^3/s\)\^2\]"),
    (dict(horizon=0), r"^horizon: prediction horizon K must be an integer >= 1 \[samples\]"),
    (dict(horizon=6), r"^horizon: prediction horizon must be an integer in 1..5 \[samples\]"),
    (dict(horizon=1.0), r"^horizon: prediction horizon K must be an integer >= 1 \[samples\]"),
    (dict(horizon=True), r"^horizon: prediction horizon K must be an integer >= 1 \[samples\]"),
    (dict(iterations=0), r"^iterations: Gauss-Newton iterations per sample must be an integer in 1..100 \[-\]"),
    (dict(iterations=10**6), r"^iterations: Gauss-Newton iterations per sample must be an integer in 1..100 \[-\]"),
    (dict(iterations=2.0), r"^iterations: Gauss-Newton iterations per sample must be an integer"),
])
def test_controller_rules(kernels, cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(kernels, **{"u_init": U0, "lam": LAM, **kwargs})


def test_narma_expand_about(kernels):
    with pytest.raises(ValueError, match=r"^expand_about: expected 'zero' or 'previous'"):
        NarmaL2Controller(kernels, u_init=U0, lam=LAM, expand_about="u_prev")


# --------------------------------------------------------------------------- PlantSimulator
@pytest.mark.parametrize("kwargs,match", [
    (dict(model="no-such-model"), r"^model: unknown model 'no-such-model'"),
    (dict(x0=[0.29, 0.14]), r"^x0: expected shape \(3,\) \(h1, h2, h3 \[m\]\)"),
    (dict(x0=[0.29, inf, 0.14]), r"^x0: non-finite value inf in h2 \[m\]"),
    (dict(x0=[0.29, 0.14, 0.7]), r"^x0: h3 = 0.7 \[m\] lies outside its bounds \[0.0, 0.6\]"),
    (dict(x0=[-0.01, 0.14, 0.1]), r"^x0: h1 = -0.01 \[m\] lies outside its bounds"),
    (dict(params=[("az13", 0.5)]), r"^params: expected a mapping of parameter names to values or functions of t \[s\]"),
    (dict(params={"az99": 0.5}), r"^params: unknown parameter 'az99'"),
    (dict(params={"A": nan}), r"^params: A must be a finite number \[m\^2\] or a function of t \[s\]"),
    (dict(params={"az13": "half"}), r"^params: az13 must be a finite number \[-\] or a function of t \[s\]"),
    (dict(params={"Sn": lambda t: inf}), r"^params: Sn\(t=0.5 s\) is not finite \(inf\) \[m\^2\]"),
    (dict(t0=nan), r"^t0: time of x0 must be a finite number \[s\]"),
])
def test_simulator_rules(cache_dir, kwargs, match):
    args = {"model": "tts", "x0": X0, **kwargs}
    with pytest.raises(ValueError, match=match):
        PlantSimulator(args.pop("model"), args.pop("x0"), cache_dir=cache_dir, **args)


def test_simulator_command_rules(cache_dir):
    sim = PlantSimulator("tts", X0, cache_dir=cache_dir)
    with pytest.raises(ValueError, match=r"^u: non-finite actuator command nan for u1 \[m\^3/s\]"):
        sim.make_step([nan, 0.0])
    with pytest.raises(ValueError, match=r"^u: expected 2 inputs, got 1"):
        sim.make_step([1e-5])


# --------------------------------------------------------------------------- Sensors
@pytest.mark.parametrize("kwargs,match", [
    (dict(noise_std=[0.03, 0.03]), r"^noise_std: expected a mapping of channel name to sigma \[channel unit\]"),
    (dict(noise_std={"m9": 0.03}), r"^noise_std: unknown measurement channel 'm9' \(channels: m1, m2, m3\)"),
    (dict(noise_std={"m1": -0.03}), r"^noise_std: m1 must be finite and >= 0 \[m\]"),
    (dict(noise_std={"m2": nan}), r"^noise_std: m2 must be finite and >= 0 \[m\]"),
    (dict(noise_std={"m2": "loud"}), r"^noise_std: m2 must be finite and >= 0 \[m\], got 'loud'"),
    (dict(seed=-1), r"^seed: expected an integer >= 0"),
    (dict(seed=1.5), r"^seed: expected an integer >= 0"),
    (dict(seed=True), r"^seed: expected an integer >= 0"),
    (dict(faults=[None]), r"^faults: entry 0 is not callable \(expected f\(t \[s\], values\) -> values\)"),
])
def test_sensor_rules(kernels, kwargs, match):
    with pytest.raises(ValueError, match=match):
        Sensors(kernels.measurements, **kwargs)


def test_sensor_channels_rule():
    with pytest.raises(ValueError, match=r"^channels: expected a non-empty sequence of measurement channels"):
        Sensors("m1")
    with pytest.raises(ValueError, match=r"^channels: expected a non-empty sequence of measurement channels"):
        Sensors([])


# --------------------------------------------------------------------------- RunConfig / run_closed_loop
@pytest.mark.parametrize("cfg,match", [
    (dict(controller="pid"), r"^controller: expected one of narma-l2, gpc"),
    (dict(case="storm"), r"^case: unknown case 'storm' for scenario TTS-A \(known: nominal, noise, param\)"),
    (dict(scenario="TTS-Z"), r"^scenario: unknown scenario 'TTS-Z'"),
    (dict(steps=2), r"^steps: number of samples must be an integer >= 3"),
    (dict(steps=10.5), r"^steps: number of samples must be an integer >= 3"),
    (dict(seed=-3, case="noise"), r"^seed: expected an integer >= 0"),
    (dict(settings={"gain": 1.0}), r"^settings: unknown setting 'gain'"),
    (dict(settings=[("lam", 1.0)]), r"^settings: expected a mapping of setting names to values"),
    (dict(settings={"lam": -1.0}), r"^lam: move penalty for u1 must be > 0 and finite \[\(output unit/m\^3/s\)\^2\]"),
    (dict(settings={"Q": 0.0}), r"^Q: covariance must be positive definite \[m\^2\]"),
    (dict(settings={"R": [1e-8] * 2}), r"^R: expected a scalar, \(3,\) variances"),
    (dict(settings={"P0": 1e9}), r"^P0: variance 1e\+09 \[m\^2\] outside the numerically safe range"),
    (dict(settings={"theta0": [3.0]}), r"^theta0: az13 = 3.0 \[-\] lies outside its bounds"),
    (dict(settings={"mu": 2.0}), r"^mu: step size must be in \(0, 1\] \[-\]"),
    (dict(settings={"delta": -1.0}), r"^delta: regularisation must be finite and >= 0"),
    (dict(settings={"hold_tol": inf}), r"^hold_tol: must be finite and >= 0"),
    (dict(settings={"horizon": 9}), r"^horizon: prediction horizon must be an integer in 1..5 \[samples\]"),
    (dict(settings={"iterations": 0}), r"^iterations: Gauss-Newton iterations per sample must be an integer in 1..100"),
    (dict(settings={"expand_about": "u_prev"}), r"^expand_about: expected 'zero' or 'previous'"),
    (dict(settings={"gate_sigma": -2.0}), r"^gate_sigma: must be a finite number > 0"),
    (dict(reference_file="/no/such/ref.csv"), r"^reference: cannot read '/no/such/ref.csv'"),
    (dict(fault="meteor"), r"^fault: unknown fault 'meteor' for model 'tts' \(known: "),
    (dict(fault="leak1", fault_time=-5.0), r"^fault time of 'leak1': must be >= 0.0 \[s\]"),
    (dict(fault="leak1", fault_time=nan), r"^fault time of 'leak1': must be finite \[s\]"),
    (dict(fault_time=100.0), r"^fault_time: an onset \[s\] was given without a fault"),
    (dict(model="no-such-model"), r"^model: unknown model 'no-such-model'"),
])
def test_run_config_rules(kernels, cfg, match):
    """Checked when the config is made, or where it first meets the model, before any sample."""
    kw = {} if cfg.get("model") else {"kernels": kernels}
    with pytest.raises(ValueError, match=match):
        run_closed_loop(RunConfig(**cfg), **kw)


def test_run_hooks_rules(kernels):
    with pytest.raises(ValueError, match=r"^params: unknown parameter 'az99'"):
        run_closed_loop(RunConfig(steps=5), kernels=kernels, plant_params={"az99": 0.1})
    with pytest.raises(ValueError, match=r"^faults: entry 0 is not callable"):
        run_closed_loop(RunConfig(steps=5), kernels=kernels, sensor_faults=[0.02])


# --------------------------------------------------------------------------- scenario and reference loading
def _manifest_with(kernels, **scenario_changes) -> Manifest:
    raw = copy.deepcopy(dict(kernels.manifest.document))
    sc = raw["scenarios"]["TTS-A"]
    for key, value in scenario_changes.items():
        if key == "initial":
            sc["reference"]["initial"] = value
        elif key == "changes":
            sc["reference"]["changes"] = value
        else:
            sc[key] = value
    return Manifest(kernels.manifest.directory, raw)


@pytest.mark.parametrize("changes,match", [
    (dict(steps=2), r"^scenario TTS-A: steps must be an integer >= 3 \[samples\]"),
    (dict(steps=100.5), r"^scenario TTS-A: steps must be an integer >= 3 \[samples\]"),
    (dict(initial=[0.29]), r"^scenario TTS-A: reference.initial needs 2 values \(y1, y2\)"),
    (dict(changes=[[100, "y3", 0.3]]), r"^scenario TTS-A: reference change at t = 100 s names unknown output 'y3' \(outputs: y1, y2\)"),
    (dict(changes=[[-50, "y1", 0.3]]), r"^scenario TTS-A: reference change time must be finite and >= 0 \[s\]"),
    (dict(changes=[[100, "y1", 0.0]]), r"^scenario TTS-A: reference y1 = 0.0 \[m\] at sample 100 must be > 0"),
    (dict(changes=[[100, "y2", 0.9]]), r"^scenario TTS-A: reference y2 = 0.9 \[m\] at sample 100 lies outside the output's range \[0.0, 0.6\]"),
    (dict(initial=[0.29, nan]), r"^scenario TTS-A: reference values must be finite"),
])
def test_scenario_rules(kernels, changes, match):
    with pytest.raises(ValueError, match=match):
        scenario_from_manifest(_manifest_with(kernels, **changes))


def test_scenario_name_rules(kernels):
    with pytest.raises(ValueError, match=r"^scenario: unknown scenario 'X'"):
        scenario_from_manifest(kernels.manifest, "X")
    raw = dict(kernels.manifest.document)
    raw["scenarios"] = {}
    with pytest.raises(ValueError, match=r"^scenario: model 'tts' declares no scenarios"):
        scenario_from_manifest(Manifest(kernels.manifest.directory, raw))
    sc = scenario_from_manifest(kernels.manifest)
    assert isinstance(sc, Scenario)
    with pytest.raises(ValueError, match=r"^steps: number of samples must be an integer >= 3"):
        sc.with_steps(0)


@pytest.mark.parametrize("content,match", [
    ("t,r1,r2\n0,0.29,abc\n", r"row 2, column r2: 'abc' is not a number"),
    ("t,r1,r2\n0,0.29,0.14\n4,0.29,inf\n", r"row 3, column r2: 'inf' is not finite"),
    ("t,r1,r2\n0,0.29,-0.1\n", r"reference y2 = -0.1 \[m\] at sample 0 must be > 0"),
    ("t,r1,r2\n0,0.29,0.14\n10,0.65,0.14\n", r"reference y1 = 0.65 \[m\] at sample 10 lies outside the output's range \[0.0, 0.6\]"),
    ("t,r1\n0,0.29\n", r"needs columns t, r1, r2 and at least one row \(missing: r2\)"),
    ("t,r1,r2\n3,0.29,0.14\n", r"row 2, column t: the first row must be at t = 0 s \(got 3.0 s\)"),
    ("t,r1,r2\n0,0.29,0.14\n5,0.3,0.14\n5,0.3,0.15\n", r"row 4, column t: time 5.0 s repeats the time 5.0 s of row 3"),
    ("t,r1,r2\n0,0.29,0.14\n9,0.3,0.14\n5,0.3,0.15\n", r"row 4, column t: time 5.0 s is before the time 9.0 s of row 3"),
    ("t,r1,r2\n-5,0.29,0.14\n0,0.3,0.14\n", r"row 2, column t: time -5.0 s is negative"),
    ("t,r1,r2\n0,0.29,0.14\n10,0.3,0.14\n8,,\n", r"row 4, column t: the end time 8.0 s must come after the last row's 10.0 s"),
])
def test_reference_file_rules(kernels, tmp_path, content, match):
    path = tmp_path / "ref.csv"
    path.write_text(content)
    with pytest.raises(ValueError, match=r"^reference.*" + match):
        reference_from_csv(path, kernels.manifest, 30, index="eq45")


def test_reference_last_row_holds_to_the_end(kernels, tmp_path):
    """The last set point lasts until --steps, the end marker, or the scenario's length (it lasted one sample before)."""
    path = tmp_path / "ref.csv"
    path.write_text("t,r1,r2\n0,0.29,0.14\n10,0.31,0.14\n")
    ref, changes = reference_from_csv(path, kernels.manifest, default_steps=200)
    assert ref.shape == (200, 2) and changes == [10.0]
    assert np.all(ref[10:, 0] == 0.31) and np.all(ref[:10, 0] == 0.29)
    path.write_text("t,r1,r2\n0,0.29,0.14\n10,0.31,0.14\n50,,\n")
    ref, _ = reference_from_csv(path, kernels.manifest, default_steps=200)
    assert ref.shape == (50, 2) and ref[-1, 0] == 0.31
    ref, _ = reference_from_csv(path, kernels.manifest, 80)
    assert ref.shape == (80, 2)


@pytest.mark.parametrize("spec,match", [
    ("0.5", r"^true_params.az13: expected a number or one of"),
    ({"sine": {"offset": 0.5}}, r"^true_params.az13: malformed 'sine' specification \('amplitude'\)"),
    ({"sine": {"offset": 0.5, "amplitude": nan, "omega": 0.1}}, r"^true_params.az13: malformed 'sine' specification \(amplitude must be a finite number \[parameter unit\]"),
    ({"step": {"before": 0.5, "after": 0.3, "time": inf}}, r"^true_params.az13: malformed 'step' specification \(time must be a finite number \[s\]"),
    ({"ramp": {"from": 0.5, "to": 0.3, "start": 100, "end": 50}}, r"^true_params.az13: malformed 'ramp' specification \(end = 50.0 \[s\] must be >= start = 100.0 \[s\]\)"),
    ({"constant": "x"}, r"^true_params.az13: malformed 'constant' specification \(constant must be a finite number"),
    ({"wobble": {}}, r"^true_params.az13: unknown kind 'wobble' \(constant, sine, step, ramp\)"),
    ({"sine": {}, "step": {}}, r"^true_params.az13: expected a number or one of"),
])
def test_param_function_rules(spec, match):
    with pytest.raises(ValueError, match=match):
        param_function("az13", spec)


def test_valid_settings_still_pass(kernels, cache_dir):
    """The rules reject only what they should: the docs/assumptions.md defaults and edge values are accepted."""
    RKEKF(kernels, Q=1e-8, R=[1e-8, 0.03**2, 1e-8], P0=(1e-3) ** 2, x0=[0.0, 0.6, 0.75], gate_sigma=3.0, range_margin=0.0 + 0.25)
    RKEstimator(kernels, theta0=1.5, mu=1.0, delta=0.0, hold_tol=0.0, theta_lo=0.52, theta_hi=1.5)
    NarmaL2Controller(kernels, u_init=[0.0, 1e-4], lam=[1e-3, 1e9], horizon=5, iterations=100, expand_about="previous")
    GPCController(kernels, u_init=U0, lam=LAM, horizon=1, iterations=1)
    PlantSimulator("tts", [0.0, 0.6, 0.3], params={"az13": lambda t: 0.5, "S_leak": 0}, t0=-10.0, cache_dir=cache_dir)
    Sensors(kernels.measurements, {"m1": 0.0, "m3": 1.0}, seed=0, faults=[lambda t, m: m])
    assert param_function("az13", {"ramp": {"from": 0.5, "to": 0.3, "start": 100, "end": 100}})(100.0) == 0.5
