"""Any plant: a plant file anywhere -> codegen -> load -> closed loop.

The toy plants live outside the repository (tmp_path) and are generated with
the ``rkctl codegen`` command line, from another working directory, as a user
would do it. The tutorial of docs/plants.md is run block by block.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import rkctl
from rkctl.cli import main
from rkctl.control.gpc import GPCController
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.studies.plots import plot_tracking
from rkctl.studies.results import read_trajectory_csv, write_trajectory_csv
from rkctl.runner import RunConfig, run_closed_loop
from tests.conftest import REPO

EXAMPLES = REPO / "examples" / "plants"
BIN = Path(sys.executable).parent  # the venv's rkctl and python


def _env(cache_dir: Path) -> dict[str, str]:
    return {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", "RKCTL_CACHE_DIR": str(cache_dir)}


def thermal_row(tmp_path: Path, rooms: int, outputs: int) -> Path:
    """examples/plants/thermal_row.py with N_ROOMS and N_OUT set, written outside the repository."""
    text = (EXAMPLES / "thermal_row.py").read_text()
    text, n1 = re.subn(r"^N_ROOMS = \d+", f"N_ROOMS = {rooms}", text, flags=re.M)
    text, n2 = re.subn(r"^N_OUT = \d+", f"N_OUT = {outputs}", text, flags=re.M)
    assert n1 == n2 == 1
    path = tmp_path / f"rooms{rooms}_{outputs}" / "thermal_row.py"
    path.parent.mkdir(parents=True)
    path.write_text(text)
    return path


def settled_relative_errors(res, tail: float = 20.0) -> np.ndarray:
    """|mean(r - y)| / r over the last `tail` s before each reference change and the end."""
    d, t = res.data, res.data["t"]
    out = []
    for b in [*sorted(set(res.scenario.changes)), t[-1] + 1.0]:
        w = (t >= b - tail) & (t < b)
        out.append(np.abs(np.mean(d["r"][w] - d["y"][w], axis=0)) / np.mean(d["r"][w], axis=0))
    return np.array(out)


@pytest.mark.parametrize("rooms", [1, 5])
def test_any_state_dimension_from_a_file_outside_the_repo(tmp_path, cache_dir, rooms):
    plant = thermal_row(tmp_path, rooms, 1 if rooms == 1 else 2)
    work = tmp_path / "elsewhere"
    work.mkdir()
    proc = subprocess.run(
        ["rkctl", "codegen", str(plant), "--out", "gen", "--kmax", "2", "--theta", "h"],
        cwd=work, env=_env(cache_dir), capture_output=True, text=True,
    )
    assert proc.returncode == 0, proc.stderr
    model = work / "gen" / "thermal_row"
    k = rkctl.load(model, cache_dir=cache_dir)
    nu = 1 if rooms == 1 else 2
    assert (k.nx, k.nu, k.ny, k.nm, k.kmax, k.theta_names) == (rooms, nu, nu, nu, 2, ("h",))
    assert k.manifest.plant_source == "thermal_row.py"  # no absolute path leaks into the manifest
    for case, h_true in (("nominal", 0.1), ("window", 0.12)):
        res = run_closed_loop(RunConfig(model=str(model), controller="narma-l2", case=case), kernels=k, cache_dir=cache_dir)
        err = settled_relative_errors(res)
        assert err.max() <= 0.01, err  # measured < 1e-6
        u = res.data["u"]
        assert np.all(np.isfinite(u)) and u.min() >= 0.0 and u.max() <= 5.0
        assert abs(res.data["theta_hat"][-1, 0] - h_true) / h_true < 1e-3  # the estimator follows the opened window
    if rooms > 1:  # the last room is controlled but not measured: the EKF reconstructs it
        assert np.max(np.abs(res.data["x_hat"][-100:, -1] - res.data["x"][-100:, -1])) < 0.05  # [degC]


def test_more_outputs_than_inputs_gpc_least_squares_and_narma_refuses(tmp_path, cache_dir, capsys):
    plant = thermal_row(tmp_path, 5, 3)
    assert main(["codegen", str(plant), "--out", str(tmp_path / "gen"), "--kmax", "1"]) == 0
    assert "codegen: wrote" in capsys.readouterr().out
    model = tmp_path / "gen" / "thermal_row"
    k = rkctl.load(model, cache_dir=cache_dir)
    assert (k.nx, k.nu, k.ny, k.nm) == (5, 2, 3, 2)
    with pytest.raises(ValueError, match=r"NARMA-L2 needs a square G .* ny=3, nu=2\. Use GPCController"):
        NarmaL2Controller(k, u_init=[0.5, 0.5], lam=0.1)
    with pytest.raises(ValueError, match=r"NARMA-L2 needs a square G"):
        run_closed_loop(RunConfig(model=str(model), controller="narma-l2"), kernels=k, cache_dir=cache_dir)
    GPCController(k, u_init=[0.5, 0.5], lam=0.1)
    res = run_closed_loop(RunConfig(model=str(model), controller="gpc"), kernels=k, cache_dir=cache_dir)
    err = settled_relative_errors(res)
    assert err.shape == (2, 3) and err.max() <= 0.01, err  # the third output (the mean) is consistent, so LS tracks all
    assert np.allclose(res.data["y"][:, 2], res.data["y"][:, [0, 1]].mean(axis=1))
    # figures and files cope with outputs that are not measurement channels (3 outputs, 2 thermometers)
    plot_tracking(res, tmp_path / "tracking.png")
    cols = read_trajectory_csv(write_trajectory_csv(res, tmp_path / "run.csv"))
    outs, meas = [f"y.{s.name}" for s in k.outputs], [f"m.{s.name}" for s in k.measurements]
    assert set(outs) | set(meas) | {f"x.{s.name}" for s in k.states} <= set(cols) and len(meas) == 2
    np.testing.assert_array_equal(cols[outs[2]], res.data["y"][:, 2])


def test_load_by_name_from_the_generated_dir_and_plant_files_are_not_models(tmp_path, cache_dir, monkeypatch, capsys):
    monkeypatch.setenv("RKCTL_GENERATED_DIR", str(tmp_path / "models"))
    plant = thermal_row(tmp_path, 1, 1)
    assert main(["codegen", str(plant), "--kmax", "1"]) == 0  # no --out: into $RKCTL_GENERATED_DIR
    assert (tmp_path / "models" / "thermal_row" / "manifest.json").is_file()
    assert rkctl.available_models() == ["quadruple_tank", "thermal_row", "tts"]  # $RKCTL_GENERATED_DIR's and the shipped ones
    assert rkctl.load("thermal_row", cache_dir=cache_dir).nx == 1
    capsys.readouterr()
    assert main(["models"]) == 0 and capsys.readouterr().out.split() == ["quadruple_tank", "thermal_row", "tts"]
    with pytest.raises(ValueError, match=r"is a plant declaration, not a generated model; generate it first with 'rkctl codegen"):
        rkctl.load(plant)


# -- docs/plants.md ------------------------------------------------------------------------------
_BLOCK = re.compile(r"<!-- tutorial-(file: (?P<file>\S+)|run) -->\n```(?:python|sh)\n(?P<code>.*?)```", re.S)


def tutorial_blocks() -> list[tuple[str | None, str]]:
    return [(m.group("file"), m.group("code")) for m in _BLOCK.finditer((REPO / "docs" / "plants.md").read_text())]


def test_tutorial_files_are_the_example_files():
    files = [(f, code) for f, code in tutorial_blocks() if f]
    assert [f for f, _ in files] == ["examples/plants/tank.py", "examples/plants/closed_loop.py"]
    for f, code in files:
        assert code == (REPO / f).read_text(), f"docs/plants.md and {f} differ: edit both"


def test_tutorial_runs_as_written(tmp_path, cache_dir):
    """Every block of docs/plants.md in order, in an empty folder, as a new user would."""
    env = _env(cache_dir)
    outputs = []
    for f, code in tutorial_blocks():
        if f:
            (tmp_path / Path(f).name).write_text(code)
            continue
        for line in code.strip().splitlines():
            proc = subprocess.run(line, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True)
            assert proc.returncode == 0, f"{line}\n{proc.stderr}"
            outputs.append(proc.stdout)
    assert (tmp_path / "generated" / "tank" / "manifest.json").is_file()
    for name in ("tracking.png", "share.png", "trajectory.csv", "summary.json"):
        assert (tmp_path / "results" / "tank" / name).stat().st_size > 1000
    assert (tmp_path / "tank_closed_loop.png").stat().st_size > 10_000
    m = re.search(r"level (\S+) m \(reference 0.6 m\), estimated hole (\S+) m\^2", outputs[-1])
    assert m and abs(float(m.group(1)) - 0.6) < 1e-3 and abs(float(m.group(2)) - 0.9e-4) / 0.9e-4 < 0.01
    # the error message the tutorial quotes is the one a typo gives
    quoted = re.search(r"^    (rkctl: error: ode: parameter 'area'.*)$", (REPO / "docs" / "plants.md").read_text(), re.M).group(1)
    (tmp_path / "typo.py").write_text((tmp_path / "tank.py").read_text().replace("p.a * sqrt", "p.area * sqrt"))
    proc = subprocess.run(["rkctl", "codegen", "typo.py", "--out", "typo"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.strip() == quoted and not (tmp_path / "typo").exists()


def test_a_plant_file_may_import_a_helper_next_to_it(tmp_path):
    from rkctl.codegen import load_plant, validate

    (tmp_path / "tank_params.py").write_text("AREA = 0.07  # [m^2]\n")
    text = (EXAMPLES / "tank.py").read_text().replace('Parameter("A", 0.05,', 'Parameter("A", AREA,')
    (tmp_path / "tank.py").write_text("from tank_params import AREA\n" + text)
    before = list(sys.path)
    plant = load_plant(tmp_path / "tank.py")
    validate(plant)
    assert plant.nominal["A"] == 0.07 and sys.path == before
