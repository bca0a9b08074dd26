"""The identification workflow end to end on a plant with a signed input and outputs in two units.

tests/data/peltier_tank.py (a pump into a tank [m], a Peltier heat flow in
[-60, 60] W on a block [degC]) is generated into a temporary folder, then:
excite → run open loop on the simulator with perturbed true parameters → identify
→ codegen --parameters → a closed loop on the calibrated model; and the
command-line refusals (one line, exit 2), atomic outputs, and the open loop's
stop at a state bound.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import identify_reference as ref
from rkctl.cli import main

TRUE = {"a": 1.2e-4, "eta": 0.7, "k": 2.5}


@pytest.fixture(scope="module")
def work(tmp_path_factory, cache_dir):
    """A folder with the plant file and its generated model; the library cache of the session."""
    d = tmp_path_factory.mktemp("identify")
    shutil.copy(ref.PLANT_FILE, d / "peltier_tank.py")
    mp = pytest.MonkeyPatch()
    mp.setenv("RKCTL_CACHE_DIR", str(cache_dir))
    mp.chdir(d)
    assert main(["codegen", "peltier_tank.py", "--out", "gen"]) == 0
    yield d
    mp.undo()


def _run(args, capsys):
    rc = main(args)
    out, err = capsys.readouterr()
    return rc, out, err


def test_the_whole_workflow(work, capsys):
    rc, out, _ = _run(["excite", "--plant", "gen/peltier_tank", "--kind", "prbs", "--duration", "600", "--out", "u.csv"], capsys)
    assert rc == 0 and "P 0 ± 30 W" in out  # the signed input excited around 0 in its own unit
    u = np.loadtxt(work / "u.csv", delimiter=",", skiprows=1)
    assert set(np.round(u[:, 2], 9)) == {-30.0, 30.0} and np.all((u[:, 1] >= 0) & (u[:, 1] <= 0.5))
    for seed, name in ((0, "log"), (1, "val")):
        args = ["run", "--plant", "gen/peltier_tank", "--controller", "open-loop", "--input", "u.csv", "--case", "noise",
                "--seed", str(seed), "--out", name, "--no-plots", "--quiet"]
        args += [f"--true-param={k}={v}" for k, v in TRUE.items()]
        assert _run(args, capsys)[0] == 0
    log = json.loads((work / "log" / "summary.json").read_text())
    assert log["complete"] and log["samples"] == 600
    rc, out, err = _run(["identify", "--plant", "gen/peltier_tank", "--data", "log/trajectory.csv", "--validate", "val/trajectory.csv",
                         "--estimate", "a,eta,k", "--case", "noise", "--out", "id"], capsys)
    assert rc == 0, err
    doc = json.loads((work / "id" / "identified.json").read_text())
    for name, v in TRUE.items():
        p = doc["parameters"][name]
        assert p["identifiable"] and p["interval"][0] < v < p["interval"][1], (name, p)
        assert p["interval_method"] == "profile likelihood"
    assert all(f > 90 for f in doc["validation"][0]["fit_percent"].values())
    assert 0.7 < doc["reduced_chi2"] < 1.4  # the case's declared R is the data's noise
    assert sorted(p.name for p in (work / "id").iterdir()) == ["fit.png", "identified.json", "intervals.png", "report.md", "residuals.png"]
    rc, _, err = _run(["codegen", "peltier_tank.py", "--parameters", "id/identified.json", "--out", "gen_id"], capsys)
    assert rc == 0, err
    from rkctl.model.store import load_manifest

    man = load_manifest(work / "gen_id" / "peltier_tank")
    values = {p.name: p.value for p in man.parameters}
    for name in TRUE:
        assert values[name] == doc["parameters"][name]["value"]
        assert man.parameter_sources[name]["file"] == "identified.json"
    assert man.parameter_sources["A"]["file"] == "plant file"
    assert man.settings["theta0"] == [doc["parameters"]["a"]["value"]]  # the estimator starts from the calibrated a
    args = ["run", "--plant", "gen_id/peltier_tank", "--controller", "narma-l2", "--case", "noise", "--out", "closed", "--no-plots",
            "--quiet", *[f"--true-param={k}={v}" for k, v in TRUE.items()]]
    assert _run(args, capsys)[0] == 0
    assert json.loads((work / "closed" / "summary.json").read_text())["complete"]


def test_the_calibrated_kernels_use_the_identified_values(work, capsys, cache_dir):
    """The regenerated model's RK4 step equals the reference RK4 with the identified values (not the nominal ones)."""
    import rkctl

    (work / "p.json").write_text(json.dumps({"a": 1.3e-4, "k": 3.0}))
    assert _run(["codegen", "peltier_tank.py", "--parameters", "p.json", "--out", "gen_p"], capsys)[0] == 0
    k = rkctl.load(str(work / "gen_p" / "peltier_tank"), cache_dir=cache_dir)
    x, u = np.array([0.4, 25.0]), np.array([0.2, -20.0])
    x_next, _ = k.step(x, u, [1.3e-4])
    p = {**ref.NOMINAL, "a": 1.3e-4, "k": 3.0}
    np.testing.assert_allclose(x_next, ref.step(x, u, p, k.eps), rtol=1e-12)


def test_open_loop_stops_at_a_state_bound(work, capsys):
    t = np.arange(400.0)
    full = np.column_stack([t, np.full(400, 0.5), np.zeros(400)])  # the pump flat out: the tank fills up
    np.savetxt(work / "fill.csv", full, delimiter=",", header="t,u.q,u.P", comments="")
    units = {"columns": [{"name": "t", "unit": "s"}, {"name": "u.q", "unit": "L/s"}, {"name": "u.P", "unit": "W"}]}
    (work / "fill.units.json").write_text(json.dumps(units))
    rc, _, err = _run(["run", "--plant", "gen/peltier_tank", "--controller", "open-loop", "--input", "fill.csv", "--case", "nominal",
                       "--out", "fill", "--no-plots", "--quiet"], capsys)
    s = json.loads((work / "fill" / "summary.json").read_text())
    assert rc == 3 and "reached its bound" in err and not s["complete"] and "h" in s["stopped"]
    assert 100 < s["samples"] < 400
    h = np.loadtxt(work / "fill" / "trajectory.csv", delimiter=",", skiprows=1, usecols=[17])  # x.h
    assert h.max() < 1.0  # stopped before the tank overflowed


@pytest.mark.parametrize("args,needle", [
    (["excite", "--plant", "gen/peltier_tank", "--kind", "prbs", "--duration", "100", "--amplitude", "0.3,10", "--out", "x.csv"],
     "--amplitude: q"),
    (["excite", "--plant", "gen/peltier_tank", "--kind", "prbs", "--duration", "100", "--band", "0.1:0.9", "--out", "x.csv"], "--band"),
    (["excite", "--plant", "gen/peltier_tank", "--kind", "optimal", "--duration", "100", "--out", "x.csv"], "--estimate"),
    (["excite", "--plant", "gen/peltier_tank", "--kind", "prbs", "--duration", "100", "--out", "x.txt"], "--out"),
    (["excite", "--plant", "nowhere", "--kind", "prbs", "--duration", "100", "--out", "x.csv"], "--plant"),
    (["identify", "--plant", "gen/peltier_tank", "--data", "missing.csv", "--estimate", "a", "--out", "o"], "missing.csv"),
    (["identify", "--plant", "gen/peltier_tank", "--data", "u.csv", "--estimate", "a", "--out", "o"], "measurement"),
    (["identify", "--plant", "gen/peltier_tank", "--data", "log/trajectory.csv", "--estimate", "a,area", "--out", "o"], "area"),
    (["identify", "--plant", "gen/peltier_tank", "--data", "log/trajectory.csv", "--estimate", "a", "--noise", "1,2,3", "--out", "o"],
     "--noise"),
    (["identify", "--plant", "gen/peltier_tank", "--data", "log/trajectory.csv", "--estimate", "a", "--start", "a=1", "--out", "o"],
     "--start: a"),
    (["run", "--plant", "gen/peltier_tank", "--controller", "open-loop", "--case", "nominal", "--out", "o"], "--input"),
    (["run", "--plant", "gen/peltier_tank", "--controller", "gpc", "--input", "u.csv", "--case", "nominal", "--out", "o"], "--input"),
    (["run", "--plant", "gen/peltier_tank", "--controller", "open-loop", "--input", "u.csv", "--case", "nominal",
      "--true-param", "a", "--out", "o"], "--true-param"),
    (["codegen", "peltier_tank.py", "--parameters", "u.csv", "--out", "g"], "--parameters"),
])
def test_command_line_refusals_are_one_line_with_status_2(work, capsys, args, needle):
    if not (work / "log" / "trajectory.csv").is_file():
        pytest.skip("needs the workflow test's log")
    rc, _, err = _run(args, capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("rkctl: error:") and needle in lines[0], err
    assert not (work / "o").exists() and not (work / "x.csv").exists() and not (work / "g").exists()


def test_units_are_checked_and_converted(work, capsys):
    """The same log with the level in mm (converted) identifies the same; a level in seconds is refused."""
    log = work / "log" / "trajectory.csv"
    text = log.read_text().splitlines()
    header = text[0].split(",")
    j = header.index("m.m_h")
    rows = [r.split(",") for r in text[1:]]
    for r in rows:
        r[j] = repr(float(r[j]) * 1000)
    (work / "mm.csv").write_text("\n".join([text[0], *(",".join(r) for r in rows)]) + "\n")
    units = json.loads(log.with_suffix(".units.json").read_text())
    for c in units["columns"]:
        if c["name"] == "m.m_h":
            c["unit"] = "mm"
    (work / "mm.units.json").write_text(json.dumps(units))
    from rkctl.identify.data import load_experiment
    from rkctl.codegen import load_plant

    plant = load_plant(str(work / "peltier_tank.py"))
    np.testing.assert_allclose(load_experiment(work / "mm.csv", plant).m, load_experiment(log, plant).m, rtol=1e-14)
    for c in units["columns"]:
        if c["name"] == "m.m_h":
            c["unit"] = "s"
    (work / "mm.units.json").write_text(json.dumps(units))
    rc, _, err = _run(["identify", "--plant", "gen/peltier_tank", "--data", "mm.csv", "--estimate", "a", "--out", "o"], capsys)
    assert rc == 2 and "column 'm.m_h' is in [s], the plant's m.m_h is in [m]" in err


def test_a_column_map_reads_a_foreign_csv(work):
    from rkctl.codegen import load_plant
    from rkctl.identify.data import DataError, load_experiment, read_column_map

    plant = load_plant(str(work / "peltier_tank.py"))
    rows = ["time,pump,heat,level,temp", *(f"{n},{0.3},{-10.0},{0.5 - 1e-4 * n},{20 + 0.01 * n}" for n in range(10))]
    (work / "foreign.csv").write_text("\n".join(rows) + "\n")
    cmap = {"columns": {"t": "time", "u.q": "pump", "u.P": "heat", "m.m_h": "level", "m.m_T": "temp"},
            "units": {"time": "s", "pump": "L/s", "heat": "W", "level": "m", "temp": "degC"}}
    (work / "map.json").write_text(json.dumps(cmap))
    e = load_experiment(work / "foreign.csv", plant, column_map=read_column_map(work / "map.json"))
    assert e.u[0].tolist() == [0.3, -10.0] and e.m[9, 1] == pytest.approx(20.09)
    del cmap["units"]["temp"]
    with pytest.raises(DataError, match="column 'temp' has no unit"):
        load_experiment(work / "foreign.csv", plant, column_map=cmap)


def test_outputs_are_written_whole_or_not_at_all(work, capsys, monkeypatch):
    """A failure while writing the figures leaves no identified.json and no partial file behind."""
    import rkctl.identify.plots as plots

    def broken(r, out):
        raise OSError(28, "No space left on device", str(out))

    monkeypatch.setattr(plots, "write_figures", broken)
    rc, _, err = _run(["identify", "--plant", "gen/peltier_tank", "--data", "log/trajectory.csv", "--estimate", "a",
                       "--intervals", "gauss-newton", "--out", "broken"], capsys)
    assert rc == 2 and "No space left" in err
    assert not (work / "broken" / "identified.json").exists()
    assert not [p for p in work.rglob("*") if ".part" in p.name]
