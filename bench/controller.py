"""Per-step controller time: the Python runtime on compiled kernels vs calling SX Functions."""

from __future__ import annotations

import statistics
import time

import casadi as ca
import numpy as np

import rkctl
from rkctl.control.registry import PAPER_CONTROLLERS
from rkctl.codegen import load_plant
from rkctl.codegen.kernel_specs import controller_kernels, model_symbols
from rkctl.algebra.correction import corrected_input, safe_command
from rkctl.algebra.kalman import predict_covariance, update_sequential
from rkctl.algebra.parameter import estimator_update
from rkctl.algebra.narma import narma_candidate
from rkctl.algebra.ops import FLOAT
from rkctl.loop import ClosedLoop
from rkctl.runner import RunConfig, run_closed_loop

from .timing import fmt_ns


def _sx_provider(fn: ca.Function):
    """A kernel callable on flat floats that evaluates the SX Function (the naive path)."""
    sizes = [fn.nnz_in(i) for i in range(fn.n_in())]

    def call(*vals: float) -> list[float]:
        args, off = [], 0
        for n in sizes:
            args.append(np.array(vals[off:off + n]))
            off += n
        return np.concatenate([np.asarray(o).ravel(order="F") for o in fn(*args)]).tolist()

    return call


def _naive_step_us(kernels: rkctl.Kernels, repeats: int = 300) -> float:
    """Median time of one full NARMA-L2 step with SX Functions and the plain loop algebra [µs]."""
    plant = load_plant(kernels.model)
    sx = {k.key: _sx_provider(k.function) for k in controller_kernels(model_symbols(plant, list(kernels.theta_names), kernels.eps), kernels.kmax)}
    x = [0.29, 0.14, 0.1429]
    u = [0.752e-4, 0.167e-4]
    th = [0.52]
    P = [1e-6, 0, 0, 0, 1e-6, 0, 0, 0, 1e-6]
    Q = [1e-8, 0, 0, 0, 1e-8, 0, 0, 0, 1e-8]
    lam = list(kernels.manifest.settings["lam"])
    lo, hi = list(kernels.u_lo), list(kernels.u_hi)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        out = sx["ekf_predict"](*x, *u, *th)
        Pp = predict_covariance(out[3:12], P, Q, 3)
        xh, Pu, _ = update_sequential(FLOAT, out[:3], Pp, out[15:18], out[18:27], x, [1, 1, 1], [1e-8] * 3, [-1] * 3, [1] * 3, float("inf"), 3, 3)
        th2, _ = estimator_update(FLOAT, th, xh, out[:3], out[12:15], 0.5, 1e-7, 1e-9, [0.05], [1.5], 3, 1)
        us, _ = narma_candidate(FLOAT, sx["predict_1"], xh, th2, [0.0, 0.0], [0.3, 0.145], lo, hi, 2, 2)
        un, _ = corrected_input(FLOAT, sx["predict_1"], xh, th2, us, u, [0.3, 0.145], lam, 1, 1, lo, hi, 2, 2)
        safe_command(FLOAT, un, u, lo, hi)
        times.append((time.perf_counter_ns() - t0) * 1e-3)
    return statistics.median(times)


def _replay_us(kernels: rkctl.Kernels, run, mode: str) -> np.ndarray:
    """Per-sample step times [µs] of a ClosedLoop in ``mode`` replaying a run's measurements (samples 1..N-1)."""
    loop = ClosedLoop(kernels, run.config.controller, run.settings, x0=run.scenario.x0, u_init=run.scenario.u_init, mode=mode)
    ms = run.data["m"].tolist()
    pre = [run.scenario.preview(n, loop.K) for n in range(len(ms))]
    t = np.empty(len(ms))
    clock = time.perf_counter_ns
    for n, m in enumerate(ms):
        t0 = clock()
        loop.step(m, pre[n])
        t[n] = (clock() - t0) * 1e-3
    return t[1:]


def run(model: str = "tts") -> str:
    kernels = rkctl.load(model)
    rows = []
    for ctrl in PAPER_CONTROLLERS:
        ref = run_closed_loop(RunConfig(model=model, controller=ctrl, case="nominal"), kernels=kernels)
        for label, how in (("object", "object"), ("object, traced Python", "traced"), ("fused", "fused")):
            # three interleaved rounds of the same closed loop (TTS-A nominal); fused: per-sample times of the runner
            # (mode "fused-python": the step as ClosedLoop.step takes it from Python; the C loop times the C call alone: bench/batch.py)
            parts = []
            for _ in range(3):
                if how == "fused":
                    cfg = RunConfig(model=model, controller=ctrl, case="nominal", mode="fused-python")
                    parts.append(run_closed_loop(cfg, kernels=kernels).data["t_ctrl_us"][1:])
                else:
                    parts.append(_replay_us(kernels, ref, how))
            t = np.concatenate(parts)
            rows.append((f"{ctrl} ({label})", float(np.median(t)), float(np.percentile(t, 99)), float(np.max(t))))
    naive = _naive_step_us(kernels)
    n_med, n_p99 = rows[0][1], rows[0][2]
    t_med = rows[1][1]
    f_med, f_p99 = rows[2][1], rows[2][2]
    out = [
        "## Controller step",
        "",
        "Full step per sample = EKF predict + update + estimator + controller (candidate + Gauss-Newton",
        "correction + clipping), measured inside the closed loop of TTS-A nominal (3 x 1199 samples), in µs.",
        "Object mode (`object`, the default, compiled objects): RKEKF (predict, update), SensorMonitor, RKEstimator and the controller",
        "each call their own generated C step (`<model>_objects.c`, `codegen/object_trace.py`), five calls per sample,",
        "the objects kept separate. Object mode, traced Python (`object, traced Python`; mode `traced`): the same algebra traced once into",
        "straight-line Python on floats (`rkctl/algebra/trace.py`) around the kernel calls. Both replay the measurements of",
        "the same closed loop. Fused mode (`RunConfig(mode=\"fused\")`, `rkctl run --mode fused`): one generated C function",
        "per controller, one call per step. All three give the same bits (tests/test_fused.py, tests/test_objects.py).",
        "",
        "| controller | median | p99 | max |",
        "|---|---:|---:|---:|",
        *[f"| {c} | {fmt_ns(m)} | {fmt_ns(p)} | {fmt_ns(x)} |" for c, m, p, x in rows],
        "",
        f"Naive path for comparison (same algebra as plain loops, kernels as CasADi SX Functions called with numpy "
        f"arrays): median **{naive:,.0f} µs** per NARMA-L2 step, **{naive / n_med:.0f} x** the object mode's {n_med:.1f} µs "
        f"and **{naive / f_med:.0f} x** the fused mode's {f_med:.1f} µs. Compiled objects against the traced Python: "
        f"**{t_med / n_med:.1f} x** faster.",
        "",
        f"Targets (whole NARMA-L2 sample in object mode, median <= 5 µs and p99 <= 10 µs): "
        f"**{'met' if n_med <= 5 and n_p99 <= 10 else 'NOT met'}** ({n_med:.1f} / {n_p99:.1f} µs); fused mode ("
        f"<= 10 / 20 µs) **{'met' if f_med <= 10 and f_p99 <= 20 else 'NOT met'}** ({f_med:.1f} / {f_p99:.1f} µs), on this machine.",
        "",
    ]
    return "\n".join(out)
