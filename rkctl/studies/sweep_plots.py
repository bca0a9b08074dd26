"""Figures of a sweep (matplotlib), from its rows (:mod:`rkctl.studies.sweep_table`).

- :func:`plot_j_distribution`: J of every run, one box per controller (and case).
- :func:`plot_robustness_map`: median J over the true-plant parameter fraction
  (or θ0 scale) × case (the case sets the measurement noise).
- :func:`plot_tuning_landscape`: median J over λ scale × K, one panel per controller.
- :func:`write_plots`: those that the sweep's axes make meaningful.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import matplotlib.pyplot as plt
import numpy as np

from rkctl.control.registry import label
from rkctl.studies.plots import save_figure

__all__ = ["plot_j_distribution", "plot_robustness_map", "plot_tuning_landscape", "write_plots", "robustness_axis"]

Rows = Sequence[dict[str, Any]]


def _finite_j(rows: Rows) -> list[float]:
    return [float(r["J"]) for r in rows if r.get("J") is not None and math.isfinite(float(r["J"]))]


def _values(rows: Rows, key: str) -> list[Any]:
    return sorted({r[key] for r in rows if key in r}, key=lambda v: (isinstance(v, str), v))


def robustness_axis(rows: Rows) -> str:
    """The parameter-error axis of the robustness map: the first ``param:NAME`` column, else ``theta0_scale``.

    Parameters
    ----------
    rows : sequence of dict
        Rows of a sweep.
    """
    names = [k for k in (rows[0] if rows else {}) if k.startswith("param:")]
    return names[0] if names else "theta0_scale"


def plot_j_distribution(rows: Rows, path: str | Path) -> Path:
    """Box plot of J [-] per controller (and case when there are several), every run of the sweep.

    Parameters
    ----------
    rows : sequence of dict
        Rows of a sweep (``controller``, ``case``, ``J``).
    path : path
        Figure file.
    """
    cases = _values(rows, "case")
    groups = [(c, k) for c in _values(rows, "controller") for k in cases]
    data = [_finite_j([r for r in rows if r["controller"] == c and r["case"] == k]) for c, k in groups]
    fig, ax = plt.subplots(figsize=(max(4.0, 1.3 * len(groups) + 1.5), 3.6))
    kept = [(g, d) for g, d in zip(groups, data) if d]
    if kept:
        ax.boxplot([d for _, d in kept], showmeans=True)
        ax.set_xticks(range(1, len(kept) + 1), [label(c) + (f"\n{k}" if len(cases) > 1 else "") for (c, k), _ in kept])
    ax.set_ylabel("J [-]")
    ax.set_title(f"J over {len(rows)} runs")
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def _heat(ax: Any, rows: Rows, xkey: str, ykey: str) -> Any:
    """Median J per (x, y) cell as an image on ``ax`` (grey: no finite J), the values printed in the cells."""
    xs, ys = _values(rows, xkey), _values(rows, ykey)
    med = np.full((len(ys), len(xs)), np.nan)
    for i, yv in enumerate(ys):
        for j, xv in enumerate(xs):
            js = _finite_j([r for r in rows if r[xkey] == xv and r[ykey] == yv])
            if js:
                med[i, j] = float(np.median(js))
    im = ax.imshow(np.ma.masked_invalid(med), origin="lower", aspect="auto", cmap=plt.get_cmap("viridis").with_extremes(bad="0.8"))
    for i in range(len(ys)):
        for j in range(len(xs)):
            if np.isfinite(med[i, j]):
                ax.text(j, i, f"{med[i, j]:.3g}", ha="center", va="center", fontsize=7, color="w")
    ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xs], fontsize=8)
    ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ys], fontsize=8)
    return im


def plot_robustness_map(rows: Rows, path: str | Path, axis: str | None = None) -> Path:
    """Heat map of median J [-] over a parameter error (x) × case, i.e. noise level (y), one panel per controller.

    Parameters
    ----------
    rows : sequence of dict
        Rows of a sweep.
    path : path
        Figure file.
    axis : str, optional
        The x column (default :func:`robustness_axis`): a true-plant parameter as a fraction of nominal [-].
    """
    axis = axis or robustness_axis(rows)
    ctrls = _values(rows, "controller")
    fig, axes = plt.subplots(1, len(ctrls), figsize=(4.2 * len(ctrls) + 0.8, 3.4), squeeze=False)
    for ax, c in zip(axes[0], ctrls):
        im = _heat(ax, [r for r in rows if r["controller"] == c], axis, "case")
        ax.set_title(label(c), fontsize=9)
        ax.set_xlabel(axis.replace("param:", "") + (" / nominal [-]" if axis.startswith("param:") else " [-]"))
        ax.set_ylabel("case (noise)")
        fig.colorbar(im, ax=ax, label="median J [-]")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_tuning_landscape(rows: Rows, path: str | Path) -> Path:
    """Heat map of median J [-] over λ scale (x) × horizon K (y), one panel per controller.

    Parameters
    ----------
    rows : sequence of dict
        Rows of a sweep (``lam_scale``, ``K``).
    path : path
        Figure file.
    """
    ctrls = _values(rows, "controller")
    fig, axes = plt.subplots(1, len(ctrls), figsize=(4.2 * len(ctrls) + 0.8, 3.4), squeeze=False)
    for ax, c in zip(axes[0], ctrls):
        im = _heat(ax, [r for r in rows if r["controller"] == c], "lam_scale", "K")
        ax.set_title(label(c), fontsize=9)
        ax.set_xlabel("λ / plant λ [-]")
        ax.set_ylabel("K [samples]")
        fig.colorbar(im, ax=ax, label="median J [-]")
    fig.tight_layout()
    return save_figure(fig, path)


def write_plots(rows: Rows, folder: str | Path) -> list[Path]:
    """``j_distribution.png`` always; ``robustness_map.png`` when a parameter axis or several cases vary;
    ``tuning_landscape.png`` when λ scale or K vary. Returns the paths written.

    Parameters
    ----------
    rows : sequence of dict
        Rows of a sweep.
    folder : path
        Output folder.
    """
    folder = Path(folder)
    out = [plot_j_distribution(rows, folder / "j_distribution.png")]
    axis = robustness_axis(rows)
    if len(_values(rows, axis)) > 1 or len(_values(rows, "case")) > 1:
        out.append(plot_robustness_map(rows, folder / "robustness_map.png", axis))
    if len(_values(rows, "lam_scale")) > 1 or len(_values(rows, "K")) > 1:
        out.append(plot_tuning_landscape(rows, folder / "tuning_landscape.png"))
    return out
