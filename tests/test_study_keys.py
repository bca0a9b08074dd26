"""The keys and summaries of a study, by hand: a sweep's points, their canonical form and chunk key, the cache, the row and table.

The points come from the generated TTS manifest, the rows from stand-in results
whose every number is written here; the few closed loops are of 3 or 10 samples
in this process, the distributed runner a stand-in (tests/test_sweep.py runs
real sweeps, on Dask too).
"""

from __future__ import annotations

import hashlib
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from rkctl import __version__
from rkctl.model.store import load_manifest
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.settings import Settings
from rkctl.studies.sweep import Point, SweepSpec, chunk_key, grid_points, point_mode, run_sweep
from rkctl.studies.sweep_grid import plain
from rkctl.studies.sweep_table import columns, read_csv, sweep_row, write_table


@pytest.fixture(scope="module")
def man():
    return load_manifest("tts")


# ------------------------------------------------------------------ points
def test_grid_points_are_every_combination_in_order(man):
    spec = SweepSpec(controllers=("narma-l2", "gpc"), cases=("nominal", "noise"), faults=(None, "bias_h2"), seeds=(3, 4),
                     lam_scales=(0.5, 2.0), horizons=(None, 2), iterations=(None, 3), params={"az13": (0.9, 1.1)}, theta0_scales=(1.5,),
                     steps=40, settings={"mu": 0.25}, setting_axes={"delta": (0.0, 1e-6)})
    pts = grid_points(spec)
    assert len(pts) == 2 * 2 * 2 * 2 * 2 * 2 * 2 * 2 * 2 and [p.index for p in pts] == list(range(len(pts)))
    p0, p1 = pts[0], pts[1]
    lam = Settings.resolve(man).lam
    assert p0.config == RunConfig(model="tts", controller="narma-l2", case="nominal", steps=40, seed=3, fault=None, mode="fused",
                                  settings={"mu": 0.25, "delta": 0.0, "lam": [v * 0.5 for v in lam], "theta0": [0.52 * 1.5]})
    assert p0.params == {"az13": pytest.approx(0.52 * 0.9)}
    assert p0.axes == {"controller": "narma-l2", "case": "nominal", "fault": "none", "seed": 3, "lam_scale": 0.5, "K": 1, "iterations": 1,
                       "theta0_scale": 1.5, "param:az13": 0.9, "set:delta": "0.0"}
    assert p1.config.seed == 4 and p1.axes["seed"] == 4  # seeds vary fastest
    last = pts[-1]
    assert last.axes == {"controller": "gpc", "case": "noise", "fault": "bias_h2", "seed": 4, "lam_scale": 2.0, "K": 2, "iterations": 3,
                         "theta0_scale": 1.5, "param:az13": 1.1, "set:delta": "1e-06"}
    assert last.config.settings["horizon"] == 2 and last.config.settings["iterations"] == 3 and last.config.mode == "object"
    assert (last.config.controller, last.config.fault, last.config.scenario) == ("gpc", "bias_h2", None)
    # the noise case's own settings are the base the scales apply to
    noise_lam = Settings.resolve(man, man.scenarios["TTS-A"]["cases"][1].get("settings", {})).lam
    assert [p for p in pts if p.config.case == "noise"][0].config.settings["lam"] == [v * 0.5 for v in noise_lam]


def test_point_mode_is_fused_only_where_the_fused_step_was_generated_for_the_settings(man):
    st = Settings.resolve(man)
    assert point_mode(man, "narma-l2", st) == "fused" and point_mode(man, "gpc", st) == "fused"
    assert point_mode(man, "narma-l2", st, "object") == "object"
    assert point_mode(man, "narma-l2", st.replace(horizon=2)) == "object"
    assert point_mode(man, "gpc", st.replace(iterations=2)) == "object"
    assert point_mode(man, "narma-l2", st.replace(expand_about="previous")) == "object"
    assert point_mode(man, "gpc", st.replace(expand_about="previous")) == "fused"  # GPC has no Taylor point
    assert point_mode(man, "pi", st) == "object" and point_mode(man, "nmpc", st) == "object"


@pytest.mark.parametrize("spec,msg", [
    (SweepSpec(controllers=("lqr",)), r"controller"),
    (SweepSpec(cases=("windy",)), r"^case: unknown case 'windy'"),
    (SweepSpec(faults=(None, "nope", "x")), r"^fault: unknown fault\(s\) nope, x for tts \(known: bias_h2, clog13, dropout_h1, leak1, pump1, stuck_h2\)$"),
    (SweepSpec(params={"zz": (1.0,)}), r"^param: tts has no parameter 'zz' \(known: az13, az32"),
    (SweepSpec(params={"az13": (1.0, 0.0)}), r"^param: fractions of az13 must be > 0, got \[1.0, 0.0\]$"),
    (SweepSpec(params={"az13": ()}), r"^param: fractions of az13 must be > 0, got \[\]$"),
    (SweepSpec(lam_scales=(0.0,)), r"^lam-scale, theta0: scales must be > 0$"),
    (SweepSpec(theta0_scales=(-1.0,)), r"^lam-scale, theta0: scales must be > 0$"),
    (SweepSpec(theta0_scales=(0.0,)), r"^lam-scale, theta0: scales must be > 0$"),
    (SweepSpec(lam_scales=()), r"^lam-scale, theta0: scales must be > 0$"),  # no scale at all: no run either
    (SweepSpec(theta0_scales=()), r"^lam-scale, theta0: scales must be > 0$"),
    (SweepSpec(scenario="no-such"), r"^scenario: unknown scenario 'no-such' \(model 'tts' has TTS-A\)$"),
    (SweepSpec(model="quadruple_tank", faults=("leak",)), r"^fault: unknown fault\(s\) leak for quadruple_tank \(known: none\)$"),
    (SweepSpec(horizons=(6,)), r"^K: prediction horizon must be an integer in 1..5 \[samples\] \(the generated kernels of 'tts'\), got 6$"),
    (SweepSpec(settings={"mu": 2.0}), r"mu"),
])
def test_grid_points_refuse_a_bad_axis_before_any_run(spec, msg):
    with pytest.raises(ValueError, match=msg):
        grid_points(spec)


def test_grid_points_carry_the_model_scenario_and_fixed_settings():
    (p,) = grid_points(SweepSpec(scenario="TTS-A", settings={"lam": [1.0, 2.0]}, lam_scales=(3.0,), horizons=(5,)))
    assert p.config.scenario == "TTS-A" and p.config.settings["lam"] == [3.0, 6.0]  # the scale applies to the fixed lam
    assert p.axes["K"] == 5 and p.config.settings["horizon"] == 5  # K = kmax is allowed
    q = grid_points(SweepSpec(model="quadruple_tank"))[0]
    assert q.config.model == "quadruple_tank"
    with pytest.raises(ValueError, match=r"^settings: unknown setting 'nope' "):
        grid_points(SweepSpec(settings={"nope": 1}))


def test_grid_points_allow_any_horizon_for_the_baselines():
    (p,) = grid_points(SweepSpec(controllers=("nmpc",), horizons=(8,), steps=10))
    assert p.config.settings["horizon"] == 8 and p.config.mode == "object"
    assert grid_points(SweepSpec(seeds=(), steps=10)) == []  # an empty axis: no point


# ------------------------------------------------------------------ the canonical form and the key
def test_a_points_canonical_form_by_hand():
    cfg = RunConfig(model="tts", case="noise", steps=50, seed=2, settings={"mu": np.float64(0.5), "R": np.array([1e-4, 2e-4, 3e-4]), "delta": 0},
                    fault="leak1", mode="fused")
    p = Point(7, cfg, {"az13": np.float32(0.5), "A": 1}, {"seed": np.int64(2), "v": (1, 2)})
    assert p.to_dict() == {
        "index": 7,
        "config": {"model": "tts", "controller": "narma-l2", "case": "noise", "scenario": None, "reference_file": None, "steps": 50, "seed": 2,
                   "settings": {"R": [1e-4, 2e-4, 3e-4], "delta": 0, "mu": 0.5}, "fault": "leak1", "fault_time": None, "mode": "fused",
                   "input_file": None},
        "params": {"A": 1.0, "az13": 0.5}, "axes": {"seed": 2, "v": [1, 2]}}
    assert list(p.to_dict()["config"]["settings"]) == ["R", "delta", "mu"]  # sorted
    assert list(p.to_dict()["params"]) == ["A", "az13"]
    assert json.dumps(p.to_dict())  # JSON-ready


def test_plain_by_hand():
    assert plain(np.array([[1, 2], [3, 4]])) == [[1, 2], [3, 4]] and type(plain(np.float64(2.5))) is float
    assert plain({1: np.int64(3), "b": (np.float32(0.5), [np.bool_(True)])}) == {"1": 3, "b": [0.5, [True]]}
    assert plain("x") == "x" and plain(None) is None


def test_the_chunk_key_is_the_sha256_of_the_canonical_json(tmp_path):
    ref = tmp_path / "r.csv"
    ref.write_bytes(b"t,r1,r2\n0,0.1,0.1\n")
    pts = [Point(0, RunConfig(steps=10)), Point(1, RunConfig(steps=10, reference_file=str(ref))),
           Point(2, RunConfig(steps=10, reference_file=str(tmp_path / "missing.csv")))]
    key, text = chunk_key(pts, sweep_row, "abc")
    assert key == hashlib.sha256(text.encode()).hexdigest()
    doc = json.loads(text)
    assert doc == {"format": 2, "rkctl": __version__, "measure": "rkctl.studies.sweep_table.sweep_row", "model_hash": "abc",
                   "points": [p.to_dict() for p in pts],
                   "reference_files": [None, hashlib.sha256(ref.read_bytes()).hexdigest(), "unreadable"], "input_files": [None, None, None]}
    assert text == json.dumps(doc, sort_keys=True, separators=(",", ":"))  # canonical: sorted keys, no spaces
    inf = chunk_key([Point(0, RunConfig(steps=10, settings={"fdi_h": math.inf}))], sweep_row, "abc")[1]
    assert '"fdi_h":Infinity' in inf


def test_a_cached_chunk_is_used_only_for_its_own_configuration(tmp_path):
    """run_sweep reads a cached chunk (no run) when the file holds this chunk's configuration and a list of rows."""
    from rkctl.studies import sweep as S

    pts = [Point(0, RunConfig(steps=10))]
    key, text = chunk_key(pts, sweep_row, load_manifest("tts").content_hash)
    rows = [{"index": 0, "J": 1.5}]
    cache = tmp_path / "c"
    cache.mkdir()
    assert S._read_cached(None, key, text) is None
    assert S._read_cached(cache, key, text) is None  # missing
    (cache / f"{key}.json").write_text("{not json")
    assert S._read_cached(cache, key, text) is None
    (cache / f"{key}.json").write_text(json.dumps({"config": json.loads(text), "rows": {"a": 1}}))
    assert S._read_cached(cache, key, text) is None  # rows not a list
    other = json.loads(text)
    other["points"][0]["config"]["seed"] = 1
    (cache / f"{key}.json").write_text(json.dumps({"config": other, "rows": rows}))
    assert S._read_cached(cache, key, text) is None  # another configuration under this key
    (cache / f"{key}.json").write_text(json.dumps({"key": key, "config": json.loads(text), "rows": rows}))
    assert S._read_cached(cache, key, text) == rows
    res = run_sweep(pts, cache=cache, progress=False)
    assert res.rows == rows and (res.chunks, res.executed) == (1, 0)


def test_the_automatic_worker_count_by_hand(monkeypatch):
    """workers=None: a cluster only on two cores or more, with Dask distributed, and when the rest of the sweep
    (chunks left x the first chunk's time) spread over the cores saves more than the cluster's start (3 s):
    rest·(1 − 1/cores) > 3 s. 4 cores: 4 s of rest saves exactly 3 s (in-process), 4.4 s saves 3.3 s (cluster)."""
    import importlib.util

    from rkctl.studies import sweep as S

    real = importlib.util.find_spec
    dask = {"here": True}
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: (real(name, *a) if dask["here"] else None) if name == "distributed"
                        else real(name, *a))
    monkeypatch.setattr(S.os, "cpu_count", lambda: 4)
    assert S._auto_workers(8, 0.5) == (0, "in-process (the rest estimated at 4.0 s here; a 4-worker cluster takes ~3 s to start)")
    if real("distributed") is not None:
        assert S._auto_workers(11, 0.4) == (4, "4 workers (the rest estimated at 4.4 s here, ~4.1 s with the cluster's start-up)")
        assert S._auto_workers(100, 1.0) == (4, "4 workers (the rest estimated at 100.0 s here, ~28.0 s with the cluster's start-up)")
    dask["here"] = False
    assert S._auto_workers(11, 0.4) == (0, "in-process (the rest estimated at 4.4 s here would go faster on 4 workers: pip install 'rkctl[sweep]')")
    dask["here"] = True
    for cores in (1, None):  # one core, or a count the system cannot tell (then 1): never a cluster
        monkeypatch.setattr(S.os, "cpu_count", lambda c=cores: c)
        assert S._auto_workers(1000, 10.0) == (0, "in-process (the rest estimated at 10000.0 s here; a 1-worker cluster takes ~3 s to start)")
    monkeypatch.setattr(S.os, "cpu_count", lambda: 2)  # 2 cores: 6 s of rest saves exactly 3 s, 6.2 s saves 3.1 s
    assert S._auto_workers(6, 1.0)[0] == 0 and S._auto_workers(31, 0.2) == (2, "2 workers (the rest estimated at 6.2 s here, ~6.1 s with the cluster's start-up)")


def test_an_empty_sweep_and_the_chunk_key_of_the_kernels_given(tmp_path):
    """No points: no chunk, nothing run, no time. Kernels given: the chunks are keyed by their manifest's content
    (a model regenerated in memory), not by the generated model of that name: a chunk cached under that content is
    read (no run), one keyed by the generated model's content is not."""
    res = run_sweep([])
    assert (res.rows, res.chunks, res.executed, res.wall_s, res.engine) == ([], 0, 0, 0.0, "")
    assert type(res.chunks) is int and type(res.executed) is int and type(res.wall_s) is float
    pts = [Point(0, RunConfig(steps=10))]
    key, text = chunk_key(pts, sweep_row, "content-of-the-kernels-given")
    cache = tmp_path / "c"
    cache.mkdir()
    rows = [{"index": 0, "J": 2.5}]
    (cache / f"{key}.json").write_text(json.dumps({"key": key, "config": json.loads(text), "rows": rows}))
    given = SimpleNamespace(manifest=SimpleNamespace(content_hash="content-of-the-kernels-given"))  # never run: every chunk is cached
    got = run_sweep(pts, cache=cache, kernels=given, progress=False)
    assert got.rows == rows and (got.chunks, got.executed) == (1, 0)


def test_a_sweep_shows_its_progress_unless_told_not_to(kernels, cache_dir, capsys, tmp_path):
    """The default: one line on stderr when the chunks start (not a terminal), one when they are done."""
    pts = [Point(0, RunConfig(steps=10))]
    res = run_sweep(pts, kernels=kernels, cache_dir=cache_dir)
    assert res.executed == 1 and len(res.rows) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "  sweep: running (1 chunks)" and err[1].startswith("  sweep: 1/1 chunks done in ")
    run_sweep(pts, kernels=kernels, cache_dir=cache_dir, progress=False)
    assert capsys.readouterr().err == ""
    two, cache = [Point(0, RunConfig(steps=10)), Point(1, RunConfig(steps=10, seed=2))], tmp_path / "c"
    run_sweep(two[:1], cache=cache, kernels=kernels, cache_dir=cache_dir, progress=False)  # the first chunk, cached
    run_sweep(two, cache=cache, chunk_size=1, kernels=kernels, cache_dir=cache_dir)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "  sweep: running (2 chunks, 1 done before)" and err[1].startswith("  sweep: 2/2 chunks done in ")


def _three(steps=3):
    return grid_points(SweepSpec(cases=("nominal",), seeds=(1, 2, 3), steps=steps))


def test_a_sweep_in_process_caches_each_chunk_and_reports_it(kernels, cache_dir, tmp_path):
    """Three 3-sample runs in chunks of two: each chunk's rows once to on_rows (in completion order) and into its cache
    file (key, configuration, rows); the rows are the runs' own (a direct run gives the same J), sorted by index; a
    rerun reads both files and runs nothing."""
    import time

    pts, cache, seen = _three(), tmp_path / "chunks", []
    t0 = time.perf_counter()
    res = run_sweep(pts, cache=cache, workers=0, chunk_size=2, progress=False, on_rows=seen.append, cache_dir=cache_dir, kernels=kernels)
    assert (res.chunks, res.executed, res.engine) == (2, 2, "in-process") and 0 < res.wall_s <= time.perf_counter() - t0
    assert [r["index"] for r in res.rows] == [0, 1, 2] and [[r["index"] for r in c] for c in seen] == [[0, 1], [2]]
    for p, row in zip(pts, res.rows):
        assert row["J"] == run_closed_loop(p.config, kernels=kernels).summary["J"] and row["mode"] == p.config.mode == "fused"
    for chunk, rows in zip((pts[:2], pts[2:]), seen):
        key, text = chunk_key(chunk, sweep_row, kernels.manifest.content_hash)
        assert json.loads((cache / f"{key}.json").read_text()) == {"key": key, "config": json.loads(text), "rows": rows}
    again = run_sweep(pts, cache=cache, workers=0, chunk_size=2, progress=False, on_rows=seen.append, cache_dir=cache_dir, kernels=kernels)
    assert (again.executed, again.rows, len(seen)) == (0, res.rows, 2)  # nothing ran, nothing new reported


def _nan_row(res):
    return {"J": math.nan, "worst": math.inf}


def test_a_chunk_of_non_finite_rows_is_cached_and_the_kernels_given_are_used(kernels, cache_dir, tmp_path, monkeypatch):
    """A row function may give NaN and inf (an unstable run): the chunk file holds them (JSON's NaN/Infinity) and a
    rerun reads them back; with kernels given, workers=None runs the first chunk on them (no load)."""
    from rkctl.studies import sweep as S

    pts, cache = _three(), tmp_path / "chunks"
    res = run_sweep(pts[:1], cache=cache, measure=_nan_row, workers=0, progress=False, kernels=kernels, cache_dir=cache_dir)
    assert math.isnan(res.rows[0]["J"]) and res.rows[0]["worst"] == math.inf
    (f,) = cache.glob("*.json")
    assert '"J": NaN' in f.read_text() and '"worst": Infinity' in f.read_text()
    again = run_sweep(pts[:1], cache=cache, measure=_nan_row, workers=0, progress=False, kernels=kernels, cache_dir=cache_dir)
    assert again.executed == 0 and math.isnan(again.rows[0]["J"])

    def no_load(*a, **kw):
        raise AssertionError("the kernels were given")

    # workers=0 without kernels: loaded once here, by model name, from the library cache given
    fresh = run_sweep(pts[:1], workers=0, progress=False, cache_dir=cache_dir)
    assert fresh.rows[0]["J"] == run_closed_loop(pts[0].config, kernels=kernels).summary["J"]
    monkeypatch.setattr(S, "load", no_load)
    other = tmp_path / "other"
    got = run_sweep(pts, cache=other, workers=None, chunk_size=3, progress=False, kernels=kernels, cache_dir=cache_dir)
    assert got.executed == 1 and [r["index"] for r in got.rows] == [0, 1, 2]
    key, text = chunk_key(pts, sweep_row, kernels.manifest.content_hash)  # workers=None's first chunk is cached too
    assert json.loads((other / f"{key}.json").read_text()) == {"key": key, "config": json.loads(text), "rows": got.rows}


def test_a_sweep_hands_its_chunks_to_the_cluster_or_scheduler_asked_for(cache_dir, monkeypatch):
    """workers >= 1 or a scheduler: every chunk goes to the distributed runner (here a stand-in that returns one row per
    point) with the model, row function, library cache, worker count, scheduler and dashboard asked for; workers=None
    runs the first chunk here and gives the rest to the count the rule chose."""
    from rkctl.studies import sweep as S

    calls = []

    def fake(todo, model, measure, lib, workers, scheduler, finished, dashboard):
        calls.append((len(todo), model, measure, lib, workers, scheduler, dashboard))
        for key, text, c in todo:
            finished(key, text, [{"index": p.index, "J": 1.0} for p in c])

    monkeypatch.setattr(S, "_run_distributed", fake)
    pts = _three()
    res = run_sweep(pts, workers=2, chunk_size=2, progress=False, cache_dir=cache_dir, dashboard=":8799")
    assert calls == [(2, "tts", sweep_row, str(cache_dir), 2, None, ":8799")] and res.engine == "2 workers"
    assert (res.chunks, res.executed, [r["index"] for r in res.rows]) == (2, 2, [0, 1, 2])
    calls.clear()
    res = run_sweep(pts, scheduler="tcp://10.0.0.1:8786", chunk_size=2, progress=False)
    assert calls == [(2, "tts", sweep_row, None, 0, "tcp://10.0.0.1:8786", None)] and res.engine == "scheduler tcp://10.0.0.1:8786"
    calls.clear()
    monkeypatch.setattr(S, "_auto_workers", lambda left, chunk_s: (3, f"3 workers for {left} chunk(s) after {0 < chunk_s < 60}"))
    res = run_sweep(pts, workers=None, chunk_size=2, progress=False, cache_dir=cache_dir)  # the first chunk's own time, seconds
    assert calls == [(1, "tts", sweep_row, str(cache_dir), 3, None, None)] and res.engine == "3 workers for 1 chunk(s) after True"
    assert [r["index"] for r in res.rows] == [0, 1, 2] and res.rows[0]["mode"] == "fused" and res.rows[2] == {"index": 2, "J": 1.0}


def test_run_sweep_refusals():
    assert run_sweep([], progress=False).rows == []
    with pytest.raises(ValueError, match=r"^chunk_size must be >= 1 and workers >= 0, got 0, 0$"):
        run_sweep([Point(0, RunConfig(steps=10))], chunk_size=0, progress=False)
    with pytest.raises(ValueError, match=r"^chunk_size must be >= 1 and workers >= 0, got 4, -1$"):
        run_sweep([Point(0, RunConfig(steps=10))], workers=-1, progress=False)
    with pytest.raises(ValueError, match=r"^points: one model per sweep, got \['quadruple_tank', 'tts'\]$"):
        run_sweep([Point(0, RunConfig(steps=10)), Point(1, RunConfig(model="quadruple_tank", steps=10))], progress=False)


# ------------------------------------------------------------------ the row of a run and the table
def _result(J=2.5, settle=(30.0, 45.0), rel=(0.01, 0.03), fallback=0, y_nan=False, worst=0.004):
    outs = {f"y{i}": {"settling_time_s": s, "worst_error_after_settle_rel": r} for i, (s, r) in enumerate(zip(settle, rel))}
    y = np.ones((5, 2))
    if y_nan:
        y[3, 1] = np.nan
    return SimpleNamespace(summary={"J": J, "J_track": 1.0, "J_du": 0.5, "J_theta": None if J is None else 1.0, "outputs": outs,
                                    "worst_error_after_settle": worst, "fallback_samples": fallback, "t_ctrl_median_us": np.float64(12.5)},
                           data={"y": y, "u": np.zeros((5, 2))})


def test_the_row_of_a_run_by_hand():
    row = sweep_row(_result())
    assert row == {"J": 2.5, "J_track": 1.0, "J_du": 0.5, "J_theta": 1.0, "max_error": 0.004, "max_error_rel": 0.03, "settling_time_s": 45.0,
                   "settled": True, "fallback_samples": 0, "stable": True, "t_median_us": 12.5}
    assert type(row["t_median_us"]) is float
    never = sweep_row(_result(settle=(30.0, None)))
    assert never["settling_time_s"] is None and never["settled"] is False
    assert sweep_row(_result(settle=(), rel=()))["settling_time_s"] == 0.0 and sweep_row(_result(settle=(), rel=()))["max_error_rel"] is None
    assert sweep_row(_result(rel=(None, 0.02)))["max_error_rel"] == 0.02
    assert sweep_row(_result(fallback=3))["stable"] is False and sweep_row(_result(fallback=3))["fallback_samples"] == 3
    assert sweep_row(_result(y_nan=True))["stable"] is False
    assert sweep_row(_result(J=math.inf))["stable"] is False
    assert sweep_row(_result(worst=None))["max_error"] is None
    none = sweep_row(_result(J=None))
    assert none["J"] is None and none["J_theta"] is None and none["stable"] is False


def test_the_table_round_trip(tmp_path):
    rows = [{"index": 0, "J": 0.1 + 0.2, "ok": True, "name": "a"}, {"index": 1, "J": None, "extra": 3},
            {"index": 2, "name": 'two\r\nlines, "quoted"'}]  # a cell with a comma, quotes and a CRLF comes back as it was
    assert columns(rows) == ["index", "J", "ok", "name", "extra"]
    out = tmp_path / "out"
    written = write_table(rows, out)
    assert written[0] == out / "results.csv"
    text = (out / "results.csv").read_bytes().decode()  # the bytes: each row ends in a bare LF
    assert text == 'index,J,ok,name,extra\n0,0.30000000000000004,True,a,\n1,,,,3\n2,,,"two\r\nlines, ""quoted""",\n'  # floats to the bit
    assert read_csv(written[0]) == [{"index": "0", "J": "0.30000000000000004", "ok": "True", "name": "a", "extra": ""},
                                    {"index": "1", "J": "", "ok": "", "name": "", "extra": "3"},
                                    {"index": "2", "J": "", "ok": "", "name": 'two\r\nlines, "quoted"', "extra": ""}]
    if len(written) > 1:  # pyarrow installed
        import pyarrow.parquet as pq

        assert written == [out / "results.csv", out / "results.parquet"]
        t = pq.read_table(out / "results.parquet").to_pylist()
        assert t == [{"index": 0, "J": 0.1 + 0.2, "ok": True, "name": "a", "extra": None}, {"index": 1, "J": None, "ok": None, "name": None, "extra": 3},
                     {"index": 2, "J": None, "ok": None, "name": 'two\r\nlines, "quoted"', "extra": None}]
