"""rkctl plot: a run's, a study's and a sweep's figures drawn again from their files; index.md; display units on the axes."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from rkctl.cli import main
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.studies import plots
from rkctl.studies.axes import display_scale
from rkctl.studies.figure_index import caption
from rkctl.studies.reproduce import figure_names, times_name
from rkctl.studies.results import write_summary_json, write_trajectory_csv


@pytest.fixture(autouse=True)
def _private_cache(cache_dir, monkeypatch):
    monkeypatch.setenv("RKCTL_CACHE_DIR", str(cache_dir))


def _pngs(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.glob("*.png")}


def _index(folder: Path) -> dict[str, str]:
    """figure -> caption, from index.md (a '## name' heading, the caption, the image)."""
    text = (folder / "index.md").read_text()
    found = re.findall(r"^## (\S+\.png)\n\n(.+)\.\n\n!\[(.+)\]\((\S+)\)$", text, re.M)
    assert all(name == link and cap == alt for name, cap, alt, link in found)
    return {name: cap for name, cap, _, _ in found}


def test_a_run_redrawn_from_its_files_is_the_same_figure(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "--controller", "narma-l2", "--case", "param", "--steps", "200", "--mode", "fused", "--out", str(run),
                 "--quiet"]) == 0
    again = tmp_path / "again"
    assert main(["plot", str(run), "--out", str(again)]) == 0
    assert "2 figures" in capsys.readouterr().out
    assert _pngs(again) == _pngs(run) and set(_pngs(run)) == {"tracking.png", "share.png"}  # byte for byte
    assert _index(again) == {"share.png": caption("share.png"), "tracking.png": caption("tracking.png")}
    assert main(["plot", str(run)]) == 0 and (run / "index.md").is_file()  # in place


@pytest.fixture(scope="module")
def study(tmp_path_factory, kernels):
    """A study folder as rkctl reproduce writes it, for two runs of RK-NARMA-L2 (80 samples)."""
    out = tmp_path_factory.mktemp("study")
    runs = []
    for case in ("nominal", "noise"):
        res = run_closed_loop(RunConfig(controller="narma-l2", case=case, steps=80, mode="fused"), kernels=kernels)
        write_trajectory_csv(res, out / f"narma-l2_{case}.csv")
        write_summary_json(res.summary, out / f"narma-l2_{case}.json")
        tracking, share = figure_names("narma-l2", case, True)
        plots.plot_tracking(res, out / tracking)
        plots.plot_share(res, out / share)
        runs.append(res)
    plots.plot_times(runs, out / times_name("narma-l2", True))
    return out


def test_a_study_redrawn_from_its_files_is_the_same_figures_with_an_index(study, tmp_path):
    assert main(["plot", str(study), "--out", str(tmp_path)]) == 0
    assert _pngs(tmp_path) == _pngs(study)
    assert set(_pngs(study)) == {"fig04_narma-l2_nominal.png", "fig05_narma-l2_nominal_share.png", "fig06_narma-l2_noise.png",
                                 "fig07_narma-l2_noise_share.png", "fig10_narma-l2_times.png"}
    index = _index(tmp_path)
    assert set(index) == set(_pngs(study))
    assert index["fig06_narma-l2_noise.png"].startswith("Fig. 6 (the paper's numbering): RK-NARMA-L2, noise case, outputs")
    assert index["fig10_narma-l2_times.png"].startswith("Fig. 10 (the paper's numbering): RK-NARMA-L2, computation time")


def test_a_sweep_redrawn_from_its_table(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    assert main(["sweep", "--steps", "60", "--lam-scale", "0.5,1", "--horizon", "1,2", "--workers", "0", "--out", str(sweep),
                 "--quiet"]) == 0
    again = tmp_path / "again"
    assert main(["plot", str(sweep), "--out", str(again)]) == 0
    assert set(_pngs(again)) == set(_pngs(sweep)) == {"j_distribution.png", "tuning_landscape.png"}
    assert _pngs(again) == _pngs(sweep)
    assert _index(again)["tuning_landscape.png"].startswith("Sweep: median J over the move penalty")


def test_every_figure_of_rkctl_reproduce_has_a_caption_and_the_tables_link_the_index():
    """The names rkctl reproduce and rkctl compare give their figures (reproduce.figure_names) all have captions."""
    names = [n for ctrl in ("narma-l2", "gpc", "pi") for case in ("nominal", "noise", "param", "my_case")
             for paper in (True, False) for n in figure_names(ctrl, case, paper)]
    names += [times_name(c, p) for c in ("narma-l2", "gpc", "nmpc") for p in (True, False)] + ["compare_noise.png"]
    for name in names:
        assert caption(name) != Path(name).stem, name  # a sentence, not the file name
    assert caption("gpc_my_case_share.png").startswith("RK-GPC, my_case case: control task share")
    assert caption("something.png") == "something"


@pytest.mark.parametrize("unit,values,factor,label", [
    ("m^3/s", [2.5e-5, 1e-4], 1e6, "ml/s"),  # the pump flows: 25 .. 100 ml/s
    ("m^3/s", [0.0, 3e-2], 1e3, "l/s"),
    ("m", [0.14, 0.35], 1.0, "m"),  # tank levels as they are
    ("W", [-8500.0, 0.0], 1e-3, "kW"),  # the CSTR's cooling duty
    ("mol/L", [0.0, 2e-4], 1e6, "1e-06 mol/L"),  # no display unit brings it to 1 .. 1000: engineering notation
    ("K", [3e4, 5e4], 1e-3, "1e03 K"),
    ("-", [0.0, 0.0], 1.0, "-"),
])
def test_display_units(unit, values, factor, label):
    f, name = display_scale(unit, values)
    assert (f, name) == (pytest.approx(factor), label)
    big = max(abs(v) for v in values) * f
    assert big == 0 or 0.1 <= big < 1000


def test_tracking_axes_are_in_display_units(kernels, monkeypatch, tmp_path):
    shown = {}
    monkeypatch.setattr(plots, "save_figure", lambda fig, path, **kw: shown.setdefault("fig", fig))
    res = run_closed_loop(RunConfig(controller="gpc", case="param", steps=150, mode="fused"), kernels=kernels)
    plots.plot_tracking(res, tmp_path / "t.png")
    axes = [ax for ax in shown["fig"].axes if ax.get_visible()]
    labels = [ax.get_ylabel() for ax in axes]
    assert labels == ["y1 [m]", "y2 [m]", "u1 [ml/s]", "u2 [ml/s]", "δu1 [ml/s]", "δu2 [ml/s]", "az13 [-]"]  # row by row
    u1 = axes[2].get_lines()[0].get_ydata()
    np.testing.assert_allclose(u1, 1e6 * res.data["u"][:, 0])  # drawn in ml/s, stored in m^3/s
    assert all(ax.yaxis.get_offset_text().get_text() == "" for ax in axes)  # no "1e-5" offset above an axis


def test_bad_folders_one_line_exit_2(tmp_path, capsys):
    assert main(["plot", str(tmp_path / "nope")]) == 2
    assert capsys.readouterr().err.strip() == f"rkctl: error: RUN_DIR: '{tmp_path / 'nope'}' is not a folder"
    assert main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds no run" in err


def test_show_without_a_display_says_so(tmp_path, capsys, monkeypatch):
    import matplotlib

    from rkctl.cli import plot as plot_cmd
    from rkctl.studies import replot

    monkeypatch.setattr(matplotlib, "get_backend", lambda: "agg")
    assert plot_cmd.show([tmp_path / "f.png"]) is False  # no window without an interactive back end, and no error
    monkeypatch.setattr(replot, "replot", lambda folder, out=None: [])
    assert main(["plot", str(tmp_path), "--show"]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--show: no display" in err
