"""Figures of an identification: measured vs simulated, residuals with their autocorrelation, intervals.

The only module of :mod:`rkctl.identify` that imports matplotlib (Agg backend,
files only); every figure is written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rkctl.atomic import atomic_path
from rkctl.identify.identify import Identification

__all__ = ["plot_fit", "plot_residuals", "plot_intervals", "write_figures"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90)
    _plt().close(fig)
    return path


def plot_fit(r: Identification, path: str | Path) -> Path:
    """Measured and simulated measurements per channel, every estimation and validation data set."""
    plt = _plt()
    meas = r.source.plant.measurements
    sets = [("est", v) for v in r.estimation] + [("val", v) for v in r.validation]
    fig, axes = plt.subplots(len(meas), len(sets), figsize=(4.2 * len(sets), 2.0 * len(meas) + 0.6), squeeze=False, sharex="col")
    for k, (kind, v) in enumerate(sets):
        t = v.experiment.t
        for j, s in enumerate(meas):
            ax = axes[j, k]
            ax.plot(t, v.experiment.m[:, j], ".", ms=1.5, color="0.6", label="measured")
            ax.plot(t, v.simulated[:, j], "-", lw=1.0, color="C0", label=f"model (fit {v.fit_percent[j]:.1f} %)")
            ax.set_ylabel(f"{s.name} [{s.unit}]")
            ax.legend(fontsize=7, loc="best")
        axes[0, k].set_title(f"{'estimation' if kind == 'est' else 'validation'}: {v.experiment.name}", fontsize=9)
        axes[-1, k].set_xlabel("t [s]")
    width = 4.2 * len(sets)
    fig.subplots_adjust(left=0.85 / width, right=1 - 0.1 / width, bottom=0.1, top=0.92, hspace=0.15, wspace=0.9 / 4.2)
    return _save(fig, Path(path))


def plot_residuals(r: Identification, path: str | Path) -> Path:
    """Residuals of the estimation data per channel, and their autocorrelation with the white-noise band."""
    plt = _plt()
    meas = r.source.plant.measurements
    fig, axes = plt.subplots(len(meas), 2, figsize=(9, 1.9 * len(meas) + 0.6), squeeze=False)
    for v in r.estimation:
        res = v.experiment.m - v.simulated
        for j, s in enumerate(meas):
            axes[j, 0].plot(v.experiment.t, res[:, j], lw=0.6)
            w = v.whiteness[j]
            lags = np.arange(1, w.lags + 1)
            axes[j, 1].vlines(lags, 0, w.acf, lw=1.5)
            axes[j, 1].axhspan(-w.band, w.band, color="0.85")
            axes[j, 1].set_title(f"{s.name}: Ljung-Box p = {w.p_value:.3g}", fontsize=8)
            axes[j, 0].set_ylabel(f"{s.name} [{s.unit}]")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("lag [samples]")
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.12, top=0.93, hspace=0.45, wspace=0.25)
    return _save(fig, Path(path))


def plot_intervals(r: Identification, path: str | Path) -> Path:
    """Estimates relative to the start, with the reported and the Gauss-Newton 95 % intervals."""
    plt = _plt()
    names = r.names
    fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(names) + 1.2))
    y = np.arange(len(names))
    ref = np.where(r.start != 0, r.start, 1.0)
    for i in range(len(names)):
        iv, gi = r.interval[i] / ref[i], r.gn.interval[i] / ref[i]
        ax.plot(gi, [y[i] + 0.12] * 2, color="C1", lw=2, label="Gauss-Newton" if i == 0 else None)
        if r.identifiable(names[i]):
            ax.plot(iv, [y[i] - 0.12] * 2, color="C0", lw=2, label=r.interval_method if i == 0 else None)
        ax.plot(r.fit.theta[i] / ref[i], y[i], "ko", ms=4)
    ax.axvline(1.0, color="0.7", ls="--")
    ax.set_yticks(y, [n + ("" if r.identifiable(n) else " (not identifiable)") for n in names])
    ax.set_xlabel("estimate / start [-]")
    ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.3, right=0.97, bottom=0.2, top=0.95)
    return _save(fig, Path(path))


def write_figures(r: Identification, out: str | Path) -> list[str]:
    """``fit.png``, ``residuals.png``, ``intervals.png`` in ``out``; their names."""
    out = Path(out)
    plot_fit(r, out / "fit.png")
    plot_residuals(r, out / "residuals.png")
    plot_intervals(r, out / "intervals.png")
    return ["fit.png", "residuals.png", "intervals.png"]
