"""rkctl fmu and rkctl run --plant-fmu: the exported plant FMU as the true plant of a run."""

from __future__ import annotations

import gc
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fmpy")

from rkctl.cli import main  # noqa: E402
from rkctl.fmi import FmuPlant  # noqa: E402
from rkctl.model.store import load_manifest  # noqa: E402
from rkctl.runner import RunConfig, run_closed_loop  # noqa: E402
from rkctl.studies.results import read_trajectory_csv  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def _collect_fmpy_garbage():
    """FMPy builds ctypes array types per call, freed only by the cyclic collector: leave none for the soak's leak count."""
    yield
    gc.collect()


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fmus")
    assert main(["fmu", "--plant", "tts", "--out", str(out)]) == 0
    assert {p.name for p in out.glob("*.fmu")} == {"tts_plant.fmu", "tts_narma_l2.fmu"}
    return out


def test_run_against_the_plant_fmu_equals_the_builtin_run(fmus, tmp_path):
    args = ["run", "--controller", "narma-l2", "--case", "nominal", "--steps", "300", "--no-plots", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "builtin")]) == 0
    assert main([*args, "--out", str(tmp_path / "fmu"), "--plant-fmu", str(fmus / "tts_plant.fmu")]) == 0
    a, b = read_trajectory_csv(tmp_path / "builtin" / "trajectory.csv"), read_trajectory_csv(tmp_path / "fmu" / "trajectory.csv")
    for col in a:
        if col == "t_ctrl_us":
            continue
        assert np.allclose(a[col], b[col], rtol=0, atol=1e-9), col
    ja = json.loads((tmp_path / "builtin" / "summary.json").read_text())["J"]
    jb = json.loads((tmp_path / "fmu" / "summary.json").read_text())["J"]
    assert abs(ja - jb) <= 1e-9 * ja


def test_theta_follows_a_changed_fmu_parameter(fmus):
    man = load_manifest("tts")
    fmu = FmuPlant(fmus / "tts_plant.fmu", man, Ts=man.Ts, params={"az13": 0.65})
    try:
        res = run_closed_loop(RunConfig(controller="gpc", case="nominal", steps=600), plant=fmu)
    finally:
        fmu.close()
    th = res.data["theta_hat"][:, 0]
    assert np.all(res.data["theta_true"][:, 0] == 0.65)
    assert abs(th[0] - 0.52) < 1e-12 and abs(th[-100:].mean() - 0.65) < 0.01  # from the plant file's 0.52 to the FMU's 0.65


def test_bad_fmus_are_one_line_exit_2(fmus, tmp_path, capsys):
    corrupt = tmp_path / "corrupt.fmu"
    corrupt.write_bytes((fmus / "tts_plant.fmu").read_bytes()[:2000])
    other = tmp_path / "other.fmu"  # an FMU with another plant's variables: the controller FMU
    other.write_bytes((fmus / "tts_narma_l2.fmu").read_bytes())
    wrong = tmp_path / "fmi4.fmu"
    with zipfile.ZipFile(fmus / "tts_plant.fmu") as src, zipfile.ZipFile(wrong, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'fmiVersion="2.0"', b'fmiVersion="4.0"')  # no such FMI version
            dst.writestr(item, data)
    for fmu, words in ((corrupt, "ZIP"), (other, "output y1 [m]: no FMU variable"), (wrong, "fmiVersion '4.0'")):
        capsys.readouterr()
        code = main(["run", "--controller", "gpc", "--case", "nominal", "--steps", "5", "--out", str(tmp_path / "o"), "--plant-fmu", str(fmu)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and err[0].startswith("rkctl: error:"), err
        assert words in err[0], err[0]
    assert main(["run", "--controller", "gpc", "--case", "nominal", "--fmu-map", "m.json"]) == 2
    capsys.readouterr()
    assert main(["fmu", "--plant", "tts", "--out", str(tmp_path / "f4"), "--fmi", "4"]) == 2  # FMI 2.0 and 3.0 only
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0] == "rkctl: error: argument --fmi: invalid choice: 4 (choose from 2, 3)", err
    assert not (tmp_path / "f4").exists()


def test_declared_capabilities_match_what_the_fmus_take(fmus, tmp_path):
    """Neither FMU takes any step size (the plant refuses 0.5 s: test_fmi.py), and both say so; FMPy's own defaults (its output
    interval from the DefaultExperiment, doubled past 1000 intervals) run both."""
    import subprocess
    import sys
    import xml.etree.ElementTree as ET

    for name in ("tts_plant", "tts_narma_l2"):
        with zipfile.ZipFile(fmus / f"{name}.fmu") as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
        assert root.find("CoSimulation").get("canHandleVariableCommunicationStepSize") == "false"
        exp = root.find("DefaultExperiment")
        assert float(exp.get("stepSize")) == 1.0 and float(exp.get("stopTime")) / float(exp.get("stepSize")) <= 1000
        run = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(fmus / f"{name}.fmu")], capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, (name, run.stderr[-500:])
