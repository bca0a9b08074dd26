"""FMI 2.0 co-simulation export (rkctl.fmi): the FMUs against the Python runtime.

References are independent of the FMU code: rkctl.sim.simulator.PlantSimulator (the
plant library built by rkctl.model.build), rkctl.runner.run_closed_loop and
rkctl.control.fused.FusedController; the masters below are written here on FMPy's
FMU2Slave. The generated C runs in both, so "equal" means bit for bit; the
tolerance asserted is 1e-9 (relative to the signal's scale where noted).
"""

from __future__ import annotations

import gc
import math
import os
import shlex
import shutil
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="FMPy is not installed (pip install fmpy); the FMI tests need it")

from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

import rkctl  # noqa: E402
from rkctl.fmi import FmuPlant, export_fmus  # noqa: E402
from rkctl.control.fused import FusedController  # noqa: E402
from rkctl.runner import RunConfig, run_closed_loop  # noqa: E402
from rkctl.sim.scenario import scenario_from_manifest  # noqa: E402
from rkctl.sim.simulator import PlantSimulator  # noqa: E402

_CC = shlex.split(os.environ.get("CC") or "cc")
if not (_CC and shutil.which(_CC[0])):
    pytest.skip(f"no C compiler ({os.environ.get('CC') or 'cc'}) on PATH to build the FMUs", allow_module_level=True)

TOL = 1e-9


@pytest.fixture(scope="module", autouse=True)
def _collect_garbage():
    """Leave no cyclic garbage (FMPy, ctypes) to later test modules: tests/test_soak.py counts memory blocks."""
    yield
    gc.collect()


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, cache_dir) -> dict[str, Path]:
    """All four FMUs, built once (both models in parallel) into a private cache."""
    out = tmp_path_factory.mktemp("fmus")
    jobs = [("tts", "narma-l2"), ("quadruple_tank", "gpc")]
    with ThreadPoolExecutor(2) as pool:
        paths = list(pool.map(lambda j: export_fmus(j[0], out, controller=j[1], cache_dir=cache_dir), jobs))
    return {p.stem: p for pair in paths for p in pair}


@pytest.fixture(scope="module")
def unzipped(fmus, tmp_path_factory) -> dict[str, str]:
    """Each FMU extracted once: instances of one FMU share its folder and so its loaded library."""
    root = tmp_path_factory.mktemp("unzipped")
    return {name: extract(str(path), unzipdir=root / name) for name, path in fmus.items()}


class Slave:
    """A minimal FMPy master-side handle: FMU2Slave plus name -> value reference and the FMU's messages."""

    def __init__(self, unzipdir: str, name: str):
        from ctypes import byref

        from fmpy import calloc, free
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.logging import addLoggerProxy

        self.md = read_model_description(unzipdir)
        self.dir = unzipdir
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log: list[str] = []
        log = self.log  # no reference cycle through the callback (cyclic garbage upsets test_soak's block count)
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: log.append(msg.decode()))
        cb.allocateMemory, cb.freeMemory = fmi2CallbackAllocateMemoryTYPE(calloc), fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self.cb = cb
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=cb)

    def start(self, **params: float) -> None:
        self.fmu.setupExperiment(startTime=0.0)
        if params:
            self.set(**params)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, **values: float) -> None:
        self.fmu.setReal([self.vr[k] for k in values], list(values.values()))

    def get(self, names: list[str]) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])


def names(man: rkctl.model.manifest.Manifest, group: str) -> list[str]:
    return [s.name for s in man.signals(group)]


# --------------------------------------------------------------------------- export
@pytest.mark.parametrize("name", ["tts_plant", "tts_narma_l2", "quadruple_tank_plant", "quadruple_tank_gpc"])
def test_fmpy_validator_finds_no_problem(fmus, name):
    assert validate_fmu(str(fmus[name])) == []
    md = read_model_description(str(fmus[name]))
    assert md.fmiVersion == "2.0" and md.generationTool == f"rkctl {rkctl.__version__}"
    assert md.coSimulation.modelIdentifier == name and md.modelExchange is None
    with zipfile.ZipFile(fmus[name]) as zf:
        assert f"binaries/linux64/{name}.so" in zf.namelist()
        assert {f"sources/{f}" for f in md.buildConfigurations[0].sourceFileSets[0].sourceFiles} <= set(zf.namelist())


def test_export_is_deterministic(fmus, tmp_path, cache_dir):
    again = export_fmus("tts", tmp_path, cache_dir=cache_dir)  # binaries from the cache
    for path in again:
        assert path.read_bytes() == fmus[path.stem].read_bytes()
    gpc = export_fmus("tts", tmp_path, controller="gpc", cache_dir=cache_dir)[1]
    assert read_model_description(str(gpc)).guid != read_model_description(str(fmus["tts_narma_l2"])).guid


# --------------------------------------------------------------------------- plant
def test_plant_fmu_in_fmpy_equals_the_simulator(fmus, cache_dir):
    """FMPy's own simulate_fmu, 300 s, piecewise-constant u (new value every 20 s), tuned parameters."""
    man = rkctl.load_manifest("tts")
    x0 = scenario_from_manifest(man).x0
    rng = np.random.default_rng(7)
    levels = rng.uniform(0.2e-4, 1.0e-4, size=(15, 2))
    u = np.repeat(levels, 20, axis=0)  # u[n] over [n, n+1) s
    params = {"az13": 0.45, "k_p1": 0.9, "S_leak": 2e-6}
    sim = PlantSimulator(man, x0, params=params, cache_dir=cache_dir)
    ref = [sim.outputs()[0] + sim.outputs()[1] + list(sim.x)]
    for n in range(300):
        sim.make_step(u[n])
        ref.append(sim.outputs()[0] + sim.outputs()[1] + list(sim.x))
    ref = np.array(ref)
    signals = np.array([(float(n), *u[min(n, 299)]) for n in range(301)], dtype=[("time", float), ("u1", float), ("u2", float)])
    cols = names(man, "outputs") + names(man, "measurements") + [f"x.{s}" for s in names(man, "states")]
    for interval in (1.0, 5.0):  # one sample per doStep, and five
        res = simulate_fmu(str(fmus["tts_plant"]), start_time=0.0, stop_time=300.0, output_interval=interval, input=signals,
                           output=cols, start_values=params, fmi_type="CoSimulation", validate=True)
        got = np.column_stack([res[c] for c in cols])
        step = int(interval)
        assert np.allclose(res["time"], np.arange(0, 301, step))
        assert np.max(np.abs(got - ref[::step])) <= TOL  # [m]; the same C runs in both, observed 0


def test_plant_fmu_rejects_bad_steps_and_values_and_stays_usable(unzipped, cache_dir):
    s = Slave(unzipped["tts_plant"], "p")
    s.set(**{"x0.h1": 0.9})  # above the tank (0.6 m)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    with pytest.raises(Exception):
        s.fmu.exitInitializationMode()
    assert "x0.h1 = 0.90000000000000002 lies outside its bounds [0, 0.6]" in s.log[-1]
    s.set(**{"x0.h1": 0.3})
    s.fmu.exitInitializationMode()
    for bad in (lambda: s.fmu.doStep(0.0, 0.5), lambda: s.fmu.doStep(3.0, 1.0), lambda: s.set(az13=math.nan),
                lambda: s.set(u1=math.inf), lambda: s.set(**{"x0.h2": 0.1}), lambda: s.set(y1=0.1)):
        with pytest.raises(Exception):
            bad()
    assert [m.split(":")[0] for m in s.log[-6:]] == ["fmi2DoStep", "fmi2DoStep", "fmi2SetReal", "fmi2SetReal", "fmi2SetReal", "fmi2SetReal"]
    assert "not a whole positive multiple of the sample time Ts = 1 s" in s.log[-6]
    assert "fixed parameter" in s.log[-2] and "computed by the FMU" in s.log[-1]
    s.set(u1=5e-5, u2=2e-5)
    s.fmu.doStep(0.0, 2.0)  # two samples in one step
    sim = PlantSimulator("tts", [0.3, *scenario_from_manifest(rkctl.load_manifest("tts")).x0[1:]], cache_dir=cache_dir)
    sim.make_step([5e-5, 2e-5])
    sim.make_step([5e-5, 2e-5])
    assert s.get(["x.h1", "x.h2", "x.h3"]) == list(sim.x)
    s.fmu.reset()  # back to the start values
    s.start()
    assert s.get(["x.h1"]) == [scenario_from_manifest(rkctl.load_manifest("tts")).x0[0]]
    s.fmu.terminate()
    s.fmu.freeInstance()


# --------------------------------------------------------------------------- closed loop of two FMUs
def fmu_loop(plant: Slave, ctrl: Slave, man, sc, steps: int) -> dict[str, np.ndarray]:
    """The master of rkctl.runner.run_closed_loop's order: y[n], m[n] -> u[n] = C(m[n], r[n+1..n+K]) -> plant over Ts."""
    K = int(ctrl.fmu.getInteger([ctrl.vr["K"]])[0])
    ys, ms, us = names(man, "outputs"), names(man, "measurements"), names(man, "inputs")
    rs = [f"r[{k}].{y}" for k in range(1, K + 1) for y in ys]
    xh, th = [f"x_hat.{s}" for s in names(man, "states")], [f"theta_hat.{p}" for p in man.theta]
    rec: dict[str, list] = {"y": [], "u": [], "x_hat": [], "theta_hat": [], "flags": []}
    for n in range(steps):
        t = n * man.Ts
        y, m = plant.get(ys), plant.get(ms)
        ctrl.set(**dict(zip(ms, m)), **dict(zip(rs, sc.preview(n, K))))
        u = ctrl.get(us)
        plant.set(**dict(zip(us, u)))
        rec["y"].append(y)
        rec["u"].append(u)
        rec["x_hat"].append(ctrl.get(xh))
        rec["theta_hat"].append(ctrl.get(th))
        rec["flags"].append(ctrl.fmu.getInteger([ctrl.vr["flags"]])[0])
        ctrl.fmu.doStep(t, man.Ts)
        plant.fmu.doStep(t, man.Ts)
    return {k: np.array(v) for k, v in rec.items()}


def assert_same_run(got: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> None:
    for key in ("u", "y", "theta_hat", "x_hat"):
        scale = max(1.0, float(np.max(np.abs(ref[key]))))
        assert got[key].shape == ref[key].shape
        assert np.max(np.abs(got[key] - ref[key])) <= TOL * scale, key


@pytest.mark.parametrize("model, controller", [("tts", "narma-l2"), ("quadruple_tank", "gpc")])
def test_closed_loop_of_two_fmus_equals_run_closed_loop(unzipped, cache_dir, kernels, model, controller):
    """TTS-A nominal, all 1200 samples (and QT-A nominal with RK-GPC, 400 samples)."""
    steps = None if model == "tts" else 400
    res = run_closed_loop(RunConfig(model=model, controller=controller, case="nominal", mode="fused", steps=steps),
                          kernels=kernels if model == "tts" else None, cache_dir=cache_dir)
    man, sc = res.kernels.manifest, res.scenario
    key = controller.replace("-", "_")
    plant, ctrl = Slave(unzipped[f"{model}_plant"], "plant"), Slave(unzipped[f"{model}_{key}"], "ctrl")
    plant.start()
    ctrl.start()
    got = fmu_loop(plant, ctrl, man, sc, sc.steps)
    assert_same_run(got, res.data)
    for s in (plant, ctrl):
        s.fmu.terminate()
        s.fmu.freeInstance()


def test_two_controller_instances_in_one_process_are_independent(unzipped, cache_dir, kernels):
    """Two loops (plant + controller each) interleaved sample by sample, one shared .so per FMU."""
    N = 300
    lam = [4e5, 4e5]
    nominal = run_closed_loop(RunConfig(model="tts", case="nominal", mode="fused", steps=N), kernels=kernels, cache_dir=cache_dir)
    other = run_closed_loop(RunConfig(model="tts", case="nominal", mode="fused", steps=N, settings={"lam": lam}),
                            kernels=kernels, plant_params={"az13": 0.3}, cache_dir=cache_dir)
    loops = []
    for ref, pp, cp in ((nominal, {}, {}), (other, {"az13": 0.3}, {"lam.u1": lam[0], "lam.u2": lam[1]})):
        plant, ctrl = Slave(unzipped["tts_plant"], f"plant{len(loops)}"), Slave(unzipped["tts_narma_l2"], f"ctrl{len(loops)}")
        plant.start(**pp)
        ctrl.start(**cp)
        loops.append((plant, ctrl, ref))
    man, sc = nominal.kernels.manifest, nominal.scenario
    recs = [{k: [] for k in ("y", "u", "x_hat", "theta_hat", "flags")} for _ in loops]
    for n in range(N):  # one sample of each loop in turn
        for (plant, ctrl, _), rec in zip(loops, recs):
            one = fmu_loop_step(plant, ctrl, man, sc, n)
            for k, v in one.items():
                rec[k].append(v)
    for (plant, ctrl, ref), rec in zip(loops, recs):
        assert_same_run({k: np.array(v) for k, v in rec.items()}, ref.data)
    assert np.max(np.abs(np.array(recs[0]["u"]) - np.array(recs[1]["u"]))) > 1e-6  # they really differ
    for plant, ctrl, _ in loops:
        for s in (plant, ctrl):
            s.fmu.terminate()
            s.fmu.freeInstance()


def fmu_loop_step(plant: Slave, ctrl: Slave, man, sc, n: int) -> dict[str, object]:
    """One sample of :func:`fmu_loop`."""
    ys, ms, us = names(man, "outputs"), names(man, "measurements"), names(man, "inputs")
    y, m = plant.get(ys), plant.get(ms)
    ctrl.set(**dict(zip(ms, m)), **{f"r[1].{k}": v for k, v in zip(ys, sc.preview(n, 1))})
    u = ctrl.get(us)
    plant.set(**dict(zip(us, u)))
    out = {"y": y, "u": u, "x_hat": ctrl.get([f"x_hat.{s}" for s in names(man, "states")]),
           "theta_hat": ctrl.get([f"theta_hat.{p}" for p in man.theta]), "flags": ctrl.fmu.getInteger([ctrl.vr["flags"]])[0]}
    ctrl.fmu.doStep(n * man.Ts, man.Ts)
    plant.fmu.doStep(n * man.Ts, man.Ts)
    return out


def test_controller_fmu_settings_errors_and_tuning(unzipped):
    c = Slave(unzipped["tts_narma_l2"], "c")
    c.fmu.setupExperiment(startTime=0.0)
    c.set(mu=math.nan)
    c.fmu.enterInitializationMode()
    with pytest.raises(Exception):
        c.fmu.exitInitializationMode()
    assert "RKCTL_ERR_MU" in c.log[-1] and "\n" not in c.log[-1]
    c.set(mu=0.5)
    c.fmu.exitInitializationMode()
    with pytest.raises(Exception):
        c.set(**{"Q[1,1]": -1.0})  # tunable, but not positive definite: refused, nothing changes
    assert "RKCTL_ERR_Q" in c.log[-1]
    with pytest.raises(Exception):
        c.set(fdi_dropout=0.0)  # the sensor FDI settings are checked too
    assert "RKCTL_ERR_FDI" in c.log[-1]
    c.set(fdi_h=math.inf)  # inf: no CUSUM, valid
    assert [c.fmu.getInteger([c.vr[f"sensor.{m}"]])[0] for m in ("m1", "m2", "m3")] == [0, 0, 0]  # RKCTL_SENSOR_HEALTHY
    with pytest.raises(Exception):
        c.set(**{"P0[1,1]": 1.0})  # fixed
    with pytest.raises(Exception):
        c.fmu.doStep(0.0, 2.0)  # one sample per step
    assert "one sample" in c.log[-1]
    c.fmu.terminate()
    c.fmu.freeInstance()


# --------------------------------------------------------------------------- FmuPlant
def test_fmu_plant_in_the_runtime_loop_equals_run_closed_loop(fmus, cache_dir, kernels):
    """The param case (az13 a sine of t): FmuPlant + FusedController against the runner."""
    N = 400
    res = run_closed_loop(RunConfig(model="tts", case="param", mode="fused", steps=N), kernels=kernels, cache_dir=cache_dir)
    sc = res.scenario
    fused = FusedController(kernels, "narma-l2", settings=res.settings, x0=sc.x0, u_init=sc.u_init, cache_dir=cache_dir)
    with FmuPlant(fmus["tts_plant"], kernels.manifest, Ts=kernels.Ts, params=sc.case("param").param_functions()) as plant:
        plant.reset(sc.x0)
        got: dict[str, list] = {"u": [], "y": [], "theta_hat": [], "x_hat": [], "x": []}
        for n in range(N):
            assert plant.t == n * kernels.Ts
            y, m = plant.read()
            got["x"].append(plant.x)
            u = fused.make_step(m, sc.preview(n, fused.K))
            got["u"].append(u), got["y"].append(y), got["theta_hat"].append(fused.theta), got["x_hat"].append(fused.x_hat)
            plant.write(u)
    got_a = {k: np.array(v) for k, v in got.items()}
    assert_same_run(got_a, res.data)
    assert np.max(np.abs(got_a["x"] - res.data["x"])) <= TOL


def test_fmu_plant_mapping_file(fmus, tmp_path):
    """An FMU whose variables carry other names: unmatched without a mapping (one error), equal with it."""
    renamed = tmp_path / "renamed.fmu"
    with zipfile.ZipFile(fmus["tts_plant"]) as src, zipfile.ZipFile(renamed, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'name="u1"', b'name="pump1.flow"').replace(b'name="y2"', b'name="tank2.level"')
                data = data.replace(b'name="m2"', b'name="tank2.sensor"')
            dst.writestr(item, data)
    with pytest.raises(ValueError) as err:
        FmuPlant(renamed, "tts", Ts=1.0)
    msg = str(err.value)
    assert "\n" not in msg and all(f"{g} {n}" in msg for g, n in (("input", "u1"), ("output", "y2"), ("measurement", "m2")))
    mapping = tmp_path / "map.json"
    mapping.write_text('{"inputs": {"u1": "pump1.flow"}, "outputs": {"y2": "tank2.level"}, "measurements": {"m2": "tank2.sensor"}}')
    with FmuPlant(renamed, "tts", Ts=1.0, mapping=mapping) as a, FmuPlant(fmus["tts_plant"], "tts", Ts=1.0) as b:
        assert a.variables["inputs"]["u1"] == "pump1.flow"
        for n in range(50):
            a.write([6e-5, 2e-5])
            b.write([6e-5, 2e-5])
        assert a.read() == b.read()
        a.set_parameter("k_p1", 0.5)  # pump 1 loses half its flow from now on
        b.set_parameter("k_p1", 0.5)
        a.write([6e-5, 2e-5])
        b.write([6e-5, 2e-5])
        assert a.read() == b.read()
        with pytest.raises(ValueError, match="unknown parameter 'nope'"):
            a.set_parameter("nope", 1.0)
    bad_map = tmp_path / "bad.json"
    bad_map.write_text('{"inputs": {"u1": "pump1.flow"}, "outputz": {}}')
    with pytest.raises(ValueError, match="unknown group 'outputz'"):
        FmuPlant(renamed, "tts", Ts=1.0, mapping=bad_map)


def test_fmu_plant_bad_files_raise_one_line_value_errors(fmus, tmp_path):
    def variant(name: str, edit) -> Path:
        path = tmp_path / name
        with zipfile.ZipFile(fmus["tts_plant"]) as src, zipfile.ZipFile(path, "w") as dst:
            for item in src.infolist():
                dst.writestr(item, edit(item.filename, src.read(item)))
        return path

    cases = {
        "missing variables": (fmus["tts_plant"], "quadruple_tank", "input v1 [V]: no FMU variable 'v1' or 'u.v1'"),
        "FMI 4.0": (variant("v4.fmu", lambda f, d: d.replace(b'fmiVersion="2.0"', b'fmiVersion="4.0"')), "tts", "fmiVersion '4.0'"),
        "FMI 1.0": (variant("v1.fmu", lambda f, d: d.replace(b'fmiVersion="2.0"', b'fmiVersion="1.0"')), "tts", "fmiVersion '1.0'"),
    }
    trunc = tmp_path / "truncated.fmu"
    trunc.write_bytes(fmus["tts_plant"].read_bytes()[:5000])
    garbage = tmp_path / "garbage.fmu"
    garbage.write_bytes(b"PK\x03\x04 this is not a zip archive" * 10)
    flipped = bytearray(fmus["tts_plant"].read_bytes())
    flipped[3000] ^= 0xFF  # inside the compressed shared library
    (tmp_path / "flipped.fmu").write_bytes(bytes(flipped))
    for path in (trunc, garbage, tmp_path / "flipped.fmu", tmp_path / "absent.fmu"):
        cases[path.name] = (path, "tts", None)
    for what, (path, model, expected) in cases.items():
        with pytest.raises(ValueError) as err:
            FmuPlant(path, model, Ts=1.0)
        msg = str(err.value)
        assert "\n" not in msg and os.fspath(path) in msg, (what, msg)
        if expected:
            assert expected in msg, (what, msg)


# --------------------------------------------------------------------------- sources/
def test_fmu_rebuilds_from_its_sources(fmus, tmp_path):
    """The documented command on sources/ alone gives a binary that behaves the same."""
    unz = Path(extract(str(fmus["tts_narma_l2"]), unzipdir=tmp_path / "unz"))
    md = read_model_description(str(unz))
    lib = tmp_path / "rebuilt.so"
    cmd = [*_CC, "-std=c99", "-O2", "-fPIC", "-shared", "-I", str(unz / "sources"),
           *(str(unz / "sources" / f) for f in md.buildConfigurations[0].sourceFileSets[0].sourceFiles), "-o", str(lib), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True)
    a = FMU2Slave(guid=md.guid, unzipDirectory=str(unz), modelIdentifier="tts_narma_l2", instanceName="a")
    b = FMU2Slave(guid=md.guid, unzipDirectory=str(unz), modelIdentifier="tts_narma_l2", instanceName="b", libraryPath=str(lib))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outs = []
    for f in (a, b):
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        seq = []
        for n in range(20):
            f.setReal([vr["m1"], vr["m2"], vr["m3"]], [0.29 + 1e-3 * n, 0.14, 0.143])
            seq.append(f.getReal([vr["u1"], vr["u2"], vr["theta_hat.az13"]]))
            f.doStep(float(n), 1.0)
        outs.append(seq)
        f.terminate()
        f.freeInstance()
    assert outs[0] == outs[1]


# --------------------------------------------------------------------------- docs/fmi.md
def test_docs_fmi_snippets_run(fmus, cache_dir, tmp_path, monkeypatch, capsys):
    """Both Python blocks of docs/fmi.md that run a loop, as written (in a scratch folder)."""
    import ast
    import re
    import tempfile

    from tests.conftest import REPO

    blocks = re.findall(r"```python\n(.*?)```", (REPO / "docs" / "fmi.md").read_text(), re.S)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("RKCTL_CACHE_DIR", str(cache_dir))  # the session's builds, not the user's cache
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # fmpy.extract's folders
    fmpy_loop = next(b for b in blocks if "FMU2Slave" in b)
    ns: dict = {}
    exec(compile(fmpy_loop, "docs/fmi.md", "exec"), ns)
    assert abs(ns["y"][0] - 0.32) < 2e-3 and abs(ns["y"][1] - 0.14) < 1e-3  # it tracked the step to 0.32 m
    runtime_loop = next(b for b in blocks if "FmuPlant(" in b)
    ns = {}
    exec(compile(runtime_loop, "docs/fmi.md", "exec"), ns)
    x = ast.literal_eval(capsys.readouterr().out.strip())  # the block prints plant.x
    assert abs(x[0] - 0.32) < 2e-3 and abs(x[1] - 0.14) < 1e-3


# --------------------------------------------------------------------------- any plant
def test_export_of_a_one_state_plant_from_outside_the_repo(tmp_path, cache_dir):
    """examples/plants/thermal_row.py with one room (nx = nu = ny = 1): valid FMUs, the runner's loop."""
    import re
    import sys

    from tests.conftest import REPO

    text = (REPO / "examples" / "plants" / "thermal_row.py").read_text()
    text = re.sub(r"^N_ROOMS = \d+", "N_ROOMS = 1", text, flags=re.M)
    text = re.sub(r"^N_OUT = \d+", "N_OUT = 1", text, flags=re.M)
    (tmp_path / "thermal_row.py").write_text(text)
    subprocess.run([sys.executable, "-m", "codegen", str(tmp_path / "thermal_row.py"), "--out", str(tmp_path / "gen")],
                   check=True, capture_output=True, cwd=REPO)
    model = tmp_path / "gen" / "thermal_row"
    paths = export_fmus(model, tmp_path / "fmus", cache_dir=cache_dir)
    assert [validate_fmu(str(p)) for p in paths] == [[], []]
    res = run_closed_loop(RunConfig(model=str(model), controller="narma-l2", case="nominal", mode="fused", steps=200), cache_dir=cache_dir)
    plant, ctrl = (Slave(extract(str(p), unzipdir=tmp_path / p.stem), p.stem) for p in paths)
    plant.start()
    ctrl.start()
    assert_same_run(fmu_loop(plant, ctrl, res.kernels.manifest, res.scenario, 200), res.data)


# --------------------------------------------------------------------------- names and units
def test_clashing_names_get_their_group_prefix_and_units_their_base_units():
    from rkctl.fmi.units import base_unit
    from rkctl.fmi.variables import plain_names

    got = plain_names({"outputs": ["h1", "h2"], "measurements": ["h1", "m2"], "inputs": ["mu"]}, reserved=["mu", "flags"])
    assert got == {"outputs": ["y.h1", "h2"], "measurements": ["m.h1", "m2"], "inputs": ["u.mu"]}
    assert base_unit("m^3/s") == {"m": "3", "s": "-1"}
    assert base_unit("cm^3/(V s)") == {"kg": "-1", "m": "1", "s": "2", "A": "1", "factor": "1e-06"}
    assert base_unit("(m/(m^3/s))^2") == {"m": "-4", "s": "2"}
    assert base_unit("furlong/fortnight") is None and base_unit("m^") is None
