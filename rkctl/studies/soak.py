"""Soak run: a very long closed loop, streamed, with its invariants checked every sample.

The sample is :class:`rkctl.loop.ClosedLoop`'s, as in :func:`rkctl.runner.run_closed_loop`, on the same objects
(:class:`~rkctl.sim.simulator.PlantSimulator`, :class:`~rkctl.sim.sensors.Sensors`,
:class:`~rkctl.estimation.ekf.RKEKF`, :class:`~rkctl.estimation.estimator.RKEstimator`, the
controller) or, with ``mode="fused"``, with the fused C controller step
(:class:`rkctl.control.fused.FusedController`) in place of the three Python objects;
nothing is recorded per sample, only running extrema and counters, so 10⁶
samples need constant memory. The scenario's reference is
repeated periodically (after its last sample comes its first again), so the
loop keeps seeing set-point changes; noise comes from one seeded generator.

Checked every sample:

- every value the loop produces is finite: command u, state estimate x̂,
  covariance P, parameter estimate θ̂ and the true state;
- P is positive definite (a Cholesky factorisation succeeds with pivots > 0)
  and bounded (its largest diagonal entry is tracked; for a positive
  definite P the largest eigenvalue lies between it and the trace);
- θ̂ lies within its bounds and u within the input bounds.

Every ``eig_every`` samples the eigenvalues of P are computed with NumPy for
the report. Memory, three ways:

- ``sys.getallocatedblocks()`` (every live CPython memory block, no tracing
  cost) after ``warmup`` samples and at the end of the whole run;
- the resident set size (Linux ``/proc/self/statm``) at the same two points;
- :mod:`tracemalloc` over the last ``trace_window`` samples (tracing makes
  each sample ~20x slower, so it does not run for all 10⁶): the traced size
  a fifth into the window against the size at the end. A leak of one small
  object per sample shows as > 100 kB there.
"""

from __future__ import annotations

import math
import os
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from rkctl.algebra.decode import sensor_health
from rkctl.algebra.fdi import memory_size
from rkctl.control.registry import FUSED
from rkctl.loop import ClosedLoop
from rkctl.model.kernels import Kernels
from rkctl.model.store import load
from rkctl.settings.presets import PAPER
from rkctl.settings import Settings
from rkctl.sim.scenario import scenario_from_manifest
from rkctl.sim.sensors import Sensors
from rkctl.sim.simulator import PlantSimulator
from rkctl.studies.soak_report import SoakReport

__all__ = ["SoakReport", "soak", "min_cholesky_pivot"]


def min_cholesky_pivot(P: Sequence[float], n: int) -> float:
    """Smallest pivot of the Cholesky factorisation of the symmetric flat n x n ``P``.

    Positive iff P is positive definite; ``-inf`` when a pivot is not positive
    (the factorisation stops there) and NaN propagates as ``-inf``.
    """
    L = [0.0] * (n * n)
    smallest = math.inf
    for j in range(n):
        d = P[j * n + j]
        for k in range(j):
            d -= L[j * n + k] * L[j * n + k]
        if not d > 0.0:
            return -math.inf
        smallest = min(smallest, d)
        ljj = math.sqrt(d)
        L[j * n + j] = ljj
        for i in range(j + 1, n):
            s = P[i * n + j]
            for k in range(j):
                s -= L[i * n + k] * L[j * n + k]
            L[i * n + j] = s / ljj
    return smallest


def _check_args(samples: int, warmup: int, trace_window: int | None, eig_every: int, controller: str, mode: str) -> int:
    """The arguments checked (``ValueError`` naming one); returns the trace window."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"samples: expected an integer >= 1 [samples], got {samples!r}")
    if isinstance(warmup, bool) or not isinstance(warmup, int) or warmup < 0:
        raise ValueError(f"warmup: expected an integer >= 0 [samples], got {warmup!r}")
    if trace_window is None:
        trace_window = min(5000, samples)
    if isinstance(trace_window, bool) or not isinstance(trace_window, int) or not 0 <= trace_window <= samples:
        raise ValueError(f"trace_window: expected an integer in 0..samples [samples], got {trace_window!r}")
    if isinstance(eig_every, bool) or not isinstance(eig_every, int) or eig_every < 1:
        raise ValueError(f"eig_every: expected an integer >= 1 [samples], got {eig_every!r}")
    if controller not in FUSED:
        raise ValueError(f"controller: expected one of {', '.join(FUSED)}, got {controller!r}")
    if mode not in ("object", "fused"):
        raise ValueError(f"mode: expected 'object' (the Python classes) or 'fused' (the fused C step, rkctl.control.fused), got {mode!r}")
    return trace_window


class _Invariants:
    """The checks of one sample, accumulated into a :class:`SoakReport`; the sensor FDI's memory decoded per block."""

    BLOCK = 10_000

    def __init__(self, rep: SoakReport, k: Kernels, st: Settings, eig_every: int):
        self.rep, self.k, self.eig_every = rep, k, eig_every
        self.nx, self.ny, self.nth = k.nx, k.ny, k.ntheta
        self.u_lo, self.u_hi = list(k.u_lo), list(k.u_hi)
        self.th_lo, self.th_hi = st.theta_lo, st.theta_hi
        self.th_min, self.th_max = [math.inf] * self.nth, [-math.inf] * self.nth
        self.bias_samples = st.fdi_bias_samples
        self.mem = np.zeros((self.BLOCK, memory_size(k.nm)))
        self.filled = 0
        self.was_faulty = False

    def sample(self, n: int, loop: ClosedLoop, u: Sequence[float], x_true: Sequence[float], y: Sequence[float], r: Sequence[float]) -> None:
        """Check sample ``n``."""
        rep, nx = self.rep, self.nx
        x_hat, theta, P = loop.x_hat, loop.theta, loop.P
        _, _, status, mem = loop.raw_outputs()
        if not math.isfinite(sum(u) + sum(x_hat) + sum(theta) + sum(P) + sum(x_true)):
            rep.nonfinite_samples += 1
            if rep.first_nonfinite is None:
                rep.first_nonfinite = n
        piv = min_cholesky_pivot(P, nx)
        if piv <= 0.0:
            rep.not_pd_samples += 1
        elif piv < rep.min_cholesky_pivot:
            rep.min_cholesky_pivot = piv
        dmax = max(P[j * nx + j] for j in range(nx))
        if not dmax <= rep.max_P_diagonal:  # NaN too
            rep.max_P_diagonal = dmax
        for j in range(self.nth):
            v = theta[j]
            rep.theta_out_of_bounds += not self.th_lo[j] <= v <= self.th_hi[j]
            self.th_min[j], self.th_max[j] = min(self.th_min[j], v), max(self.th_max[j], v)
        rep.u_out_of_bounds += any(not lo <= v <= hi for v, lo, hi in zip(u, self.u_lo, self.u_hi))
        rep.fallback_samples += status[1] == 0  # all_finite (rkctl.algebra.steps.status_names)
        rep.max_abs_error = max(rep.max_abs_error, max(abs(r[q] - y[q]) for q in range(self.ny)))
        if n % self.eig_every == 0:
            eig = np.linalg.eigvalsh(np.array(P).reshape(nx, nx))
            rep.P_eig_min = min(rep.P_eig_min, float(eig[0]))
            rep.P_eig_max = max(rep.P_eig_max, float(eig[-1]))
        self.mem[self.filled] = mem
        self.filled += 1
        if self.filled == self.BLOCK:
            self.flush()

    def flush(self) -> None:
        """Count the sensor alarms of the memories recorded since the last flush (no sensor is faulty in a soak)."""
        if not self.filled:
            return
        codes, _, _ = sensor_health(self.mem[: self.filled], self.bias_samples, self.k.nm)
        faulty = (codes != 0).any(axis=1)
        self.rep.sensor_alarm_samples += int(faulty.sum())
        starts = faulty & ~np.concatenate([[self.was_faulty], faulty[:-1]])
        self.rep.sensor_alarms += int(starts.sum())
        self.was_faulty = bool(faulty[-1])
        self.filled = 0


def soak(
    model: str = "tts",
    *,
    controller: str = "narma-l2",
    case: str | None = None,
    samples: int = 10**6,
    seed: int = 0,
    kernels: Kernels | None = None,
    warmup: int = 2000,
    trace_window: int | None = None,
    eig_every: int = 1000,
    cache_dir: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    mode: str = "object",
) -> SoakReport:
    """Run ``samples`` closed-loop samples of ``case`` and check the invariants every sample.

    Parameters
    ----------
    model, controller, case, seed
        As in :class:`rkctl.runner.RunConfig` (settings: the plant's, with the case's overrides);
        default case: the scenario's first with measurement noise (else its first).
    samples : int
        Number of samples (>= 1).
    warmup : int
        Samples before the memory baseline is taken (caches, first-call allocations).
    trace_window : int, optional
        Run :mod:`tracemalloc` over the last this many samples (0: not at all;
        default: 5000, or all samples if fewer).
    eig_every : int
        Period of the NumPy eigenvalue check of P [samples].
    progress : callable, optional
        ``progress(n, samples)`` every 100 000 samples.
    mode : {"object", "fused"}
        The runner's Python objects, or the fused C controller step
        (:class:`rkctl.control.fused.FusedController`) between the same plant and sensors.
    """
    trace_window = _check_args(samples, warmup, trace_window, eig_every, controller, mode)
    k = kernels if kernels is not None else load(model, cache_dir=cache_dir)
    man = k.manifest
    sc = scenario_from_manifest(man)
    cs = sc.case(case or _noisy_case(sc))
    st = Settings.resolve(man, PAPER, names=("settings",), case=cs)  # the paper's estimator, as docs/faults.md measured it
    sim = PlantSimulator(man, sc.x0, params=cs.param_functions(), cache_dir=cache_dir)
    sensors = Sensors(k.measurements, cs.noise_std, seed=seed)
    ref = sc.reference.tolist()
    period = len(ref)
    previews = [[v for kk in range(1, st.horizon + 1) for v in ref[(i + kk) % period]] for i in range(period)]
    rep = SoakReport(k.model, controller, cs.name, samples, seed, mode=mode, warmup=min(warmup, samples), traced_window=trace_window)
    trace_from = samples - trace_window if trace_window else -1
    trace_base = trace_from + trace_window // 5 if trace_window else -1
    spans = [s.hi - s.lo for s in k.states if math.isfinite(s.hi - s.lo)]
    rep.P_bound = max(float(np.array(st.P0).reshape(k.nx, k.nx).diagonal().max()), max(spans, default=1.0) ** 2)
    check = _Invariants(rep, k, st, eig_every)
    u_prev = list(sc.u_init)
    loop = ClosedLoop(k, controller, st, x0=sc.x0, u_init=sc.u_init, mode=mode, cache_dir=cache_dir)
    t_start, t_trace = time.perf_counter(), 0.0
    for n in range(samples):
        if n == rep.warmup:
            rep.blocks_after_warmup, rep.rss_after_warmup_bytes = sys.getallocatedblocks(), _rss_bytes()
        if n == trace_from:
            tracemalloc.start()
            t_trace = time.perf_counter()
        elif n == trace_base:
            rep.traced_start_bytes = tracemalloc.get_traced_memory()[0]
        y, m_true = sim.outputs(u_prev)
        u = loop.step(sensors.measure(n * k.Ts, m_true), previews[n % period])  # r[n+1..n+K]: the reference repeats with its period
        check.sample(n, loop, u, sim.state, y, ref[n % period])
        sim.make_step(u)
        u_prev = u
        if progress is not None and (n + 1) % 100_000 == 0:
            progress(n + 1, samples)
    check.flush()
    if trace_window:
        rep.traced_at_end_bytes, rep.traced_peak_bytes = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rep.traced_s = time.perf_counter() - t_trace
    rep.elapsed_s = time.perf_counter() - t_start
    _finish(rep, check, samples)
    return rep


def _noisy_case(sc: Any) -> str:
    """The scenario's first case with measurement noise, else its first."""
    return next((c.name for c in sc.cases.values() if any(v > 0 for v in c.noise_std.values())), next(iter(sc.cases)))


def _finish(rep: SoakReport, check: _Invariants, samples: int) -> None:
    """The memory at the end (and after the warm-up when the run was no longer) and the θ̂ range, into the report."""
    if samples == rep.warmup:
        rep.blocks_after_warmup, rep.rss_after_warmup_bytes = sys.getallocatedblocks(), _rss_bytes()
    rep.blocks_at_end, rep.rss_at_end_bytes = sys.getallocatedblocks(), _rss_bytes()
    rep.theta_min, rep.theta_max = check.th_min, check.th_max


def _rss_bytes() -> int | None:
    """Resident set size [bytes] from /proc/self/statm (Linux), else None."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return None
