"""A plant of another kind end to end: examples/plants/cstr.py.

Outputs in two units (mol/L and degC), inputs of very different size, one
bounded above by 0 (a cooling duty in [-8500, 0] W), a state that is not
measured, kmax and the horizon declared in the plant file.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import rkctl
from rkctl.cli import main
from rkctl.codegen import generate, load_plant
from rkctl.metrics import index_scales, performance_index
from rkctl.runner import RunConfig, run_closed_loop
from tests.conftest import REPO

PLANT_FILE = REPO / "examples" / "plants" / "cstr.py"


@pytest.fixture(scope="module")
def cstr(tmp_path_factory, cache_dir):
    out = generate(load_plant(str(PLANT_FILE)), tmp_path_factory.mktemp("gen"))
    return rkctl.load(out, cache_dir=cache_dir)


def test_kmax_and_defaults_come_from_the_plant_file(cstr):
    assert cstr.kmax == 10  # Plant(kmax=10), no --kmax
    assert cstr.manifest.controller.horizon == 8
    assert [s.unit for s in cstr.outputs] == ["mol/L", "degC"] and cstr.u_hi[1] == 0.0


@pytest.mark.parametrize("controller", ["narma-l2", "gpc"])
def test_both_controllers_settle_within_the_declared_bands(cstr, controller, cache_dir):
    res = run_closed_loop(RunConfig(model=str(cstr.manifest.directory), controller=controller, case="nominal"), kernels=cstr, cache_dir=cache_dir)
    s = res.summary
    assert math.isfinite(s["J"]) and s["index"] == "scaled"
    for name, m in s["outputs"].items():
        assert m["steps"] == 2, name
        assert m["settling_time_s"] is not None and m["settling_time_s"] <= 400, (name, m)  # within its band (0.005 mol/L, 0.25 degC)
        assert m["worst_error_after_settle"] <= m["band"], (name, m)
    assert s["outputs"]["CA_out"]["unit"] == "mol/L" and s["outputs"]["T_out"]["unit"] == "degC"
    assert s["worst_error_after_settle"] is None  # no single number over a concentration and a temperature
    u = res.data["u"]
    assert np.all(u[:, 1] <= 0.0) and np.all(u[:, 1] >= -8500.0) and np.all((u[:, 0] >= 0.05) & (u[:, 0] <= 0.5))
    # the set-point step of one output leaves the other within its band once settled (the weights balance the units)
    assert s["outputs"]["CA_out"]["worst_error_after_settle"] < 0.005


def test_fused_equals_object_on_the_third_plant(cstr, cache_dir):
    cfg = dict(model=str(cstr.manifest.directory), controller="narma-l2", case="noise", steps=200)
    a = run_closed_loop(RunConfig(**cfg), kernels=cstr, cache_dir=cache_dir)
    b = run_closed_loop(RunConfig(**cfg, mode="fused"), kernels=cstr, cache_dir=cache_dir)
    for key in ("u", "x_hat", "theta_hat"):
        assert np.array_equal(a.data[key], b.data[key]), key


def test_eq45_refuses_an_input_bounded_above_by_zero(cstr):
    """eq. (45) divides input moves by u_max = 0 here: a clear error, never a NaN (it printed J = nan before)."""
    with pytest.raises(ValueError, match=r"J: eq. \(45\) divides input moves by u_max; Qc has u_max = 0.0 \[W\]"):
        index_scales("eq45", cstr.outputs, cstr.inputs, cstr.theta_info)
    scales = index_scales("scaled", cstr.outputs, cstr.inputs, cstr.theta_info)
    assert scales.u == (0.45, 8500.0) and scales.y == (1.0, 50.0)
    r = np.array([[0.0, 40.0]] * 4)  # r = 0 is fine for the scaled index
    J = performance_index(r, r + 0.01, np.zeros((4, 2)), scales, np.full((4, 1), 500.0), np.full((4, 1), 500.0))
    assert J["J"] == pytest.approx(2 * ((0.01 / 1.0) ** 2 + (0.01 / 50.0) ** 2))
    with pytest.raises(ValueError, match="J: the index is not finite"):
        performance_index(r, r + np.nan, np.zeros((4, 2)), scales, np.full((4, 1), 500.0), np.full((4, 1), 500.0))


def test_cli_run_and_pi_nmpc_without_the_plant_file(cstr, tmp_path, monkeypatch):
    """The baselines read the generated folder's serialised model: no plant file needed."""
    import rkctl.codegen

    out = tmp_path / "run"
    assert main(["run", "--model", str(cstr.manifest.directory), "--controller", "gpc", "--case", "nominal", "--steps", "120",
                 "--out", str(out), "--no-plots", "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["J"] is not None and math.isfinite(s["J"])
    monkeypatch.setattr(rkctl.codegen, "load_plant", lambda *a, **k: (_ for _ in ()).throw(AssertionError("plant file read")))
    for controller in ("pi", "nmpc"):
        res = run_closed_loop(RunConfig(model=str(cstr.manifest.directory), controller=controller, case="nominal", steps=60), kernels=cstr)
        assert math.isfinite(res.summary["J"]), controller


def test_a_declared_display_unit_reaches_the_figures(cstr, cache_dir, monkeypatch, tmp_path):
    """Signal("F", "L/s", ..., display=("L/min", 60.0)): the manifest carries it and the tracking figure draws F in L/min."""
    from rkctl.studies import plots

    (feed, duty) = cstr.inputs
    assert feed.display == ("L/min", 60.0) and duty.display is None
    shown = {}
    monkeypatch.setattr(plots, "save_figure", lambda fig, path, **kw: shown.setdefault("fig", fig))
    res = run_closed_loop(RunConfig(model=str(cstr.manifest.directory), controller="gpc", case="nominal", steps=30, mode="fused"),
                          kernels=cstr, cache_dir=cache_dir)
    plots.plot_tracking(res, tmp_path / "t.png")
    axes = {ax.get_ylabel(): ax for ax in shown["fig"].axes if ax.get_visible()}
    assert {"F [L/min]", "Qc [kW]", "CA_out [mol/L]", "T_out [degC]"} <= set(axes)  # declared; chosen by the unit table
    np.testing.assert_allclose(axes["F [L/min]"].get_lines()[0].get_ydata(), 60.0 * res.data["u"][:, 0])
