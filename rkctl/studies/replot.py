"""``rkctl plot``: the figures of a run, study or sweep folder, drawn again from its files alone.

- a sweep folder (``results.csv``): its figures (:func:`rkctl.studies.sweep_plots.write_plots`);
- a run folder (``rkctl run``: ``trajectory.csv``): ``tracking.png`` and ``share.png``;
- a study folder (``rkctl reproduce``, ``rkctl compare``: ``<controller>_<case>.csv``):
  each run's tracking and share figures under the names ``rkctl reproduce`` gives
  them, each controller's step times, and ``compare_<case>.png`` where a case
  was run by several controllers;

then ``index.md`` with every figure of the folder and its caption. The
figures are the ones the run drew: the files hold every value to the last bit.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rkctl.studies.figure_index import write_index
from rkctl.studies.run_files import RunFiles, find_runs

__all__ = ["replot", "typed_rows"]


def _value(text: str) -> Any:
    if text == "":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"True": True, "False": False}.get(text, text)


def typed_rows(rows: list[dict[str, str]]) -> list[dict[str, Any]]:
    """A sweep's ``results.csv`` rows with numbers as numbers and empty cells as None.

    Parameters
    ----------
    rows : list of dict
        As :func:`rkctl.studies.sweep_table.read_csv` returns them.
    """
    return [{k: _value(v) for k, v in r.items()} for r in rows]


def _case_order(run: RunFiles) -> tuple[int, str]:
    """The scenario's order of cases (as the study ran them), cases it does not declare last."""
    cases = run.scenario.cases
    return (cases.index(run.config.case) if run.config.case in cases else len(cases), run.config.case)


def _run_figures(runs: list[RunFiles], out: Path) -> list[Path]:
    from rkctl.studies.compare import plot_comparison
    from rkctl.studies.plots import plot_share, plot_times, plot_tracking
    from rkctl.studies.reproduce import figure_names, times_name

    if len(runs) == 1 and runs[0].path.stem == "trajectory":  # rkctl run's folder, rkctl run's names
        return [plot_tracking(runs[0], out / "tracking.png"), plot_share(runs[0], out / "share.png")]
    written = []
    for run in runs:
        tracking, share = figure_names(run.config.controller, run.config.case, run.scenario.paper)
        written += [plot_tracking(run, out / tracking), plot_share(run, out / share)]
    controllers = list(dict.fromkeys(r.config.controller for r in runs))
    for ctrl in controllers:
        mine = sorted((r for r in runs if r.config.controller == ctrl), key=_case_order)
        written.append(plot_times(mine, out / times_name(ctrl, mine[0].scenario.paper)))
    for case in dict.fromkeys(r.config.case for r in runs):
        on_case = [r for r in runs if r.config.case == case]
        if len(on_case) > 2:
            written.append(plot_comparison(on_case, out / f"compare_{case}.png"))
    return written


def replot(folder: str | Path, out: str | Path | None = None) -> list[Path]:
    """Draw the figures of ``folder`` from its files into ``out`` (default: the folder itself) and write ``out/index.md``.

    Parameters
    ----------
    folder : path
        A run, study or sweep folder.
    out : path, optional
        Where the figures go (created).

    Returns
    -------
    list of Path
        The figures written.

    Raises
    ------
    ValueError
        ``folder`` holds no run and no sweep.
    """
    folder = Path(folder)
    target = Path(out) if out is not None else folder
    if not folder.is_dir():
        raise ValueError(f"RUN_DIR: {folder} is not a folder")
    runs = find_runs(folder)
    sweep = folder / "results.csv"
    if not runs and not sweep.is_file():
        raise ValueError(f"RUN_DIR: {folder} holds no run (a trajectory CSV with its .units.json) and no sweep (results.csv)")
    target.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if sweep.is_file():
        from rkctl.studies.sweep_plots import write_plots
        from rkctl.studies.sweep_table import read_csv

        written += write_plots(typed_rows(read_csv(sweep)), target)
    if runs:
        written += _run_figures(runs, target)
    write_index(target, f"Figures of {folder}", f"Drawn by `rkctl plot` from the files in {folder}.", source=None if target == folder else folder)
    return written
