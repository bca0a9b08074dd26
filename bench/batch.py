"""The closed loop in C: a 1200-sample fused run's loop in Python and in C, and the batch engine's runs per second.

Loop only: the C loop is timed around :func:`rkctl.engine.run_loops` of a
prepared run; the Python loop between its progress reports at samples 100 and
1200 (1100 samples, scaled to 1200), so neither includes the set-up or the
summary. Rounds interleave the two; medians.
"""

from __future__ import annotations

import os
import statistics
import time
from dataclasses import replace

import rkctl
from rkctl import batch
from rkctl.engine import run_loops
from rkctl.runner import ResolvedRun, RunConfig, compile_run, run_closed_loop

ROUNDS = 15
BATCH = 64


def _python_loop_ms(cfg: RunConfig, k: rkctl.Kernels) -> tuple[float, float]:
    """(loop ms scaled to all samples, whole run ms) of the Python loop."""
    ticks: dict[int, int] = {}
    t0 = time.perf_counter_ns()
    res = run_closed_loop(cfg, kernels=k, progress=lambda n, N: ticks.setdefault(n, time.perf_counter_ns()))
    whole = (time.perf_counter_ns() - t0) * 1e-6
    N = res.summary["samples"]
    return (ticks[N] - ticks[100]) * 1e-6 * N / (N - 100), whole


def _c_loop_ms(cfg: RunConfig, k: rkctl.Kernels, shared: dict) -> tuple[float, float]:
    """(loop ms, whole run ms) of the C loop."""
    run = compile_run(ResolvedRun.resolve(cfg, k), shared=shared)
    t0 = time.perf_counter_ns()
    run_loops(run.loop.model, [run.loop])
    loop = (time.perf_counter_ns() - t0) * 1e-6
    t0 = time.perf_counter_ns()
    run_closed_loop(cfg, kernels=k)
    return loop, (time.perf_counter_ns() - t0) * 1e-6


def run() -> str:
    k = rkctl.load("tts")
    cfg = RunConfig(model="tts", controller="narma-l2", case="nominal", mode="fused")
    shared: dict = {}
    py_cfg = replace(cfg, mode="fused-python")
    _c_loop_ms(cfg, k, shared)  # warm up
    _python_loop_ms(py_cfg, k)
    py, c = [], []
    for _ in range(ROUNDS):
        py.append(_python_loop_ms(py_cfg, k))
        c.append(_c_loop_ms(cfg, k, shared))
    py_loop, py_whole = statistics.median(v[0] for v in py), statistics.median(v[1] for v in py)
    c_loop, c_whole = statistics.median(v[0] for v in c), statistics.median(v[1] for v in c)

    configs = [RunConfig(model="tts", controller="narma-l2", case="noise", mode="fused", seed=s) for s in range(BATCH)]
    batch.run(k, configs[:4])  # warm up
    rates, cpu = {}, {}
    for threads in (1, 2):
        times, cpus = [], []
        for _ in range(5):
            t0, c0 = time.perf_counter(), time.process_time()
            batch.run(k, configs, chunk=16, threads=threads)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        rates[threads] = BATCH / statistics.median(times)
        cpu[threads] = BATCH / statistics.median(cpus)
    engine_only, engine_cpu = [], []  # the C calls alone: prepared runs, no summaries
    for _ in range(5):
        prepared = [compile_run(ResolvedRun.resolve(c, k), shared=shared, timed=False) for c in configs]
        t0, c0 = time.perf_counter(), time.process_time()
        run_loops(prepared[0].loop.model, [p.loop for p in prepared])
        engine_only.append(time.perf_counter() - t0)
        engine_cpu.append(time.process_time() - c0)
    rates["engine"] = BATCH / statistics.median(engine_only)
    cpu["engine"] = BATCH / statistics.median(engine_cpu)
    cores = min(2, os.cpu_count() or 1)
    return "\n".join([
        "## Closed loop in C and batch engine",
        "",
        f"TTS-A nominal, RK-NARMA-L2 fused, 1200 samples; medians of {ROUNDS} interleaved rounds. Loop only: the Python loop between",
        "its progress reports (samples 100 to 1200, scaled to 1200), the C loop around `rkctl.engine.run_loops`.",
        "",
        "| | loop [ms] | per sample [µs] | whole `run_closed_loop` [ms] |",
        "| --- | ---: | ---: | ---: |",
        f"| Python loop (mode `fused-python`) | {py_loop:.1f} | {1e3 * py_loop / 1200:.1f} | {py_whole:.1f} |",
        f"| **C loop** (mode `fused`, the default) | **{c_loop:.2f}** | {1e3 * c_loop / 1200:.2f} | {c_whole:.1f} |",
        f"| ratio | {py_loop / c_loop:.1f}x | | |",
        "",
        f"Batch engine (`rkctl.batch.run`), {BATCH} TTS-A noise runs (seeds 0..{BATCH - 1}), 1200 samples each, chunks of 16, summaries included:",
        "",
        "| threads | runs/s (wall clock) | runs/s per core (wall clock / cores used) | runs per CPU second |",
        "| ---: | ---: | ---: | ---: |",
        f"| 1 | {rates[1]:.1f} | **{rates[1]:.1f}** | {cpu[1]:.1f} |",
        f"| 2 | {rates[2]:.1f} | {rates[2] / cores:.1f} | {cpu[2]:.1f} |",
        f"| 1, the C call alone (runs prepared beforehand, no summaries) | {rates['engine']:.1f} | {rates['engine']:.1f} | {cpu['engine']:.1f} |",
        "",
        "Runs per CPU second (this process's CPU time, all threads) is what one fully used core does, whatever else the machine runs.",
        "",
        f"Load average while measuring: {os.getloadavg()[0]:.1f} on {os.cpu_count()} logical cores.",
        "",
    ])


if __name__ == "__main__":
    print(run())
