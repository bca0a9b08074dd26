"""``rkctl reproduce``: all cases for both controllers, Tables 2-3 and Figures 4-14."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

from rkctl.atomic import write_text
from rkctl.control.registry import PAPER_CONTROLLERS
from rkctl.model.kernels import Kernels
from rkctl.model.store import load
from rkctl.settings.presets import PAPER
from rkctl.studies.figure_index import write_index
from rkctl.studies.plots import plot_share, plot_times, plot_tracking
from rkctl.studies.results import write_summary_json, write_trajectory_csv
from rkctl.runner import RunConfig, RunResult, run_closed_loop
from rkctl.sim.scenario import scenario_from_manifest

__all__ = ["reproduce", "table2", "table3", "figure_names", "times_name", "PAPER_TABLE2", "PAPER_TABLE3"]

#: The paper's Table 2 (index J, eq. 45) on its own, unpublished scenario.
PAPER_TABLE2 = {"nominal": (216.9048, 220.1724), "noise": (216.8309, 244.0223), "param": (609.0902, 627.7495)}
#: The paper's Table 3 (maximum computation time [ms]).
PAPER_TABLE3 = {"nominal": (2.7561, 5.7146), "noise": (2.5959, 5.7053), "param": (3.9749, 5.8008)}

#: Paper figure numbers for the three cases: (tracking, share) for NARMA-L2, tracking for GPC.
_FIGS = {"nominal": (4, 5, 11), "noise": (6, 7, 12), "param": (8, 9, 13)}


def table2(results: dict[tuple[str, str], RunResult], cases: Sequence[str], paper: bool) -> str:
    """Markdown Table 2: J and its parts per case and controller."""
    lines = [
        "| case | RK-NARMA-L2 J | RK-GPC J | NARMA-L2 better by | J_track N / G | J_du N / G | J_theta N / G |" + (" paper N / G | paper: better by |" if paper else ""),
        "|---|---:|---:|---:|---:|---:|---:|" + ("---:|---:|" if paper else ""),
    ]
    for case in cases:
        n, g = results[("narma-l2", case)].summary, results[("gpc", case)].summary
        row = (
            f"| {case} | {n['J']:.4f} | {g['J']:.4f} | {100 * (g['J'] - n['J']) / g['J']:+.2f} % | "
            f"{n['J_track']:.4f} / {g['J_track']:.4f} | {n['J_du']:.4f} / {g['J_du']:.4f} | {n['J_theta']:.4f} / {g['J_theta']:.4f} |"
        )
        if paper and case in PAPER_TABLE2:
            pn, pg = PAPER_TABLE2[case]
            row += f" {pn} / {pg} | {100 * (pg - pn) / pg:+.2f} % |"
        elif paper:
            row += " - | - |"
        lines.append(row)
    return "\n".join(lines) + "\n"


def table3(results: dict[tuple[str, str], RunResult], cases: Sequence[str], paper: bool) -> str:
    """Markdown Table 3: controller step time per case (median, p99, max) [µs]."""
    lines = [
        "| case | NARMA-L2 median | NARMA-L2 p99 | NARMA-L2 max | GPC median | GPC p99 | GPC max |" + (" paper max N / G [ms] |" if paper else ""),
        "|---|---:|---:|---:|---:|---:|---:|" + ("---:|" if paper else ""),
    ]
    for case in cases:
        n, g = results[("narma-l2", case)].summary, results[("gpc", case)].summary
        row = (
            f"| {case} | {n['t_ctrl_median_us']:.1f} | {n['t_ctrl_p99_us']:.1f} | {n['t_ctrl_max_us']:.1f} | "
            f"{g['t_ctrl_median_us']:.1f} | {g['t_ctrl_p99_us']:.1f} | {g['t_ctrl_max_us']:.1f} |"
        )
        if paper and case in PAPER_TABLE3:
            row += f" {PAPER_TABLE3[case][0]} / {PAPER_TABLE3[case][1]} |"
        elif paper:
            row += " - |"
        lines.append(row)
    return "\n".join(lines) + "\n"


def figure_names(controller: str, case: str, paper: bool) -> tuple[str, str]:
    """File names of a run's tracking and share figures: the paper's numbering on its benchmark, else by controller and case.

    Parameters
    ----------
    controller, case : str
        The run's.
    paper : bool
        Whether the run's scenario is the paper's benchmark (``"paper": True``).
    """
    if paper and case in _FIGS:
        ft, fs, fg = _FIGS[case]
        if controller == "narma-l2":
            return f"fig{ft:02d}_narma-l2_{case}.png", f"fig{fs:02d}_narma-l2_{case}_share.png"
        if controller == "gpc":
            return f"fig{fg:02d}_gpc_{case}.png", f"gpc_{case}_share.png"
    return f"{controller}_{case}_tracking.png", f"{controller}_{case}_share.png"


def times_name(controller: str, paper: bool) -> str:
    """File name of a controller's step-time figure (Fig. 10/14 on the paper's benchmark).

    Parameters
    ----------
    controller : str
        The controller.
    paper : bool
        Whether the scenario is the paper's benchmark.
    """
    return {"narma-l2": "fig10_narma-l2_times.png", "gpc": "fig14_gpc_times.png"}.get(controller, f"{controller}_times.png") if paper \
        else f"{controller}_times.png"


def _family_section(k: Kernels, results: dict[tuple[str, str], RunResult], cases: list[str], paper: bool, steps: int | None,
                    seeds: int, settings: dict[str, Any] | None, out: Path) -> list[str]:
    """Table 2 over ``seeds`` noise seeds (lines of tables.md; ``family.json``); nothing when ``seeds`` is 0."""
    if seeds <= 0 or any(r.summary["worst_error_after_settle"] is None for r in results.values()):
        return []  # none asked for, or outputs in different units (no one worst error)
    from rkctl.studies.families import family_note, family_stats, family_table, run_family
    from rkctl.studies.results import error_scale

    sc = scenario_from_manifest(k.manifest)
    noisy = [c for c in cases if any(v > 0 for v in sc.case(c).noise_std.values())]  # where seeds differ: kept for the bands
    try:
        got = {}
        for group, keep in ((noisy, True), ([c for c in cases if c not in noisy], False)):
            if group:
                got.update(run_family(k, range(seeds), group, PAPER_CONTROLLERS, steps=steps, settings=settings, threads=2,
                                      trajectories=keep))
    except ValueError as exc:  # a run the C loop cannot make (rkctl.batch says which): the seed-0 tables stand alone
        return [f"## Table 2 over {seeds} noise seeds", "", f"Not run: {exc}", ""]
    fam = {(c, cs): got[(c, cs)] for c in PAPER_CONTROLLERS for cs in cases}  # run_family's order
    scale, unit = error_scale(k)
    seed0 = {key: r.summary for key, r in results.items()}
    write_summary_json({f"{c}_{cs}": family_stats(v) for (c, cs), v in fam.items()}, out / "family.json")
    bands = _family_bands(k, sc, {key: v for key, v in fam.items() if key[1] in noisy}, seeds, out, scale)
    return [f"## Table 2 over {seeds} noise seeds", "", family_note(fam, cases, PAPER_CONTROLLERS),
            family_table(fam, seed0, cases, PAPER_CONTROLLERS, paper=PAPER_TABLE2 if paper else None, scale=scale, unit=unit),
            "Table 3 (step times) is a property of the machine, not of the seed: it is not repeated over seeds.", "",
            *bands]


def _family_bands(k: Kernels, sc: Any, fam: dict[tuple[str, str], list[Any]], seeds: int, out: Path, scale: float) -> list[str]:
    """``<controller>_<case>_bands.png`` for each family of a case with sensor noise (runs with their trajectories):
    J, θ̂, x − x̂ as bands; lines of tables.md."""
    from rkctl.studies.bands import plot_family_bands

    if not fam:
        return []
    names = []
    for (ctrl, case), runs in fam.items():
        plot_family_bands(k, sc, runs, out / f"{ctrl}_{case}_bands.png", scale)
        names.append(f"[{ctrl}_{case}_bands.png]({ctrl}_{case}_bands.png)")
    return [f"The spread over the {seeds} seeds of the cases with sensor noise (J up to each time, θ̂, max |x − x̂|: median and "
            f"10-90 % band): {', '.join(names)}.", ""]


def reproduce(
    model: str = "tts",
    out: str | Path = "results",
    *,
    steps: int | None = None,
    seed: int = 0,
    family_seeds: int = 50,
    settings: dict[str, Any] | None = None,
    kernels: Kernels | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> dict[tuple[str, str], RunResult]:
    """Run every case of the plant's default scenario for both controllers and write everything.

    Writes into ``out``: ``<controller>_<case>.csv`` and ``.json`` per run,
    ``summary.json`` (all runs), ``tables.md`` (Tables 2 and 3), ``index.md``
    (every figure with its caption, linked from ``tables.md``), and PNG
    figures: ``fig04``-``fig14`` in the paper's numbering, with the paper's
    numbers beside ours, when the plant declares its scenario as the paper's
    benchmark (``"paper": True``, as TTS-A does); else ``<controller>_<case>_{tracking,share}.png``
    and ``<controller>_times.png``. The paper's estimator unless ``settings`` names another.

    With ``family_seeds`` > 0, every case and controller also runs over the
    noise seeds 0 .. family_seeds − 1 in the C loop
    (:mod:`rkctl.studies.families`): ``tables.md`` gains Table 2 as a
    distribution (median [IQR], 90th percentile, share above 5 mm), ``family.json``
    its numbers and ``<controller>_<case>_bands.png`` the noisy cases' spread.
    """
    k = kernels if kernels is not None else load(model)
    settings = {**PAPER, **(settings or {})}  # the reproduction: the paper's estimator unless the caller names another
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sc = scenario_from_manifest(k.manifest)
    cases = list(sc.cases)
    paper = bool(k.manifest.scenarios[sc.name].get("paper", False))
    results: dict[tuple[str, str], RunResult] = {}
    for ctrl in PAPER_CONTROLLERS:
        for case in cases:
            cfg = RunConfig(model=model, controller=ctrl, case=case, steps=steps, seed=seed, settings=settings or {})
            cb = (lambda n, N, c=ctrl, cs=case: progress(f"{c} {cs}", n, N)) if progress else None
            res = run_closed_loop(cfg, kernels=k, progress=cb)
            results[(ctrl, case)] = res
            stem = f"{ctrl}_{case}"
            write_trajectory_csv(res, out / f"{stem}.csv")
            write_summary_json(res.summary, out / f"{stem}.json")
    # figures
    for ctrl in PAPER_CONTROLLERS:
        for case in cases:
            res = results[(ctrl, case)]
            tracking, share = figure_names(ctrl, case, paper)
            plot_tracking(res, out / tracking)
            plot_share(res, out / share)
        plot_times([results[(ctrl, c)] for c in cases], out / times_name(ctrl, paper))
    # tables
    text = [
        f"# Reproduction: model `{k.model}`, scenario {sc.name}",
        "",
        "Written by `rkctl reproduce`; every number below was measured in this run.",
        "",
        "## Table 2: performance index J (eq. 45)",
        "",
        "N = RK-NARMA-L2, G = RK-GPC. \"Better by\" is (J_GPC - J_NARMA) / J_GPC."
        + (" The paper's numbers are on its own, unpublished scenario; only the relative difference is comparable." if paper else ""),
        "",
        table2(results, cases, paper),
        "## Table 3: computation time of one controller step [µs]",
        "",
        "Wall time of EKF + estimator + controller per sample (Python runtime on compiled kernels)."
        + (" The paper reports milliseconds." if paper else ""),
        "",
        table3(results, cases, paper),
        *_family_section(k, results, cases, paper, steps, family_seeds, settings, out),
        "## Figures",
        "",
        f"Every figure of this folder with its caption: [index.md](index.md) (`rkctl plot {out}` redraws them from the files here).",
        "",
    ]
    write_text(out / "tables.md", "\n".join(text))
    write_index(out, f"Figures: model `{k.model}`, scenario {sc.name}", "Written by `rkctl reproduce`.")
    write_summary_json({f"{c}_{cs}": r.summary for (c, cs), r in results.items()}, out / "summary.json")
    return results
