"""rkctl sweep and rkctl tune: bit-for-bit runs, equal tables on 0, 1 and 2 Dask workers, resumable chunks, the CLI.

The clusters are real ``distributed.LocalCluster`` s on 127.0.0.1 (at most 2
worker processes); runs are short (300 samples).
"""

from __future__ import annotations

import json
import socket
import warnings

import numpy as np
import pytest

distributed = pytest.importorskip("distributed", reason="rkctl[sweep] (dask[distributed]) is in the test extra")

from rkctl.cli import main  # noqa: E402
from rkctl.model.store import load_manifest  # noqa: E402
from rkctl.runner import RunConfig, run_closed_loop  # noqa: E402
from rkctl.settings import Settings  # noqa: E402
from rkctl.studies.sweep import Point, SweepSpec, chunk_key, grid_points, run_chunk, run_sweep  # noqa: E402
from rkctl.studies.sweep_table import read_csv, sweep_row  # noqa: E402

STEPS = 300
TIMED = ("wall_s", "t_median_us")  #: measured times: the only columns allowed to differ between runs


def _untimed(rows):
    return [{k: v for k, v in r.items() if k not in TIMED} for r in rows]


@pytest.fixture(autouse=True)
def _private_cache(cache_dir, monkeypatch):
    monkeypatch.setenv("RKCTL_CACHE_DIR", str(cache_dir))  # the workers inherit it


@pytest.fixture(scope="module")
def small_grid():
    """8 points: both controllers, two cases, az13 at 0.9 and 1.1 of nominal; fused and object mode (K = 1, 2)."""
    return grid_points(SweepSpec(controllers=("narma-l2", "gpc"), cases=("nominal", "noise"), params={"az13": (0.9, 1.1)},
                                 horizons=(1,), steps=STEPS, seeds=(4,)))


@pytest.mark.parametrize("mode,K", [("fused", 1), ("object", 2)])
def test_a_sweep_point_reproduces_rkctl_run_bit_for_bit(kernels, cache_dir, mode, K):
    (p,) = grid_points(SweepSpec(cases=("noise",), seeds=(7,), horizons=(K,), steps=STEPS))
    assert p.config.mode == mode  # the fused step exists for the plant's K = 1 only: K = 2 falls back to objects
    ref = run_closed_loop(RunConfig(controller="narma-l2", case="noise", steps=STEPS, seed=7, settings={"horizon": K}, mode=mode), kernels=kernels)
    got = run_closed_loop(p.config, kernels=kernels, plant_params=dict(p.params) or None)
    assert got.summary["J"] == ref.summary["J"]
    for key, arr in ref.data.items():
        if key != "t_ctrl_us":
            np.testing.assert_array_equal(got.data[key], arr, err_msg=key)
    (row,) = run_chunk("tts", [p], sweep_row, str(cache_dir))  # what a worker returns
    assert row["J"] == ref.summary["J"] and row["J_track"] == ref.summary["J_track"] and row["mode"] == mode


def test_equal_tables_on_0_1_and_2_workers(small_grid, cache_dir):
    serial = run_sweep(small_grid, workers=0, chunk_size=2, progress=False, cache_dir=cache_dir)
    with socket.socket() as taken, warnings.catch_warnings(record=True) as caught:
        try:  # Dask's default dashboard port in use (as by another cluster): no sweep may warn about it
            taken.bind(("127.0.0.1", 8787))
            taken.listen()
        except OSError:
            pass  # in use already
        warnings.simplefilter("always")
        one = run_sweep(small_grid, workers=1, chunk_size=2, progress=False, cache_dir=cache_dir)
        two = run_sweep(small_grid, workers=2, chunk_size=2, progress=False, cache_dir=cache_dir)
    assert not [str(w.message) for w in caught if "8787" in str(w.message) or "already in use" in str(w.message)]
    assert [r["index"] for r in serial.rows] == list(range(len(small_grid)))
    assert _untimed(one.rows) == _untimed(serial.rows) == _untimed(two.rows)
    assert {r["mode"] for r in serial.rows} == {"fused"} and serial.executed == two.executed == 4
    assert len({r["J"] for r in serial.rows}) == len(small_grid)  # the axes do change the runs


def test_default_engine_stays_in_process_when_a_cluster_would_not_pay(small_grid, cache_dir, monkeypatch):
    """workers=None: the first chunk here, timed; the rest on one worker per core only when rest·(1 − 1/cores) > CLUSTER_START_S."""
    import rkctl.studies.sweep as sweep

    serial = run_sweep(small_grid, workers=0, chunk_size=2, progress=False, cache_dir=cache_dir)
    small = run_sweep(small_grid, workers=None, chunk_size=2, progress=False, cache_dir=cache_dir)
    assert small.engine.startswith("in-process (the rest estimated at") and small.executed == 4
    monkeypatch.setattr(sweep.os, "cpu_count", lambda: 2)
    monkeypatch.setattr(sweep, "CLUSTER_START_S", 0.0)  # any work pays for a free cluster
    big = run_sweep(small_grid, workers=None, chunk_size=2, progress=False, cache_dir=cache_dir)
    assert big.engine.startswith("2 workers (the rest estimated at") and big.executed == 4
    monkeypatch.setattr(sweep.os, "cpu_count", lambda: 1)  # one core: never a cluster
    assert run_sweep(small_grid, workers=None, chunk_size=2, progress=False, cache_dir=cache_dir).engine.startswith("in-process")
    assert _untimed(small.rows) == _untimed(serial.rows) == _untimed(big.rows)


def test_resumable_a_rerun_executes_no_chunk_and_a_changed_config_is_not_reused(small_grid, tmp_path, cache_dir):
    cache = tmp_path / "chunks"
    first = run_sweep(small_grid, cache=cache, workers=0, chunk_size=3, progress=False, cache_dir=cache_dir)
    assert (first.chunks, first.executed) == (3, 3) and len(list(cache.glob("*.json"))) == 3
    again = run_sweep(small_grid, cache=cache, workers=0, chunk_size=3, progress=False, cache_dir=cache_dir)
    assert again.executed == 0 and again.rows == first.rows  # the cached rows, times included
    # a changed configuration has another key: nothing is reused
    longer = grid_points(SweepSpec(controllers=("narma-l2", "gpc"), cases=("nominal", "noise"), params={"az13": (0.9, 1.1)},
                                   horizons=(1,), steps=STEPS + 1, seeds=(4,)))
    assert run_sweep(longer, cache=cache, workers=0, chunk_size=3, progress=False, cache_dir=cache_dir).executed == 3
    # a cache file whose stored configuration is not the chunk's (edited, or a hash collision) is not trusted
    key, _ = chunk_key(small_grid[:3], sweep_row, load_manifest("tts").content_hash)
    doc = json.loads((cache / f"{key}.json").read_text())
    doc["config"]["points"][0]["config"]["seed"] = 99
    (cache / f"{key}.json").write_text(json.dumps(doc))
    assert run_sweep(small_grid, cache=cache, workers=0, chunk_size=3, progress=False, cache_dir=cache_dir).executed == 1
    # and an interrupted sweep (two of its three chunks lost) runs exactly those again; the longer grid's files stay
    man_hash = load_manifest("tts").content_hash
    for i in (0, 3):
        (cache / f"{chunk_key(small_grid[i:i + 3], sweep_row, man_hash)[0]}.json").unlink()
    assert run_sweep(small_grid, cache=cache, workers=0, chunk_size=3, progress=False, cache_dir=cache_dir).executed == 2


def _other_row(res):  # a second row function: another name, so another key
    return sweep_row(res)


def test_the_chunk_key_changes_with_each_field_that_changes_a_result_alone(tmp_path):
    """Every field of a point's RunConfig, its true-plant parameters, axes and index, the reference file's content (same
    path), the row function and the model's hash: each changed alone gives another key (the cache never reuses a row of
    another run); the same chunk gives the same key. A RunConfig field added without a variation here fails the test."""
    import dataclasses

    ref = tmp_path / "ref.csv"
    ref.write_text("t,h1,h2\n0,0.1,0.1\n100,0.2,0.15\n")
    base = RunConfig(model="tts", controller="narma-l2", case="noise", scenario="TTS-A", reference_file=str(ref), steps=50, seed=3,
                     settings={"mu": 0.5, "fdi_h": float("inf")}, fault="bias_h2", fault_time=10.0, mode="fused")
    point = Point(2, base, {"az13": 0.5}, {"seed": 3})
    key0 = chunk_key([point], sweep_row, "hash-a")[0]
    assert chunk_key([Point(2, RunConfig(**base.as_dict()), {"az13": 0.5}, {"seed": 3})], sweep_row, "hash-a")[0] == key0
    (tmp_path / "other.csv").write_text(ref.read_text())
    config_changes = {
        "model": "quadruple_tank", "controller": "gpc", "case": "nominal", "scenario": "TTS-B", "reference_file": str(tmp_path / "other.csv"),
        "steps": 51, "seed": 4, "settings": {"mu": 0.25, "fdi_h": float("inf")}, "fault": "stuck_h2", "fault_time": 11.0, "mode": "object",
    }
    assert set(config_changes) | {"input_file"} == {f.name for f in dataclasses.fields(RunConfig)}
    changed = {f"config.{k}": [dataclasses.replace(point, config=dataclasses.replace(base, **{k: v}))] for k, v in config_changes.items()}
    # an input schedule goes only with the open-loop controller: its path and its content change the key
    sched = tmp_path / "u.csv"
    sched.write_text("t,u.u1,u.u2\ns,m^3/s,m^3/s\n0,1e-5,1e-5\n")
    open_loop = dataclasses.replace(point, config=dataclasses.replace(base, controller="open-loop", mode="object", input_file=str(sched)))
    key_ol = chunk_key([open_loop], sweep_row, "hash-a")[0]
    (tmp_path / "u2.csv").write_text(sched.read_text())
    changed["config.input_file"] = [dataclasses.replace(open_loop, config=dataclasses.replace(open_loop.config, input_file=str(tmp_path / "u2.csv")))]
    assert chunk_key(changed["config.input_file"], sweep_row, "hash-a")[0] != key_ol
    sched.write_text("t,u.u1,u.u2\ns,m^3/s,m^3/s\n0,2e-5,1e-5\n")
    assert chunk_key([open_loop], sweep_row, "hash-a")[0] != key_ol  # the same file, one value changed
    changed["config.settings (one more)"] = [dataclasses.replace(point, config=dataclasses.replace(base, settings={**base.settings, "delta": 0.0}))]
    changed["config.reference_file None"] = [dataclasses.replace(point, config=dataclasses.replace(base, reference_file=None))]
    changed["params"] = [dataclasses.replace(point, params={"az13": 0.51})]
    changed["axes"] = [dataclasses.replace(point, axes={"seed": 4})]
    changed["index"] = [dataclasses.replace(point, index=3)]
    keys = {name: chunk_key(pts, sweep_row, "hash-a")[0] for name, pts in changed.items()}
    keys["measure"] = chunk_key([point], _other_row, "hash-a")[0]
    keys["model hash"] = chunk_key([point], sweep_row, "hash-b")[0]
    ref.write_text("t,h1,h2\n0,0.1,0.1\n100,0.2,0.16\n")  # the same file, one value changed
    keys["reference file content"] = chunk_key([point], sweep_row, "hash-a")[0]
    same = [name for name, k in keys.items() if k == key0]
    assert not same, f"the key ignores {same}"
    assert len(set(keys.values())) == len(keys)


def test_the_chunk_key_changes_with_each_axis_and_the_fixed_tuning_of_a_grid():
    """A SweepSpec changed in one field (axes, steps, mode, the fixed settings of every run, setting axes) gives other keys."""
    import dataclasses

    from rkctl.studies.sweep_grid import SweepSpec as Spec

    base = Spec(steps=20, settings={"mu": 0.5})
    changes = {"model": "quadruple_tank", "controllers": ("gpc",), "cases": ("noise",), "faults": ("bias_h2",), "seeds": (1,),
               "lam_scales": (2.0,), "horizons": (2,), "iterations": (2,), "params": {"az13": (0.9,)}, "theta0_scales": (0.9,),
               "steps": 21, "mode": "object", "settings": {"mu": 0.25}, "setting_axes": {"delta": (0.0,)}}
    # scenario: TTS-A is the model's only one (None means it: the same runs, which may share a key)
    assert set(changes) | {"scenario"} == {f.name for f in dataclasses.fields(Spec)}

    def key(spec):
        return chunk_key(grid_points(spec), sweep_row, "h")[0]

    k0 = key(base)
    assert key(Spec(steps=20, settings={"mu": 0.5})) == k0
    for name, v in changes.items():
        assert key(dataclasses.replace(base, **{name: v})) != k0, name
    for fixed in ({"mu": 0.5, "gate_sigma": 3.0}, {"mu": 0.5, "fdi_h": float("inf")}, {"mu": 0.5, "R": [1e-4, 1e-4, 2e-4]}):
        assert key(dataclasses.replace(base, settings=fixed)) != k0, fixed


@pytest.mark.parametrize(
    "argv,message",
    [
        (["sweep", "--seeds", "5:2"], "--seeds: expected a non-empty list of integers >= 0"),
        (["sweep", "--lam-scale", "1,x"], "--lam-scale: expected numbers"),
        (["sweep", "--lam-scale", "0,1"], "expected finite numbers > 0"),
        (["sweep", "--param", "az13"], "expected NAME=FRACTIONS"),
        (["sweep", "--param", "nope=1,2", "--workers", "0"], "param: tts has no parameter 'nope'"),
        (["sweep", "--fault", "nope", "--workers", "0"], "fault: unknown fault(s) nope"),
        (["sweep", "--case", "windy", "--workers", "0"], "case: unknown case 'windy'"),
        (["sweep", "--horizon", "9", "--workers", "0"], "K: prediction horizon must be an integer in 1..5"),
        (["sweep", "--scheduler", "localhost:8786"], "--scheduler: expected an address like tcp://HOST:PORT"),
        (["tune", "--lam-scale", "-1"], "expected finite numbers > 0"),
    ],
)
def test_cli_bad_axis_one_line_exit_2(argv, message, capsys, tmp_path):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rkctl: error: ") and message in err, err
    assert not (tmp_path / "o").exists()


def test_cli_out_under_a_file_fails_before_any_work(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["sweep", "--out", str(tmp_path / "file" / "sweep"), "--seeds", "0:1000", "--workers", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and "is a file" in err


def test_cli_sweep_on_2_workers_writes_the_table_and_figures(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["sweep", "--steps", str(STEPS), "--controller", "narma-l2,gpc", "--case", "nominal,noise", "--param", "az13=0.9:1.1:2",
            "--lam-scale", "0.5,1", "--horizon", "1,2", "--workers", "2", "--chunk-size", "4", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    assert "32 runs in 8 chunks (8 run, 0 cached)" in capsys.readouterr().out
    rows = read_csv(out / "results.csv")
    assert len(rows) == 32 and [int(r["index"]) for r in rows] == list(range(32))
    for col in ("controller", "case", "fault", "seed", "lam_scale", "K", "iterations", "param:az13", "J", "J_track", "J_du",
                "J_theta", "max_error", "settled", "stable", "mode", "wall_s"):
        assert col in rows[0]
    assert {r["mode"] for r in rows} == {"fused", "object"}  # K = 2 runs in object mode, and says so
    for name in ("j_distribution.png", "robustness_map.png", "tuning_landscape.png"):
        assert (out / name).stat().st_size > 5_000, name
    if (out / "results.parquet").exists():
        import pyarrow.parquet as pq

        assert pq.read_table(out / "results.parquet").num_rows == 32
    assert main([*argv[:-5], "--workers", "0", "--chunk-size", "4", "--out", str(out), "--quiet"]) == 0  # in-process, all cached
    assert "(0 run, 8 cached)" in capsys.readouterr().out
    assert _untimed(read_csv(out / "results.csv")) == _untimed(rows)


def test_tune_writes_a_suggested_tuning_that_resolves(tmp_path, capsys):
    out = tmp_path / "tune"
    rc = main(["tune", "--plant", "tts", "--steps", str(STEPS), "--horizon", "1,2", "--lam-scale", "1,2", "--iterations", "1",
               "--workers", "0", "--out", str(out), "--quiet"])
    assert rc == 0
    assert "suggested: K = " in capsys.readouterr().out
    ns: dict = {}
    exec((out / "suggested_tuning.py").read_text(), ns)
    man = load_manifest("tts")
    st = Settings.resolve(man, ns["SETTINGS"])
    assert st.horizon in (1, 2) and st.iterations == 1 and set(ns["SETTINGS"]) >= set(man.settings)
    assert "| **suggested** |" in (out / "region.md").read_text().replace("| **suggested** |", "| **suggested** |")
    assert len(read_csv(out / "results.csv")) == 2 * 2 * 3  # K x lambda x (plant's y_scale and each doubled)
