"""A recorded run read back from its files, in the shape the figures take (:mod:`rkctl.studies.plots`).

A run folder holds ``<stem>.csv`` (one row per sample, columns named after
the plant's signals, 17 significant digits), ``<stem>.units.json`` beside it
(each column's unit) and its summary (``<stem>.json``, or ``summary.json`` for
``rkctl run``'s ``trajectory.csv``). :func:`read_run` turns these into a
:class:`RunFiles` with the attributes of a :class:`rkctl.runner.RunResult`
the plots read (``data``, ``kernels``, ``config``, ``summary``); the signals'
descriptions and bounds come from the model's manifest when it can be found,
else the columns give names and units only. The values round-trip exactly, so
a figure re-drawn from the files is the figure of the run.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rkctl.record import SIGNALS
from rkctl.studies.results import read_trajectory_csv

__all__ = ["FileSignal", "FileModel", "FileConfig", "FileScenario", "RunFiles", "read_run", "find_runs"]

#: RunResult.data key -> the signal group its columns (``<key>.<signal>``) are indexed by: every CSV signal of rkctl.record.
_GROUP_OF = {"outputs": "outputs", "inputs": "inputs", "states": "states", "meas": "measurements", "theta": "theta_info"}
_GROUPS = {s.name: _GROUP_OF[s.group] for s in SIGNALS if s.csv and s.group in _GROUP_OF}
#: column prefix -> the signal group whose names it carries.
_NAMES = {"y": "outputs", "m": "measurements", "u": "inputs", "x": "states", "theta_hat": "theta_info"}


@dataclass(frozen=True)
class FileSignal:
    """A signal known from a trajectory file's columns: name and unit, unbounded, no description."""

    name: str
    unit: str
    lo: float = -math.inf
    hi: float = math.inf
    description: str = ""
    value: float = math.nan
    display: tuple[str, float] | None = None


@dataclass(frozen=True)
class FileModel:
    """The signals of a recorded run (the manifest's, or the columns'), with the sizes the plots read."""

    model: str
    states: tuple[Any, ...]
    inputs: tuple[Any, ...]
    outputs: tuple[Any, ...]
    measurements: tuple[Any, ...]
    theta_info: tuple[Any, ...]

    nx = property(lambda self: len(self.states))
    nu = property(lambda self: len(self.inputs))
    ny = property(lambda self: len(self.outputs))
    nm = property(lambda self: len(self.measurements))
    ntheta = property(lambda self: len(self.theta_info))


@dataclass(frozen=True)
class FileConfig:
    """Controller and case of a recorded run."""

    controller: str
    case: str


@dataclass(frozen=True)
class FileScenario:
    """The scenario of a recorded run, by name: whether it is the paper's benchmark and its cases in order (from the manifest)."""

    name: str
    paper: bool = False
    cases: tuple[str, ...] = ()


@dataclass(frozen=True)
class RunFiles:
    """One recorded run: its trajectories, signals, summary and where it came from.

    Attributes
    ----------
    path : Path
        The trajectory file.
    config : FileConfig
        Controller and case (from the summary).
    kernels : FileModel
        The signals.
    scenario : FileScenario
        The scenario's name (from the summary) and whether it is the paper's benchmark (from the manifest).
    data : dict of ndarray
        As :attr:`rkctl.runner.RunResult.data` (``t`` [s], ``r``, ``y``, ``u`` ... one row per sample).
    summary : dict
        The run's summary.
    """

    path: Path
    config: FileConfig
    kernels: FileModel
    scenario: FileScenario
    data: dict[str, np.ndarray] = field(repr=False)
    summary: dict[str, Any] = field(repr=False)


def _summary_path(csv_path: Path) -> Path:
    own = csv_path.with_suffix(".json")
    return own if own.is_file() else csv_path.parent / "summary.json"


def _signals(model: str, columns: dict[str, str], scenario: str) -> tuple[dict[str, tuple[Any, ...]], FileScenario]:
    """The signal groups (the manifest's when it matches the columns, else from the column names and units), and the scenario."""
    from_cols = {group: tuple(FileSignal(c.split(".", 1)[1], u) for c, u in columns.items() if c.startswith(prefix + "."))
                 for prefix, group in _NAMES.items()}
    try:
        from rkctl.model.store import load_manifest

        man = load_manifest(model)
        groups = {g: man.signals(g) for g in ("states", "inputs", "outputs", "measurements")}
        groups["theta_info"] = man.theta_info
        declared = man.scenarios.get(scenario, {})
        found = FileScenario(scenario, bool(declared.get("paper", False)), tuple(c["name"] for c in declared.get("cases", ())))
    except (ValueError, OSError, RuntimeError, KeyError):  # a model that is not here (another machine's run): the columns say enough
        return from_cols, FileScenario(scenario)
    same = all([s.name for s in groups[g]] == [s.name for s in from_cols[g]] for g in groups)
    return (groups, found) if same else (from_cols, FileScenario(scenario))


def read_run(csv_path: str | Path) -> RunFiles:
    """The run recorded in ``csv_path`` (a trajectory file with its ``.units.json`` and summary beside it).

    Parameters
    ----------
    csv_path : path
        ``trajectory.csv`` of ``rkctl run`` or ``<controller>_<case>.csv`` of a study.

    Raises
    ------
    ValueError
        Not a trajectory file of rkctl (no units file, no summary, or columns missing).
    """
    path = Path(csv_path)
    units_file = path.with_suffix(".units.json")
    if not units_file.is_file() or not _summary_path(path).is_file():
        raise ValueError(f"{path}: not a run's trajectory (needs {units_file.name} and its summary beside it)")
    meta = json.loads(units_file.read_text())
    columns = {c["name"]: c["unit"] for c in meta["columns"]}
    summary = json.loads(_summary_path(path).read_text())
    if "controller" not in summary:  # a study's summary.json of all runs: this run's entry
        summary = summary.get(path.stem, {})
    cols = read_trajectory_csv(path)
    groups, scenario = _signals(meta.get("model", summary.get("model", "")), columns, summary.get("scenario", ""))
    n = len(cols["t"])
    data: dict[str, np.ndarray] = {"t": cols["t"], "t_ctrl_us": cols.get("t_ctrl_us", np.full(n, np.nan))}
    for key, group in _GROUPS.items():
        names = [s.name for s in groups[group]]
        if names and f"{key}.{names[0]}" not in cols:  # a signal this run did not record
            continue
        data[key] = np.column_stack([cols[f"{key}.{name}"] for name in names]) if names else np.empty((n, 0))
    if "controller" not in summary or "case" not in summary:
        raise ValueError(f"{path}: its summary names no controller and case")
    model = FileModel(meta.get("model", ""), *(tuple(groups[g]) for g in ("states", "inputs", "outputs", "measurements", "theta_info")))
    return RunFiles(path, FileConfig(summary["controller"], summary["case"]), model, scenario, data, summary)


def find_runs(folder: str | Path) -> list[RunFiles]:
    """Every run recorded in ``folder`` (each ``*.csv`` with a ``.units.json`` beside it), sorted by file name.

    Parameters
    ----------
    folder : path
        A run folder (``rkctl run``) or a study folder (``rkctl reproduce``, ``rkctl compare``).
    """
    folder = Path(folder)
    return [read_run(p) for p in sorted(folder.glob("*.csv")) if p.with_suffix(".units.json").is_file()]
