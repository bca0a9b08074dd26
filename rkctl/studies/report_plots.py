"""The report's figures of the Gauss-Newton study: chattering along the horizon, the per-sample mechanism."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from rkctl.control.registry import label
from rkctl.runner import RunResult
from rkctl.studies.plots import save_figure

__all__ = ["plot_chatter", "plot_mechanism"]


def plot_chatter(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Σ|Δu|/umax over the horizon K per case, one line per controller and λ factor (1 iteration)."""
    import matplotlib.pyplot as plt

    cases = sorted({r["case"] for r in rows}, key=lambda c: ["nominal", "noise", "param"].index(c) if c in ("nominal", "noise", "param") else 9)
    fig, axes = plt.subplots(1, len(cases), figsize=(4.2 * len(cases), 3.4), squeeze=False)
    for ax, case in zip(axes[0], cases):
        for ctrl, ls in (("narma-l2", "-o"), ("gpc", "--s")):
            for lf in sorted({r["lam_factor"] for r in rows}):
                pts = sorted((r["K"], r["chatter"]) for r in rows if r["case"] == case and r["controller"] == ctrl and r["lam_factor"] == lf and r["iterations"] == 1)
                if pts:
                    ax.plot([p[0] for p in pts], [p[1] for p in pts], ls, ms=4, lw=1, label=f"{label(ctrl)} λ×{lf:g}")
        ax.set_title(f"{case}: chattering vs horizon", fontsize=9)
        ax.set_xlabel("K [samples]")
        ax.set_ylabel("Σ|Δu|/umax")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)


def plot_mechanism(m: Any, res: RunResult, path: Path) -> None:
    """Gaps between the starting and end points of the two Gauss-Newton steps, and objective (37) above F*, per sample."""
    import matplotlib.pyplot as plt

    t = res.data["t"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.2), sharex=True)
    axes[0].semilogy(t, np.maximum(m.start_gap, 1e-16), lw=0.8, label="starting points |u* − u[n−1]|/umax")
    axes[0].semilogy(t, np.maximum(m.end_gap, 1e-16), lw=0.8, label="end points |u_NARMA − u_GPC|/umax")
    axes[0].set_title("(a) same x̂, θ̂, u[n−1] and reference: the two Gauss-Newton steps", fontsize=9)
    axes[0].legend(fontsize=7)
    with np.errstate(divide="ignore", invalid="ignore"):
        sn = np.where(m.F_opt > 0, (m.F_narma - m.F_opt) / np.where(m.F_opt > 0, m.F_opt, 1), 0)
        sg = np.where(m.F_opt > 0, (m.F_gpc - m.F_opt) / np.where(m.F_opt > 0, m.F_opt, 1), 0)
    axes[1].semilogy(t, np.maximum(sn, 1e-16), lw=0.8, label="NARMA-L2: (F − F*)/F*")
    axes[1].semilogy(t, np.maximum(sg, 1e-16), lw=0.8, label="GPC: (F − F*)/F*")
    axes[1].set_title("(b) objective (37) above its exact minimum F* (IPOPT); floor 1e-16", fontsize=9)
    axes[1].legend(fontsize=7)
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
