"""Figures in the layout of the paper's Figures 4-14 (matplotlib, Agg back end).

- :func:`plot_tracking` — Fig. 4/6/8 (NARMA-L2) and 11/12/13 (GPC): (a, d)
  outputs with references, (b, e) control inputs, (c, f) correction terms,
  and (g) θ̂ against the true parameter when it varies.
- :func:`plot_share` — Fig. 5/7/9: control task share of u* and of δu.
- :func:`plot_times` — Fig. 10/14: controller step time per sample, one panel per case.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import matplotlib.pyplot as plt
import numpy as np

from rkctl.atomic import atomic_path
from rkctl.control.registry import label
from rkctl.runner import RunResult
from rkctl.studies.axes import display_scale
from rkctl.studies.run_files import RunFiles

Run = RunResult | RunFiles  #: a run just made, or one read back from its files

__all__ = ["plot_tracking", "plot_share", "plot_times", "save_figure"]



def save_figure(fig: plt.Figure, path: str | Path, dpi: int = 110, **kwargs: Any) -> Path:
    """Save ``fig`` as ``path`` atomically (whole file or none) and close it.

    Parameters
    ----------
    fig : matplotlib Figure
        The figure.
    path : path
        Target file; its suffix picks the format.
    dpi : int
        Resolution [dots per inch].
    **kwargs
        Passed to ``savefig``.
    """
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, **kwargs)
    finally:
        plt.close(fig)
    return path





def _label(result: Run) -> str:
    return f"{label(result.config.controller)}, {result.config.case} case"


def plot_tracking(result: Run, path: str | Path) -> Path:
    """Outputs, inputs and corrections (and θ̂ when θ varies) of one run, in display units (:mod:`rkctl.studies.axes`)."""
    d, k = result.data, result.kernels
    t = d["t"]
    varies = bool(np.ptp(d["theta_true"]) > 0)
    ncols = max(k.ny, k.nu)
    nrows = 3 + (1 if varies else 0)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.2 * ncols, 2.3 * nrows), sharex=True, squeeze=False)
    letters = iter("abcdefghijklmnop")
    panels: list[tuple[int, int, str]] = []
    for j in range(ncols):
        for i in range(3):
            panels.append((i, j, next(letters)))
    for i, j, letter in panels:
        ax = axes[i][j]
        if i == 0 and j < k.ny:
            s = k.outputs[j]
            f, unit = display_scale(s.unit, np.concatenate([d["r"][:, j], d["y"][:, j]]), s.display)
            ax.plot(t, f * d["r"][:, j], "k--", lw=1.0, label=f"r{j + 1}")
            ax.plot(t, f * d["y"][:, j], lw=1.2, label=f"y{j + 1}")
            # measured points only where measurement channel j is output j (not true in general)
            same = j < k.nm and np.array_equal(d["m_true"][:, j], d["y"][:, j])
            if same and np.any(d["m"][:, j] != d["m_true"][:, j]):
                ax.plot(t, f * d["m"][:, j], ".", ms=1.0, alpha=0.25, color="gray", label="measured")
            ax.set_ylabel(f"{s.name} [{unit}]")
            ax.set_title(f"({letter}) output {s.name}: {s.description}".rstrip(": "), fontsize=9)
            ax.legend(fontsize=7, loc="best")
        elif i == 1 and j < k.nu:
            s = k.inputs[j]
            f, unit = display_scale(s.unit, [*d["u"][:, j], s.lo, s.hi], s.display)
            ax.plot(t, f * d["u"][:, j], lw=1.0)
            ax.axhline(f * s.hi, color="r", lw=0.6, ls=":")
            ax.axhline(f * s.lo, color="r", lw=0.6, ls=":")
            ax.set_ylabel(f"{s.name} [{unit}]")
            ax.set_title(f"({letter}) control input {s.name}", fontsize=9)
        elif i == 2 and j < k.nu:
            s = k.inputs[j]
            f, unit = display_scale(s.unit, d["du"][:, j], s.display)
            ax.plot(t, f * d["du"][:, j], lw=0.8)
            ax.set_ylabel(f"δ{s.name} [{unit}]")
            ax.set_title(f"({letter}) correction term δ{s.name}", fontsize=9)
        else:
            ax.set_visible(False)
        ax.grid(alpha=0.3)
    if varies:
        for j in range(ncols):
            ax = axes[3][j]
            if j < k.ntheta:
                p = k.theta_info[j]
                f, unit = display_scale(p.unit, np.concatenate([d["theta_true"][:, j], d["theta_hat"][:, j]]))
                ax.plot(t, f * d["theta_true"][:, j], "k--", lw=1.0, label=f"{p.name}(t)")
                ax.plot(t, f * d["theta_hat"][:, j], lw=1.2, label="estimate")
                ax.set_ylabel(f"{p.name} [{unit}]")
                ax.set_title(f"({next(letters)}) uncertain parameter {p.name} and its estimate", fontsize=9)
                ax.legend(fontsize=7)
                ax.grid(alpha=0.3)
            else:
                ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(_label(result), fontsize=11)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_share(result: Run, path: str | Path) -> Path:
    """Fig. 5/7/9: share of u* (a) and of δu (b) in the command, per input [%]."""
    d, k = result.data, result.kernels
    share = d["share"]
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    start = "u*" if result.config.controller == "narma-l2" else "u[n-1]"
    for j in range(k.nu):
        axes[0].plot(d["t"], share[:, j], lw=0.8, label=f"{k.inputs[j].name} (mean {share[:, j].mean():.1f} %)")
        axes[1].plot(d["t"], 100.0 - share[:, j], lw=0.8, label=f"{k.inputs[j].name} (mean {100 - share[:, j].mean():.1f} %)")
    axes[0].set_title(f"(a) share of {label(result.config.controller)} start {start}", fontsize=9)
    axes[1].set_title("(b) share of the correction term δu", fontsize=9)
    for ax in axes:
        ax.set_ylabel("task share [%]")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Control task share: {_label(result)}", fontsize=11)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_times(results: Sequence[Run], path: str | Path) -> Path:
    """Fig. 10/14: per-sample controller step time, one panel per run [µs]."""
    fig, axes = plt.subplots(len(results), 1, figsize=(8, 2.2 * len(results)), sharex=True, squeeze=False)
    for ax, res, letter in zip(axes[:, 0], results, "abcdefgh"):
        tt = res.data["t_ctrl_us"]
        ax.plot(res.data["t"], tt, lw=0.6)
        ax.set_yscale("log")
        ax.set_ylabel("step time [µs]")
        ax.set_title(f"({letter}) {res.config.case}: median {np.median(tt):.1f} µs, max {tt.max():.1f} µs", fontsize=9)
        ax.grid(alpha=0.3, which="both")
    axes[-1, 0].set_xlabel("time [s]")
    name = label(results[0].config.controller) if results else ""
    fig.suptitle(f"Computation time per controller step: {name}", fontsize=11)
    fig.tight_layout()
    return save_figure(fig, path)
