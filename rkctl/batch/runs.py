"""Many closed loops of one model, a chunk of them per C call, on a pool of threads."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from rkctl.engine import run_loops
from rkctl.model.kernels import Kernels
from rkctl.model.store import load
from rkctl.runner import CompiledRun, ResolvedRun, RunConfig, compile_run, result_of

__all__ = ["BatchRun", "run"]


@dataclass(frozen=True)
class BatchRun:
    """One run of a batch: what was run, its summary and (if asked for) its samples.

    Attributes
    ----------
    config : RunConfig
        The configuration as given.
    summary : dict
        As :func:`rkctl.runner.run_closed_loop` gives it (J and its parts, flags, settings).
    data : dict of ndarray or None
        The samples, as ``RunResult.data`` (``trajectories=True``), else None.
    """

    config: RunConfig
    summary: dict[str, Any]
    data: dict[str, np.ndarray] | None


def _positive(value: Any, name: str, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}: expected a positive integer ({what}), got {value!r}")
    return int(value)


def _kernels(model: str | Kernels, cache_dir: str | Path | None) -> Kernels:
    if isinstance(model, Kernels):
        return model
    if isinstance(model, (str, Path)):
        return load(str(model), cache_dir=cache_dir)
    raise ValueError(f"model: expected a model name or folder or loaded Kernels, got {type(model).__name__}")


def _check_configs(configs: Sequence[RunConfig], k: Kernels) -> None:
    if isinstance(configs, (str, bytes, RunConfig)) or not isinstance(configs, Sequence):
        raise ValueError(f"configs: expected a sequence of RunConfig, got {type(configs).__name__}")
    for i, c in enumerate(configs):
        if not isinstance(c, RunConfig):
            raise ValueError(f"configs[{i}]: expected a RunConfig, got {type(c).__name__}")
        if c.model not in (k.model, str(k.manifest.directory)):
            raise ValueError(f"configs[{i}]: model {c.model!r} is not the batch's model {k.model!r}")
        if c.mode == "fused-python":
            raise ValueError(f"configs[{i}]: mode 'fused-python' asks for the Python loop; the batch runs the C loop (use 'fused')")


def _plant_params(plant_params: Sequence[Mapping[str, Any] | None] | None, n: int) -> Sequence[Mapping[str, Any] | None]:
    if plant_params is None:
        return [None] * n
    if isinstance(plant_params, (str, bytes, Mapping)) or not isinstance(plant_params, Sequence) or len(plant_params) != n:
        got = len(plant_params) if isinstance(plant_params, Sequence) else type(plant_params).__name__
        raise ValueError(f"plant_params: expected one mapping (or None) per config ({n}), got {got}")
    return plant_params


def _prepare(i: int, config: RunConfig, k: Kernels, plant_params: Mapping[str, Any] | None, shared: dict[Any, Any],
             cache_dir: str | Path | None, timed: bool) -> CompiledRun:
    """Run ``i`` resolved and laid out for the C loop (runs that differ only in their seed share what they resolve to)."""
    try:
        cfg = replace(config, mode="fused")
        key = ("resolved", repr(replace(cfg, seed=0)))
        if plant_params is None:
            base = shared[key] = shared.get(key) or ResolvedRun.resolve(cfg, k)
            resolved = replace(base, config=cfg)
        else:
            resolved = ResolvedRun.resolve(cfg, k, plant_params=plant_params)
        out = compile_run(resolved, cache_dir=cache_dir, shared=shared, timed=timed)
    except ValueError as exc:
        raise ValueError(f"configs[{i}]: {exc}") from exc
    if out is None:
        raise ValueError(f"configs[{i}]: this run cannot run in the C loop (a controller without a fused step, a sensor fault "
                         "the C loop does not apply, or no C compiler for the engine)")
    return out


def _result(i: int, config: RunConfig, run: CompiledRun, trajectories: bool) -> BatchRun:
    """Run ``i`` after the C loop: checked as ``rkctl run`` would have, summarised."""
    try:
        run.loop.check()
    except ValueError as exc:
        raise ValueError(f"configs[{i}]: {exc}") from exc
    res = result_of(run.run, run.loop.result(), engine="c")
    return BatchRun(config, res.summary, res.data if trajectories else None)


def run(
    model: str | Kernels,
    configs: Sequence[RunConfig],
    *,
    chunk: int = 16,
    threads: int = 1,
    trajectories: bool = False,
    plant_params: Sequence[Mapping[str, Any] | None] | None = None,
    timed: bool = True,
    cache_dir: str | Path | None = None,
) -> list[BatchRun]:
    """Run B closed loops in C, ``chunk`` of them per call, each the same to the last bit as ``rkctl run``.

    Each configuration is resolved as :func:`rkctl.runner.run_closed_loop`
    resolves it (case, scenario, steps, seed, fault, tuning) and laid out for
    the C loop (:mod:`rkctl.engine`: noise drawn ahead from the same seeded
    generator as :class:`rkctl.sim.sensors.Sensors`, the plant's parameters per
    sample); one C call runs a chunk, with the GIL released, so ``threads``
    chunks run at once on as many cores. Summaries are computed afterwards in
    NumPy (:func:`rkctl.metrics.summarize`). Every run uses the fused step
    (the modes "object" and "traced" give the same samples: they run as "fused").

    Parameters
    ----------
    model : str or Kernels
        Generated model name or folder, or its loaded kernels.
    configs : sequence of RunConfig
        The runs; each ``config.model`` must name ``model``, its controller
        must have a fused step, ``mode`` must not be ``"fused-python"``.
    chunk : int
        Runs per C call.
    threads : int
        Chunks run at once (one core each).
    trajectories : bool
        Keep every run's samples (``BatchRun.data``); else only the summaries.
    plant_params : sequence of mapping, optional
        Per run, extra true-plant parameter overrides (constants or functions
        of t [s]; None for none), as ``run_closed_loop(plant_params=...)``.
    timed : bool
        Time each controller call in C (``t_ctrl_us`` and the summary's timing, about
        0.1 ms per 1200-sample run); else NaN.
    cache_dir : path, optional
        Library cache root.

    Returns
    -------
    list of BatchRun
        In the order of ``configs``.

    Raises
    ------
    ValueError
        A bad argument (named), a configuration that cannot run (``configs[i]: ...``)
        or a run that stopped as ``rkctl run`` would have.
    """
    k = _kernels(model, cache_dir)
    _check_configs(configs, k)
    chunk = _positive(chunk, "chunk", "runs per C call")
    threads = _positive(threads, "threads", "chunks run at once")
    plant_params = _plant_params(plant_params, len(configs))
    shared: dict[Any, Any] = {}

    def one_chunk(start: int) -> list[BatchRun]:
        idx = range(start, min(start + chunk, len(configs)))
        runs = [_prepare(i, configs[i], k, plant_params[i], shared, cache_dir, timed) for i in idx]
        for m in {id(r.loop.model): r.loop.model for r in runs}.values():
            run_loops(m, [r.loop for r in runs if r.loop.model is m], check=False)
        return [_result(i, configs[i], r, trajectories) for i, r in zip(idx, runs)]

    if configs:  # build the engine and bind the functions once, before any thread does
        _prepare(0, configs[0], k, plant_params[0], shared, cache_dir, timed)
    starts = range(0, len(configs), chunk)
    if threads == 1 or len(starts) == 1:
        parts = [one_chunk(s) for s in starts]
    else:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            parts = list(pool.map(one_chunk, starts))
    return [r for part in parts for r in part]
