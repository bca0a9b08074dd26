"""A sweep's measures per run and its results table (``results.csv``, ``results.parquet``).

:func:`sweep_row` is the default row of a sweep point (:mod:`rkctl.studies.sweep`):
the index J and its parts, the worst error after settling, whether every
output settled within its band after every step, whether the loop stayed
stable (everything finite, no fallback sample). :func:`write_table` writes
the rows as CSV, and as Parquet when pyarrow is installed; both atomically.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rkctl.atomic import atomic_path
from rkctl.runner import RunResult

__all__ = ["sweep_row", "write_table", "read_csv", "columns"]


def _num(v: Any) -> float | None:
    return None if v is None else float(v)


def sweep_row(res: RunResult) -> dict[str, Any]:
    """The measures of one run of a sweep.

    Parameters
    ----------
    res : RunResult
        A finished closed-loop run.

    Returns
    -------
    dict
        ``J``, ``J_track``, ``J_du``, ``J_theta`` [-] (eq. 45 or the scenario's
        scaled index); ``max_error`` worst |r − y| after settling over the
        outputs [output unit] (None when the outputs have different units) and
        ``max_error_rel`` the same relative to the step [-]; ``settling_time_s``
        the slowest settling over outputs and steps [s] (None if one never
        settles); ``settled`` every output within its band after every step;
        ``fallback_samples``; ``stable`` J and the trajectory finite and no
        fallback; ``t_median_us`` median controller step [µs].
    """
    s, d = res.summary, res.data
    outs = s["outputs"].values()
    settle = [o["settling_time_s"] for o in outs]
    rel = [o["worst_error_after_settle_rel"] for o in outs if o["worst_error_after_settle_rel"] is not None]
    finite = all(v is not None and math.isfinite(v) for v in (s["J"], s["J_track"], s["J_du"]))
    finite = finite and bool(np.isfinite(d["y"]).all() and np.isfinite(d["u"]).all())
    return {
        "J": _num(s["J"]), "J_track": _num(s["J_track"]), "J_du": _num(s["J_du"]), "J_theta": _num(s["J_theta"]),
        "max_error": _num(s["worst_error_after_settle"]),
        "max_error_rel": max(map(float, rel)) if rel else None,
        "settling_time_s": None if any(v is None for v in settle) else max(map(float, settle), default=0.0),
        "settled": bool(all(v is not None for v in settle)),
        "fallback_samples": int(s["fallback_samples"]),
        "stable": bool(finite and s["fallback_samples"] == 0),
        "t_median_us": float(s["t_ctrl_median_us"]),
    }


def columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Column names of ``rows``, in first-seen order (every row's keys)."""
    out: dict[str, None] = {}
    for r in rows:
        out.update(dict.fromkeys(r))
    return list(out)


def write_table(rows: Sequence[dict[str, Any]], folder: str | Path) -> list[Path]:
    """``results.csv`` (and ``results.parquet`` if pyarrow imports) in ``folder``; returns the paths written.

    Parameters
    ----------
    rows : sequence of dict
        One per point (missing values and None are empty cells / nulls).
    folder : path
        Output folder.
    """
    folder = Path(folder)
    cols = columns(rows)
    with atomic_path(folder / "results.csv") as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, restval="", lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    written = [folder / "results.csv"]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.Table.from_pylist([{c: r.get(c) for c in cols} for r in rows])
    with atomic_path(folder / "results.parquet") as tmp:
        pq.write_table(table, tmp)
    return [*written, folder / "results.parquet"]


def read_csv(path: str | Path) -> list[dict[str, str]]:
    """The rows of a ``results.csv`` as strings (empty cell: ``""``).

    Parameters
    ----------
    path : path
        The file.
    """
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))
