"""Reading logged experiments: rkctl's trajectory CSVs, or any CSV with its units or a column map.

What a file must give, by rkctl's column names (:func:`rkctl.studies.results.trajectory_columns`):
``t`` [s], every input ``u.<input>`` and at least one measurement ``m.<channel>``
(NaN or an empty field: missing). Other columns are ignored.

Units come from the sidecar ``<name>.units.json`` that rkctl writes next to
every trajectory (``{"columns": [{"name", "unit", ...}]}``), or from a column
map (a JSON file)::

    {"columns": {"t": "time", "u.u1": "pump1", "m.m1": "level1"},
     "units": {"time": "s", "pump1": "L/s", "level1": "mm"}}

``columns`` maps rkctl's names to the file's (names not listed are looked up
as they are); ``units`` gives the file's column units and overrides the sidecar.
Every unit is checked against the plant's: equal, or the same dimension with
another factor (mm for m, L/s for m^3/s: converted), else the file is
refused in one line naming the column. Samples must be spaced by the plant's
Ts. A column without a unit anywhere is refused too: a number without its unit
is not data.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from rkctl.identify.experiment import Experiment
from rkctl.plant import Plant

__all__ = ["DataError", "load_experiment", "read_column_map", "read_table", "unit_factor"]


class DataError(ValueError):
    """A data file does not fit the plant; the message names the file and the column."""


def unit_factor(given: str, wanted: str) -> float | None:
    """Factor that turns a value in ``given`` into ``wanted`` (1.0 when equal), None when they do not convert.

    Parameters
    ----------
    given, wanted : str
        Unit strings (``m``, ``mm``, ``m^3/s``, ``L/s``, ``cm^3/(V s)``, ...).
    """
    if given.strip() == wanted.strip():
        return 1.0
    from rkctl.fmi.units import base_unit

    a, b = base_unit(given), base_unit(wanted)
    if a is None or b is None:
        return None
    fa, fb = float(a.pop("factor", 1.0)), float(b.pop("factor", 1.0))
    return fa / fb if a == b else None


def read_column_map(path: str | Path) -> dict:
    """A column map file: ``{"columns": {rkctl name: file column}, "units": {file column: unit}}``.

    Parameters
    ----------
    path : path
        The JSON file.
    """
    p = Path(path)
    try:
        raw = json.loads(p.read_text())
    except OSError as exc:
        raise DataError(f"--columns: cannot read {p} ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise DataError(f"--columns: {p} is not JSON ({exc})") from None
    if not isinstance(raw, dict) or set(raw) - {"columns", "units"}:
        raise DataError(f"--columns: {p} must be an object with 'columns' and/or 'units' (got keys {sorted(raw) if isinstance(raw, dict) else type(raw).__name__})")
    for key in ("columns", "units"):
        v = raw.get(key, {})
        if not isinstance(v, dict) or not all(isinstance(a, str) and isinstance(b, str) for a, b in v.items()):
            raise DataError(f"--columns: {p}: '{key}' must map names to names (strings)")
    return {"columns": dict(raw.get("columns", {})), "units": dict(raw.get("units", {}))}


def _read_csv(path: Path, what: str) -> tuple[list[str], np.ndarray]:
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise DataError(f"{what}: cannot read {path} ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise DataError(f"{what}: {path} is not a CSV file ({exc})") from None
    if len(rows) < 2:
        raise DataError(f"{what}: {path} has no data rows")
    header = [h.strip() for h in rows[0]]
    body = [r for r in rows[1:] if r]
    if any(len(r) != len(header) for r in body):
        raise DataError(f"{what}: {path}: rows do not all have the {len(header)} columns of the header")
    try:
        vals = np.array([[float(v) if v.strip() else math.nan for v in r] for r in body], dtype=float)
    except ValueError as exc:
        raise DataError(f"{what}: {path}: a value is not a number ({exc})") from None
    return header, vals.reshape(len(body), len(header))


def _sidecar_units(path: Path, what: str) -> dict[str, str]:
    side = path.with_suffix(".units.json")
    if not side.is_file():
        return {}
    try:
        meta = json.loads(side.read_text())
        return {str(c["name"]): str(c["unit"]) for c in meta["columns"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DataError(f"{what}: {side} is not an rkctl units file ({exc})") from None


def _column(path: Path, header: list[str], vals: np.ndarray, units: Mapping[str, str], names: Mapping[str, str],
            key: str, wanted: str, required: bool, what: str) -> np.ndarray | None:
    col = names.get(key, key)
    if col not in header:
        if required:
            raise DataError(f"{what}: {path.name} has no column {col!r} ({key} [{wanted}])"
                            + (" (mapped by --columns)" if key in names else ""))
        return None
    unit = units.get(col)
    if unit is None:
        raise DataError(f"{what}: {path.name}: column {col!r} has no unit (no {path.with_suffix('.units.json').name}; "
                        f"give a column map with \"units\"); the plant's is [{wanted}]")
    f = unit_factor(unit, wanted)
    if f is None:
        raise DataError(f"{what}: {path.name}: column {col!r} is in [{unit}], the plant's {key} is in [{wanted}]")
    return vals[:, header.index(col)] * f


def read_table(path: str | Path, specs: Sequence[tuple[str, str, bool]], Ts: float, *,
               column_map: Mapping | None = None, what: str = "--data") -> dict[str, np.ndarray | None]:
    """Columns of a CSV file by rkctl name, converted to the wanted units, with ``t`` checked to be Ts apart.

    Parameters
    ----------
    path : path
        The CSV file.
    specs : sequence of (name, unit, required)
        rkctl column names (``t`` first), the unit each must be in, and whether it must be there.
    Ts : float
        Sample time the rows must be spaced by [s].
    column_map : mapping, optional
        :func:`read_column_map`'s result.
    what : str
        The option the file came from, for messages.

    Returns
    -------
    dict
        name -> values [the wanted unit], or None for an absent optional column.
    """
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{what}: file {str(path)!r} does not exist")
    header, vals = _read_csv(p, what)
    cmap = column_map or {"columns": {}, "units": {}}
    units = {**_sidecar_units(p, what), **cmap["units"]}
    out = {key: _column(p, header, vals, units, cmap["columns"], key, unit, req, what) for key, unit, req in specs}
    _check_time(p, out["t"], Ts, what)
    return out


def load_experiment(path: str | Path, plant: Plant, *, column_map: Mapping | None = None) -> Experiment:
    """Read one experiment for ``plant`` from a CSV file (see the module docstring).

    Parameters
    ----------
    path : path
        The CSV file.
    plant : Plant
        The plant the data are for (its signals, units and Ts [s]).
    column_map : mapping, optional
        :func:`read_column_map`'s result.

    Raises
    ------
    DataError
        One line: the file, the column and what is wrong.
    """
    specs = [("t", "s", True), *((f"u.{s.name}", s.unit, True) for s in plant.inputs),
             *((f"m.{s.name}", s.unit, False) for s in plant.measurements)]
    cols = read_table(path, specs, plant.Ts, column_map=column_map)
    name = Path(path).name
    t = cols["t"]
    u = np.column_stack([cols[f"u.{s.name}"] for s in plant.inputs])
    ms = [cols[f"m.{s.name}"] for s in plant.measurements]
    if all(m is None for m in ms):
        want = ", ".join(f"m.{s.name}" for s in plant.measurements)
        raise DataError(f"--data: {name} has no measurement column (expected some of {want})")
    m = np.column_stack([np.full(len(t), np.nan) if c is None else c for c in ms])
    bad = ~np.isfinite(u)
    if bad.any():
        n, j = np.argwhere(bad)[0]
        raise DataError(f"--data: {name}: u.{plant.inputs[j].name} is missing at t = {t[n]:g} s; inputs must be known at every sample")
    m[~np.isfinite(m)] = np.nan
    return Experiment(name, t, u, m)


def _check_time(path: Path, t: np.ndarray, Ts: float, what: str) -> None:
    if len(t) < 3 or not np.all(np.isfinite(t)):
        raise DataError(f"{what}: {path.name}: column t needs at least 3 finite times [s]")
    dt = np.diff(t)
    if not np.allclose(dt, Ts, rtol=1e-6, atol=1e-9 * max(1.0, abs(t[-1]))):
        k = int(np.argmax(np.abs(dt - Ts)))
        raise DataError(f"{what}: {path.name}: samples must be Ts = {Ts:g} s apart; t[{k}] = {t[k]:g} s to t[{k + 1}] = {t[k + 1]:g} s")
