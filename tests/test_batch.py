"""The closed loop in C (rkctl.engine) and the batch engine (rkctl.batch): the Python loop's samples, bit for bit."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

import rkctl
from rkctl import batch
from rkctl.engine import fault_table
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.sim.faults import SensorBias, SensorStuck
from rkctl.sim.sensors import Sensors

TIMING = "t_ctrl"  # summary keys of the controller's timing: measured differently in C (documented)


def _assert_same_run(a, b):
    """Every recorded array equal to the last bit (NaN payloads included), and the summary except timing."""
    assert a.data.keys() == b.data.keys()
    for key in a.data:
        if key == "t_ctrl_us":
            continue
        x, y = a.data[key], b.data[key]
        assert x.dtype == y.dtype and x.shape == y.shape, key
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), key
        assert x.tobytes() == y.tobytes(), key
    how = ("mode", "engine")  # which loop ran them: all they may differ in
    sa = {k: v for k, v in a.summary.items() if not k.startswith(TIMING) and k not in how}
    sb = {k: v for k, v in b.summary.items() if not k.startswith(TIMING) and k not in how}
    assert json.dumps(sa, sort_keys=True) == json.dumps(sb, sort_keys=True)
    assert a.summary.keys() == b.summary.keys()


@pytest.fixture(scope="module")
def qt(cache_dir) -> rkctl.Kernels:
    return rkctl.load("quadruple_tank", cache_dir=cache_dir)


CASES = [  # (case, fault, seed)
    ("nominal", None, 0),
    ("noise", None, 7),
    ("param", None, 0),  # az13(t) varies in the true plant
    ("nominal", "bias_h2", 0),
    ("noise", "stuck_h2", 3),
    ("nominal", "dropout_h1", 0),
    ("param", "clog13", 0),  # a parameter fault on top of a time-varying parameter
]


@pytest.mark.parametrize("case,fault,seed", CASES)
def test_c_loop_is_the_python_loop_bit_for_bit(kernels, cache_dir, case, fault, seed):
    cfg = RunConfig(model="tts", mode="fused", case=case, fault=fault, seed=seed)
    py = run_closed_loop(replace(cfg, mode="fused-python"), kernels=kernels, cache_dir=cache_dir)
    c = run_closed_loop(replace(cfg, mode="fused"), kernels=kernels, cache_dir=cache_dir)
    _assert_same_run(py, c)
    assert c.summary["complete"] and c.summary["samples"] == 1200
    assert np.isfinite(c.data["t_ctrl_us"]).all() and (c.data["t_ctrl_us"] >= 0).all()


def test_auto_engine_is_the_c_loop_and_gpc_too(kernels, cache_dir):
    cfg = RunConfig(model="tts", controller="gpc", mode="fused", case="noise", seed=1, steps=300)
    _assert_same_run(run_closed_loop(replace(cfg, mode="fused-python"), kernels=kernels, cache_dir=cache_dir),
                     run_closed_loop(cfg, kernels=kernels, cache_dir=cache_dir))


@pytest.mark.parametrize("case", ["nominal", "noise", "param"])
def test_c_loop_quadruple_tank(qt, cache_dir, case):
    cfg = RunConfig(model="quadruple_tank", mode="fused", case=case, seed=4)
    _assert_same_run(run_closed_loop(replace(cfg, mode="fused-python"), kernels=qt, cache_dir=cache_dir),
                     run_closed_loop(replace(cfg, mode="fused"), kernels=qt, cache_dir=cache_dir))


def test_c_loop_with_extra_sensor_faults_and_plant_params_and_progress(kernels, cache_dir):
    cfg = RunConfig(model="tts", mode="fused", case="noise", seed=2, steps=450)
    params = {"az32": lambda t: 0.47 + 0.05 * math.sin(0.02 * t), "az10": 0.4}
    faults = [SensorBias(0, 0.01, 100.0, 200.0), SensorStuck(2, 150.0, 300.0)]
    seen: list[tuple[int, int]] = []
    a = run_closed_loop(replace(cfg, mode="fused-python"), kernels=kernels, cache_dir=cache_dir,
                        sensor_faults=[SensorBias(0, 0.01, 100.0, 200.0), SensorStuck(2, 150.0, 300.0)], plant_params=params)
    b = run_closed_loop(replace(cfg, mode="fused"), kernels=kernels, cache_dir=cache_dir, sensor_faults=faults, plant_params=params,
                        progress=lambda n, N: seen.append((n, N)))
    _assert_same_run(a, b)
    assert seen == [(100, 450), (200, 450), (300, 450), (400, 450), (450, 450)]  # as the Python loop reports it
    assert faults[1].held is not None  # the stuck sensor's state is left as the Python loop leaves it


def test_a_sensor_fault_callable_runs_in_python(kernels, cache_dir):
    def offset(t, values):
        return [v + 0.001 for v in values]

    cfg = RunConfig(model="tts", mode="fused", steps=50)
    assert fault_table([offset]) is None
    res = run_closed_loop(cfg, kernels=kernels, cache_dir=cache_dir, sensor_faults=[offset])  # the Python loop, and says so
    assert res.summary["complete"] and res.summary["engine"] == "python"
    plain = run_closed_loop(cfg, kernels=kernels, cache_dir=cache_dir)
    assert plain.summary["engine"] == "c" and not np.array_equal(plain.data["m"], res.data["m"])


def test_noise_drawn_ahead_is_the_noise_drawn_per_sample(kernels):
    s1 = Sensors(kernels.measurements, {"m1": 0.03, "m3": 0.01}, seed=11)
    table = Sensors(kernels.measurements, {"m1": 0.03, "m3": 0.01}, seed=11).noise(50)
    for n in range(50):
        m = s1.measure(n * 5.0, [0.0, 0.0, 0.0])
        assert m == [table[n, 0], 0.0, table[n, 2]]


# --------------------------------------------------------------------------- the batch engine
def test_batch_runs_are_the_single_runs(kernels, cache_dir):
    cfgs = [RunConfig(model="tts", mode="fused", case=c, seed=s, fault=f, steps=400, settings=t)
            for c, f, s, t in [("nominal", None, 0, {}), ("noise", None, 5, {}), ("param", "bias_h2", 0, {}),
                               ("noise", "stuck_h2", 9, {"lam": [2e4, 2e4]}), ("nominal", "dropout_h1", 0, {})]]
    cfgs.append(RunConfig(model="tts", controller="gpc", mode="fused", case="noise", seed=3, steps=400))
    out = batch.run(kernels, cfgs, chunk=2, threads=2, trajectories=True, cache_dir=cache_dir)
    assert [r.config for r in out] == cfgs
    for cfg, r in zip(cfgs, out):
        single = run_closed_loop(replace(cfg, mode="fused-python"), kernels=kernels, cache_dir=cache_dir)
        _assert_same_run(single, r)
    lean = batch.run(kernels, cfgs[:3], chunk=16, cache_dir=cache_dir, timed=False)
    assert all(r.data is None for r in lean)
    assert [r.summary["J"] for r in lean] == [r.summary["J"] for r in out[:3]]
    assert math.isnan(lean[0].summary["t_ctrl_median_us"]) and out[0].summary["t_ctrl_median_us"] > 0


def test_batch_plant_params_per_run(kernels, cache_dir):
    cfg = RunConfig(model="tts", mode="fused", steps=200)
    pp = [None, {"az13": 0.6}]
    out = batch.run("tts", [cfg, cfg], plant_params=pp, cache_dir=cache_dir)
    ref = run_closed_loop(replace(cfg, mode="fused-python"), kernels=kernels, plant_params={"az13": 0.6}, cache_dir=cache_dir)
    assert out[1].summary["J"] == ref.summary["J"] and out[0].summary["J"] != ref.summary["J"]


@pytest.mark.parametrize("kwargs,match", [
    ({"model": 3}, "model"),
    ({"configs": RunConfig()}, "configs"),
    ({"configs": ["nominal"]}, r"configs\[0\]"),
    ({"configs": [RunConfig(model="quadruple_tank")]}, r"configs\[0\]: model"),
    ({"configs": [RunConfig(mode="fused-python")]}, r"configs\[0\]: mode 'fused-python'"),
    ({"configs": [RunConfig(), RunConfig(case="windy")]}, r"configs\[1\]: case"),
    ({"configs": [RunConfig(controller="pi")]}, r"configs\[0\]: mode: 'fused' exists for narma-l2, gpc, not for controller 'pi'"),
    ({"configs": [RunConfig(fault="leak1")]}, None),  # a process fault runs in C
    ({"chunk": 0}, "chunk"),
    ({"chunk": 2.5}, "chunk"),
    ({"threads": True}, "threads"),
    ({"plant_params": [{}, {}]}, "plant_params"),
    ({"plant_params": [{"nope": 1.0}]}, r"configs\[0\]: params"),
])
def test_batch_bad_arguments_raise_value_errors_naming_them(kernels, cache_dir, kwargs, match):
    args = {"model": kernels, "configs": [RunConfig(steps=20)], **kwargs}
    model, configs = args.pop("model"), args.pop("configs")
    if match is None:
        assert batch.run(model, configs, cache_dir=cache_dir, **args)[0].summary["engine"] == "c"
        return
    with pytest.raises(ValueError, match=match):
        batch.run(model, configs, cache_dir=cache_dir, **args)


def test_mode_is_checked_when_the_config_is_made():
    with pytest.raises(ValueError, match="^mode: expected one of object, traced, fused, fused-python, got 'fortran'"):
        RunConfig(mode="fortran", steps=20)
    with pytest.raises(ValueError, match="^mode: 'fused' exists for narma-l2, gpc, not for controller 'pi'"):
        RunConfig(controller="pi", mode="fused")


def test_a_fused_run_says_which_loop_ran_it(kernels, cache_dir):
    cfg = RunConfig(steps=20, mode="fused")
    assert run_closed_loop(cfg, kernels=kernels, cache_dir=cache_dir).summary["engine"] == "c"
    assert run_closed_loop(replace(cfg, mode="fused-python"), kernels=kernels, cache_dir=cache_dir).summary["engine"] == "python"


def test_port_roles_come_from_the_step_definition_by_name():
    from rkctl.algebra.steps import port_roles

    ins = ["x_prev", "P_prev", "theta_prev", "u_prev", "m", "mask", "r", "p", "first"]
    outs = ["x_hat", "P", "theta", "u", "ustar", "du", "status"]
    roles = port_roles(ins, outs, "f")
    assert roles[:4] == [("feedback", 0), ("feedback", 1), ("feedback", 2), ("feedback", 3)]
    assert [r for r, _ in roles[4:]] == ["measurement", "constant", "stream", "constant", "stream"]
    assert port_roles([*ins, "fdi_prev"], [*outs, "fdi_mem"], "f")[-1] == ("feedback", 7)  # the sensor FDI's state pair
    with pytest.raises(ValueError, match="fdi_prev.*fdi_mem"):  # fed from an output the function lacks
        port_roles([*ins, "fdi_prev"], outs, "f")
    with pytest.raises(ValueError, match="extra_prev.*regenerate the model"):  # an input rkctl's fused step does not have
        port_roles([*ins, "extra_prev"], outs, "f")


def test_engine_prebuilt_next_to_its_source_needs_no_compiler(tmp_path, monkeypatch):
    import shutil

    from rkctl.engine.native import ENGINE_CFLAGS, ENGINE_SOURCE
    from rkctl.model.build import CompilerNotFoundError, build_source, prebuild_source

    src = tmp_path / "engine.c"
    shutil.copyfile(ENGINE_SOURCE, src)
    info = prebuild_source(src, ENGINE_CFLAGS)  # as setup.py does in the wheel's build tree
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.setenv("CC", "/nonexistent")
    monkeypatch.setenv("PATH", str(empty))
    assert build_source(src, "engine", tmp_path / "cache", ENGINE_CFLAGS) == tmp_path / info["library"]
    with pytest.raises(CompilerNotFoundError):  # other flags: not this library, and no compiler to build one
        build_source(src, "engine", tmp_path / "cache", (*ENGINE_CFLAGS, "-DOTHER"))
    src.write_text(src.read_text() + "\n/* edited */\n")
    with pytest.raises(CompilerNotFoundError):  # edited source: the prebuilt library is stale, never loaded
        build_source(src, "engine", tmp_path / "cache", ENGINE_CFLAGS)
