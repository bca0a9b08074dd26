"""Input schedules on disk, and the design defaults a plant gives them.

A schedule file is a CSV with ``t`` [s] and one ``u.<input>`` column per
input, and the same sidecar ``<name>.units.json`` as rkctl's trajectories
(units per column, plus the design that made it). ``rkctl run --controller
open-loop --input FILE`` plays any file with these columns, also a logged
trajectory (its applied inputs), with units converted where they differ.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Sequence

import casadi as ca
import numpy as np

from rkctl.atomic import atomic_path, write_text
from rkctl.identify.data import read_table
from rkctl.identify.excite import Design, Schedule, default_band
from rkctl.plant import Plant

__all__ = ["write_schedule", "read_schedule", "operating_point", "time_constants", "make_design"]


def write_schedule(schedule: Schedule, path: str | Path, model: str) -> Path:
    """Write ``schedule`` as CSV (17 significant digits) with its units sidecar; both atomically.

    Parameters
    ----------
    schedule : Schedule
        The schedule.
    path : path
        The CSV file.
    model : str
        The model it is for (recorded in the sidecar).
    """
    path = Path(path)
    d = schedule.design
    names = ["t", *(f"u.{n}" for n in d.names)]
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for t, row in zip(schedule.t, schedule.u):
            w.writerow([repr(float(t)), *(repr(float(v)) for v in row)])
    cols = [{"name": "t", "unit": "s", "description": "time of the sample"}]
    cols += [{"name": f"u.{n}", "unit": u, "description": f"input {n}, held over the sample"} for n, u in zip(d.names, d.units)]
    design = {"kind": schedule.kind, "u0": d.u0.tolist(), "amplitude": d.amplitude.tolist(), "band_hz": list(d.band),
              "duration_s": d.duration, "Ts": d.Ts, "seed": d.seed,
              "du_max": [v if math.isfinite(v) else None for v in d.du_max.tolist()], **schedule.info}
    write_text(path.with_suffix(".units.json"), json.dumps({"model": model, "columns": cols, "design": design}, indent=1) + "\n")
    return path


def read_schedule(path: str | Path, inputs: Sequence, Ts: float) -> np.ndarray:
    """The inputs of a schedule (or trajectory) file, shape (N, nu) [input units], checked against ``inputs``.

    Parameters
    ----------
    path : path
        The CSV file (with its ``.units.json``).
    inputs : sequence of SignalInfo
        The plant's inputs (names, units, bounds).
    Ts : float
        Sample time [s].
    """
    specs = [("t", "s", True), *((f"u.{s.name}", s.unit, True) for s in inputs)]
    cols = read_table(path, specs, Ts, what="--input")
    u = np.column_stack([cols[f"u.{s.name}"] for s in inputs])
    for j, s in enumerate(inputs):
        col = u[:, j]
        bad = ~np.isfinite(col) | (col < s.lo - 1e-12 * max(1.0, abs(s.lo))) | (col > s.hi + 1e-12 * max(1.0, abs(s.hi)))
        if bad.any():
            n = int(np.argmax(bad))
            raise ValueError(f"--input: {Path(path).name}: u.{s.name} = {col[n]:g} [{s.unit}] at t = {cols['t'][n]:g} s "
                             f"is not within its bounds [{s.lo:g}, {s.hi:g}]")
    return np.clip(u, [s.lo for s in inputs], [s.hi for s in inputs])


def operating_point(plant: Plant, manifest=None) -> tuple[np.ndarray, np.ndarray]:
    """(x0, u0): the default scenario's initial state and input, else the plant's nominal point [state, input units].

    Parameters
    ----------
    plant : Plant
        The declaration.
    manifest : Manifest, optional
        The generated model (its default scenario).
    """
    scenarios = manifest.scenarios if manifest is not None else plant.scenarios
    if scenarios:
        first = next(iter(scenarios.values()))
        if "x0" in first and "u_init" in first:
            return np.asarray(first["x0"], float), np.asarray(first["u_init"], float)
    return np.asarray(plant.x_nominal, float), np.asarray(plant.u_nominal, float)


def time_constants(plant: Plant, x0: Sequence[float], u0: Sequence[float]) -> list[float]:
    """Time constants −1/Re(λ) of the linearised ODE at (x0, u0), nominal parameters [s] (stable modes only).

    Parameters
    ----------
    plant : Plant
        The declaration.
    x0 : sequence (nx,)
        State [state units].
    u0 : sequence (nu,)
        Input [input units].
    """
    x, u = ca.SX.sym("x", plant.nx), ca.SX.sym("u", plant.nu)
    A = ca.Function("A", [x, u], [ca.jacobian(plant.f(x, u, dict(plant.nominal), plant.eps), x)])(x0, u0)
    lam = np.linalg.eigvals(np.array(A, dtype=float))
    return sorted(float(-1.0 / v.real) for v in lam if v.real < 0)


def make_design(plant: Plant, manifest=None, *, duration: float, u0: Sequence[float] | None = None,
                amplitude: Sequence[float] | None = None, band: tuple[float, float] | None = None, seed: int = 0) -> Design:
    """The design of a schedule with the plant's defaults for what is not given.

    u0: the default scenario's u_init (else the nominal input); amplitude: half
    the distance from u0 to the nearer bound, per input; band: from the
    linearisation's time constants (:func:`rkctl.identify.excite.default_band`);
    rate limits: the plant's declared ``du_max``.

    Parameters
    ----------
    plant : Plant
        The declaration.
    manifest : Manifest, optional
        The generated model (scenario, settings).
    duration : float
        Length [s].
    u0 : sequence (nu,), optional
        Operating point [input units].
    amplitude : sequence (nu,), optional
        Largest excursion per input [input units].
    band : (float, float), optional
        (f_lo, f_hi) [Hz].
    seed : int
        Seed of the random parts.
    """
    x_op, u_op = operating_point(plant, manifest)
    c = np.asarray(u_op if u0 is None else u0, float)
    lo = np.array([s.lo for s in plant.inputs], float)
    hi = np.array([s.hi for s in plant.inputs], float)
    a = 0.5 * np.minimum(c - lo, hi - c) if amplitude is None else np.asarray(amplitude, float)
    if band is None:
        band = default_band(time_constants(plant, x_op, np.clip(c, lo, hi)), plant.Ts)
    settings = manifest.settings if manifest is not None else plant.settings
    du = settings.get("du_max", math.inf)
    du_max = np.array([math.inf if v is None else float(v) for v in np.broadcast_to(np.asarray(du, dtype=object), (plant.nu,))])
    return Design(tuple(s.name for s in plant.inputs), tuple(s.unit for s in plant.inputs), lo, hi, c, a,
                  (float(band[0]), float(band[1])), float(duration), float(plant.Ts), du_max, int(seed))
