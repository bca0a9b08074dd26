"""Sweep scaling: runs per second of ``rkctl sweep`` in-process and on a Dask LocalCluster of 1 and 2 workers.

The same 64 TTS-A runs (RK-NARMA-L2, fused mode, 1200 samples, seeds 0..15,
noise case) on each; a cluster is started and warmed up (every worker loads
the kernels and runs once) before its timed rounds, so the rates are the
sweep's, not the cluster's start-up. Median of the rounds; the ratio is
between the 2- and 1-worker rates of this run.
"""

from __future__ import annotations

import os
import statistics
import time

from rkctl.studies.sweep import SweepSpec, grid_points, run_sweep

RUNS, SAMPLES, ROUNDS = 64, 1200, 3
#: runs per task: a fused run takes ~25 ms in the C loop, so one run per task would time Dask's per-task cost
CHUNK = 8


def _rate(points: list, **where: object) -> float:
    times = []
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        res = run_sweep(points, chunk_size=CHUNK, progress=False, **where)
        times.append(time.perf_counter() - t0)
        assert res.executed == -(-len(points) // CHUNK)
    return len(points) / statistics.median(times)


def _cluster_rate(points: list, warm: list, workers: int) -> float:
    from distributed import LocalCluster

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster:
        run_sweep(warm, scheduler=cluster.scheduler_address, chunk_size=1, progress=False)  # every worker loads the kernels
        return _rate(points, scheduler=cluster.scheduler_address)


def run() -> str:
    spec = SweepSpec(cases=("noise",), seeds=tuple(range(RUNS)), steps=SAMPLES, mode="fused")
    points = grid_points(spec)
    assert {p.config.mode for p in points} == {"fused"}
    warm = grid_points(SweepSpec(cases=("noise",), seeds=(100, 101, 102, 103), steps=SAMPLES))
    serial = _rate(points, workers=0)
    try:
        one, two = _cluster_rate(points, warm, 1), _cluster_rate(points, warm, 2)
    except ImportError:
        return "## Sweep scaling\n\nDask distributed is not installed (pip install 'rkctl[sweep]'): not measured.\n"
    ratio = two / one
    return "\n".join([
        "## Sweep scaling",
        "",
        f"`rkctl sweep`'s engine on {RUNS} TTS-A runs (RK-NARMA-L2, noise case, fused mode, {SAMPLES} samples, seeds 0..{RUNS - 1}),",
        f"{CHUNK} runs per task; LocalCluster of single-threaded worker processes on 127.0.0.1, started and warmed up before timing;",
        f"median of {ROUNDS} rounds; {os.cpu_count()} logical cores.",
        "",
        "| engine | runs/s | s per run |",
        "| --- | ---: | ---: |",
        f"| in-process (workers=0, no Dask) | {serial:.1f} | {1 / serial:.4f} |",
        f"| Dask, 1 worker | {one:.1f} | {1 / one:.4f} |",
        f"| Dask, 2 workers | {two:.1f} | {1 / two:.4f} |",
        "",
        f"**2 workers / 1 worker: {ratio:.2f}x** (target >= 1.8x).",
        "",
    ])


if __name__ == "__main__":
    print(run())
