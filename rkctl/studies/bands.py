"""Spreads over a family of seeds drawn as bands: a median and its 10-90 % band per series, stacked panels over time.

:func:`plot_bands` draws them (the estimation bound's figure in the report, :mod:`rkctl.studies.report_families`);
:func:`plot_family_bands` gives a (controller, case) over its seeds the panels ``make demo`` shows: the index J
up to each time, θ̂ and the state estimation error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from rkctl.model.kernels import Kernels
from rkctl.studies.plots import save_figure

__all__ = ["plot_bands", "plot_family_bands"]


def _band(ax: Any, t: np.ndarray, series: np.ndarray, color: str, name: str) -> None:
    lo, med, hi = np.percentile(series, [10, 50, 90], axis=0)
    ax.fill_between(t, lo, hi, color=color, alpha=0.25, lw=0)
    ax.plot(t, med, color=color, lw=1, label=f"{name}: median, 10-90 % band")


def plot_bands(t: np.ndarray, panels: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Stacked panels over ``t``, each series a median with its 10-90 % band over the seeds.

    Parameters
    ----------
    t : ndarray (N,)
        Time [s].
    panels : sequence of mapping
        Per panel: ``title``, ``ylabel``, ``bands`` (a list of (series (seeds, N), colour, name)) and
        optionally ``log`` (a log y axis).
    path : path
        The PNG.
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.6 * len(panels)), sharex=True, squeeze=False)
    for ax, panel in zip(axes[:, 0], panels):
        for series, color, name in panel["bands"]:
            _band(ax, t, np.asarray(series, float), color, name)
        if panel.get("log"):
            ax.set_yscale("log")
        ax.set_ylabel(panel["ylabel"])
        ax.set_title(panel["title"], fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)


def plot_family_bands(k: Kernels, scenario: Any, runs: Sequence[Any], path: Path, scale: float = 1e3, every: int = 20) -> None:
    """One (controller, case) over its seeds: (a) J up to each time, (b) θ̂, (c) max over states |x − x̂|, as bands.

    J(t) is :func:`rkctl.metrics.index.performance_index` over the samples up to t, every ``every`` samples.
    """
    from rkctl.metrics.index import performance_index
    from rkctl.metrics.summary import run_index_scales

    sc = run_index_scales(k, scenario)
    t = runs[0].data["t"]
    cut = list(range(every, len(t) + 1, every))
    J = [[performance_index(d["r"][:n], d["y"][:n], d["u"][:n], sc, d["theta_true"][:n], d["theta_hat"][:n])["J"] for n in cut]
         for d in (r.data for r in runs)]
    hold = np.searchsorted(np.asarray(cut) - 1, np.arange(len(t)), side="left").clip(0, len(cut) - 1)  # J held between its samples
    J = np.asarray(J)[:, hold]
    err = [scale * np.max(np.abs(r.data["x"] - r.data["x_hat"]), axis=1) for r in runs]
    who = f"{runs[0].config.controller}, {runs[0].config.case} case, {len(runs)} seeds"
    est = runs[0].config.settings.get("estimator", "derived")
    panels = [{"title": f"(a) {who} ({est} estimator): the index J up to each time", "ylabel": "J(t)",
               "bands": [(J, "tab:purple", "J")]},
              {"title": "(b) the parameter estimate", "ylabel": "θ̂ (first)",
               "bands": [(np.array([r.data["theta_hat"][:, 0] for r in runs]), "tab:green", "θ̂")]},
              {"title": "(c) the state estimation error", "ylabel": "max |x − x̂| [mm]" if scale == 1e3 else "max |x − x̂|", "log": True,
               "bands": [(np.array(err), "tab:red", "max over states |x − x̂|")]}]
    plot_bands(t, panels, path)
