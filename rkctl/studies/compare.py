"""``rkctl compare``: RK-NARMA-L2, RK-GPC, PI and NMPC on every case; Tables 2-3 with baseline rows.

All four controllers run in the same loop (simulator → sensors → RK-EKF →
RK estimator → controller) with the same settings; only the control law
differs. Writes per run ``<controller>_<case>.csv/.json``, ``tables.md``,
``summary.json`` and figures: ``compare_<case>.png`` (all controllers on one
case) and ``<controller>_<case>_tracking.png`` for the baselines.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import matplotlib.pyplot as plt

from rkctl.atomic import write_text
from rkctl.control.registry import label
from rkctl.studies.axes import display_scale
from rkctl.studies.figure_index import write_index
from rkctl.studies.plots import save_figure
from rkctl.studies.results import error_scale, per_output_text
import numpy as np  # noqa: E402

from rkctl.model.kernels import Kernels  # noqa: E402
from rkctl.model.store import load  # noqa: E402
from rkctl.studies.plots import plot_tracking  # noqa: E402
from rkctl.studies.reproduce import PAPER_TABLE2, PAPER_TABLE3  # noqa: E402
from rkctl.studies.results import write_summary_json, write_trajectory_csv  # noqa: E402
from rkctl.runner import RunConfig, RunResult, run_closed_loop  # noqa: E402
from rkctl.sim.scenario import scenario_from_manifest  # noqa: E402

__all__ = ["COMPARED", "BASELINES", "compare", "run_comparison", "comparison_table2", "comparison_parts", "comparison_table3", "plot_comparison",
           "baseline_notes"]

#: Controllers compared, in table order.
COMPARED = ("narma-l2", "gpc", "pi", "nmpc")
#: The baselines: they may refuse a plant they do not apply to (:func:`run_comparison`).
BASELINES = ("pi", "nmpc")
_PAPER_COL = {"narma-l2": 0, "gpc": 1}
#: Line styles: the three model-based controllers nearly coincide, so they differ in dash and width.
_STYLE = {"narma-l2": dict(lw=2.2, ls="-"), "gpc": dict(lw=1.4, ls="--"), "nmpc": dict(lw=1.0, ls=":"), "pi": dict(lw=1.0, ls="-")}


def run_comparison(
    kernels: Kernels,
    *,
    controllers: Sequence[str] = COMPARED,
    cases: Sequence[str] | None = None,
    steps: int | None = None,
    seed: int = 0,
    settings: Mapping[str, Any] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    refused: dict[str, str] | None = None,
) -> dict[tuple[str, str], RunResult]:
    """Closed-loop runs of ``controllers`` on ``cases`` (default: all of the default scenario).

    A baseline (:data:`BASELINES`) that does not apply to the plant refuses when it is built (the PI on a
    plant that is not a stable first-order-like process, :mod:`rkctl.baselines.pi`): its reason goes into
    ``refused`` (controller -> one line) and it has no runs; any other error propagates.
    """
    sc = scenario_from_manifest(kernels.manifest)
    cases = list(cases) if cases is not None else list(sc.cases)
    out: dict[tuple[str, str], RunResult] = {}
    why: dict[str, str] = {} if refused is None else refused
    for case in cases:
        for ctrl in controllers:
            if ctrl in why:
                continue
            cb = (lambda n, N, c=ctrl, cs=case: progress(f"{c} {cs}", n, N)) if progress else None
            cfg = RunConfig(model=kernels.model, controller=ctrl, case=case, steps=steps, seed=seed, settings=dict(settings or {}))
            try:
                out[(ctrl, case)] = run_closed_loop(cfg, kernels=kernels, progress=cb)
            except ValueError as exc:
                if ctrl not in BASELINES:
                    raise
                why[ctrl] = " ".join(str(exc).split())
    return out


def baseline_notes(results: Mapping[tuple[str, str], RunResult], refused: Mapping[str, str]) -> str:
    """Markdown lines: how the PI was tuned and checked, and every baseline that refused, with its reason."""
    lines = []
    if any(c == "pi" for c, _ in results):
        from rkctl.baselines.pi import simc_tuning

        res = next(r for (c, _), r in results.items() if c == "pi")
        sc = res.scenario
        lines.append(f"- {label('pi')}: " + simc_tuning(res.kernels, sc.x0, sc.u_init, res.settings.theta0, tau_c=res.settings.pi_tau_c).describe() + ".")
    lines += [f"- {label(c)}: **refused**: {why}" for c, why in refused.items()]
    return "\n".join(lines) + ("\n" if lines else "")


def _ctrls(results: Mapping[tuple[str, str], RunResult]) -> list[str]:
    seen: list[str] = []
    for c, _ in results:
        if c not in seen:
            seen.append(c)
    return seen


def comparison_table2(results: Mapping[tuple[str, str], RunResult], cases: Sequence[str], paper: bool) -> str:
    """Markdown: J (eq. 45) per controller (rows) and case (columns), relative to RK-GPC, with the paper's."""
    ctrls = _ctrls(results)
    head = "| controller | " + " | ".join(f"{c} J | vs RK-GPC" for c in cases) + (" | " + " | ".join(f"paper {c}" for c in cases) if paper else "") + " |"
    lines = [head, "|---|" + "---:|---:|" * len(cases) + ("---:|" * len(cases) if paper else "")]
    for ctrl in ctrls:
        cells = []
        for case in cases:
            s = results[(ctrl, case)].summary
            g = results.get(("gpc", case))
            rel = f"{100 * (s['J'] - g.summary['J']) / g.summary['J']:+.2f} %" if g is not None else "-"
            cells.append(f"{s['J']:.4f} | {rel}")
        row = f"| {label(ctrl)} | " + " | ".join(cells)
        if paper:
            pc = []
            for case in cases:
                if ctrl in _PAPER_COL and case in PAPER_TABLE2:
                    v, g = PAPER_TABLE2[case][_PAPER_COL[ctrl]], PAPER_TABLE2[case][1]
                    pc.append(f"{v} ({100 * (v - g) / g:+.2f} %)")
                else:
                    pc.append("-")
            row += " | " + " | ".join(pc)
        lines.append(row + " |")
    return "\n".join(lines) + "\n"


def comparison_parts(results: Mapping[tuple[str, str], RunResult], cases: Sequence[str]) -> str:
    """Markdown: parts of J, settling error (mm for levels in m) and θ̂ RMSE per controller and case."""
    first = next(iter(results.values()))
    k = first.kernels
    es, eu = error_scale(k)
    one = len({s.unit for s in k.outputs}) == 1
    settle = f"{first.scenario.settle_window_s:g}"
    unit = f" [{eu}]" if one else " (per output)"
    lines = [
        f"| case | controller | J_track | J_du | J_theta | worst error {settle} s after a step{unit} | steady-state error{unit} | input at a bound [%] | θ̂ RMSE |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def err(s: Mapping[str, Any], key: str, digits: int) -> str:
        if one:
            return f"{es * s[key]:.{digits}f}"
        outs = s["outputs"]
        return per_output_text(list(outs), [o["unit"] for o in outs.values()], [o[key] for o in outs.values()])
    for case in cases:
        for ctrl in _ctrls(results):
            s = results[(ctrl, case)].summary
            lines.append(
                f"| {case} | {label(ctrl)} | {s['J_track']:.4f} | {s['J_du']:.4f} | {s['J_theta']:.4f} | "
                f"{err(s, 'worst_error_after_settle', 2)} | {err(s, 'steady_state_error', 3)} | "
                f"{100 * float(np.mean(s['saturated_fraction'])):.1f} | {np.mean(s['theta_rmse']):.4f} |"
            )
    return "\n".join(lines) + "\n"


def comparison_table3(results: Mapping[tuple[str, str], RunResult], cases: Sequence[str], paper: bool) -> str:
    """Markdown: median and maximum (after the first sample) step time [ms] per controller and case."""
    head = "| controller | " + " | ".join(f"{c} median | {c} max" for c in cases) + (" | paper max " + " / ".join(cases) if paper else "") + " |"
    lines = [head, "|---|" + "---:|---:|" * len(cases) + ("---:|" if paper else "")]
    for ctrl in _ctrls(results):
        cells = []
        for case in cases:
            s = results[(ctrl, case)].summary
            cells.append(f"{s['t_ctrl_median_us'] / 1e3:.3f} | {s['t_ctrl_max_after_first_us'] / 1e3:.3f}")
        row = f"| {label(ctrl)} | " + " | ".join(cells)
        if paper:
            row += " | " + (" / ".join(f"{PAPER_TABLE3[c][_PAPER_COL[ctrl]]}" for c in cases if c in PAPER_TABLE3) if ctrl in _PAPER_COL else "-")
        lines.append(row + " |")
    return "\n".join(lines) + "\n"


def plot_comparison(results: Sequence[Any], path: str | Path) -> Path:
    """Outputs with references (top row) and inputs (bottom row) of several controllers on one case."""
    k = results[0].kernels
    fig, axes = plt.subplots(2, max(k.ny, k.nu), figsize=(12, 6), sharex=True, squeeze=False)
    t = results[0].data["t"]
    for j in range(k.ny):
        ax = axes[0][j]
        f, unit = display_scale(k.outputs[j].unit, np.concatenate([res.data["y"][:, j] for res in results]), k.outputs[j].display)
        ax.plot(t, f * results[0].data["r"][:, j], "k--", lw=1.0, label="reference")
        for res in results:
            ax.plot(t, f * res.data["y"][:, j], label=label(res.config.controller), **_STYLE.get(res.config.controller, {"lw": 0.9}))
        ax.set_title(f"output {k.outputs[j].name} [{unit}]", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for j in range(k.nu):
        ax = axes[1][j]
        f, unit = display_scale(k.inputs[j].unit, np.concatenate([res.data["u"][:, j] for res in results]), k.inputs[j].display)
        for res in results:
            ax.plot(t, f * res.data["u"][:, j], label=label(res.config.controller), **_STYLE.get(res.config.controller, {"lw": 0.7}))
        ax.set_title(f"input {k.inputs[j].name} [{unit}]", fontsize=9)
        ax.grid(alpha=0.3)
        ax.set_xlabel("time [s]")
    fig.suptitle(f"{results[0].scenario.name}, {results[0].config.case} case: all controllers, same loop (the model-based three nearly coincide)", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    save_figure(fig, path, dpi=100)
    return path


def compare(
    model: str = "tts",
    out: str | Path = "results/compare",
    *,
    steps: int | None = None,
    seed: int = 0,
    kernels: Kernels | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    settings: Mapping[str, Any] | None = None,
) -> dict[tuple[str, str], RunResult]:
    """Run :data:`COMPARED` on every case (with ``settings``, e.g. the estimator preset) and write trajectories, tables and figures into ``out``."""
    k = kernels if kernels is not None else load(model)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sc = scenario_from_manifest(k.manifest)
    cases = list(sc.cases)
    paper = k.model == "tts" and sc.name == "TTS-A"
    refused: dict[str, str] = {}
    results = run_comparison(k, steps=steps, seed=seed, progress=progress, refused=refused, settings=settings)
    index = next(iter(results.values())).summary["index"]
    index_name = "index J (eq. 45)" if index == "eq45" else "scaled index J (docs/metrics.md)"
    for (ctrl, case), res in results.items():
        write_trajectory_csv(res, out / f"{ctrl}_{case}.csv")
        write_summary_json(res.summary, out / f"{ctrl}_{case}.json")
        if ctrl in ("pi", "nmpc"):
            plot_tracking(res, out / f"{ctrl}_{case}_tracking.png")
    for case in cases:
        plot_comparison([results[(c, case)] for c in COMPARED if (c, case) in results], out / f"compare_{case}.png")
    text = [
        f"# Comparison: model `{k.model}`, scenario {sc.name}",
        "",
        "Written by `rkctl compare`; every number was measured in this run. Same loop, same EKF and",
        "estimator, same λ and horizon for the three model-based controllers.",
        "",
        f"## Table 2 with baselines: {index_name}",
        "",
        comparison_table2(results, cases, paper),
        baseline_notes(results, refused),
        "## Parts of J and settling",
        "",
        comparison_parts(results, cases),
        "## Table 3 with baselines: step time [ms] (EKF + estimator + controller)",
        "",
        comparison_table3(results, cases, paper),
        "## Figures",
        "",
        f"Every figure of this folder with its caption: [index.md](index.md) (`rkctl plot {out}` redraws them from the files here).",
        "",
    ]
    write_text(out / "tables.md", "\n".join(text))
    write_index(out, f"Figures: comparison on model `{k.model}`, scenario {sc.name}", "Written by `rkctl compare`.")
    write_summary_json({f"{c}_{cs}": r.summary for (c, cs), r in results.items()}, out / "summary.json")
    return results
