"""Closed-loop scenarios: reference, initial state, cases (paper section 4, docs/assumptions.md).

A scenario comes from the generated manifest (the plant file declares it, e.g.
TTS-A for the three-tank system) or is built from a reference CSV file with
columns ``t, r1, r2, ...``. Time convention (docs/assumptions.md): sample n is at
t_n = n·Ts; r[n] is the reference value in force at t_n (a CSV row applies
from its t until the next row), and the controller at n sees r[n+1..n+K].

Cases modify only the true plant and the sensors (and, where the plant
declares it, the settings): ``noise_std`` per measurement channel, and
``true_params`` as time functions::

    {"az13": {"sine": {"offset": 0.52, "amplitude": 0.28, "omega": 0.0418}}}
    {"az13": {"step": {"before": 0.52, "after": 0.21, "time": 400}}}
    {"k_p1": {"constant": 0.7}}
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping

import numpy as np

from rkctl.model.manifest import Manifest

__all__ = ["Case", "Scenario", "scenario_from_manifest", "reference_from_csv", "param_function", "INDEX_KINDS"]

#: The performance indices a scenario can report (:func:`rkctl.metrics.performance_index`).
INDEX_KINDS = ("eq45", "scaled")


def param_function(name: str, spec: Any) -> float | Callable[[float], float]:
    """A constant or a function of t [s] from a ``true_params`` entry."""
    if isinstance(spec, (int, float)):
        return float(spec)
    if not isinstance(spec, Mapping) or len(spec) != 1:
        raise ValueError(f"true_params.{name}: expected a number or one of {{'constant', 'sine', 'step', 'ramp'}}, got {spec!r}")
    kind, a = next(iter(spec.items()))

    def num(key: str | None, unit: str) -> float:
        v = a if key is None else a[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{key or kind} must be a finite number [{unit}], got {v!r}")
        return float(v)

    try:
        if kind == "constant":
            return num(None, "parameter unit")
        if kind == "sine":
            off, amp, om = num("offset", "parameter unit"), num("amplitude", "parameter unit"), num("omega", "rad/s")
            return lambda t: off + amp * math.sin(om * t)
        if kind == "step":
            b0, b1, ts = num("before", "parameter unit"), num("after", "parameter unit"), num("time", "s")
            return lambda t: b1 if t >= ts else b0
        if kind == "ramp":
            v0, v1, t0, t1 = num("from", "parameter unit"), num("to", "parameter unit"), num("start", "s"), num("end", "s")
            if t1 < t0:
                raise ValueError(f"end = {t1} [s] must be >= start = {t0} [s]")
            return lambda t: v0 if t <= t0 else v1 if t >= t1 else v0 + (v1 - v0) * (t - t0) / (t1 - t0)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"true_params.{name}: malformed {kind!r} specification ({exc})") from None
    raise ValueError(f"true_params.{name}: unknown kind {kind!r} (constant, sine, step, ramp)")


@dataclass(frozen=True)
class Case:
    """One operating condition of section 4 (nominal, noise, param, or a plant's own).

    Attributes
    ----------
    name : str
        ``nominal``, ``noise``, ``param``, ...
    description : str
        One line.
    noise_std : dict
        Measurement noise standard deviation per channel [measurement units].
    true_params : dict
        True-plant parameter values or time functions (see :func:`param_function`) [parameter units].
    settings : dict
        Setting overrides of this case (:data:`rkctl.settings.SETTINGS`).
    """

    name: str
    description: str = ""
    noise_std: Mapping[str, float] = field(default_factory=dict)
    true_params: Mapping[str, Any] = field(default_factory=dict)
    settings: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, name: str, d: Mapping[str, Any]) -> "Case":
        return cls(name, str(d.get("description", "")), dict(d.get("noise_std", {})), dict(d.get("true_params", {})), dict(d.get("settings", {})))

    def param_functions(self) -> dict[str, float | Callable[[float], float]]:
        return {k: param_function(k, v) for k, v in self.true_params.items()}


@dataclass(frozen=True)
class Scenario:
    """Reference, initial condition and cases of a closed-loop run.

    Attributes
    ----------
    name : str
    steps : int
        Number of samples N.
    x0 : list of float
        True initial state [state units].
    u_init : list of float
        u[−1] [input units].
    reference : ndarray, shape (steps, ny)
        r[n] [output units]; held beyond the end for the preview.
    changes : list of float
        Times [s] at which the reference changes (for settling metrics).
    cases : dict of Case

    description : str
        One line about the scenario.
    index : {"eq45", "scaled"}
        Which index J the runs report: the paper's eq. (45), relative to r, u_max
        and θ (only where those cannot be 0), or the scaled index of any plant
        (:func:`rkctl.metrics.performance_index`). Default: eq. (45) for the
        paper's scenario, else scaled.
    settle_s : float or None
        Settling window after a reference step [s] (worst error after it), as
        declared; None: derived (:attr:`settle_window_s`).
    bands : dict
        Settling band per output [output units] (default: 1 % of its declared range).
    Ts : float or None
        Sample time [s] (the end of the run for the derived windows).
    recovery_bands : dict
        Band per output a fault study counts as recovered [output units]
        (default: ``bands``).
    """

    name: str
    steps: int
    x0: list[float]
    u_init: list[float]
    reference: np.ndarray
    changes: list[float]
    cases: dict[str, Case]
    description: str = ""
    index: str = "scaled"
    settle_s: float | None = None
    bands: Mapping[str, float] = field(default_factory=dict)
    Ts: float | None = None
    recovery_bands: Mapping[str, float] = field(default_factory=dict)

    @property
    def settle_window_s(self) -> float:
        """Settling window after each reference change [s]: as declared, else half the shortest
        interval between successive changes (the run's start and end included), so that every
        interval keeps checked samples whatever the plant's time scale (docs/assumptions.md)."""
        if self.settle_s is not None:
            return float(self.settle_s)
        end = self.steps * self.Ts if self.Ts else max([*self.changes, 0.0]) * 2.0 or 1.0
        edges = [0.0, *sorted(self.changes), end]
        gaps = [b - a for a, b in zip(edges[:-1], edges[1:]) if b > a]
        return 0.5 * min(gaps) if gaps else 0.5 * end

    @property
    def steady_window_s(self) -> float:
        """Averaging window of the steady-state error at the end of each settled interval [s]:
        a third of :attr:`settle_window_s` (20 s for the paper's 60 s)."""
        return self.settle_window_s / 3.0

    def recovery_band(self, output: str) -> float:
        """Recovery band of ``output`` in a fault study [output units] (default: its settling band)."""
        return float(self.recovery_bands.get(output, self.bands[output]))

    def preview(self, n: int, K: int) -> list[float]:
        """r[n+1..n+K] flattened k-major (held after the last sample)."""
        last = len(self.reference) - 1
        out: list[float] = []
        for k in range(1, K + 1):
            out.extend(self.reference[min(n + k, last)].tolist())
        return out

    def case(self, name: str) -> Case:
        try:
            return self.cases[name]
        except KeyError:
            raise ValueError(f"case: unknown case {name!r} for scenario {self.name} (known: {', '.join(self.cases)})") from None

    def with_steps(self, steps: int) -> "Scenario":
        """The same scenario cut or extended (reference held) to ``steps`` samples."""
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 3:
            raise ValueError(f"steps: number of samples must be an integer >= 3, got {steps!r}")
        ref = self.reference
        if steps > len(ref):
            ref = np.vstack([ref, np.repeat(ref[-1:], steps - len(ref), axis=0)])
        return replace(self, steps=steps, reference=ref[:steps].copy())

    def with_reference(self, reference: np.ndarray, changes: list[float], name: str) -> "Scenario":
        """The same initial condition and cases with another reference (steps = its length)."""
        return replace(self, name=name, steps=len(reference), reference=reference, changes=changes)


#: Smallest reference of the eq. 45 index, as a fraction of the output's declared range [-].
EQ45_FLOOR = 1e-6


def _check_reference(ref: np.ndarray, outputs: list[Any], what: str, *, positive: bool) -> None:
    if not np.all(np.isfinite(ref)):
        raise ValueError(f"{what}: reference values must be finite")
    if positive:  # eq. 45 divides by r: a reference must be > 0, and not so small that (r - y)/r overflows
        floor = np.array([EQ45_FLOOR * (s.hi - s.lo) if math.isfinite(s.hi - s.lo) else 0.0 for s in outputs])
        bad = (ref <= 0) | (ref < floor)
        if np.any(bad):
            i, j = np.argwhere(bad)[0]
            raise ValueError(
                f"{what}: reference {outputs[j].name} = {ref[i, j]} [{outputs[j].unit}] at sample {i} must be > 0 and >= {floor[j]:g} "
                f"{outputs[j].unit}, a millionth of the output's range (the index J of eq. 45 divides by r)"
            )
    for j, s in enumerate(outputs):  # a set point the output can never reach (a level above the tank) is a typo
        bad = np.flatnonzero((ref[:, j] < s.lo) | (ref[:, j] > s.hi))
        if bad.size:
            raise ValueError(
                f"{what}: reference {s.name} = {ref[bad[0], j]} [{s.unit}] at sample {bad[0]} lies outside the output's range [{s.lo}, {s.hi}]"
            )


def scenario_from_manifest(manifest: Manifest, name: str | None = None) -> Scenario:
    """The plant's declared scenario ``name`` (default: its first).

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    name : str, optional
        A declared scenario (default: the plant's default, else its first).
    """
    scenarios = manifest.scenarios
    if not scenarios:
        raise ValueError(f"scenario: model '{manifest.model}' declares no scenarios; give a reference CSV file")
    name = name or manifest.default_scenario or next(iter(scenarios))
    if name not in scenarios:
        raise ValueError(f"scenario: unknown scenario {name!r} (model '{manifest.model}' has {', '.join(scenarios)})")
    d = scenarios[name]
    outputs = list(manifest.signals("outputs"))
    names = [s.name for s in outputs]
    steps = d["steps"]
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 3:
        raise ValueError(f"scenario {name}: steps must be an integer >= 3 [samples], got {steps!r}")
    ref = np.tile(np.asarray(d["reference"]["initial"], float), (steps, 1))
    if ref.shape != (steps, len(names)):
        raise ValueError(f"scenario {name}: reference.initial needs {len(names)} values ({', '.join(names)}), got {d['reference']['initial']!r}")
    changes = []
    for t, out, value in sorted(d["reference"].get("changes", []), key=lambda c: c[0]):
        if out not in names:
            raise ValueError(f"scenario {name}: reference change at t = {t} s names unknown output {out!r} (outputs: {', '.join(names)})")
        if not 0 <= float(t) < math.inf:
            raise ValueError(f"scenario {name}: reference change time must be finite and >= 0 [s], got {t!r}")
        n = int(round(float(t) / manifest.Ts))
        ref[n:, names.index(out)] = float(value)
        changes.append(float(t))
    index = str(d.get("index") or ("eq45" if d.get("paper") else "scaled"))
    if index not in INDEX_KINDS:
        raise ValueError(f"scenario {name}: index must be one of {', '.join(INDEX_KINDS)}, got {index!r}")
    _check_reference(ref, outputs, f"scenario {name}", positive=index == "eq45")
    raw_cases = d.get("cases") or [{"name": "nominal"}]
    cases = {c["name"]: Case.from_dict(c["name"], c) for c in raw_cases}
    bands = {s.name: float(d.get("bands", {}).get(s.name, 0.01 * (s.hi - s.lo))) for s in outputs}
    settle = float(d["settle_s"]) if d.get("settle_s") is not None else None
    recovery = {q: float(v) for q, v in d.get("recovery_bands", {}).items()}
    return Scenario(name, steps, [float(v) for v in d["x0"]], [float(v) for v in d["u_init"]], ref, changes, cases, str(d.get("description", "")),
                    index, settle, bands, float(manifest.Ts), recovery)


def reference_from_csv(path: str | os.PathLike, manifest: Manifest, steps: int | None = None, *, index: str = "scaled",
                       default_steps: int | None = None) -> tuple[np.ndarray, list[float]]:
    """Read a reference file with columns ``t, r1, ..., r_ny`` (t in s, r in output units).

    Each row applies from its t until the next row, and the last row holds to
    the end of the run: ``steps`` samples, or, without ``steps``, until the
    time of an optional final row whose r cells are all empty (an end marker,
    ``t_end,,``), else ``default_steps`` (the scenario's length), and never
    less than one sample past the last row. The first row must be at t = 0
    (earlier rows are an error: a negative time). Errors name the row
    (1 = the header) and the column.

    Parameters
    ----------
    path : path
        CSV with columns ``t`` [s] and one per controlled output [output units].
    manifest : Manifest
        The generated model (outputs, Ts).
    steps : int, optional
        Run length [samples].
    index : {"eq45", "scaled"}
        The scenario's index: with eq. (45) the reference must be > 0.
    default_steps : int, optional
        Run length [samples] when neither ``steps`` nor an end marker gives one.

    Returns
    -------
    tuple
        (r[n] for n = 0..steps−1, shape (steps, ny) [output units]; change times [s]).
    """
    outputs = list(manifest.signals("outputs"))
    ny = len(outputs)
    cols = ["t"] + [f"r{i + 1}" for i in range(ny)]
    where = f"reference {os.fspath(path)!r}"
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            header = reader.fieldnames or []
            rows = list(reader)
    except OSError as exc:
        raise ValueError(f"reference: cannot read {os.fspath(path)!r} ({exc.strerror})") from None
    missing = [c for c in cols if c not in header]
    if missing or not rows:
        raise ValueError(f"{where}: needs columns {', '.join(cols)} and at least one row" + (f" (missing: {', '.join(missing)})" if missing else ""))
    end_time = None
    if len(rows) > 1 and all((rows[-1].get(c) or "").strip() == "" for c in cols[1:]):
        end_row = rows.pop()  # "t_end,,": the end of the run
        end_time = _cell(end_row, "t", len(rows) + 2, where)
    data = np.array([[_cell(r, c, i + 2, where) for c in cols] for i, r in enumerate(rows)])
    t = data[:, 0]
    for i in range(len(t)):
        if t[i] < 0:
            raise ValueError(f"{where}: row {i + 2}, column t: time {t[i]} s is negative")
        if i and t[i] <= t[i - 1]:
            what = "repeats" if t[i] == t[i - 1] else "is before"
            raise ValueError(f"{where}: row {i + 2}, column t: time {t[i]} s {what} the time {t[i - 1]} s of row {i + 1} (times must be strictly increasing)")
    if t[0] != 0:
        raise ValueError(f"{where}: row 2, column t: the first row must be at t = 0 s (got {t[0]} s)")
    Ts = manifest.Ts
    if end_time is not None and not end_time > t[-1]:
        raise ValueError(f"{where}: row {len(rows) + 2}, column t: the end time {end_time} s must come after the last row's {t[-1]} s")
    if steps is not None:
        n_steps = steps
    elif end_time is not None:
        n_steps = int(math.floor(end_time / Ts + 1e-9))
    else:
        n_steps = max(int(math.floor(t[-1] / Ts + 1e-9)) + 1, default_steps or 0)
    n_steps = max(n_steps, 3)
    tn = np.arange(n_steps) * Ts
    idx = np.searchsorted(t, tn + 1e-9 * Ts, side="right") - 1
    ref = data[idx, 1:]
    _check_reference(ref, outputs, where, positive=index == "eq45")
    changes = [float(v) for v in t[1:] if v < n_steps * Ts]
    return ref, changes


def _cell(row: Mapping[str, Any], col: str, line: int, where: str) -> float:
    """A finite number from ``row[col]``; the error names the row and the column."""
    text = (row.get(col) or "").strip()
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{where}: row {line}, column {col}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{where}: row {line}, column {col}: {text!r} is not finite")
    return v
