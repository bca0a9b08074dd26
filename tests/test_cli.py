"""The rkctl command line: files written, read back, and one-line errors."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from rkctl.cli import main
from rkctl.metrics import performance_index
from rkctl.studies.results import read_trajectory_csv
from tests.conftest import REPO

COLUMNS = ["t", "r.y1", "r.y2", "y.y1", "y.y2", "m.m1", "m.m2", "m.m3", "m_true.m1", "m_true.m2", "m_true.m3", "u.u1", "u.u2",
           "ustar.u1", "ustar.u2", "du.u1", "du.u2", "x.h1", "x.h2", "x.h3", "x_hat.h1", "x_hat.h2", "x_hat.h3", "x_std.h1", "x_std.h2", "x_std.h3",
           "theta_true.az13", "theta_hat.az13", "share.u1", "share.u2", "meas_reason.m1", "meas_reason.m2", "meas_reason.m3",
           "sensor_state.m1", "sensor_state.m2", "sensor_state.m3", "sensor_bias.m1", "sensor_bias.m2", "sensor_bias.m3", "t_ctrl_us"]


@pytest.fixture(autouse=True)
def _private_cache(cache_dir, monkeypatch):
    monkeypatch.setenv("RKCTL_CACHE_DIR", str(cache_dir))


def test_run_writes_trajectory_summary_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["run", "--controller", "narma-l2", "--case", "param", "--steps", "250", "--seed", "3", "--out", str(out), "--quiet"])
    assert rc == 0
    assert "J = " in capsys.readouterr().out
    cols = read_trajectory_csv(out / "trajectory.csv")
    assert list(cols) == COLUMNS  # named after the plant's signals, every true state included
    units = {c["name"]: c["unit"] for c in json.loads((out / "trajectory.units.json").read_text())["columns"]}
    assert list(units) == COLUMNS and units["u.u1"] == "m^3/s" and units["x.h3"] == "m" and units["x_std.h3"] == "m" and units["t"] == "s"
    assert len(cols["t"]) == 250 and cols["t"][1] - cols["t"][0] == 1.0
    s = json.loads((out / "summary.json").read_text())
    for key in ("J", "J_track", "J_du", "J_theta", "share", "t_ctrl_median_us", "t_ctrl_p99_us", "t_ctrl_max_us", "settings", "sensor_faults"):
        assert key in s
    assert s["steps"] == 250 and s["seed"] == 3 and s["case"] == "param" and s["controller"] == "narma-l2"
    # J recomputed from the CSV equals the summary's
    r = np.column_stack([cols["r.y1"], cols["r.y2"]])
    y = np.column_stack([cols["y.y1"], cols["y.y2"]])
    u = np.column_stack([cols["u.u1"], cols["u.u2"]])
    J = performance_index(r, y, u, [1e-4, 1e-4], cols["theta_true.az13"][:, None], cols["theta_hat.az13"][:, None])
    assert J["J"] == pytest.approx(s["J"], rel=1e-12)
    assert np.ptp(cols["theta_true.az13"]) > 0.1  # the param case varied az13
    assert (out / "tracking.png").stat().st_size > 10_000 and (out / "share.png").is_file()


def test_run_fused_mode_equals_object_mode(tmp_path):
    outs = {}
    for mode in ("object", "fused"):
        out = tmp_path / mode
        assert main(["run", "--controller", "narma-l2", "--case", "noise", "--steps", "200", "--mode", mode, "--out", str(out), "--no-plots", "--quiet"]) == 0
        outs[mode] = read_trajectory_csv(out / "trajectory.csv")
    for col in ("u.u1", "u.u2", "x_hat.h1", "x_hat.h2", "x_hat.h3", "theta_hat.az13", "ustar.u1", "du.u2"):
        np.testing.assert_array_equal(outs["object"][col], outs["fused"][col])


def test_run_with_reference_file(tmp_path):
    ref = tmp_path / "ref.csv"
    ref.write_text("t,r1,r2\n0,0.29,0.14\n50,0.31,0.15\n")
    out = tmp_path / "run"
    assert main(["run", "--controller", "gpc", "--case", "nominal", "--reference", str(ref), "--steps", "150", "--out", str(out), "--no-plots", "--quiet"]) == 0
    cols = read_trajectory_csv(out / "trajectory.csv")
    assert np.all(cols["r.y1"][:50] == 0.29) and np.all(cols["r.y1"][50:] == 0.31)
    assert abs(cols["y.y1"][-1] - 0.31) < 2e-3 and abs(cols["y.y2"][-1] - 0.15) < 2e-3


@pytest.mark.parametrize(
    "argv,message",
    [
        (["run", "--controller", "narma-l2", "--case", "windy"], "case: unknown case 'windy'"),
        (["run", "--controller", "pid", "--case", "nominal"], "invalid choice"),
        (["run", "--controller", "gpc", "--case", "nominal", "--horizon", "9"], "horizon: prediction horizon must be an integer in 1..5"),
        (["run", "--controller", "gpc", "--case", "nominal", "--steps", "-3"], "expected an integer >= 1"),
        (["run", "--controller", "gpc", "--case", "nominal", "--reference", "missing.csv"], "does not exist"),
        (["run", "--controller", "gpc", "--case", "nominal", "--model", "nope"], "model: unknown model 'nope'"),
        (["reproduce", "--seed", "x"], "expected an integer"),
        ([], "a command is required"),
    ],
)
def test_bad_arguments_one_line_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rkctl: error: ") and message in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    "content,message",
    [
        ("t,r1,r2\n0,0.29,abc\n", "row 2, column r2: 'abc' is not a number"),
        ("t,r1,r2\n0,0.29,nan\n", "row 2, column r2: 'nan' is not finite"),
        ("t,r1,r2\n0,0.29,0.0\n", "must be > 0"),
        ("t,r1,r2\n0,0.29,-0.1\n", "must be > 0"),
        ("t,r1\n0,0.29\n", "needs columns t, r1, r2"),
        ("t,r1,r2\n5,0.29,0.14\n", "row 2, column t: the first row must be at t = 0 s"),
        ("t,r1,r2\n0,0.29,0.14\n0,0.3,0.14\n", "strictly increasing"),
    ],
)
def test_malformed_reference_file(tmp_path, content, message, capsys):
    ref = tmp_path / "ref.csv"
    ref.write_text(content)
    assert main(["run", "--controller", "gpc", "--case", "nominal", "--reference", str(ref), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_reproduce_writes_tables_and_figures(tmp_path):
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out), "--steps", "120", "--family-seeds", "3", "--quiet"]) == 0
    tables = (out / "tables.md").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == {f"{c}_{k}" for c in ("narma-l2", "gpc") for k in ("nominal", "noise", "param")}
    for key, s in summary.items():
        assert f"{s['J']:.4f}" in tables, key  # the table shows the measured numbers
    for n in range(4, 15):
        assert list(out.glob(f"fig{n:02d}_*.png")), n
    assert "216.9048" in tables  # the paper's Table 2 beside ours
    assert "## Table 2 over 3 noise seeds" in tables and "(deterministic)" in tables  # Table 2 as a distribution
    assert set(json.loads((out / "family.json").read_text())) == set(summary)
    assert "[index.md](index.md)" in tables  # every figure, with its caption
    index = (out / "index.md").read_text()
    pngs = sorted(p.name for p in out.glob("*.png"))
    # Figs. 4-14 and the noise case's bands over the seeds, one per controller
    assert len(pngs) == 16 and {"narma-l2_noise_bands.png", "gpc_noise_bands.png"} <= set(pngs)
    assert re.findall(r"^## (\S+\.png)$", index, re.M) == pngs
    assert all(f"]({name})" in index for name in pngs)


def test_module_entry_point_and_console_script():
    proc = subprocess.run([sys.executable, "-m", "rkctl", "models"], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0 and "tts" in proc.stdout.split()
    proc = subprocess.run([sys.executable, "-m", "rkctl", "run", "--case", "nominal"], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2 and proc.stderr.startswith("rkctl: error:") and proc.stderr.count("\n") == 1
