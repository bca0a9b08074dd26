"""FMI 3.0 co-simulation export (rkctl fmu --fmi 3) and FMI 3.0 plant FMUs in --plant-fmu.

References are independent of the FMU code: rkctl.runner.run_closed_loop (the
fused runtime), rkctl.sim.simulator.PlantSimulator, FMPy's FMI 3.0 validator and
master (FMU3Slave, simulate_fmu), the FMI 3.0 header's list of functions, and a
Reference FMU (Feedthrough, the Modelica Association's) built here from
tests/data/reference_fmus. The generated C runs in both sides of every
comparison, so the differences asserted are 0.0.
"""

from __future__ import annotations

import gc
import json
import os
import re
import shlex
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fmpy", reason="FMPy is not installed (pip install fmpy); the FMI tests need it")

from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

import rkctl  # noqa: E402
from rkctl.cli import main  # noqa: E402
from rkctl.fmi import FmuPlant, export_fmus  # noqa: E402
from rkctl.runner import RunConfig, run_closed_loop  # noqa: E402
from rkctl.sim.scenario import scenario_from_manifest  # noqa: E402
from rkctl.sim.simulator import PlantSimulator  # noqa: E402
from rkctl.studies.results import read_trajectory_csv  # noqa: E402
from tests.conftest import REPO  # noqa: E402

_CC = shlex.split(os.environ.get("CC") or "cc")
if not (_CC and shutil.which(_CC[0])):
    pytest.skip(f"no C compiler ({os.environ.get('CC') or 'cc'}) on PATH to build the FMUs", allow_module_level=True)

HEADERS = REPO / "rkctl" / "fmi" / "c" / "fmiheaders"


@pytest.fixture(scope="module", autouse=True)
def _collect_garbage():
    """Leave no cyclic garbage (FMPy, ctypes) to later test modules: tests/test_soak.py counts memory blocks."""
    yield
    gc.collect()


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, cache_dir) -> dict[str, Path]:
    """The FMI 3.0 plant and RK-NARMA-L2 FMUs of tts (binaries in the session's cache)."""
    v3 = export_fmus("tts", tmp_path_factory.mktemp("fmus3"), fmi_version=3, cache_dir=cache_dir)
    return {"plant": v3[0], "ctrl": v3[1]}


def _fmi2_twin(which: str, folder: Path, cache_dir: Path) -> tuple[Path, str]:
    """The FMI 2.0 modelDescription.xml of the same FMU (written as export_fmus would, no compile) and its GUID."""
    from rkctl.fmi.export import GENERATION_TOOL
    from rkctl.fmi.model_description import fmu_guid, model_description
    from rkctl.fmi.specs import controller_spec, plant_spec

    man = rkctl.load_manifest("tts")
    spec = plant_spec(man, 2) if which == "plant" else controller_spec(man, "narma-l2", cache_dir=cache_dir, fmi_version=2)
    guid = fmu_guid(spec, {n: Path(p).read_bytes() for n, p in spec.sources.items()}, GENERATION_TOOL)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "modelDescription.xml").write_text(model_description(spec, guid, GENERATION_TOOL))
    return folder / "modelDescription.xml", guid


class Slave3:
    """FMPy's FMU3Slave with name -> value reference and the FMU's messages."""

    def __init__(self, path: Path, root: Path, name: str):
        self.dir = extract(str(path), unzipdir=root / name)
        self.md = read_model_description(self.dir)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log: list[str] = []
        log = self.log
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(logMessage=lambda env, status, cat, msg: log.append(msg.decode()))

    def start(self) -> None:
        self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()

    def get(self, names: list[str]) -> list[float]:
        return self.fmu.getFloat64([self.vr[n] for n in names])

    def set(self, values: dict[str, float]) -> None:
        self.fmu.setFloat64([self.vr[n] for n in values], list(values.values()))

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def _names(man, group: str) -> list[str]:
    return [s.name for s in man.signals(group)]


# --------------------------------------------------------------------------- export
@pytest.mark.parametrize("which", ["plant", "ctrl"])
def test_fmpy_validates_the_fmi3_fmus_and_they_list_their_sources(fmus, which):
    path = fmus[which]
    assert validate_fmu(str(path)) == []  # the modelDescription against FMPy's FMI 3.0 schema, and its own checks
    md = read_model_description(str(path))
    assert md.fmiVersion == "3.0" and md.generationTool == f"rkctl {rkctl.__version__}" and md.modelExchange is None
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False and md.coSimulation.hasEventMode is False
    ident = md.coSimulation.modelIdentifier
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    assert f"binaries/x86_64-linux/{ident}.so" in names and "sources/buildDescription.xml" in names
    assert {f"sources/{f}" for f in md.buildConfigurations[0].sourceFileSets[0].sourceFiles} <= names
    assert not any("fmi2" in n for n in names)  # only the FMI 3.0 headers and API
    vrs = [v.valueReference for v in md.modelVariables]
    assert len(set(vrs)) == len(vrs) and md.modelVariables[0].name == "time" and vrs[0] == 0  # unique across types (FMI 3.0)


@pytest.mark.parametrize("which", ["plant", "ctrl"])
def test_one_description_of_the_variables_serves_both_versions(fmus, which, tmp_path, cache_dir):
    """Names, causality, variability, units, start values and bounds of FMI 2.0 and 3.0 agree; only the type names differ."""
    def table(path: Path) -> list[tuple]:
        md = read_model_description(str(path))
        kind = {"Real": "Float64", "Integer": "Int32"}
        return [(v.name, kind.get(v.type, v.type), v.causality, v.variability, v.unit, v.start, v.min, v.max, v.initial)
                for v in md.modelVariables if v.name != "time"]

    twin, _ = _fmi2_twin(which, tmp_path, cache_dir)
    assert read_model_description(str(twin)).fmiVersion == "2.0"
    assert table(fmus[which]) == table(twin)
    assert float(read_model_description(str(fmus[which])).defaultExperiment.stepSize) == 1.0  # Ts, the fixed communication step


def test_fmi3_export_is_deterministic(fmus, tmp_path, cache_dir):
    again = export_fmus("tts", tmp_path, fmi_version=3, cache_dir=cache_dir)  # binaries from the cache
    assert [p.read_bytes() for p in again] == [fmus["plant"].read_bytes(), fmus["ctrl"].read_bytes()]
    tokens = {read_model_description(str(fmus[k])).guid for k in ("plant", "ctrl")}
    tokens |= {_fmi2_twin(k, tmp_path / k, cache_dir)[1] for k in ("plant", "ctrl")}
    assert len(tokens) == 4  # another version is another FMU: its own instantiationToken


def _fmi3_api() -> set[str]:
    """Every function fmi3Functions.h declares (FMI3_Export fmi3XTYPE fmi3X;)."""
    return set(re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+);", (HEADERS / "fmi3Functions.h").read_text()))


@pytest.mark.parametrize("which", ["plant", "ctrl"])
def test_the_binary_exports_exactly_the_fmi3_api(fmus, which, tmp_path):
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("no nm on PATH")
    ident = fmus[which].stem
    with zipfile.ZipFile(fmus[which]) as zf:
        (tmp_path / "lib.so").write_bytes(zf.read(f"binaries/x86_64-linux/{ident}.so"))
    out = subprocess.run([nm, "-D", "--defined-only", str(tmp_path / "lib.so")], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in out.splitlines() if line.strip()}
    api = _fmi3_api()
    assert len(api) == 75 and exported == api  # nothing else (the core and the model are hidden), nothing missing


# --------------------------------------------------------------------------- stepped by FMPy
def test_two_fmi3_fmus_in_a_loop_equal_run_closed_loop(fmus, tmp_path, cache_dir, kernels):
    """TTS-A nominal, all 1200 samples: plant FMU 3 + controller FMU 3 in the runner's order, FMPy's FMU3Slave as master."""
    res = run_closed_loop(RunConfig(model="tts", controller="narma-l2", case="nominal", mode="fused"), kernels=kernels, cache_dir=cache_dir)
    man, sc = res.kernels.manifest, res.scenario
    plant, ctrl = Slave3(fmus["plant"], tmp_path, "plant"), Slave3(fmus["ctrl"], tmp_path, "ctrl")
    plant.start()
    ctrl.start()
    K = ctrl.fmu.getInt32([ctrl.vr["K"]])[0]
    ys, ms, us = _names(man, "outputs"), _names(man, "measurements"), _names(man, "inputs")
    rs = [f"r[{k}].{y}" for k in range(1, K + 1) for y in ys]
    xh, th = [f"x_hat.{s}" for s in _names(man, "states")], [f"theta_hat.{p}" for p in man.theta]
    got: dict[str, list] = {"y": [], "u": [], "x_hat": [], "theta_hat": []}
    for n in range(sc.steps):
        y, m = plant.get(ys), plant.get(ms)
        ctrl.set({**dict(zip(ms, m)), **dict(zip(rs, sc.preview(n, K)))})
        u = ctrl.get(us)
        plant.set(dict(zip(us, u)))
        for key, v in (("y", y), ("u", u), ("x_hat", ctrl.get(xh)), ("theta_hat", ctrl.get(th))):
            got[key].append(v)
        for s in (ctrl, plant):
            assert s.fmu.doStep(n * man.Ts, man.Ts) == (False, False, False, (n + 1) * man.Ts)
    for key, v in got.items():
        diff = float(np.max(np.abs(np.array(v) - res.data[key])))
        print(f"FMI 3.0 loop vs run_closed_loop, {key}: max |difference| = {diff}")
        assert diff == 0.0, key
    plant.close()
    ctrl.close()


def test_fmpy_simulate_fmu_runs_the_fmi3_plant_like_the_simulator(fmus, cache_dir):
    """FMPy's own FMI 3.0 co-simulation master, 100 s, u changing every 10 s, a tuned parameter, output every 2 s."""
    man = rkctl.load_manifest("tts")
    x0 = scenario_from_manifest(man).x0
    u = np.repeat(np.random.default_rng(3).uniform(0.2e-4, 1.0e-4, size=(10, 2)), 10, axis=0)
    sim = PlantSimulator(man, x0, params={"az13": 0.45}, cache_dir=cache_dir)
    ref = [sim.outputs()[0] + list(sim.x)]
    for n in range(100):
        sim.make_step(u[n])
        ref.append(sim.outputs()[0] + list(sim.x))
    signals = np.array([(float(n), *u[min(n, 99)]) for n in range(101)], dtype=[("time", float), ("u1", float), ("u2", float)])
    cols = ["y1", "y2", "x.h1", "x.h2", "x.h3"]
    out = simulate_fmu(str(fmus["plant"]), stop_time=100.0, output_interval=2.0, input=signals, output=cols,
                       start_values={"az13": 0.45}, fmi_type="CoSimulation", validate=True)
    assert np.array_equal(out["time"], np.arange(0.0, 101.0, 2.0))
    assert float(np.max(np.abs(np.column_stack([out[c] for c in cols]) - np.array(ref)[::2]))) == 0.0


def test_fmi3_fmus_refuse_wrong_calls_with_fmi3_names_and_stay_usable(fmus, tmp_path):
    p = Slave3(fmus["plant"], tmp_path, "p")
    p.start()
    for bad in (lambda: p.fmu.doStep(0.0, 0.5), lambda: p.set({"x0.h1": 0.2}), lambda: p.fmu.setFloat64([0], [1.0]),
                lambda: p.fmu.getFloat64([p.vr["y1"]], nValues=2), lambda: p.fmu.enterEventMode()):
        with pytest.raises(Exception):
            bad()
    assert "fmi3DoStep: communication step 0.5 s is not a whole positive multiple of the sample time Ts = 1 s" in p.log[0]
    assert "fixed parameter: set it before fmi3ExitInitializationMode" in p.log[1]
    assert "value reference 0 is the independent variable time" in p.log[2]
    assert "fmi3GetFloat64: 2 values for 1 value references" in p.log[3] and "fmi3EnterEventMode: not supported" in p.log[4]
    assert p.fmu.getFloat64([0]) == [0.0]  # time
    p.set({"u1": 5e-5, "u2": 2e-5})
    p.fmu.doStep(0.0, 3.0)  # three samples in one step
    assert p.fmu.getFloat64([0]) == [3.0]
    p.close()
    c = Slave3(fmus["ctrl"], tmp_path, "c")
    c.start()
    with pytest.raises(Exception):
        c.fmu.doStep(0.0, 2.0)
    assert "this FMU takes one sample of Ts = 1 s per step" in c.log[-1]
    assert c.fmu.getInt32([c.vr["iterations"]]) == [int(read_model_description(c.dir).modelVariables[-1].start)]
    c.close()


# --------------------------------------------------------------------------- --plant-fmu
def test_run_against_the_fmi3_plant_fmu_equals_the_builtin_run(fmus, tmp_path):
    args = ["run", "--controller", "gpc", "--case", "nominal", "--steps", "300", "--no-plots", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "builtin")]) == 0
    assert main([*args, "--out", str(tmp_path / "fmu3"), "--plant-fmu", str(fmus["plant"])]) == 0
    a, b = read_trajectory_csv(tmp_path / "builtin" / "trajectory.csv"), read_trajectory_csv(tmp_path / "fmu3" / "trajectory.csv")
    for col in a:
        if col != "t_ctrl_us":
            diff = float(np.max(np.abs(np.asarray(a[col], float) - np.asarray(b[col], float))))
            assert diff == 0.0 or (np.isnan(a[col]).all() and np.isnan(b[col]).all()), (col, diff)
    ja = json.loads((tmp_path / "builtin" / "summary.json").read_text())["J"]
    assert json.loads((tmp_path / "fmu3" / "summary.json").read_text())["J"] == ja


def test_fmu_cli_writes_fmi3_and_refuses_other_versions_in_one_line(tmp_path, capsys, cache_dir, monkeypatch):
    monkeypatch.setenv("RKCTL_CACHE_DIR", str(cache_dir))  # the binaries the module fixture built
    assert main(["fmu", "--plant", "tts", "--out", str(tmp_path / "f3"), "--fmi", "3"]) == 0
    assert "(FMI 3.0," in capsys.readouterr().out
    assert [read_model_description(str(p)).fmiVersion for p in sorted((tmp_path / "f3").glob("*.fmu"))] == ["3.0", "3.0"]
    assert main(["fmu", "--plant", "tts", "--out", str(tmp_path / "f4"), "--fmi", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["rkctl: error: argument --fmi: invalid choice: 4 (choose from 2, 3)"] and not (tmp_path / "f4").exists()


# --------------------------------------------------------------------------- an FMI 3.0 FMU rkctl did not write
@pytest.fixture(scope="module")
def feedthrough(tmp_path_factory) -> Path:
    """The Reference FMU Feedthrough (FMI 3.0 co-simulation) built from tests/data/reference_fmus: its outputs are its inputs."""
    src = REPO / "tests" / "data" / "reference_fmus"
    root = tmp_path_factory.mktemp("feedthrough")
    lib = root / "fmu" / "binaries" / "x86_64-linux" / "Feedthrough.so"
    lib.parent.mkdir(parents=True)
    subprocess.run([*_CC, "-O1", "-fPIC", "-shared", "-DFMI_VERSION=3", "-DDISABLE_PREFIX", "-I", str(src / "include"), "-I", str(HEADERS),
                    "-I", str(src / "Feedthrough"), str(src / "src" / "fmi3Functions.c"), str(src / "src" / "cosimulation.c"),
                    str(src / "Feedthrough" / "model.c"), "-o", str(lib), "-lm"], check=True, capture_output=True, timeout=120)
    fmu = root / "Feedthrough.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(src / "Feedthrough" / "FMI3.xml", "modelDescription.xml")
        zf.write(lib, "binaries/x86_64-linux/Feedthrough.so")
    return fmu


_FEED = {"inputs": {"u1": "Float64_continuous_input", "u2": "Float64_discrete_input"},
         "outputs": {"y1": "Float64_continuous_output", "y2": "Float64_discrete_output"},
         "measurements": {"m1": "Float64_continuous_output", "m2": "Float64_discrete_output", "m3": "Float64_continuous_output"}}


def test_a_reference_fmi3_fmu_is_refused_in_one_line_without_a_mapping_and_runs_with_one(feedthrough, tmp_path, capsys):
    assert validate_fmu(str(feedthrough)) == []
    with pytest.raises(ValueError) as err:
        FmuPlant(feedthrough, "tts", Ts=1.0)
    msg = str(err.value)
    assert "\n" not in msg and "input u1 [m^3/s]: no FMU variable 'u1' or 'u.u1'" in msg and "measurement m3 [m]" in msg
    bad = {**_FEED, "inputs": {"u1": "Int32_input", "u2": "Float64_discrete_input"}}
    with pytest.raises(ValueError, match="FMU variable 'Int32_input' is input Int32, expected a scalar Real"):
        FmuPlant(feedthrough, "tts", Ts=1.0, mapping=bad)
    with FmuPlant(feedthrough, "tts", Ts=1.0, mapping=_FEED) as plant:
        assert plant.read() == ([0.0, 0.0], [0.0, 0.0, 0.0])
        for u in ([6e-5, 2e-5], [1e-5, 3e-5], [5e-4, -1.0]):  # the last one beyond the pumps' bounds [0, 1e-4] m^3/s
            plant.write(u)
            held = [min(max(v, 0.0), 1e-4) for v in u]
            assert plant.read() == (held, [held[0], held[1], held[0]])
        assert plant.t == 3.0
    (tmp_path / "map.json").write_text(json.dumps(_FEED))
    code = main(["run", "--controller", "gpc", "--case", "nominal", "--steps", "20", "--no-plots", "--quiet", "--plant-fmu",
                 str(feedthrough), "--fmu-map", str(tmp_path / "map.json"), "--out", str(tmp_path / "run")])
    assert code == 0 and "own initial state" in capsys.readouterr().err  # no start-state parameters: said, and it runs
    col = read_trajectory_csv(tmp_path / "run" / "trajectory.csv")
    assert np.array_equal(col["y.y1"][1:], np.clip(col["u.u1"][:-1], 0.0, 1e-4))  # y[n+1] = u[n], the Feedthrough's law
