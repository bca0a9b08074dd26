"""The fused controller step (codegen/fused_trace.py, rkctl/control/fused.py) against the object-mode runtime.

The object mode (RKEKF + RKEstimator + NarmaL2Controller/GPCController, traced
Python around the compiled kernels) is the reference: the fused C step is
generated from the same scalar functions, so the two must agree to the last
bit: every comparison below is exact (measured bit-identical on all six TTS-A
closed loops and on the adversarial sequences).
"""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest

import rkctl
from rkctl.codegen import generate, load_plant
from rkctl.algebra.fdi import SETTINGS as FDI_SETTINGS
from rkctl.plant import Parameter, Plant, Signal
from rkctl.estimation.ekf import RKEKF
from rkctl.estimation.estimator import RKEstimator
from rkctl.estimation.fdi import SensorMonitor
from rkctl.control.fused import FusedController
from rkctl.control.gpc import GPCController
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.loop import initial_estimate
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.settings import Settings
from rkctl.sim.scenario import scenario_from_manifest
from tests.conftest import GENERATED

CLASSES = {"narma-l2": NarmaL2Controller, "gpc": GPCController}


@pytest.fixture(scope="module")
def tts_setup(kernels):
    sc = scenario_from_manifest(kernels.manifest)
    return sc, Settings.resolve(kernels.manifest)


# ------------------------------------------------------------------ closed loop, all TTS-A cases
@pytest.mark.slow
@pytest.mark.parametrize("controller", ["narma-l2", "gpc"])
@pytest.mark.parametrize("case", ["nominal", "noise", "param"])
def test_fused_runner_equals_object_runner(kernels, cache_dir, controller, case):
    """Every logged signal of the fused mode equals the object mode, bit for bit, over all 1200 samples of TTS-A (the paper's estimator)."""
    paper = {"estimator": "paper"}
    a = run_closed_loop(RunConfig(controller=controller, case=case, settings=paper), kernels=kernels, cache_dir=cache_dir)
    b = run_closed_loop(RunConfig(controller=controller, case=case, mode="fused", settings=paper), kernels=kernels, cache_dir=cache_dir)
    assert len(a.data["u"]) == len(b.data["u"]) == 1200
    assert set(a.data) == set(b.data)
    for key in ("u", "theta_hat", "x_hat", "ustar", "du", "x", "y", "m"):  # all of them except the timing
        assert a.data[key].dtype.kind == "f" and np.array_equal(b.data[key], a.data[key], equal_nan=True), key
    for key in sorted(set(a.data) - {"t_ctrl_us"}):
        np.testing.assert_array_equal(b.data[key], a.data[key], err_msg=key)
    assert b.summary["J"] == a.summary["J"]
    # the index reproduces what the object mode measured for TTS-A (README numbers)
    assert b.summary["J"] == pytest.approx({"narma-l2": {"nominal": 2.2490, "noise": 2.6319, "param": 3.5350},
                                           "gpc": {"nominal": 2.2543, "noise": 2.6361, "param": 3.5330}}[controller][case], abs=6e-4)


@pytest.mark.slow
def test_fused_runner_equals_object_runner_under_the_derived_estimator(kernels, cache_dir):
    """The scale-free estimator (state and parameter scales not 1) is the same algebra in the fused C step, bit for bit."""
    a = run_closed_loop(RunConfig(controller="narma-l2", case="noise", steps=300), kernels=kernels, cache_dir=cache_dir)
    b = run_closed_loop(RunConfig(controller="narma-l2", case="noise", steps=300, mode="fused"), kernels=kernels, cache_dir=cache_dir)
    assert a.summary["settings"]["estimator"] == "derived" and a.summary["settings"]["x_scale"] == [0.6] * 3
    for key in ("u", "theta_hat", "x_hat"):
        np.testing.assert_array_equal(b.data[key], a.data[key], err_msg=key)


# ------------------------------------------------------------------ one step, adversarial inputs
def _objects(kernels, controller, st, sc, m0, **over):
    """The runner's objects (x̂[0] from y[0] = m0) and the fused controller, for the same settings."""
    s = {**st, **over}
    ekf = RKEKF(kernels, Q=s["Q"], R=s["R"], P0=s["P0"], x0=initial_estimate(kernels, m0, sc.x0), gate_sigma=s["gate_sigma"])
    est = RKEstimator(kernels, theta0=s["theta0"], mu=s["mu"], delta=s["delta"], hold_tol=s["hold_tol"])
    extra = {"expand_about": s["expand_about"]} if controller == "narma-l2" else {}
    ctl = CLASSES[controller](kernels, u_init=sc.u_init, lam=s["lam"], horizon=s["horizon"], iterations=s["iterations"], **extra)
    fused = FusedController(kernels, controller, settings=st.replace(**over), x0=sc.x0, u_init=sc.u_init)
    ekf.monitor = SensorMonitor(kernels, settings=st.replace(**over))  # the loop's sensor FDI
    return ekf, est, ctl, fused


def _update(ekf, m, mask=None):
    """The loop's measurement update: sensor FDI on the prior innovations, then the EKF update (rkctl.loop.ClosedLoop)."""
    pred = ekf.prediction
    z, use = ekf.monitor.step(m, pred.m_pred, pred.H, pred.P_pred)
    if mask is not None:
        use = [a * b for a, b in zip(use, mask)]
    return ekf.update(z, use)


def _object_verdict(ekf, mask):
    """The object side's verdict per channel: its EKF's raw flags and its monitor's memory, decoded by the loop's rules."""
    from rkctl.algebra.decode import measurement_reasons, sensor_health
    from rkctl.estimation import EkfUpdate

    nm = len(mask)
    _, _, used = sensor_health(ekf.monitor.memory, ekf.monitor.settings.fdi_bias_samples, nm)
    return EkfUpdate.from_codes(measurement_reasons(np.reshape(ekf.flags, (nm, 3)), mask, used))


def assert_same_step(a, b):
    """Two ControlStep equal bit for bit (NaN equal to NaN, e.g. u* from a NaN reference)."""
    for field in ("u", "ustar", "du", "saturated"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert (a.ill_conditioned, a.fallback) == (b.ill_conditioned, b.fallback)


def _bad_measurements(rng, n, x0):
    """Level measurements with dropouts, infinities, implausible and huge values, and bad references."""
    out = []
    for i in range(n):
        m = list(np.asarray(x0) + rng.normal(0, 0.01, 3))
        r = [0.29 + 0.05 * rng.random(), 0.14 + 0.03 * rng.random()]
        kind = i % 9
        if kind == 1:
            m[0] = math.nan
        elif kind == 2:
            m[1] = math.inf
        elif kind == 3:
            m[2] = -5.0  # outside the plausible range
        elif kind == 4:
            m = [math.nan] * 3  # total dropout: the filter only predicts
        elif kind == 5:
            r[0] = math.nan  # broken reference: the command falls back to u[n-1]
        elif kind == 6:
            r = [5.0, 5.0]  # unreachable: saturation
        elif kind == 7:
            m[0] = 1e300
        out.append((m, r))
    return out


@pytest.mark.parametrize("controller", ["narma-l2", "gpc"])
@pytest.mark.parametrize("gate_sigma", [None, 3.0])
def test_fused_step_equals_object_step_on_bad_inputs(kernels, tts_setup, controller, gate_sigma):
    """Dropouts, infinities, implausible values, a NaN reference: same u, x̂, θ̂, P and diagnostics."""
    sc, st = tts_setup
    rng = np.random.default_rng(7)
    seq = _bad_measurements(rng, 120, sc.x0)
    ekf, est, ctl, fused = _objects(kernels, controller, st, sc, seq[0][0], gate_sigma=gate_sigma)
    seen = {"fallback": 0, "missing": 0, "range": 0, "gate": 0, "saturated": 0}
    for n, (m, r) in enumerate(seq):
        if n == 0:
            x_hat, theta = ekf.x.tolist(), est.theta
        else:
            pred = ekf.predict(ctl.u_prev, est.theta)
            x_hat = _update(ekf, m)
            theta = est.update(x_hat, pred.x_pred, pred.dtheta)
        u = ctl.make_step(x_hat, theta, r)
        uf = fused.make_step(m, r)
        assert uf == u, (n, m, r)  # bit for bit
        assert fused.x_hat == list(x_hat) and fused.theta == list(theta), n
        np.testing.assert_array_equal(fused.P, ekf.P)
        assert_same_step(fused.last, ctl.last)
        assert all(math.isfinite(v) and lo <= v <= hi for v, lo, hi in zip(uf, kernels.u_lo, kernels.u_hi))
        if n > 0:
            assert fused.ekf_last == _object_verdict(ekf, fused.mask), n
            assert fused.estimator_last == est.last, n
            for why in fused.ekf_last.reason:
                seen[why] = seen.get(why, 0) + 1
        seen["fallback"] += fused.last.fallback
        seen["saturated"] += any(fused.last.saturated)
    # the sequence really exercised every path
    assert seen["fallback"] > 0 and seen["missing"] > 0 and seen["range"] > 0 and seen["saturated"] > 0
    if gate_sigma is not None:
        assert seen["gate"] > 0


def test_mask_skips_channels_as_in_object_mode(kernels, tts_setup):
    sc, st = tts_setup
    m = [0.291, 0.141, 0.143]
    # readings held while the model moves: by the fifth sample m1 is 5 σ (σ = 0.1 mm) from the prediction, which
    # the FDI's outlier gate would exclude; this test is about the caller's mask, so the gate is off
    ekf, est, ctl, fused = _objects(kernels, "narma-l2", st, sc, m, fdi_gate=math.inf)
    fused.mask = [1, 0, 1]
    for n in range(5):
        if n:
            pred = ekf.predict(ctl.u_prev, est.theta)
            x_hat = _update(ekf, m, mask=[1, 0, 1])
            theta = est.update(x_hat, pred.x_pred, pred.dtheta)
        else:
            x_hat, theta = ekf.x.tolist(), est.theta
        assert fused.make_step(m, [0.3, 0.15]) == ctl.make_step(x_hat, theta, [0.3, 0.15])
        assert fused.x_hat == list(x_hat)
    assert fused.ekf_last.reason == ("ok", "missing", "ok")
    with pytest.raises(ValueError, match="mask"):
        fused.mask = [1, 0.5, 1]


@pytest.mark.parametrize("y0", [[0.31, 0.12, 0.2], [math.nan, 0.12, 0.2], [1e300, -0.1, math.inf], [0.61, 0.0, 0.6]])
def test_first_sample_initial_estimate_is_the_runners(kernels, tts_setup, y0):
    """x̂[0] follows rkctl.loop.initial_estimate (y[0] where plausible, else the scenario's x0)."""
    sc, st = tts_setup
    fused = FusedController(kernels, "narma-l2", settings=st, x0=sc.x0, u_init=sc.u_init)
    fused.make_step(y0, [0.3, 0.15])
    assert fused.x_hat == initial_estimate(kernels, y0, sc.x0)
    assert fused.ekf_last is None and fused.theta == list(st["theta0"])


# ------------------------------------------------------------------ settings
def test_generated_defaults_are_the_runtime_resolved_tuning(kernels, tts_setup):
    """The C defaults (manifest controller.defaults, header macros) equal what the runtime resolves."""
    sc, st = tts_setup
    fused = FusedController(kernels, "narma-l2", settings=st, x0=sc.x0, u_init=sc.u_init)
    defaults = kernels.manifest.controller.defaults
    for key, value in fused.c_params().items():
        expect = value if isinstance(value, list) else [value]
        assert defaults[key] == expect, key
    header = (GENERATED / "tts" / "tts_ctrl.h").read_text()
    assert "#define TTS_CTRL_DEFAULT_LAM {42165.62658121099, 42165.62658121099}" in header


def test_settings_are_checked_like_object_mode(kernels, tts_setup):
    sc, st = tts_setup
    ok = dict(st)
    with pytest.raises(ValueError, match="Q"):
        FusedController(kernels, "narma-l2", x0=sc.x0, u_init=sc.u_init, **{**ok, "Q": [[1, 2, 0], [2, 1, 0], [0, 0, 1]]})
    with pytest.raises(ValueError, match="mu"):
        FusedController(kernels, "gpc", x0=sc.x0, u_init=sc.u_init, **{**ok, "mu": 0.0})
    with pytest.raises(ValueError, match="horizon: the fused step of 'tts' was generated for horizon = 1"):
        FusedController(kernels, "narma-l2", x0=sc.x0, u_init=sc.u_init, **{**ok, "horizon": 2})
    with pytest.raises(ValueError, match="iterations"):
        FusedController(kernels, "gpc", x0=sc.x0, u_init=sc.u_init, **{**ok, "iterations": 3})
    with pytest.raises(ValueError, match="expand_about"):
        FusedController(kernels, "narma-l2", x0=sc.x0, u_init=sc.u_init, **{**ok, "expand_about": "previous"})
    with pytest.raises(ValueError, match="controller"):
        FusedController(kernels, "pid", x0=sc.x0, u_init=sc.u_init, **ok)
    fused = FusedController(kernels, "gpc", x0=sc.x0, u_init=sc.u_init, **ok)
    with pytest.raises(ValueError, match="m, r_preview"):
        fused.make_step([0.3, 0.1], [0.3, 0.15])
    with pytest.raises(ValueError, match="m, r_preview"):
        fused.make_step([0.3, 0.1, 0.2], [0.3])


def test_runner_mode_is_checked(kernels):
    with pytest.raises(ValueError, match="mode"):
        run_closed_loop(RunConfig(mode="turbo", steps=5), kernels=kernels)


# ------------------------------------------------------------------ generation
def test_controller_group_is_in_the_manifest_and_hash(kernels):
    raw = kernels.manifest.document
    assert raw["sources"]["controller"] == {"c": "tts_ctrl.c", "h": "tts_ctrl.h"}
    info = raw["controller"]
    assert set(info["functions"]) == {"narma_l2", "gpc"}
    assert info["horizon"] == 1 and info["iterations"] == 1 and info["expand_about"] == "zero"
    # 30 + w_y (2) + du_max (2) + w_x (3) + theta_scale (1), then the sensor FDI block: one entry per setting of rkctl.algebra.fdi.SETTINGS (the last is ε)
    assert sum(b["size"] for b in info["params"]) == 38 + len(FDI_SETTINGS)
    assert "tts_ctrl.c" in kernels.manifest.source_bytes()  # covered by the content hash


def test_fused_c_is_strict_c99_in_both_precisions(cc, tmp_path):
    src = GENERATED / "tts" / "tts_ctrl.c"
    text = src.read_text()
    assert "malloc" not in text and "GENERATED FILE - DO NOT EDIT" in text
    for extra in ([], ["-Dcasadi_real=float"]):
        proc = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", *extra, "-c", str(src), "-o", str(tmp_path / "x.o")],
                              capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr


def _toy_plant() -> Plant:
    """Two states, one input, one measurement (H is not I), two uncertain parameters."""

    def ode(x, u, p, sm):
        return [(p.k_in * u.q - p.a * sm.sqrt_abs(x.h)) / p.A, p.b * (x.h - x.T) - 0.01 * x.T]

    return Plant(
        name="toy",
        states=[Signal("h", "m", 0.0, 1.0), Signal("T", "K", -50.0, 50.0)],
        inputs=[Signal("q", "m^3/s", 0.0, 2e-4)],
        parameters=[Parameter("a", 3e-4, "m^2.5/s", 1e-5, 1e-2), Parameter("b", 0.05, "1/s", 0.0, 1.0),
                    Parameter("A", 0.02, "m^2", 1e-3, 1.0), Parameter("k_in", 1.0, "-", 0.0, 2.0)],
        ode=ode,
        outputs=[Signal("y", "m", 0.0, 1.0)],
        output=lambda x, u: [x.h],
        measurements=[Signal("z", "m", 0.0, 1.0)],
        measure=lambda x, u: [1.5 * x.h],
        theta=["a", "b"],
        Ts=1.0,
        eps=1e-3,
        x_nominal=[0.4, 0.2],
        u_nominal=[1.2e-4],
        settings={"lam": [1e4], "Q": 1e-6, "R": 1e-6, "P0": 1e-4, "theta0": [3e-4, 0.05], "mu": 0.5, "delta": 1e-9, "horizon": 2},
    )


def test_fused_step_is_generic_in_plant_sizes(tmp_path):
    """Another plant (nx=2, nu=ny=nm=1, two θ, H != I, K = 2): fused equals object mode bit for bit."""
    out = generate(_toy_plant(), tmp_path / "gen", kmax=3)
    k = rkctl.load(out, cache_dir=tmp_path / "cache")
    info = k.manifest.document["controller"]
    assert info["horizon"] == 2 and set(info["functions"]) == {"narma_l2", "gpc"}
    st = Settings.resolve(k.manifest)
    x0, u0 = [0.4, 0.2], [1.2e-4]
    rng = np.random.default_rng(3)
    for controller in ("narma-l2", "gpc"):
        ekf = RKEKF(k, Q=st["Q"], R=st["R"], P0=st["P0"], x0=x0)
        est = RKEstimator(k, theta0=st["theta0"], mu=st["mu"], delta=st["delta"])
        extra = {"expand_about": "zero"} if controller == "narma-l2" else {}
        ctl = CLASSES[controller](k, u_init=u0, lam=st["lam"], horizon=2, **extra)
        fused = FusedController(k, controller, settings=st, x0=x0, u_init=u0, cache_dir=tmp_path / "cache")
        ekf.monitor = SensorMonitor(k, settings=st)
        for n in range(60):
            m = [0.6 + 0.05 * np.sin(0.1 * n) + 0.001 * rng.normal()] if n % 13 else [math.nan]
            r = [0.42 + 0.02 * rng.random(), 0.43]
            if n:
                pred = ekf.predict(ctl.u_prev, est.theta)
                x_hat = _update(ekf, m)
                theta = est.update(x_hat, pred.x_pred, pred.dtheta)
            else:
                x_hat, theta = ekf.x.tolist(), est.theta
            assert fused.make_step(m, r) == ctl.make_step(x_hat, theta, r), (controller, n)
            assert fused.x_hat == list(x_hat) and fused.theta == list(theta)
        assert fused.x_hat[0] != x0[0]  # the filter moved


def test_generation_is_deterministic_with_the_controller_group(tmp_path):
    a = generate(load_plant("tts"), tmp_path / "a")
    b = generate(load_plant("tts"), tmp_path / "b")
    for name in ("tts_ctrl.c", "tts_ctrl.h", "manifest.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_reset_repeats_the_same_trajectory(kernels, tts_setup):
    sc, st = tts_setup
    fused = FusedController(kernels, "gpc", settings=st, x0=sc.x0, u_init=sc.u_init)
    rng = np.random.default_rng(5)
    seq = [(list(np.asarray(sc.x0) + rng.normal(0, 0.002, 3)), [0.3, 0.15]) for _ in range(30)]
    first = [fused.make_step(m, r) for m, r in seq]
    x_end = fused.x_hat
    fused.reset()
    assert fused.samples == 0 and fused.u_prev == list(sc.u_init) and fused.x_hat == list(sc.x0)
    assert [fused.make_step(m, r) for m, r in seq] == first and fused.x_hat == x_end
