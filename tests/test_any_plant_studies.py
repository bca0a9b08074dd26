"""Studies, summaries and defaults on a plant unlike the three-tank: tests/data/belt_drive.py.

Ts = 0.01 s, signed inputs (F in N, T in N*m), outputs in m and rad, set points 2 s apart, an
integrating and lightly damped plant. Every window and band comes from its scenario; every error
is reported in its output's unit; the sweep and tune summaries lead with what failed; the PI baseline
refuses a plant it does not apply to; each run gets its own folder and says what it came from.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import rkctl
from rkctl.baselines.pi import FIT_LIMIT, fit_fopdt, linear_closed_loop, simc_tuning
from rkctl.cli import main
from rkctl.codegen import generate, load_plant
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.settings import Settings
from rkctl.sim.scenario import scenario_from_manifest
from rkctl.studies.fault_report import fault_table, run_fault_benchmark
from rkctl.studies.sweep_summary import failure_counts, failure_lines, worst_run
from rkctl.studies.sweep_table import read_csv
from rkctl.studies.tune import Candidate, edge_notes, suggestion
from tests.conftest import REPO

PLANT_FILE = REPO / "tests" / "data" / "belt_drive.py"


@pytest.fixture(scope="module")
def belt(tmp_path_factory, cache_dir):
    out = generate(load_plant(str(PLANT_FILE)), tmp_path_factory.mktemp("belt"))
    return rkctl.load(out, cache_dir=cache_dir)


@pytest.fixture(scope="module")
def belt_run(belt, cache_dir):
    cfg = RunConfig(model=str(belt.manifest.directory), controller="narma-l2", case="nominal")
    return run_closed_loop(cfg, kernels=belt, cache_dir=cache_dir)


# --------------------------------------------------------------------------- windows from the scenario
def test_windows_follow_the_scenario_not_the_three_tank(belt, kernels):
    sc = scenario_from_manifest(belt.manifest)
    assert sc.settle_s is None and sc.settle_window_s == pytest.approx(1.0)  # half of the 2 s between set points
    assert sc.steady_window_s == pytest.approx(1.0 / 3.0)
    assert sc.bands == {"y_x": 1e-3, "y_phi": 0.02} and sc.recovery_band("y_phi") == 0.02  # recovery defaults to the bands
    tts = scenario_from_manifest(kernels.manifest)
    assert (tts.settle_window_s, tts.steady_window_s) == (60.0, 20.0)  # declared: the paper's numbers do not move
    assert tts.recovery_band("y1") == 5e-3 and tts.bands["y1"] == pytest.approx(6e-3)


def test_steady_state_error_is_measured_after_settling_in_each_unit(belt_run):
    """Both outputs settle (Ts = 0.01 s, 0.2-0.3 s), and the steady-state error is the mean over the last third of
    each settled interval, recomputed here by hand from the trajectory (not over a fixed 20 s, which would average
    whole transients: set points are 2 s apart)."""
    s, d = belt_run.summary, belt_run.data
    assert s["settle_window_s"] == pytest.approx(1.0) and s["steady_window_s"] == pytest.approx(1 / 3)
    t, r, y = d["t"], d["r"], d["y"]
    lead = s["preview_lead_s"]
    for q, (name, m) in enumerate(s["outputs"].items()):
        assert m["unit"] == ("m" if name == "y_x" else "rad")
        assert m["settling_time_s"] is not None and m["settling_time_s"] <= 0.5, (name, m)
        assert m["worst_error_after_settle"] <= m["band"], (name, m)
        worst_ss = 0.0
        changes = [i + 1 for i in np.flatnonzero(np.any(np.diff(r, axis=0) != 0, axis=1))]
        for a, b in zip(changes, changes[1:] + [len(t)]):
            if r[a, q] == r[a - 1, q]:
                continue
            end = (t[b] if b < len(t) else t[-1] + 0.01) - lead
            win = (t >= max(end - 1 / 3, t[a] + 1.0)) & (t < end)
            worst_ss = max(worst_ss, abs(float(np.mean(r[win, q] - y[win, q]))))
        assert m["steady_state_error"] == pytest.approx(worst_ss, rel=1e-12, abs=1e-15), name
        assert m["steady_state_error"] < 0.05 * m["band"]  # settled: a small fraction of the band, not a transient


# --------------------------------------------------------------------------- the fault study
def test_fault_study_runs_on_the_belt_drive_in_its_units(belt, cache_dir):
    runs = run_fault_benchmark(str(belt.manifest.directory), controllers=("narma-l2",), faults=["bias_phi"], kernels=belt, cache_dir=cache_dir)
    base = next(fr for fr in runs if fr.fault is None)
    assert base.response["never_left"]  # fault-free: every checked sample within 1 mm and 0.02 rad
    faulty = [fr for fr in runs if fr.fault is not None]
    assert len(faulty) == 2  # with the sensor FDI and without
    for fr in faulty:  # per output, in its own unit
        ex, ephi = fr.response["max_error_by_output"]
        assert fr.response["max_error"] == max(ex, ephi) and math.isfinite(ex)
        if fr.fdi:  # the offset isolated and removed: both outputs stay within their bands
            assert fr.response["never_left"] and ephi <= 0.02 and ex <= 1e-3
        else:  # tracking the 0.2 rad offset on the encoder: the true angle ends 0.2 rad off, outside 0.02 rad
            assert ephi > 0.1 and fr.response["recovery_s"] is None
    table = fault_table(runs)
    assert "back within y_x 1 mm, y_phi 0.02 rad" in table and "| max error |" in table  # no single unit over m and rad
    assert " mm, y_phi " in table.split("\n")[2] and "[mm]" not in table


# --------------------------------------------------------------------------- compare and the PI baseline
def test_compare_on_the_belt_drive_refuses_the_pi_and_reports_each_unit(belt, tmp_path, cache_dir):
    out = tmp_path / "cmp"
    from rkctl.studies.compare import compare

    results = compare(str(belt.manifest.directory), out, kernels=belt)
    assert ("pi", "nominal") not in results and ("narma-l2", "nominal") in results
    text = (out / "tables.md").read_text()
    assert "scaled index J" in text and "eq. 45" not in text.split("## Parts")[0]
    assert "(SIMC, decentralised): **refused**: " in text and "not stable" in text  # an integrating plant: no first-order model
    assert "y_x " in text and " rad" in text and " mm" in text  # per-output errors in their units


def test_pi_refuses_a_lightly_damped_loop_and_accepts_the_three_tank(kernels):
    """A stable second-order loop with damping 0.1 misses its FOPDT model by far more than FIT_LIMIT; the TTS
    loops fit within it (measured 8-9 %), so Table 2's PI row is unchanged."""
    Ts, wn, zeta = 0.01, 10.0, 0.1
    Ac = np.array([[0.0, 1.0], [-wn**2, -2 * zeta * wn]])
    A = np.eye(2) + Ts * Ac  # Euler is enough: a stable, oscillating sampled loop (spectral radius < 1)
    assert max(abs(np.linalg.eigvals(A))) < 1
    B, C, D = np.array([[0.0], [Ts * wn**2]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    with pytest.raises(ValueError, match=r"not a first-order process .* overshoot [0-9]+ %"):
        fit_fopdt(A, B, C, D, 0, 0, Ts)
    sc = scenario_from_manifest(kernels.manifest)
    st = Settings.resolve(kernels.manifest)
    g = simc_tuning(kernels, sc.x0, sc.u_init, st.theta0, tau_c=st.pi_tau_c)
    assert max(m.fit_error for m in g.models) < FIT_LIMIT and g.closed_loop_radius < 1
    assert "SIMC from FOPDT fits" in g.describe()


def test_linear_closed_loop_radius_against_the_characteristic_polynomial():
    """SISO x+ = a x + b u, y = x, u = Kc e + I, I+ = I + ki e: the closed loop's poles are the roots of
    z^2 - (1 + a - b Kc) z + (a - b Kc + b ki), written out by hand."""
    for a, b, Kc, ki in [(0.9, 0.1, 2.0, 0.3), (0.99, 0.01, 10.0, 0.5), (0.5, 1.0, 1.5, 1.2)]:
        rho, over = linear_closed_loop(np.array([[a]]), np.array([[b]]), np.array([[1.0]]), np.zeros((1, 1)), [Kc], [ki])
        roots = np.roots([1.0, -(1 + a - b * Kc), a - b * Kc + b * ki])
        assert rho == pytest.approx(max(abs(roots)), rel=1e-12)
        if rho < 1:  # the overshoot of a unit step, simulated here in plain arithmetic
            x = i = 0.0
            peak = 0.0
            for _ in range(5000):
                e = 1.0 - x
                u = Kc * e + i
                x, i = a * x + b * u, i + ki * e
                peak = max(peak, x - 1.0)
            assert over == pytest.approx(peak, abs=1e-9)
        else:
            assert over == math.inf


# --------------------------------------------------------------------------- sweep and tune summaries
def _row(ctrl, seed, J, stable=True, settled=True, fallback=0, rel=0.01):
    return {"controller": ctrl, "case": "noise", "seed": seed, "fault": "none", "J": J, "stable": stable, "settled": settled,
            "fallback_samples": fallback, "max_error_rel": rel}


def test_sweep_summary_leads_with_the_failures():
    rows = [_row("gpc", 0, 1.0), _row("gpc", 1, 2.5, settled=False, rel=1.59), _row("gpc", 2, 1.2),
            _row("gpc", 3, None, stable=False, settled=False, fallback=4, rel=None), _row("narma-l2", 0, 1.1)]
    assert failure_counts(rows[:4]) == {"runs": 4, "unstable": 1, "unsettled": 2, "fallback": 1}
    assert worst_run(rows[:4])["seed"] == 3  # an unstable run before any stable one, even with a smaller J
    assert worst_run(rows[:3])["seed"] == 1
    lines = failure_lines(rows)
    assert lines[0] == ("gpc / noise: 1 unstable, 2 unsettled, 1 with fallback samples of 4 runs; worst: seed 3, J not finite")
    assert lines[1].startswith("narma-l2 / noise: 0 unstable, 0 unsettled, 0 with fallback samples of 1 runs; worst: J 1.1")


def test_cli_sweep_on_the_belt_drive_prints_its_unsettled_runs_first(belt, tmp_path, capsys):
    out = tmp_path / "sweep"
    rc = main(["sweep", "--plant", str(belt.manifest.directory), "--controller", "narma-l2", "--case", "nominal", "--lam-scale", "1,100",
               "--workers", "0", "--out", str(out), "--quiet", "--no-plots"])
    assert rc == 0
    printed = capsys.readouterr().out.splitlines()
    rows = read_csv(out / "results.csv")
    unsettled = sum(r["settled"] != "True" for r in rows)
    assert unsettled >= 1  # lambda x 100 on this plant never settles (measured)
    first = next(i for i, line in enumerate(printed) if "unsettled" in line)
    assert f"{unsettled} unsettled" in printed[first] and first < next(i for i, line in enumerate(printed) if "median J" in line)
    assert json.loads((out / "sweep.json").read_text())["failures"][0] == printed[first].strip()


def _cand(K, ls, J, good=True, track=None):
    return Candidate(K, 1, ls, None, J, good, good, 1, track if track is not None else J, 0.01, 1.0 if good else None, 1.0)


def test_tune_never_suggests_an_unsettled_candidate_and_says_when_it_sits_on_the_edge():
    cands = [_cand(1, 1.0, 0.5, good=False), _cand(1, 2.0, 0.9), _cand(2, 1.0, 0.8), _cand(2, 2.0, 0.7)]
    best = suggestion(cands)
    assert best is not None and best.good and best.median_J == 0.7
    notes = edge_notes(best, cands)
    assert any(n.startswith("K = 2 is the largest tried") and "--horizon 1,2,4" in n for n in notes)
    assert any(n.startswith("lam_scale = 2 is the largest tried") for n in notes)
    inner = [_cand(K, ls, 1.0 + abs(K - 2) + abs(ls - 1.0)) for K in (1, 2, 3) for ls in (0.5, 1.0, 2.0)]
    assert edge_notes(suggestion(inner), inner) == []  # the optimum inside the grid: nothing to say
    # tracking counts: a candidate with a slightly larger J but far better tracking wins on the stated criteria
    mixed = [Candidate(1, 1, 1.0, None, 1.00, True, True, 1, 0.60, 0.01, 0.5, 1.0),
             Candidate(2, 1, 1.0, None, 1.02, True, True, 1, 0.30, 0.01, 0.4, 1.0)]
    assert suggestion(mixed).K == 2


# --------------------------------------------------------------------------- run folders and provenance
def test_each_run_gets_its_own_folder_and_says_what_it_came_from(belt, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    model = str(belt.manifest.directory)
    args = ["run", "--plant", model, "--controller", "gpc", "--case", "nominal", "--steps", "50", "--no-plots", "--quiet"]
    assert main(args) == 0 and main(args) == 0
    folders = sorted((tmp_path / "results").iterdir())
    assert len(folders) == 2 and all(f.name.startswith("belt_drive-gpc-nominal-object-") for f in folders)
    s = json.loads((folders[0] / "summary.json").read_text())
    assert s["mode"] == "object" and s["engine"] in ("c", "python")
    p = s["provenance"]
    assert p["model"] == "belt_drive" and p["content_hash"] == belt.manifest.content_hash and p["rkctl"] == rkctl.__version__
    assert p["casadi"] == belt.manifest.casadi_version
    assert s["command"].startswith("rkctl run --plant ") and "--steps 50" in s["command"]


def test_codegen_names_the_folder_when_the_file_name_differs(tmp_path, capsys):
    src = tmp_path / "my_drive.py"
    src.write_text(PLANT_FILE.read_text())
    assert main(["codegen", str(src), "--out", str(tmp_path / "gen")]) == 0
    out = capsys.readouterr().out
    assert "named after the plant's name 'belt_drive'" in out and f"--plant {tmp_path / 'gen' / 'belt_drive'}" in out


def test_cli_tune_on_the_belt_drive_suggests_a_settled_candidate_and_names_the_edges(belt, tmp_path, capsys):
    out = tmp_path / "tune"
    rc = main(["tune", "--plant", str(belt.manifest.directory), "--horizon", "3,5", "--lam-scale", "1,100", "--iterations", "1",
               "--workers", "0", "--out", str(out), "--quiet"])
    assert rc == 0
    printed = capsys.readouterr().out
    rows = read_csv(out / "results.csv")
    assert any(r["settled"] != "True" for r in rows)  # lambda x 100 never settles here: in the grid, never suggested
    ns: dict = {}
    exec((out / "suggested_tuning.py").read_text(), ns)
    best = ns["SETTINGS"]
    suggested = [r for r in rows if int(r["K"]) == best["horizon"] and float(r["lam_scale"]) == 1.0]
    assert suggested and all(r["settled"] == "True" for r in suggested)
    assert "the model's kmax" in printed  # K = 5 = kmax: growing K needs a model generated for more
    assert "lam_scale = 1 is the smallest tried" in printed and "--lam-scale 0.5,1,100" in printed
    region = (out / "region.md").read_text()
    assert "slowest settling [s]" in region and "Note: K = 5 is the largest tried and the model's kmax" in region
