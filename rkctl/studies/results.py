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


def _numbered(prefix: str, n: int) -> list[str]:
    return [f"{prefix}{i + 1}" for i in range(n)]


def trajectory_columns(result: RunResult) -> dict[str, np.ndarray]:
    """Columns of the trajectory file, in order, with plain names.

    ``t`` [s]; ``r1..`` references; ``y1..`` the true noise-free value of each
    measurement channel (for the TTS the three true levels; the controlled
    outputs are y1, y2); ``yc1..`` the true controlled outputs when they are
    not the first measurement channels; ``m1..`` measurements; ``u1..``
    applied inputs; ``ustar1..`` where the correction started (NARMA-L2's
    u*, GPC's u[n−1]); ``du1..`` the correction δu; ``xhat1..`` the EKF
    estimate; ``theta_hat``/``theta_true`` (numbered if several θ);
    ``share1..`` the task share [%]; ``t_ctrl_us`` the controller step time [µs].
    """
    d = result.data
    k = result.kernels
    cols: dict[str, np.ndarray] = {"t": d["t"]}
    for name, arr in zip(_numbered("r", k.ny), d["r"].T):
        cols[name] = arr
    for name, arr in zip(_numbered("y", k.nm), d["y_meas_true"].T):
        cols[name] = arr
    if not (k.nm >= k.ny and np.array_equal(d["y_meas_true"][:, : k.ny], d["y"])):
        for name, arr in zip(_numbered("yc", k.ny), d["y"].T):
            cols[name] = arr
    for prefix, key, n in (("m", "m", k.nm), ("u", "u", k.nu), ("ustar", "ustar", k.nu), ("du", "du", k.nu), ("xhat", "xhat", k.nx)):
        for name, arr in zip(_numbered(prefix, n), d[key].T):
            cols[name] = arr
    if k.ntheta == 1:
        cols["theta_hat"], cols["theta_true"] = d["theta_hat"][:, 0], d["theta_true"][:, 0]
    else:
        for name, arr in zip(_numbered("theta_hat", k.ntheta), d["theta_hat"].T):
            cols[name] = arr
        for name, arr in zip(_numbered("theta_true", k.ntheta), d["theta_true"].T):
            cols[name] = arr
    from rkctl.metrics import task_share

    for name, arr in zip(_numbered("share", k.nu), task_share(d["ustar"], d["du"]).T):
        cols[name] = arr
    cols["t_ctrl_us"] = d["t_ctrl_us"]
    return cols


def write_trajectory_csv(result: RunResult, path: str | Path) -> Path:
    """Write one row per sample; values with 17 significant digits (round-trip exact)."""
    cols = trajectory_columns(result)
    path = Path(path)
    names = list(cols)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*(cols[c] for c in names)):
            w.writerow([repr(float(v)) for v in row])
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
