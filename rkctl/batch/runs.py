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
from rkctl.runner import CompiledRun, RunConfig, compile_run, compiled_result, resolve_run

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
    NumPy (:func:`rkctl.runner.summarize`). Every run uses the fused step
    (``mode`` "object" gives the same samples: it runs as "fused").

    Parameters
    ----------
    model : str or Kernels
        Generated model name or folder, or its loaded kernels.
    configs : sequence of RunConfig
        The runs; each ``config.model`` must name ``model``, its controller
        must have a fused step, ``engine`` must not be ``"python"``.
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
        or a run that stopped as ``rkctl run`` would have (a non-finite command).
    """
    if isinstance(model, Kernels):
        k = model
    elif isinstance(model, (str, Path)):
        k = load(str(model), cache_dir=cache_dir)
    else:
        raise ValueError(f"model: expected a model name or folder or loaded Kernels, got {type(model).__name__}")
    if isinstance(configs, (str, bytes, RunConfig)) or not isinstance(configs, Sequence):
        raise ValueError(f"configs: expected a sequence of RunConfig, got {type(configs).__name__}")
    for i, c in enumerate(configs):
        if not isinstance(c, RunConfig):
            raise ValueError(f"configs[{i}]: expected a RunConfig, got {type(c).__name__}")
        if c.model not in (k.model, str(k.manifest.directory)):
            raise ValueError(f"configs[{i}]: model {c.model!r} is not the batch's model {k.model!r}")
        if c.engine == "python":
            raise ValueError(f"configs[{i}]: engine 'python' asks for the Python loop; the batch runs the C loop (use 'auto' or 'c')")
    chunk = _positive(chunk, "chunk", "runs per C call")
    threads = _positive(threads, "threads", "chunks run at once")
    if plant_params is None:
        plant_params = [None] * len(configs)
    elif isinstance(plant_params, (str, bytes, Mapping)) or not isinstance(plant_params, Sequence) or len(plant_params) != len(configs):
        n = len(plant_params) if isinstance(plant_params, Sequence) else type(plant_params).__name__
        raise ValueError(f"plant_params: expected one mapping (or None) per config ({len(configs)}), got {n}")
    shared: dict[Any, Any] = {}

    def prepare(i: int) -> CompiledRun:
        cfg = replace(configs[i], mode="fused", engine="c")
        key = ("resolved", repr(replace(cfg, seed=0)))  # runs that differ only in their seed share scenario, settings, fault
        try:
            resolved = shared[key] = shared.get(key) or resolve_run(cfg, k)
            out = compile_run(cfg, k, resolved=resolved, plant_params=plant_params[i], cache_dir=cache_dir, shared=shared, timed=timed)
        except ValueError as exc:
            raise ValueError(f"configs[{i}]: {exc}") from exc
        assert out is not None  # engine "c" raises instead
        return out

    def one_chunk(start: int) -> list[BatchRun]:
        idx = range(start, min(start + chunk, len(configs)))
        runs = [prepare(i) for i in idx]
        for m in {id(r.loop.model): r.loop.model for r in runs}.values():
            run_loops(m, [r.loop for r in runs if r.loop.model is m], check=False)
        out = []
        for i, r in zip(idx, runs):
            try:
                r.loop.check()
            except ValueError as exc:
                raise ValueError(f"configs[{i}]: {exc}") from exc
            res = compiled_result(r, k)
            out.append(BatchRun(configs[i], res.summary, res.data if trajectories else None))
        return out

    if configs:
        prepare(0)  # build the engine and bind the functions once, before any thread does
    starts = range(0, len(configs), chunk)
    if threads == 1 or len(starts) == 1:
        parts = [one_chunk(s) for s in starts]
    else:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            parts = list(pool.map(one_chunk, starts))
    return [r for part in parts for r in part]
