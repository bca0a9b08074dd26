"""Figure of one fault for the fault benchmark (:mod:`rkctl.studies.fault_report`): outputs, errors, inputs, the first θ̂."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from rkctl.control.registry import label
from rkctl.studies.plots import save_figure
from rkctl.studies.results import unit_scale

__all__ = ["plot_fault"]


def plot_fault(runs: Sequence[Any], baseline: Sequence[Any], path: str | Path, *, bands: Sequence[float]) -> Path:
    """Outputs, errors, inputs and θ̂ of one fault for each controller, with the fault-free run.

    Parameters
    ----------
    runs, baseline : sequence of FaultRun
        The faulted runs (one per controller) and the fault-free run(s) (:mod:`rkctl.studies.fault_report`).
    path : path
        PNG file to write.
    bands : sequence of float (ny,)
        Recovery band of each output [output units], drawn around zero error;
        errors of outputs in m are drawn in mm, others in their own unit.
    """
    import matplotlib.pyplot as plt

    f = runs[0].fault
    k = runs[0].result.kernels
    fig, axes = plt.subplots(3, 2, figsize=(10, 7.5), sharex=True)
    styles = {"narma-l2": dict(lw=1.3), "gpc": dict(lw=1.0, ls="--")}
    for fr in baseline[:1]:
        d = fr.result.data
        for j in range(min(2, k.ny)):
            axes[0][j].plot(d["t"], d["y"][:, j], color="0.7", lw=1.0, label="no fault")
    for fr in runs:
        d, lab, st = fr.result.data, label(fr.controller), dict(styles.get(fr.controller, {}))
        if not getattr(fr, "fdi", True):  # the same sensor fault with the sensor FDI off
            lab, st = f"{lab}, FDI off", {**st, "alpha": 0.55, "color": "tab:red" if fr.controller == "narma-l2" else "tab:orange"}
        for j in range(min(2, k.ny)):
            axes[0][j].plot(d["t"], d["y"][:, j], label=lab, **st)
            axes[1][j].plot(d["t"], unit_scale(k.outputs[j].unit)[0] * (d["r"][:, j] - d["y"][:, j]), label=lab, **st)
        for j in range(min(2, k.nu)):
            axes[2][0].plot(d["t"], d["u"][:, j], label=f"{k.inputs[j].name}, {lab}", **st)
        axes[2][1].plot(d["t"], d["theta_hat"][:, 0], label=f"estimate, {lab}", **st)
    d0 = runs[0].result.data
    for j in range(min(2, k.ny)):
        s = k.outputs[j]
        scale, unit = unit_scale(s.unit)
        axes[0][j].plot(d0["t"], d0["r"][:, j], "k:", lw=1.0, label="reference")
        if f.is_sensor_fault and f.target == k.measurements[j].name:
            axes[0][j].plot(d0["t"], d0["m"][:, j], ".", ms=1.5, color="tab:red", alpha=0.5, label="measured (faulty)")
        axes[0][j].set_ylabel(f"{s.name} [{s.unit}]")
        axes[0][j].set_title(f"({'ab'[j]}) {s.name}: {s.description}", fontsize=9)
        axes[1][j].axhspan(-scale * bands[j], scale * bands[j], color="tab:green", alpha=0.12, label=f"±{scale * bands[j]:g} {unit}")
        axes[1][j].set_ylabel(f"r{j + 1} − {s.name} [{unit}]")
        axes[1][j].set_title(f"({'cd'[j]}) tracking error of {s.name}", fontsize=9)
    axes[2][0].axhline(k.inputs[0].hi, color="r", lw=0.6, ls=":")
    axes[2][0].set_ylabel(f"u [{k.inputs[0].unit}]")
    axes[2][0].set_title("(e) inputs", fontsize=9)
    p = k.theta_info[0]
    axes[2][1].plot(d0["t"], d0["theta_true"][:, 0], "k:", lw=1.0, label=f"true {p.name}")
    axes[2][1].set_ylabel(f"{p.name} [{p.unit}]")
    axes[2][1].set_title(f"(f) estimate of {p.name}", fontsize=9)
    for ax in axes.ravel():
        ax.axvline(f.time, color="tab:red", lw=0.8, alpha=0.6)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="best")
    for ax in axes[2]:
        ax.set_xlabel("time [s]")
    fig.suptitle(f"Fault {f.name} at t = {f.time:.0f} s: {f.description}", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    save_figure(fig, path, dpi=66, pil_kwargs={"optimize": True})
    return path
