"""Monte-Carlo and grid studies: many closed loops, in chunks, cached on disk, on Dask distributed.

A sweep is a list of :class:`Point` s, each one :class:`rkctl.runner.RunConfig`
run with :func:`rkctl.runner.run_closed_loop` (plus true-plant parameter
overrides) and measured by a row function (default
:func:`rkctl.studies.sweep_table.sweep_row`). :func:`grid_points` builds the
points of a grid over seeds × λ scale × K × iterations × parameter fractions ×
initial-estimate scale × faults × cases × controllers (:class:`SweepSpec`).

:func:`run_sweep` groups the points into chunks of ``chunk_size``; each
chunk's rows are cached as ``<cache>/<key>.json``, ``key`` = SHA-256 of the
chunk's canonical JSON (every point's configuration with the SHA-256 of its
reference file's content, the row function, the model's content hash, the
rkctl version), written atomically as soon as the chunk finishes, so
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

import hashlib
import importlib.util
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from rkctl.atomic import write_text
from rkctl.model.kernels import Kernels
from rkctl.model.store import load, load_manifest
from rkctl.runner import run_closed_loop
from rkctl.studies.progress import ProgressBar
from rkctl.studies.sweep_grid import Point, SweepSpec, grid_points, plain, point_mode
from rkctl.studies.sweep_table import sweep_row

__all__ = ["Point", "SweepSpec", "SweepResult", "grid_points", "point_mode", "chunk_key", "run_chunk", "run_sweep", "INSTALL_HINT"]

#: What to install when Dask distributed is missing (one line).
INSTALL_HINT = "Dask distributed is needed for --workers/--scheduler: pip install 'rkctl[sweep]' (or: pip install 'dask[distributed]')"
_FORMAT = 2  #: version of the cached chunk format; part of every key (2: reference files by content, rkctl version)

#: What starting a LocalCluster of one worker per core costs [s] (processes started, rkctl imported, kernels loaded, first task
#: back): 2.7-6.3 s on the 2-core benchmark machine under load (BENCHMARKS.md, sweep section). ``workers=None`` (the CLI's
#: default) runs the first chunk here, times it, and starts the cluster only when the rest would finish sooner on it:
#: rest·(1 − 1/cores) > CLUSTER_START_S, rest = chunks left × the first chunk's time (docs/assumptions.md).
CLUSTER_START_S = 3.0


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
    engine : str
        Where the chunks ran (``in-process``, ``N workers``, ``scheduler ...``) and, when chosen by
        ``workers=None``, the estimate it was chosen on.
    """

    rows: list[dict[str, Any]]
    chunks: int
    executed: int
    wall_s: float
    engine: str = ""  #: where the chunks ran and why (``workers=None``: the rule's estimate)


def chunk_key(points: Sequence[Point], measure: Callable[..., dict[str, Any]], content_hash: str) -> tuple[str, str]:
    """(SHA-256 hex key, canonical JSON) of a chunk: everything a row depends on.

    Every point's configuration (:meth:`Point.to_dict`: all fields of its :class:`rkctl.runner.RunConfig`, the true-plant
    parameters, the axes, the index), the content of each point's reference file and open-loop input file (their SHA-256:
    the same path with other values is another run), the row function, the model's content hash and the rkctl version.

    Parameters
    ----------
    points : sequence of Point
        The chunk.
    measure : callable
        The row function (by its module and name).
    content_hash : str
        The model's manifest content hash.
    """
    from rkctl import __version__

    doc = {"format": _FORMAT, "rkctl": __version__, "measure": f"{measure.__module__}.{measure.__qualname__}", "model_hash": content_hash,
           "points": [p.to_dict() for p in points], "reference_files": [_file_hash(p.config.reference_file) for p in points],
           "input_files": [_file_hash(p.config.input_file) for p in points]}
    # settings may be infinite (fdi_h = inf turns the CUSUM off): JSON's Infinity, deterministic like the rest
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest(), text


def _file_hash(path: str | None) -> str | None:
    """SHA-256 of a reference or input file's bytes (None: no file; ``"unreadable"``: the run will say why)."""
    if path is None:
        return None
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return "unreadable"


def run_chunk(model: str, points: Sequence[Point], measure: Callable[..., dict[str, Any]] = sweep_row,
              cache_dir: str | None = None, kernels: Kernels | None = None) -> list[dict[str, Any]]:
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
    kernels : Kernels, optional
        Already loaded kernels of ``model`` (in-process runs); loaded here if omitted.
    """
    k = kernels if kernels is not None else load(model, cache_dir=cache_dir)
    rows = []
    for p in points:
        t0 = time.perf_counter()
        res = run_closed_loop(p.config, kernels=k, plant_params=dict(p.params) or None, cache_dir=cache_dir)
        row = {"index": p.index, **p.axes, **{k_: plain(v) for k_, v in measure(res).items()}, "mode": p.config.mode}
        rows.append({**row, "wall_s": time.perf_counter() - t0})
    return rows


def run_sweep(
    points: Sequence[Point],
    *,
    cache: str | Path | None = None,
    workers: int | None = 0,
    scheduler: str | None = None,
    chunk_size: int = 4,
    measure: Callable[..., dict[str, Any]] = sweep_row,
    progress: bool = True,
    on_rows: Callable[[list[dict[str, Any]]], None] | None = None,
    cache_dir: str | Path | None = None,
    kernels: Kernels | None = None,
    dashboard: str | None = None,
) -> SweepResult:
    """Run ``points`` in chunks, skipping chunks cached in ``cache``; rows sorted by index.

    Parameters
    ----------
    points : sequence of Point
        The sweep (one model).
    cache : path, optional
        Folder of cached chunks (None: no cache).
    workers : int or None
        0: in this process, no Dask; N >= 1: a LocalCluster of N processes on 127.0.0.1; None: the first chunk
        here, then a LocalCluster of one worker per core for the rest only if that is estimated to finish sooner
        (:data:`CLUSTER_START_S`; never without Dask distributed or on one core).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``), instead of ``workers``.
    chunk_size : int
        Points per chunk (per task and per cache file).
    measure : callable
        Row function, importable by the workers (a module-level function).
    progress : bool
        A progress bar on stderr (chunks, rate and time left; :mod:`rkctl.studies.progress`).
    on_rows : callable, optional
        Called with each chunk's rows as it finishes (in completion order).
    cache_dir : path, optional
        Library cache root of the kernels.
    kernels : Kernels, optional
        Loaded kernels of the model, for the in-process runs (workers load their own).
    dashboard : str, optional
        The LocalCluster's Dask dashboard there, e.g. ``":8787"`` (default: none, HTTP on a free port).
    """
    t0 = time.perf_counter()
    if not points:
        return SweepResult([], 0, 0, 0.0)
    model, chunks = _chunked(points, chunk_size, workers)
    chash = (kernels.manifest if kernels is not None else load_manifest(model)).content_hash
    keyed = [(*chunk_key(c, measure, chash), c) for c in chunks]
    cached = {key: _read_cached(cache, key, text) for key, text, _ in keyed}
    todo = [(key, text, c) for key, text, c in keyed if cached[key] is None]
    rows: list[dict[str, Any]] = [r for hit in cached.values() if hit is not None for r in hit]
    bar = ProgressBar(len(chunks), "sweep", "chunk", initial=len(chunks) - len(todo), enabled=progress and bool(todo))

    def finished(key: str, text: str, got: list[dict[str, Any]]) -> None:
        if cache is not None:
            write_text(Path(cache) / f"{key}.json", json.dumps({"key": key, "config": json.loads(text), "rows": got}, allow_nan=True) + "\n")
        rows.extend(got)
        if on_rows is not None:
            on_rows(got)
        bar.update()

    lib, executed = str(cache_dir) if cache_dir is not None else None, len(todo)
    engine = "in-process" if scheduler is None and not workers else f"scheduler {scheduler}" if scheduler is not None else f"{workers} workers"
    try:
        if todo and workers is None and scheduler is None:  # the first chunk here, timed; the rest where it finishes sooner
            kernels = kernels if kernels is not None else load(model, cache_dir=cache_dir)
            (key, text, c), todo = todo[0], todo[1:]
            t1 = time.perf_counter()
            finished(key, text, run_chunk(model, c, measure, lib, kernels))
            workers, engine = _auto_workers(len(todo), time.perf_counter() - t1)
        if todo and workers == 0 and scheduler is None:
            for key, text, c in todo:
                finished(key, text, run_chunk(model, c, measure, lib, kernels))
        elif todo:
            _run_distributed(todo, model, measure, lib, workers or 0, scheduler, finished, dashboard)
    finally:
        bar.close()
    rows.sort(key=lambda r: r["index"])
    return SweepResult(rows, len(chunks), executed, time.perf_counter() - t0, engine)


def _chunked(points: Sequence[Point], chunk_size: int, workers: int | None) -> tuple[str, list[list[Point]]]:
    """(the one model, the chunks of ``points``), the arguments checked."""
    if chunk_size < 1 or (workers is not None and workers < 0):
        raise ValueError(f"chunk_size must be >= 1 and workers >= 0, got {chunk_size}, {workers}")
    models = {p.config.model for p in points}
    if len(models) != 1:
        raise ValueError(f"points: one model per sweep, got {sorted(models)}")
    return models.pop(), [list(points[i:i + chunk_size]) for i in range(0, len(points), chunk_size)]


def _auto_workers(chunks_left: int, chunk_s: float) -> tuple[int, str]:
    """``workers=None``: (workers, engine) for the ``chunks_left`` chunks after a first one that took ``chunk_s`` [s] here."""
    cores = os.cpu_count() or 1
    rest = chunks_left * chunk_s
    if cores < 2 or rest * (1 - 1 / cores) <= CLUSTER_START_S:
        return 0, f"in-process (the rest estimated at {rest:.1f} s here; a {cores}-worker cluster takes ~{CLUSTER_START_S:.0f} s to start)"
    if importlib.util.find_spec("distributed") is None:
        return 0, f"in-process (the rest estimated at {rest:.1f} s here would go faster on {cores} workers: pip install 'rkctl[sweep]')"
    return cores, f"{cores} workers (the rest estimated at {rest:.1f} s here, ~{CLUSTER_START_S + rest / cores:.1f} s with the cluster's start-up)"


def _run_distributed(todo: list[tuple[str, str, list[Point]]], model: str, measure: Callable[..., dict[str, Any]], lib: str | None,
                     workers: int, scheduler: str | None, finished: Callable[[str, str, list[dict[str, Any]]], None],
                     dashboard: str | None = None) -> None:
    """The chunks ``todo`` on a LocalCluster of ``workers`` processes or on ``scheduler``; ``finished`` as each completes."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise RuntimeError(INSTALL_HINT) from None
    cluster = None
    if scheduler is None:
        # Dask's scheduler always serves HTTP, on 8787 when given no address (and warns when that port is taken):
        # a free port unless a dashboard was asked for
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=dashboard if dashboard is not None else "127.0.0.1:0")
    client = Client(cluster if cluster is not None else scheduler)
    if dashboard is not None:
        print(f"  sweep: Dask dashboard at {client.dashboard_link}", file=sys.stderr)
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
