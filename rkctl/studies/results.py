"""Writing a run to disk: the trajectory CSV and the JSON summary."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rkctl.atomic import atomic_path, write_text
from rkctl.record import csv_columns
from rkctl.runner import RunResult

__all__ = ["unit_scale", "per_output_text", "trajectory_columns", "write_trajectory_csv", "write_summary_json", "read_trajectory_csv", "error_scale"]


def error_scale(kernels: Any) -> tuple[float, str]:
    """(factor, unit) to print output errors: mm for outputs in m, else the outputs' own unit.

    Parameters
    ----------
    kernels : Kernels
        The model (its output units decide).
    """
    units = {s.unit for s in kernels.outputs}
    if len(units) == 1:
        return unit_scale(units.pop())
    return 1.0, "output units"


def unit_scale(unit: str) -> tuple[float, str]:
    """(factor, unit) to print an error of a signal in ``unit``: mm for m, else the unit itself."""
    return (1e3, "mm") if unit == "m" else (1.0, unit)


def per_output_text(names: Sequence[str], units: Sequence[str], values: Sequence[float], fmt: str = ".3g") -> str:
    """``"y_x 12.4 mm, y_phi 0.194 rad"``: each value in its output's unit (:func:`unit_scale`: m printed in mm)."""
    return ", ".join(f"{n} {format(unit_scale(u)[0] * v, fmt)} {unit_scale(u)[1]}" for n, u, v in zip(names, units, values))


def trajectory_columns(result: RunResult) -> dict[str, tuple[np.ndarray, str, str]]:
    """Columns of the trajectory file, in order: name -> (values, unit, description).

    The recorded signals of :data:`rkctl.record.SIGNALS` that go to the CSV,
    named ``<signal>.<entry>`` (``r.y1``, ``x_hat.h1``, ``meas_reason.m2``, ...)
    or ``t``, ``t_ctrl_us`` (:func:`rkctl.record.csv_columns`).
    """
    return csv_columns(result.data, result.kernels)


def write_trajectory_csv(result: RunResult, path: str | Path) -> Path:
    """Write one row per sample, values with 17 significant digits (round-trip exact), and the units beside it.

    The header row names the columns (:func:`trajectory_columns`); the sidecar
    ``<name>.units.json`` gives each column's unit and meaning:
    ``{"columns": [{"name": ..., "unit": ..., "description": ...}, ...]}``.
    """
    cols = trajectory_columns(result)
    path = Path(path)
    names = list(cols)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        csv.writer(fh).writerow(names)
        columns = [np.asarray(cols[c][0], dtype=float).tolist() for c in names]  # Python floats: repr is the round-trip text
        fh.writelines(",".join(map(repr, row)) + "\r\n" for row in zip(*columns))  # what csv.writer writes for numbers
    meta = {"model": result.kernels.model, "columns": [{"name": n, "unit": u, "description": desc} for n, (_, u, desc) in cols.items()]}
    write_text(path.with_suffix(".units.json"), json.dumps(meta, indent=1) + "\n")
    return path


def read_trajectory_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a trajectory file back into named columns."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


def write_summary_json(summary: dict[str, Any], path: str | Path) -> Path:
    """Write the summary (keys J, J_track, J_du, J_theta, share, t_ctrl_*_us, settings ...)."""
    return write_text(path, json.dumps(_jsonable(summary), indent=2, sort_keys=True) + "\n")
