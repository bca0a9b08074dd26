"""Compiled object steps (codegen/object_trace.py, ``<model>_objects.c``) against their traced Python twins.

Each object of the object mode (RKEKF predict/update, SensorMonitor,
RKEstimator, NarmaL2Controller/GPCController) calls its generated C step by
default and runs the straight-line Python trace of the same algebra with
``compiled=False``; every comparison here is exact.
"""

from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest

import rkctl
from rkctl.baselines.ablations import UncorrectedNarmaL2
from rkctl.control.gpc import GPCController
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.estimation.ekf import RKEKF
from rkctl.estimation.estimator import RKEstimator
from rkctl.estimation.fdi import SensorMonitor
from rkctl.loop import ClosedLoop, initial_estimate
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.settings import Settings
from rkctl.sim.scenario import scenario_from_manifest
from tests.conftest import GENERATED

CLASSES = {"narma-l2": NarmaL2Controller, "gpc": GPCController}


@pytest.fixture(scope="module")
def setup(kernels):
    return scenario_from_manifest(kernels.manifest), Settings.resolve(kernels.manifest)


def _same(a, b, what):
    np.testing.assert_array_equal(np.asarray(a, float), np.asarray(b, float), err_msg=what)


@pytest.mark.parametrize("controller", ["narma-l2", "gpc"])
def test_each_compiled_object_equals_its_traced_twin_over_a_faulty_closed_loop(kernels, cache_dir, controller):
    """Object by object, sample by sample, on the measurements of a closed loop with a sensor bias (and noise)."""
    run = run_closed_loop(RunConfig(controller=controller, case="noise", fault="bias_h2"), kernels=kernels, cache_dir=cache_dir)
    sc, st, ms = run.scenario, run.settings, run.data["m"]
    twins = {}
    for b, compiled in (("compiled", True), ("traced", False)):
        x0 = initial_estimate(kernels, ms[0].tolist(), sc.x0)
        twins[b] = (RKEKF(kernels, x0=x0, settings=st, compiled=compiled), SensorMonitor(kernels, settings=st, compiled=compiled),
                    RKEstimator(kernels, settings=st, compiled=compiled),
                    CLASSES[controller](kernels, u_init=sc.u_init, settings=st, compiled=compiled))
    assert all(o.compiled for o in twins["compiled"]) and not any(o.compiled for o in twins["traced"])
    states = set()
    for n in range(len(ms)):
        m, r = ms[n].tolist(), sc.preview(n, st.horizon)
        got = {}
        for b, (ekf, mon, est, ctl) in twins.items():
            if n == 0:
                x_hat = ekf.x.tolist()
            else:
                p = ekf.predict(ctl.u_prev, est.theta)
                P_prior = p.P_pred
                z, mask = mon.step(m, p.m_pred, p.H, P_prior)
                x_hat = ekf.update(z, mask)
                est.update(x_hat, p.x_pred, p.dtheta)
                got[b] = {"predict": [*p.x_pred, *p.dtheta, *p.m_pred, *p.H, *P_prior], "monitor": [*z, *mask, *mon.memory],
                          "update": [*x_hat, *ekf.P.ravel()], "flags": ekf.last, "estimator": est.theta, "held": est.last}
            u = ctl.make_step(x_hat, est.theta, r)
            got.setdefault(b, {})["controller"] = [*u, *ctl.last.ustar, *ctl.last.du, ctl.last.ill_conditioned, ctl.last.fallback]
        for key in got["compiled"]:
            if key in ("flags", "held"):
                assert got["compiled"][key] == got["traced"][key], (n, key)
            else:
                _same(got["compiled"][key], got["traced"][key], f"sample {n}: {key}")
        states.update(twins["compiled"][1].states)
        _same(got["compiled"]["controller"][:kernels.nu], run.data["u"][n], f"sample {n}: u against the run")
    assert "bias" in states  # the fault was seen, isolated and corrected on both sides


def test_a_traced_loop_reproduces_the_compiled_closed_loop(kernels, cache_dir):
    """Replaying a compiled run's measurements, the all-traced loop gives its commands and estimates to the last bit."""
    run = run_closed_loop(RunConfig(controller="narma-l2", case="param", fault="bias_h2"), kernels=kernels, cache_dir=cache_dir)
    sc, st = run.scenario, run.settings
    loop = ClosedLoop(kernels, "narma-l2", st, x0=sc.x0, u_init=sc.u_init, mode="traced")
    for n, m in enumerate(run.data["m"]):
        u = loop.step(m.tolist(), sc.preview(n, loop.K))
        _same(u, run.data["u"][n], f"u[{n}]")
        _same(loop.x_hat, run.data["x_hat"][n], f"xhat[{n}]")
        _same(loop.theta, run.data["theta_hat"][n], f"theta[{n}]")


def test_objects_swap_one_at_a_time(kernels, setup):
    """A Python estimator of one's own beside the compiled EKF, monitor and controller: a plain loop, no framework."""
    sc, st = setup

    class MyEstimator:  # a user's own: holds θ̂ at its initial value
        def __init__(self, theta0):
            self.theta = list(theta0)

        def update(self, x_hat, x_pred, dtheta):
            return self.theta

    ekf = RKEKF(kernels, x0=sc.x0, settings=st)
    mon, est = SensorMonitor(kernels, settings=st), MyEstimator(st.theta0)
    ctl = NarmaL2Controller(kernels, u_init=sc.u_init, settings=st)
    assert ekf.compiled and mon.compiled and ctl.compiled
    for n in range(30):
        p = ekf.predict(ctl.u_prev, est.theta)
        z, mask = mon.step(list(sc.x0), p.m_pred, p.H, p.P_pred)
        x_hat = ekf.update(z, mask)
        est.update(x_hat, p.x_pred, p.dtheta)
        u = ctl.make_step(x_hat, est.theta, sc.preview(n, ctl.K))
        assert all(math.isfinite(v) for v in u)


def test_the_traced_python_is_the_fallback_where_no_step_applies(kernels, setup):
    sc, st = setup
    other_k = NarmaL2Controller(kernels, u_init=sc.u_init, settings=st, horizon=3)  # K = 3: the C was generated for K = 1
    assert not other_k.compiled
    assert not UncorrectedNarmaL2(kernels, u_init=sc.u_init, settings=st).compiled  # its own algebra
    with pytest.raises(ValueError, match="^compiled: model 'tts' has no compiled step 'narma_l2'"):
        NarmaL2Controller(kernels, u_init=sc.u_init, settings=st, horizon=3, compiled=True)
    with pytest.raises(ValueError, match="^settings: unknown setting 'backend'"):
        RKEstimator(kernels, settings=st, backend="fast")
    with pytest.raises(ValueError, match="^mode: 'traced' exists for narma-l2, gpc, not for controller 'pi'"):
        ClosedLoop(kernels, "pi", st, x0=sc.x0, u_init=sc.u_init, mode="traced")


def test_a_model_without_the_objects_group_runs_traced(tmp_path, cache_dir, setup):
    """Remove the group from a copy of the model (manifest and hash): every object falls back, with the same results."""
    import json

    from rkctl.model.manifest import content_hash, dumps

    d = tmp_path / "tts"
    shutil.copytree(GENERATED / "tts", d)
    raw = json.loads((d / "manifest.json").read_text())
    raw["sources"].pop("objects")
    raw.pop("objects")
    (d / "tts_objects.c").unlink()
    (d / "tts_objects.h").unlink()
    raw["content_hash"] = content_hash(raw, _sources(d, raw))
    (d / "manifest.json").write_text(dumps(raw))
    k = rkctl.load(d, cache_dir=cache_dir)
    assert k.manifest.objects is None and k.object_step("ekf_update") is None
    sc, st = setup
    ekf = RKEKF(k, x0=sc.x0, settings=st)
    assert not ekf.compiled
    with pytest.raises(ValueError, match="^compiled: model 'tts' has no compiled step 'ekf_predict'"):
        RKEKF(k, x0=sc.x0, settings=st, compiled=True)


def _sources(d, raw):
    names = [f for group in raw["sources"].values() for f in group.values()] + [raw["symbolic_model"]]
    return {n: (d / n).read_bytes() for n in names}


def test_objects_c_is_strict_c99_in_both_precisions(cc, tmp_path):
    for model in ("tts", "quadruple_tank"):
        c = GENERATED / model / f"{model}_objects.c"
        for real in ("double", "float"):
            subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-Dcasadi_real={real}", "-c", str(c),
                            "-o", str(tmp_path / f"{model}_{real}.o")], check=True, cwd=GENERATED / model)
        text = c.read_text()
        assert "malloc" not in text
        exported = [ln.split("(")[0].split()[-1] for ln in text.splitlines() if ln.startswith("CASADI_SYMBOL_EXPORT")]
        assert exported and all(name.lstrip("*").startswith(f"{model}_") for name in exported)


def test_objects_group_is_in_the_manifest_and_hash(kernels):
    man = kernels.manifest
    assert man.sources["objects"] == {"c": "tts_objects.c", "h": "tts_objects.h"}
    info = man.objects
    assert set(info.functions) == {"ekf_predict", "sensor_monitor", "ekf_update", "estimator", "narma_l2", "gpc"}
    assert (info.horizon, info.iterations, info.expand_about) == (man.controller.horizon, man.controller.iterations, man.controller.expand_about)
    assert "tts_objects.c" in man.source_bytes()
