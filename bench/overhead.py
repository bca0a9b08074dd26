"""Python overhead against the C it calls: CLI start-up, the array API, a run, a batch, a sweep, an object-mode sample.

Each path beside its floor, measured in this run (medians; ratios between numbers of the same run).
CLI commands run as child processes with bytecode caching on (as an installed rkctl has it), after one
warm-up call. With ``RKCTL_BENCH_BASELINE=<folder of another rkctl checkout>`` the same measurements are
first taken of that checkout (a child process with it first on ``PYTHONPATH``), as a "before" column.

Self-contained (no ``bench`` imports), so that it can measure another checkout: ``python bench/overhead.py --json``.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROUNDS = 7


def _child_env(baseline: str | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    if baseline:
        env["PYTHONPATH"] = baseline + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _cli(args: list[str], env: dict[str, str], cwd: str, rounds: int) -> tuple[float, float]:
    """(median wall s, median CPU s of the child) of ``python args`` after one warm-up."""
    walls, cpus = [], []
    for i in range(rounds + 1):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, *args], env=env, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if i:
            walls.append(wall)
            cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    return statistics.median(walls), statistics.median(cpus)


def _ns(fn, number: int = 20000, repeat: int = 15) -> float:
    for _ in range(number // 10):
        fn()
    rounds = []
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        for _ in range(number):
            fn()
        rounds.append((time.perf_counter_ns() - t0) / number)
    return statistics.median(rounds)


def measure_cli(baseline: str | None) -> dict[str, float]:
    env = _child_env(baseline)
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out["python_s"], out["python_cpu_s"] = _cli(["-c", "pass"], env, tmp, ROUNDS)
        out["numpy_s"], out["numpy_cpu_s"] = _cli(["-c", "import numpy"], env, tmp, ROUNDS)
        out["version_s"], out["version_cpu_s"] = _cli(["-m", "rkctl", "--version"], env, tmp, ROUNDS)
        run = ["-m", "rkctl", "run", "--controller", "narma-l2", "--case", "nominal", "--mode", "fused", "--no-plots", "--quiet",
               "--out", str(Path(tmp) / "run")]
        out["run_s"], out["run_cpu_s"] = _cli(run, env, tmp, ROUNDS)
        sweep = ["-m", "rkctl", "sweep", "--seeds", "0:32", "--case", "noise", "--no-plots", "--quiet", "--fresh"]
        out["sweep_s"], out["sweep_cpu_s"] = _cli([*sweep, "--out", str(Path(tmp) / "sw")], env, tmp, 3)
        out["sweep0_s"], out["sweep0_cpu_s"] = _cli([*sweep, "--workers", "0", "--out", str(Path(tmp) / "sw0")], env, tmp, 3)
    return out


def measure_api() -> dict[str, float]:
    """In this process: the array API, a run and a batch against the C inside them."""
    import numpy as np

    import rkctl
    from rkctl import batch
    from rkctl.engine import run_loops
    from rkctl.runner import ResolvedRun, RunConfig, compile_run, run_closed_loop

    k = rkctl.load("tts")
    x, u, th = np.array([0.3, 0.2, 0.25]), np.array([5e-5, 5e-5]), np.array([0.5])
    v = x.tolist() + u.tolist() + th.tolist()
    out: dict[str, float] = {}
    p1, sj = k.call("predict_1").fast, k.call("step_jac").fast
    out["predict_raw_ns"] = _ns(lambda: p1(*v))
    out["predict_ns"] = _ns(lambda: k.predict(x, u, th, 1))
    out["step_jac_raw_ns"] = _ns(lambda: sj(*v))
    out["step_jac_ns"] = _ns(lambda: k.step_jacobians(x, u, th))

    cfg = RunConfig(model="tts", controller="narma-l2", case="nominal", mode="fused")
    shared: dict = {}
    loops, wholes = [], []
    cpu = time.thread_time  # this thread's CPU time: a loaded machine's preemptions fall on the longer whole run, not on the work
    for i in range(3 * ROUNDS + 2):  # interleaved: the C loop of a prepared run, then a whole run_closed_loop
        prepared = compile_run(ResolvedRun.resolve(cfg, k), shared=shared)
        t0 = cpu()
        run_loops(prepared.loop.model, [prepared.loop])
        loop = cpu() - t0
        t0 = cpu()
        run_closed_loop(cfg, kernels=k)
        if i >= 2:
            loops.append(loop)
            wholes.append(cpu() - t0)
    out["c_loop_ms"], out["run_ms"] = 1e3 * statistics.median(loops), 1e3 * statistics.median(wholes)

    configs = [RunConfig(model="tts", controller="narma-l2", case="noise", mode="fused", seed=s) for s in range(32)]
    batch.run(k, configs[:4])
    walls, cpus, engine = [], [], []
    for _ in range(5):
        t0, c0 = time.perf_counter(), time.process_time()
        batch.run(k, configs, chunk=16, threads=1)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        prepared = [compile_run(ResolvedRun.resolve(c, k), shared=shared, timed=False) for c in configs]
        c0 = time.process_time()
        run_loops(prepared[0].loop.model, [p.loop for p in prepared])
        engine.append(time.process_time() - c0)
    out["batch_runs_s"] = len(configs) / statistics.median(walls)
    out["batch_runs_cpu_s"] = len(configs) / statistics.median(cpus)
    out["engine_runs_cpu_s"] = len(configs) / statistics.median(engine)

    for mode in ("object", "fused-python"):
        ts = [run_closed_loop(RunConfig(model="tts", controller="narma-l2", case="nominal", mode=mode), kernels=k).summary["t_ctrl_median_us"]
              for _ in range(3)]
        out[f"sample_{mode}_us"] = statistics.median(ts)
    return out


def measure(baseline: str | None = None) -> dict[str, float]:
    return {**measure_cli(baseline), **measure_api()}


def _baseline(path: str) -> dict[str, float]:
    """The same measurements of the checkout at ``path`` (a child process; this file's folder has no rkctl)."""
    with tempfile.TemporaryDirectory() as tmp:
        done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--json", "--baseline", path], env=_child_env(path), cwd=tmp,
                              check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _row(label: str, before: tuple[float | None, float | None], now: float, floor: float | None, fmt: str, target: str,
         met: bool | None) -> str:
    b = "" if before[0] is None else format(before[0], fmt)
    b_ratio = "" if before[0] is None or not before[1] else f"{before[0] / before[1]:.2f}"
    f = "" if floor is None else format(floor, fmt)
    ratio = "" if floor in (None, 0) else f"{now / floor:.2f}"
    verdict = "" if met is None else ("met" if met else "**NOT met**")
    return f"| {label} | {b} | {b_ratio} | **{format(now, fmt)}** | {f} | {ratio} | {target} | {verdict} |"


def measure_first_use() -> dict[str, float]:
    """The example reactor (examples/plants/cstr.py) generated afresh: rkctl.load into an empty cache (every group, in
    parallel) against the same compiler commands one after the other; the libraries compared byte for byte."""
    import hashlib

    from rkctl.model import build as B
    from rkctl.model.store import load

    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "rkctl", "codegen", str(root / "examples" / "plants" / "cstr.py"), "--out", tmp], check=True,
                       stdout=subprocess.DEVNULL, env=_child_env(None))
        man_dir = Path(tmp) / "cstr"
        from rkctl.model.store import load_manifest

        man = load_manifest(man_dir)
        t0 = time.perf_counter()
        load(man_dir, cache_dir=Path(tmp) / "cache", with_groups=[g for g in man.sources if g != "kernels"])  # every group, as the serial compiles
        parallel = time.perf_counter() - t0
        cmd = B.compiler_command()
        t0 = time.perf_counter()
        serial_libs = {g: B.compile_library(cmd, man.directory, man.sources[g]["c"], Path(tmp) / "serial" / f"{g}.so") for g in man.sources}
        serial = time.perf_counter() - t0
        same = all(hashlib.sha256(B.build_library(man, g, Path(tmp) / "cache").read_bytes()).digest()
                   == hashlib.sha256(lib.read_bytes()).digest() for g, lib in serial_libs.items())
    return {"first_use_s": parallel, "first_use_serial_s": serial, "first_use_same_bits": float(same)}


def run() -> str:
    base_dir = os.environ.get("RKCTL_BENCH_BASELINE")
    before = _baseline(base_dir) if base_dir else {}
    now = measure()
    first = measure_first_use()

    def b(key: str, floor: str | None = None) -> tuple[float | None, float | None]:
        return before.get(key), before.get(floor) if floor else None

    rows = [
        _row("`rkctl --version` wall [s] (floor: `python -c pass`)", b("version_s", "python_s"), now["version_s"], now["python_s"], ".3f", "<= 0.3 s",
             now["version_s"] <= 0.3),
        _row("`rkctl --version` CPU [s]", b("version_cpu_s", "python_cpu_s"), now["version_cpu_s"], now["python_cpu_s"], ".3f", "", None),
        _row("`rkctl run --mode fused`, 1200 samples, wall [s] (floor: `python -c 'import numpy'`)", b("run_s", "numpy_s"), now["run_s"], now["numpy_s"],
             ".3f", "<= 0.5 s", now["run_s"] <= 0.5),
        _row("`rkctl run --mode fused` CPU [s]", b("run_cpu_s", "numpy_cpu_s"), now["run_cpu_s"], now["numpy_cpu_s"], ".3f", "", None),
        _row("`rkctl sweep --seeds 0:32`, default engine, wall [s] (floor: `--workers 0`)", b("sweep_s", "sweep0_s"), now["sweep_s"], now["sweep0_s"], ".2f",
             "<= 1.5 s", now["sweep_s"] <= 1.5),
        _row("`kernels.predict(x, u, θ, K=1)` [ns] (floor: raw `call.fast`)", b("predict_ns", "predict_raw_ns"), now["predict_ns"], now["predict_raw_ns"], ",.0f",
             "<= 2.5x raw", now["predict_ns"] <= 2.5 * now["predict_raw_ns"]),
        _row("`kernels.step_jacobians` [ns] (floor: raw `call.fast`)", b("step_jac_ns", "step_jac_raw_ns"), now["step_jac_ns"], now["step_jac_raw_ns"], ",.0f",
             "<= 2,000 ns", now["step_jac_ns"] <= 2000),
        _row("`run_closed_loop`, 1200 samples, C engine, CPU [ms] (floor: the C loop alone)", b("run_ms", "c_loop_ms"), now["run_ms"], now["c_loop_ms"], ".2f",
             "<= 1.5x the C loop", now["run_ms"] <= 1.5 * now["c_loop_ms"]),
        _row("`rkctl.batch.run`, 1 thread, runs per CPU second (ceiling: `run_loops` alone)", b("batch_runs_cpu_s", "engine_runs_cpu_s"), now["batch_runs_cpu_s"],
             now["engine_runs_cpu_s"], ".1f", ">= 150", now["batch_runs_cpu_s"] >= 150),
        _row("`rkctl.batch.run`, 1 thread, runs/s wall clock", b("batch_runs_s"), now["batch_runs_s"], None, ".1f", "", None),
        _row("object-mode RK-NARMA-L2 sample, median of the run [µs] (beside: the fused C step from Python)", b("sample_object_us", "sample_fused-python_us"),
             now["sample_object_us"], now["sample_fused-python_us"], ".2f", "<= 3 µs", now["sample_object_us"] <= 3),
        _row("fused RK-NARMA-L2 step from Python (`make_step`), median of the run [µs]", b("sample_fused-python_us"), now["sample_fused-python_us"], None,
             ".2f", "<= 1.3 µs", now["sample_fused-python_us"] <= 1.3),
        _row("first use of the example reactor (cstr): `rkctl.load` into an empty cache [s] (floor: the same compiles one after the other)",
             (first["first_use_serial_s"], None), first["first_use_s"], first["first_use_serial_s"], ".1f", "<= 10 s, same bits",
             first["first_use_s"] <= 10 and first["first_use_same_bits"] == 1.0),
    ]
    head = "| path | before | before/its floor | now | floor | now/floor | target | |" + "\n| --- | ---: | ---: | ---: | ---: | ---: | --- | --- |"
    where = f" before: the checkout in `{Path(base_dir).name}`, measured first in this run;" if base_dir else ""
    return "\n".join([
        "## Python overhead against the C it calls",
        "",
        f"TTS, RK-NARMA-L2; CLI commands as child processes (bytecode cached, one warm-up; medians of {ROUNDS}, the sweep of 3), the rest",
        f"in this process (medians).{where} Wall times on a shared machine: the CPU rows and the ratios are what carries over.",
        "",
        head,
        *rows,
        "",
        f"First use: the libraries of the parallel build and of the serial compiles are {'byte-identical' if first['first_use_same_bits'] else 'DIFFERENT'};"
        " its before column is the serial compile time (what rkctl did before: one group at a time).",
        "",
        f"Load average while measuring: {os.getloadavg()[0]:.1f} on {os.cpu_count()} logical cores.",
        "",
    ])


if __name__ == "__main__":
    if "--json" in sys.argv:
        base = sys.argv[sys.argv.index("--baseline") + 1] if "--baseline" in sys.argv else None
        print(json.dumps(measure(base)))
    else:
        print(run())
