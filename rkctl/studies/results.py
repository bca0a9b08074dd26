"""Writing a run to disk: the trajectory CSV and the JSON summary."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from rkctl.atomic import atomic_path, write_text
from rkctl.runner import RunResult

__all__ = ["trajectory_columns", "write_trajectory_csv", "write_summary_json", "read_trajectory_csv", "error_scale"]


def error_scale(kernels: Any) -> tuple[float, str]:
    """(factor, unit) to print output errors: mm for outputs in m, else the outputs' own unit.

    Parameters
    ----------
    kernels : Kernels
        The model (its output units decide).
    """
    units = {s.unit for s in kernels.outputs}
    if units == {"m"}:
        return 1e3, "mm"
    return 1.0, units.pop() if len(units) == 1 else "output units"


def trajectory_columns(result: RunResult) -> dict[str, tuple[np.ndarray, str, str]]:
    """Columns of the trajectory file, in order: name -> (values, unit, description).

    Named after the plant's signals (``<group>.<signal>``): ``t`` [s];
    ``r.<output>`` references and ``y.<output>`` the true controlled outputs;
    ``m.<meas>`` the measurements (NaN: missing) and ``m_true.<meas>`` their
    noise-free values; ``u.<input>`` applied inputs, ``ustar.<input>`` where
    the correction started (NARMA-L2's u*, GPC's u[n−1]) and ``du.<input>`` the
    correction δu; ``x.<state>`` the true state and ``xhat.<state>`` the EKF
    estimate; ``theta_true.<param>`` and ``theta_hat.<param>``; ``share.<input>``
    the task share [%]; ``sensor.<meas>`` the sensor FDI state code (0 healthy,
    1 bias, 2 stuck, 3 dropout) and ``sensor_bias.<meas>`` the offset it
    corrects; ``t_ctrl_us`` the controller step time [µs].
    """
    from rkctl.metrics import task_share

    d, k = result.data, result.kernels
    cols: dict[str, tuple[np.ndarray, str, str]] = {"t": (d["t"], "s", "time of the sample")}

    def group(prefix: str, key: str | np.ndarray, signals: Any, what: str, unit: str | None = None) -> None:
        arr = d[key] if isinstance(key, str) else key
        for j, sig in enumerate(signals):
            cols[f"{prefix}.{sig.name}"] = (arr[:, j], unit if unit is not None else sig.unit, f"{what} {sig.name}")

    group("r", "r", k.outputs, "reference of")
    group("y", "y", k.outputs, "true controlled output")
    group("m", "m", k.measurements, "measurement (NaN: missing)")
    group("m_true", "y_meas_true", k.measurements, "noise-free measurement")
    group("u", "u", k.inputs, "applied input")
    group("ustar", "ustar", k.inputs, "start of the correction (u* or u[n-1]) for")
    group("du", "du", k.inputs, "Gauss-Newton correction of")
    group("x", "x", k.states, "true state")
    group("xhat", "xhat", k.states, "EKF estimate of")
    group("theta_true", "theta_true", k.theta_info, "true value of")
    group("theta_hat", "theta_hat", k.theta_info, "estimate of")
    group("share", task_share(d["ustar"], d["du"]), k.inputs, "task share of u* in", "%")
    group("sensor", "sensor_state", k.measurements, "sensor FDI state (0 healthy, 1 bias, 2 stuck, 3 dropout) of", "-")
    group("sensor_bias", "sensor_bias", k.measurements, "offset corrected by the sensor FDI on")
    cols["t_ctrl_us"] = (d["t_ctrl_us"], "us", "controller step time")
    return cols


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
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*(cols[c][0] for c in names)):
            w.writerow([repr(float(v)) for v in row])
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
