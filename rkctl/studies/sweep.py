"""Monte-Carlo and grid studies: many closed loops, in chunks, cached on disk, on Dask distributed.

A sweep is a list of :class:`Point` s, each one :class:`rkctl.runner.RunConfig`
run with :func:`rkctl.runner.run_closed_loop` (plus true-plant parameter
overrides) and measured by a row function (default
:func:`rkctl.studies.sweep_table.sweep_row`). :func:`grid_points` builds the
points of a grid over seeds × λ scale × K × iterations × parameter fractions ×
initial-estimate scale × faults × cases × controllers (:class:`SweepSpec`).

:func:`run_sweep` groups the points into chunks of ``chunk_size``; each
chunk's rows are cached as ``<cache>/<key>.json``, ``key`` = SHA-256 of the
chunk's canonical JSON (every point's configuration, the row function, the
model's content hash), written atomically as soon as the chunk finishes, so
a re-run (after Ctrl-C, or with more points) runs only what is missing, and a
changed configuration never reuses a stale chunk. The chunks run
in-process (``workers=0``), on a ``distributed.LocalCluster`` of ``workers``
single-threaded processes on 127.0.0.1, or on an existing cluster
(``scheduler="tcp://HOST:PORT"``); each worker loads the kernels itself
(:func:`rkctl.model.store.load`). Rows come back sorted by point index and
every run is deterministic (its seed is in its configuration), so the table
is the same whatever the number of workers, except measured times (``wall_s``,
step times).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from rkctl.atomic import write_text
from rkctl.control.registry import FUSED, spec as controller_spec
from rkctl.model.manifest import Manifest
from rkctl.model.store import load, load_manifest
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.settings import Tuning
from rkctl.sim.faults import declared_faults
from rkctl.sim.scenario import scenario_from_manifest
from rkctl.studies.sweep_table import sweep_row

__all__ = ["Point", "SweepSpec", "SweepResult", "grid_points", "point_mode", "chunk_key", "run_chunk", "run_sweep", "INSTALL_HINT"]

#: What to install when Dask distributed is missing (one line).
INSTALL_HINT = "Dask distributed is needed for --workers/--scheduler: pip install 'rkctl[sweep]' (or: pip install 'dask[distributed]')"
_FORMAT = 1  #: version of the cached chunk format; part of every key


@dataclass(frozen=True)
class Point:
    """One closed-loop run of a sweep.

    Attributes
    ----------
    index : int
        Position in the sweep (rows are sorted by it).
    config : RunConfig
        What to run (its ``mode`` is the one that runs: see :func:`point_mode`).
    params : mapping
        True-plant parameter overrides, constants [parameter units] (``run_closed_loop(plant_params=)``).
    axes : mapping
        The axis values of this point, as they appear in the table.
    """

    index: int
    config: RunConfig
    params: Mapping[str, float] = field(default_factory=dict)
    axes: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Canonical, JSON-ready form (what the cache key hashes)."""
        cfg = dataclasses.asdict(self.config)
        cfg["tuning"] = {k: _plain(v) for k, v in sorted(dict(self.config.tuning).items())}
        return {"index": self.index, "config": cfg, "params": {k: float(v) for k, v in sorted(self.params.items())},
                "axes": {k: _plain(v) for k, v in self.axes.items()}}


@dataclass(frozen=True)
class SweepSpec:
    """A grid over the axes of a sweep; every combination is one point.

    Attributes
    ----------
    model : str
        Generated model name or folder.
    controllers, cases : tuple of str
        Controllers (:mod:`rkctl.control.registry`) and cases of the scenario.
    faults : tuple of (str or None)
        Declared faults; None: no fault.
    seeds : tuple of int
        Measurement noise seeds.
    lam_scales : tuple of float
        Multiples of the resolved move penalty λ [-].
    horizons, iterations : tuple of (int or None)
        K [samples] and Gauss-Newton iterations; None: the plant's.
    params : mapping
        Parameter name -> fractions of its nominal value [-] in the true plant.
    theta0_scales : tuple of float
        Multiples of the initial parameter estimate θ0 [-].
    steps : int or None
        Samples per run (None: the scenario's).
    mode : {"fused", "object"}
        Preferred mode; ``fused`` falls back to ``object`` where no fused step exists.
    tuning : mapping
        Fixed overrides of every run (:data:`rkctl.settings.TUNING_KEYS`).
    scenario : str or None
        Declared scenario (None: the plant's first).
    """

    model: str = "tts"
    controllers: tuple[str, ...] = ("narma-l2",)
    cases: tuple[str, ...] = ("nominal",)
    faults: tuple[str | None, ...] = (None,)
    seeds: tuple[int, ...] = (0,)
    lam_scales: tuple[float, ...] = (1.0,)
    horizons: tuple[int | None, ...] = (None,)
    iterations: tuple[int | None, ...] = (None,)
    params: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    theta0_scales: tuple[float, ...] = (1.0,)
    steps: int | None = None
    mode: str = "fused"
    tuning: Mapping[str, Any] = field(default_factory=dict)
    scenario: str | None = None


@dataclass
class SweepResult:
    """Rows of a sweep (sorted by point index) and what ran.

    Attributes
    ----------
    rows : list of dict
        One per point: ``index``, the axes, the row function's measures, ``mode``, ``wall_s`` [s].
    chunks : int
        Number of chunks.
    executed : int
        Chunks run now (the others came from the cache).
    wall_s : float
        Wall time of :func:`run_sweep` [s].
    """

    rows: list[dict[str, Any]]
    chunks: int
    executed: int
    wall_s: float


def point_mode(manifest: Manifest, controller: str, tuning: Tuning, preferred: str = "fused") -> str:
    """``"fused"`` when ``preferred`` is and the model has a fused step generated for these settings, else ``"object"``.

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    controller : str
        Controller name.
    tuning : Tuning
        The run's resolved settings (K, iterations, Taylor point are fixed in the fused C).
    preferred : {"fused", "object"}
        The mode asked for.
    """
    info = manifest.controller
    if preferred != "fused" or info is None or FUSED.get(controller) not in info.functions:
        return "object"
    same = (tuning.horizon, tuning.iterations) == (info.horizon, info.iterations)
    if controller == "narma-l2":
        same = same and tuning.expand_about == info.expand_about
    return "fused" if same else "object"


def grid_points(spec: SweepSpec) -> list[Point]:
    """Every combination of ``spec``'s axes, checked against the model before any run.

    Parameters
    ----------
    spec : SweepSpec
        The grid.

    Raises
    ------
    ValueError
        An unknown controller, case, fault or parameter, a fraction <= 0, or settings the model refuses.
    """
    man = load_manifest(spec.model)
    sc = scenario_from_manifest(man, spec.scenario)
    for c in spec.controllers:
        controller_spec(c)
    for c in spec.cases:
        sc.case(c)
    known = declared_faults(man)
    bad = [f for f in spec.faults if f is not None and f not in known]
    if bad:
        raise ValueError(f"fault: unknown fault(s) {', '.join(bad)} for {man.model} (known: {', '.join(known) or 'none'})")
    nominal = {p.name: p.value for p in man.parameters}
    for name, fracs in spec.params.items():
        if name not in nominal:
            raise ValueError(f"param: {man.model} has no parameter {name!r} (known: {', '.join(nominal)})")
        if not fracs or min(fracs) <= 0:
            raise ValueError(f"param: fractions of {name} must be > 0, got {list(fracs)}")
    if min(spec.lam_scales, default=0) <= 0 or min(spec.theta0_scales, default=0) <= 0:
        raise ValueError("lam-scale, theta0: scales must be > 0")
    pnames = list(spec.params)
    axes = itertools.product(spec.controllers, spec.cases, spec.faults, spec.horizons, spec.iterations, spec.lam_scales,
                             spec.theta0_scales, itertools.product(*(spec.params[n] for n in pnames)), spec.seeds)
    points = []
    for i, (ctrl, case, fault, K, it, ls, ts, fracs, seed) in enumerate(axes):
        base = Tuning.resolve(man, sc.case(case).tuning, spec.tuning, names=("case tuning", "tuning"))
        over = {**spec.tuning, "lam": [float(v) * ls for v in base.lam], "theta0": [float(v) * ts for v in base.theta0]}
        if K is not None:
            over["horizon"] = int(K)
        if it is not None:
            over["iterations"] = int(it)
        st = Tuning.resolve(man, sc.case(case).tuning, over, names=("case tuning", "sweep"))
        mode = point_mode(man, ctrl, st, spec.mode)
        cfg = RunConfig(model=spec.model, controller=ctrl, case=case, scenario=spec.scenario, steps=spec.steps, seed=int(seed),
                        tuning=over, fault=fault, mode=mode)
        ax = {"controller": ctrl, "case": case, "fault": fault or "none", "seed": int(seed), "lam_scale": float(ls), "K": st.horizon,
              "iterations": st.iterations, "theta0_scale": float(ts), **{f"param:{n}": float(f) for n, f in zip(pnames, fracs)}}
        points.append(Point(i, cfg, {n: nominal[n] * float(f) for n, f in zip(pnames, fracs)}, ax))
    return points


def chunk_key(points: Sequence[Point], measure: Callable[..., dict[str, Any]], content_hash: str) -> tuple[str, str]:
    """(SHA-256 hex key, canonical JSON) of a chunk: its points, the row function and the model's content hash.

    Parameters
    ----------
    points : sequence of Point
        The chunk.
    measure : callable
        The row function (by its module and name).
    content_hash : str
        The model's manifest content hash.
    """
    doc = {"format": _FORMAT, "measure": f"{measure.__module__}.{measure.__qualname__}", "model_hash": content_hash,
           "points": [p.to_dict() for p in points]}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest(), text


def run_chunk(model: str, points: Sequence[Point], measure: Callable[..., dict[str, Any]] = sweep_row,
              cache_dir: str | None = None) -> list[dict[str, Any]]:
    """Run the points of one chunk (in a worker or in-process); the kernels are loaded here.

    Parameters
    ----------
    model : str
        Generated model name or folder (the same for every point).
    points : sequence of Point
        What to run.
    measure : callable
        ``measure(result) -> dict`` row of a :class:`rkctl.runner.RunResult`.
    cache_dir : str, optional
        Library cache root.
    """
    k = load(model, cache_dir=cache_dir)
    rows = []
    for p in points:
        t0 = time.perf_counter()
        res = run_closed_loop(p.config, kernels=k, plant_params=dict(p.params) or None, cache_dir=cache_dir)
        row = {"index": p.index, **p.axes, **{k_: _plain(v) for k_, v in measure(res).items()}, "mode": p.config.mode}
        rows.append({**row, "wall_s": time.perf_counter() - t0})
    return rows


def run_sweep(
    points: Sequence[Point],
    *,
    cache: str | Path | None = None,
    workers: int = 0,
    scheduler: str | None = None,
    chunk_size: int = 4,
    measure: Callable[..., dict[str, Any]] = sweep_row,
    progress: bool = True,
    on_rows: Callable[[list[dict[str, Any]]], None] | None = None,
    cache_dir: str | Path | None = None,
) -> SweepResult:
    """Run ``points`` in chunks, skipping chunks cached in ``cache``; rows sorted by index.

    Parameters
    ----------
    points : sequence of Point
        The sweep (one model).
    cache : path, optional
        Folder of cached chunks (None: no cache).
    workers : int
        0: in this process, no Dask; N >= 1: a LocalCluster of N processes on 127.0.0.1.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``), instead of ``workers``.
    chunk_size : int
        Points per chunk (per task and per cache file).
    measure : callable
        Row function, importable by the workers (a module-level function).
    progress : bool
        A progress bar on stderr (tqdm if installed).
    on_rows : callable, optional
        Called with each chunk's rows as it finishes (in completion order).
    cache_dir : path, optional
        Library cache root of the kernels.
    """
    t0 = time.perf_counter()
    if not points:
        return SweepResult([], 0, 0, 0.0)
    if chunk_size < 1 or workers < 0:
        raise ValueError(f"chunk_size must be >= 1 and workers >= 0, got {chunk_size}, {workers}")
    models = {p.config.model for p in points}
    if len(models) != 1:
        raise ValueError(f"points: one model per sweep, got {sorted(models)}")
    model = models.pop()
    chunks = [list(points[i:i + chunk_size]) for i in range(0, len(points), chunk_size)]
    chash = load_manifest(model).content_hash
    keyed = [(*chunk_key(c, measure, chash), c) for c in chunks]
    rows: list[dict[str, Any]] = []
    todo = []
    for key, text, c in keyed:
        hit = _read_cached(cache, key, text)
        if hit is None:
            todo.append((key, text, c))
        else:
            rows += hit
    bar = _Bar(len(chunks), len(chunks) - len(todo), progress)

    def finished(key: str, text: str, got: list[dict[str, Any]]) -> None:
        if cache is not None:
            write_text(Path(cache) / f"{key}.json", json.dumps({"key": key, "config": json.loads(text), "rows": got}, allow_nan=True) + "\n")
        rows.extend(got)
        if on_rows is not None:
            on_rows(got)
        bar.update()

    lib = str(cache_dir) if cache_dir is not None else None
    try:
        if todo and workers == 0 and scheduler is None:
            for key, text, c in todo:
                finished(key, text, run_chunk(model, c, measure, lib))
        elif todo:
            _run_distributed(todo, model, measure, lib, workers, scheduler, finished)
    finally:
        bar.close()
    rows.sort(key=lambda r: r["index"])
    return SweepResult(rows, len(chunks), len(todo), time.perf_counter() - t0)


def _run_distributed(todo: list[tuple[str, str, list[Point]]], model: str, measure: Callable[..., dict[str, Any]], lib: str | None,
                     workers: int, scheduler: str | None, finished: Callable[[str, str, list[dict[str, Any]]], None]) -> None:
    """The chunks ``todo`` on a LocalCluster of ``workers`` processes or on ``scheduler``; ``finished`` as each completes."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise RuntimeError(INSTALL_HINT) from None
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None)
    client = Client(cluster if cluster is not None else scheduler)
    try:
        futures = {client.submit(run_chunk, model, c, measure, lib, key=f"rkctl-chunk-{key}", pure=False): (key, text)
                   for key, text, c in todo}
        for fut in as_completed(futures):
            key, text = futures[fut]
            finished(key, text, fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _read_cached(cache: str | Path | None, key: str, text: str) -> list[dict[str, Any]] | None:
    """The rows of a finished chunk, or None (no cache, missing, unreadable or for another configuration)."""
    if cache is None:
        return None
    path = Path(cache) / f"{key}.json"
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if doc.get("config") != json.loads(text) or not isinstance(doc.get("rows"), list):
        return None
    return doc["rows"]


def _plain(v: Any) -> Any:
    """A JSON-ready copy of ``v`` (NumPy scalars and arrays to Python)."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


class _Bar:
    """Chunks done, on stderr: tqdm when installed, else one line per 10 %."""

    def __init__(self, total: int, done: int, enabled: bool):
        self.total, self.done, self.enabled, self.tqdm = total, done, enabled, None
        if not enabled:
            return
        try:
            from tqdm import tqdm
        except ImportError:
            print(f"  sweep: {done}/{total} chunks cached", file=sys.stderr)
            return
        self.tqdm = tqdm(total=total, initial=done, unit="chunk", desc="sweep", file=sys.stderr)

    def update(self) -> None:
        self.done += 1
        if self.tqdm is not None:
            self.tqdm.update(1)
        elif self.enabled and (self.done == self.total or self.done % max(1, self.total // 10) == 0):
            print(f"  sweep: {self.done}/{self.total} chunks", file=sys.stderr)

    def close(self) -> None:
        if self.tqdm is not None:
            self.tqdm.close()
