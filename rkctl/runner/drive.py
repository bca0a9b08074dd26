"""Driving a resolved run: the samples in Python (any plant) or in C (the built-in simulator, fused step).

Both fill one :class:`rkctl.record.Trajectory` and decode it the same way
(:func:`rkctl.record.decode`); to the last bit, the same samples.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rkctl.control.fused import FusedController
from rkctl.control.registry import FUSED
from rkctl.engine import CompiledModel, LoopRun, fault_table, run_loops
from rkctl.loop import ClosedLoop
from rkctl.model.build import CompilerNotFoundError
from rkctl.record import Trajectory, decode
from rkctl.runner.resolve import ResolvedRun
from rkctl.sim.plant_io import PlantIO, PlantStopped

__all__ = ["drive_python", "CompiledRun", "compile_run", "drive_c"]

Progress = Callable[[int, int], None]


def drive_python(run: ResolvedRun, plant: PlantIO, *, progress: Progress | None = None, keep_partial: bool = False,
                 cache_dir: str | Path | None = None) -> Trajectory:
    """The run's samples in the Python loop (:class:`rkctl.loop.ClosedLoop`) against ``plant``, recorded and decoded.

    Parameters
    ----------
    run : ResolvedRun
        What to run.
    plant : PlantIO
        The plant with its sensors (the simulator, a sensed FMU, a rig).
    progress : callable, optional
        ``progress(n, N)`` every 100 samples and at the end.
    keep_partial : bool
        On Ctrl-C or a plant that cannot go on (:class:`rkctl.sim.PlantStopped`), keep what was recorded instead of raising.
    cache_dir : path, optional
        Library cache root.
    """
    k, sc, cfg = run.kernels, run.scenario, run.config
    mode = "fused" if cfg.mode in ("fused", "fused-python") else cfg.mode
    options = {"schedule": cfg.input_file} if cfg.input_file is not None else None
    loop = ClosedLoop(k, cfg.controller, run.settings, x0=sc.x0, u_init=sc.u_init, mode=mode, cache_dir=cache_dir, controller_options=options)
    N = sc.steps
    tr = Trajectory.allocate(k, N)
    tr.array("t")[:] = np.arange(N) * k.Ts
    tr.array("r")[:] = sc.reference[:N]
    try:
        _samples(tr, plant, loop, run, progress)
    except (KeyboardInterrupt, PlantStopped) as exc:  # Ctrl-C / SIGTERM, or a plant that cannot go on (a lost rig)
        if not keep_partial:
            raise
        if isinstance(exc, PlantStopped):  # why it ended early (a lost rig, an open loop at a state bound)
            tr.stopped = str(exc)
    return decode(tr, k, bias_samples=run.settings.fdi_bias_samples, mask=loop.mask)


def _samples(tr: Trajectory, plant: PlantIO, loop: ClosedLoop, run: ResolvedRun, progress: Progress | None) -> None:
    """Read, step, record, write: every sample, counting the recorded ones in ``tr.done``."""
    sc, K = run.scenario, loop.K
    a = {name: tr.array(name) for name in ("y", "m_true", "m", "u", "ustar", "du", "x_hat", "x", "theta_hat", "theta_true",
                                           "t_ctrl_us", "status", "fdi_mem", "P", "clipped")}
    N = tr.steps
    says_clipped = getattr(plant, "clipped", None) is not None  # a simulated plant says where it held a state at a bound
    for n in range(N):
        rd = plant.read()
        if rd.restart:  # after a gap, a restarted or reset plant: the estimate starts again from this reading
            loop.restart()
        r_preview = sc.preview(n, K)
        t0 = time.perf_counter_ns()
        u = loop.step(rd.m, r_preview)
        a["t_ctrl_us"][n] = (time.perf_counter_ns() - t0) * 1e-3
        ustar, du, status, mem = loop.raw_outputs()
        for name, v in (("y", rd.y), ("m_true", rd.m_true), ("x", rd.x), ("theta_true", rd.theta)):
            if v is not None:  # what the plant does not report stays NaN (a real rig may not know its true outputs)
                a[name][n] = v
        a["m"][n], a["u"][n], a["ustar"][n], a["du"][n] = rd.m, u, ustar, du
        a["x_hat"][n], a["theta_hat"][n], a["status"][n], a["fdi_mem"][n] = loop.x_hat, loop.theta, status, mem
        a["P"][n] = loop.P
        tr.done = n + 1
        applied = plant.write(u)
        if says_clipped:
            a["clipped"][n] = plant.clipped
        if applied is not None:  # the plant applied another command (a rig's watchdog fallback): record it, predict with it
            a["u"][n] = applied
            loop.override_command(applied)
        if progress is not None and (n % 100 == 99 or n == N - 1):
            progress(n + 1, N)


@dataclass(frozen=True)
class CompiledRun:
    """A resolved run laid out for the C loop (:mod:`rkctl.engine`).

    Attributes
    ----------
    run : ResolvedRun
        What is run.
    loop : LoopRun
        Its inputs and records (run it with :func:`rkctl.engine.run_loops`).
    """

    run: ResolvedRun
    loop: LoopRun


def compile_run(run: ResolvedRun, *, cache_dir: str | Path | None = None, shared: dict[Any, Any] | None = None,
                timed: bool = True) -> CompiledRun | None:
    """``run`` against the built-in simulator laid out for the C loop; None where the Python loop must run it.

    None when the mode is not ``fused``, a sensor fault is not one of
    :mod:`rkctl.sim.faults`, or no C compiler can build the engine.

    Parameters
    ----------
    run : ResolvedRun
        What to run.
    cache_dir : path, optional
        Library cache root.
    shared : dict, optional
        The bound functions and fused controllers built so far, keyed by what
        they depend on; pass one dict to many calls to build each once (:func:`rkctl.batch.run`).
    timed : bool
        Time each controller call (``t_ctrl_us``; else NaN).
    """
    cfg, k = run.config, run.kernels
    if cfg.mode != "fused" or cfg.controller not in FUSED:
        return None
    sensors = run.sensors()
    if fault_table(sensors.faults) is None:
        return None
    shared = {} if shared is None else shared
    try:
        key = ("model", k.model, cfg.controller)
        model = shared[key] = shared.get(key) or CompiledModel(k, cfg.controller, cache_dir=cache_dir)
    except CompilerNotFoundError:
        return None
    sc = run.scenario
    key = ("fused", k.model, cfg.controller, repr(run.settings.as_dict()), tuple(sc.x0), tuple(sc.u_init))
    fused = shared[key] = shared.get(key) or FusedController(k, cfg.controller, settings=run.settings, x0=sc.x0, u_init=sc.u_init,
                                                             cache_dir=cache_dir)
    return CompiledRun(run, LoopRun(model, fused, sc, dict(run.params), sensors, timed=timed))


def drive_c(compiled: CompiledRun, *, progress: Progress | None = None, keep_partial: bool = False) -> Trajectory:
    """Run a compiled run in the C loop (segments of 100 samples with ``progress``), recorded and decoded.

    Parameters
    ----------
    compiled : CompiledRun
        The run.
    progress : callable, optional
        ``progress(n, N)`` after each segment.
    keep_partial : bool
        On Ctrl-C between two segments, keep what was recorded instead of raising.
    """
    loop = compiled.loop
    try:
        run_loops(loop.model, [loop], samples=100 if progress is not None else 10_000, progress=progress)
    except KeyboardInterrupt:  # Ctrl-C between two segments: what was recorded
        if not keep_partial:
            raise
    return loop.result()
