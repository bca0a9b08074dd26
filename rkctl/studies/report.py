"""``make report``: run everything behind docs/reproduction.md and write it from its template.

Every number in the report comes from the runs made here: the template
(``docs/reproduction.template.md``) holds only text and ``{{name}}``
placeholders, :func:`measure` fills a dictionary of formatted values, and
:func:`render` refuses a template that names a value the run did not make.
The figures go next to the report (``docs/figures/``).

Measured: the comparison (four controllers × cases, :mod:`rkctl.studies.compare`),
the K × λ × iterations grid (:func:`rkctl.studies.grid.run_grid`), the per-sample
Gauss-Newton mechanism (:func:`rkctl.studies.grid.gn_mechanism`), ablations of
NARMA-L2, NMPC over longer horizons, and PI variants (τc, raw measurement).
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from rkctl.control.registry import PAPER_CONTROLLERS, label
from rkctl.studies.compare import COMPARED, comparison_parts, comparison_table2, comparison_table3, plot_comparison, run_comparison
from rkctl.model.kernels import Kernels
from rkctl.studies.results import error_scale
from rkctl.atomic import write_text
from rkctl.studies.plots import plot_share, plot_tracking
from rkctl.settings.presets import PAPER
from rkctl.studies.report_families import bound_section, families_section, remedy_section
from rkctl.studies.report_plots import plot_chatter as _plot_chatter, plot_mechanism as _plot_mechanism
from rkctl.studies.reproduce import PAPER_TABLE2, PAPER_TABLE3
from rkctl.runner import RunConfig, RunResult, run_closed_loop
from rkctl.sim.scenario import scenario_from_manifest
from rkctl.studies.grid import GridConfig, gn_mechanism, row_of, run_grid, summarize_mechanism

__all__ = ["ReportConfig", "measure", "render", "generate_report", "TEMPLATE"]

TEMPLATE = Path(__file__).resolve().parents[2] / "docs" / "reproduction.template.md"
_PLACEHOLDER = re.compile(r"\{\{([A-Za-z0-9_.\-]+)\}\}")


@dataclass(frozen=True)
class ReportConfig:
    """What ``make report`` runs (defaults: the full study; tests use a tiny one).

    Attributes
    ----------
    steps : int or None
        Samples per run (None: the scenario's).
    seed : int
        Noise seed.
    grid : GridConfig
        The K × λ × iterations study.
    mechanism_horizons : tuple of int
        Horizons of the per-sample GN analysis (every case).
    nmpc_horizons : tuple of int
        NMPC horizons [samples] for the long-horizon rows (may exceed kmax).
    nmpc_cases : tuple of str
    pi_tau_c_ratios : tuple of float
        PI variants τc/τ; 0 means SIMC's tight rule τc = θ_e.
    ablations : tuple of str
        NARMA-L2 variants run on every case at the default settings.
    """

    steps: int | None = None
    seed: int = 0
    grid: GridConfig = field(default_factory=GridConfig)
    mechanism_horizons: tuple[int, ...] = (1, 5)
    nmpc_horizons: tuple[int, ...] = (1, 5, 10, 20)
    nmpc_cases: tuple[str, ...] = ("nominal", "noise")
    pi_tau_c_ratios: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2)
    ablations: tuple[str, ...] = ("narma-l2-uncorrected", "narma-l2-unclipped", "narma-l2-previous")
    family_seeds: int = 50  #: noise seeds of Table 2 as a distribution (rkctl.studies.families)
    bound_seeds: int = 50  #: noise seeds of the estimation bound (rkctl.studies.bound)


def _f(v: float, nd: int = 4) -> str:
    return f"{v:.{nd}f}"


def _e(v: float) -> str:
    return f"{v:.2g}" if v != 0 else "0"


def _pct(a: float, b: float) -> str:
    """(a − b)/b in per cent, signed."""
    return f"{100 * (a - b) / b:+.2f} %"


def _grid_table(rows: Sequence[Mapping[str, Any]], case: str) -> str:
    lines = [
        "| K | λ factor | iterations | J N | J G | (N − G)/G | J_track N / G | J_du N / G | settle err N / G [mm] | same, excl. preview [mm] | Σ\\|Δu\\|/umax N / G | reversals N / G | step median N / G [µs] |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    by = {(r["controller"], r["K"], r["lam_factor"], r["iterations"]): r for r in rows if r["case"] == case}
    keys = sorted({(K, lf, it) for (_, K, lf, it) in by})
    for K, lf, it in keys:
        n, g = by.get(("narma-l2", K, lf, it)), by.get(("gpc", K, lf, it))
        if n is None or g is None:
            continue
        lines.append(
            f"| {K} | {lf:g} | {it} | {n['J']:.4f} | {g['J']:.4f} | {_pct(n['J'], g['J'])} | {n['J_track']:.4f} / {g['J_track']:.4f} | "
            f"{n['J_du']:.4f} / {g['J_du']:.4f} | {1e3 * n['settle_err']:.2f} / {1e3 * g['settle_err']:.2f} | "
            f"{1e3 * n['settle_err_before_preview']:.2f} / {1e3 * g['settle_err_before_preview']:.2f} | {n['chatter']:.3f} / {g['chatter']:.3f} | "
            f"{n['reversals']} / {g['reversals']} | {n['t_median_us']:.0f} / {g['t_median_us']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def _mechanism_table(mech: Mapping[tuple[str, int], Mapping[str, float]]) -> str:
    lines = [
        "| case | K | start gap median / max | end gap median / max | NARMA-L2 end to optimum max | GPC end to optimum max | (F_N − F*)/F* median / max | (F_G − F*)/F* median / max | F after / before correction (NARMA-L2, median) | u* at a bound [%] |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for (case, K), m in mech.items():
        lines.append(
            f"| {case} | {K} | {_e(m['start_gap_median'])} / {_e(m['start_gap_max'])} | {_e(m['end_gap_median'])} / {_e(m['end_gap_max'])} | "
            f"{_e(m['narma_to_opt_max'])} | {_e(m['gpc_to_opt_max'])} | {_e(m['subopt_narma_median'])} / {_e(m['subopt_narma_max'])} | "
            f"{_e(m['subopt_gpc_median'])} / {_e(m['subopt_gpc_max'])} | {_e(m['start_reduction_median'])} | {100 * m['ustar_clipped_fraction']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def _rows_table(rows: Sequence[Mapping[str, Any]], label: Callable[[Mapping[str, Any]], str]) -> str:
    lines = [
        "| case | variant | J | J_track | J_du | J_theta | settle err [mm] | excl. preview [mm] | Σ\\|Δu\\|/umax | step median [ms] | step max [ms] |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {label(r)} | {r['J']:.4f} | {r['J_track']:.4f} | {r['J_du']:.4f} | {r['J_theta']:.4f} | {1e3 * r['settle_err']:.2f} | "
            f"{1e3 * r['settle_err_before_preview']:.2f} | "
            f"{r['chatter']:.3f} | {r['t_median_us'] / 1e3:.3f} | {r['t_max_us'] / 1e3:.3f} |"
        )
    return "\n".join(lines) + "\n"


def _theta_lag(res: RunResult, max_lag: int = 100) -> tuple[int, float]:
    """Lag [samples] that best aligns θ̂ with θ(t), and the RMSE at that lag (first θ)."""
    th, tt = res.data["theta_hat"][:, 0], res.data["theta_true"][:, 0]
    best = (0, float(np.sqrt(np.mean((th - tt) ** 2))))
    for L in range(1, min(max_lag, len(th) // 2)):
        e = float(np.sqrt(np.mean((th[L:] - tt[:-L]) ** 2)))
        if e < best[1]:
            best = (L, e)
    return best


def _comparison(c: _Context) -> None:
    """Tables 2-3 with the baselines, J differences, timing, task share, θ̂ tracking."""
    k, cfg, cases, fig_dir, v, say, paper, first, es = (
        c.k, c.cfg, c.cases, c.fig_dir, c.v, c.say, c.paper, c.first, c.scale)
    say("comparison")
    comp = c.comp = run_comparison(k, controllers=COMPARED, cases=cases, steps=cfg.steps, seed=cfg.seed, settings=PAPER)
    v["table2"] = comparison_table2(comp, cases, paper)
    v["parts"] = comparison_parts(comp, cases)
    v["table3"] = comparison_table3(comp, cases, paper)
    for (ctrl, case), res in comp.items():
        s = res.summary
        key = f"{ctrl}.{case}"
        v[f"J.{key}"] = _f(s["J"])
        v[f"settle.{key}"] = f"{es * s['worst_error_after_settle']:.2f}"
        v[f"tmed.{key}"] = f"{s['t_ctrl_median_us'] / 1e3:.3f}"
        v[f"tmax.{key}"] = f"{s['t_ctrl_max_after_first_us'] / 1e3:.3f}"
        v[f"Jtrack.{key}"] = _f(s["J_track"])
    for case in cases:
        n, g = comp[("narma-l2", case)].summary["J"], comp[("gpc", case)].summary["J"]
        v[f"NvsG.{case}"] = f"{100 * (g - n) / g:+.2f} %"
        if paper and case in PAPER_TABLE2:
            pn, pg = PAPER_TABLE2[case]
            v[f"paperNvsG.{case}"] = f"{100 * (pg - pn) / pg:+.2f} %"
        plot_comparison([comp[(c, case)] for c in COMPARED], fig_dir / f"compare_{case}.png")
    nv = [abs(comp[("gpc", c)].summary["J"] - comp[("narma-l2", c)].summary["J"]) / comp[("gpc", c)].summary["J"] for c in cases]
    v["NvsG_maxabs"] = f"{100 * max(nv):.2f} %"
    between = sum(min(comp[("narma-l2", c)].summary["J"], comp[("gpc", c)].summary["J"]) <= comp[("nmpc", c)].summary["J"]
                  <= max(comp[("narma-l2", c)].summary["J"], comp[("gpc", c)].summary["J"]) for c in cases)
    v["nmpc_between"] = f"lies between the two in {between} of {len(cases)} cases"
    gapn = [abs(comp[("nmpc", c)].summary["J"] - comp[(x, c)].summary["J"]) / comp[(x, c)].summary["J"] for c in cases for x in PAPER_CONTROLLERS]
    v["nmpc_gap_max"] = f"{100 * max(gapn):.2f} %"
    best_pi = [c for c in cases if comp[("pi", c)].summary["J"] == min(comp[(x, c)].summary["J"] for x in COMPARED)]
    v["pi_best_cases"] = ", ".join(best_pi) if best_pi else "no"
    if paper:
        v["paper_ratio"] = f"{PAPER_TABLE2[first_case(cases)][0] / comp[('narma-l2', first_case(cases))].summary['J']:.0f}"
    for case in cases:
        v[f"compare_fig.{case}"] = f"figures/compare_{case}.png"
    worst_ms = 0.0
    for ctrl in PAPER_CONTROLLERS:
        v[f"tmax_all_ms.{ctrl}"] = f"{max(comp[(ctrl, c)].summary['t_ctrl_max_after_first_us'] for c in cases) / 1e3:.3f}"
        v[f"tp99_all_ms.{ctrl}"] = f"{max(comp[(ctrl, c)].summary['t_ctrl_p99_us'] for c in cases) / 1e3:.3f}"
        worst_ms = max(worst_ms, max(comp[(ctrl, c)].data["t_ctrl_us"].max() for c in cases) / 1e3)
        v[f"tfirst_ms.{ctrl}"] = f"{max(comp[(ctrl, c)].data['t_ctrl_us'][0] for c in cases) / 1e3:.3f}"
    v["t5_verdict"] = "holds for every sample" if worst_ms < 5.0 else f"holds for 99 % of the samples but not for the single worst one ({worst_ms:.2f} ms)"
    v["tmed_ms.nmpc"] = f"{max(comp[('nmpc', c)].summary['t_ctrl_median_us'] for c in cases) / 1e3:.2f}"
    v["nmpc_ratio"] = f"{comp[('nmpc', first_case(cases))].summary['t_ctrl_median_us'] / comp[('narma-l2', first_case(cases))].summary['t_ctrl_median_us']:.0f}"
    v["tmax_ms.nmpc"] = f"{max(comp[('nmpc', c)].summary['t_ctrl_max_after_first_us'] for c in cases) / 1e3:.2f}"
    if paper:
        v["paper_tmax_ms"] = f"{max(max(p) for p in PAPER_TABLE3.values())}"
    nres = comp[("narma-l2", first)]
    plot_share(nres, fig_dir / f"share_narma-l2_{first}.png")
    v["share_fig"] = f"figures/share_narma-l2_{first}.png"
    share = nres.summary["share"]
    v["share.narma-l2"] = " / ".join(f"{x:.1f} %" for x in share)
    v["share.gpc"] = " / ".join(f"{x:.1f} %" for x in comp[("gpc", first)].summary["share"])
    pcase = "param" if "param" in cases else first
    pres = comp[("narma-l2", pcase)]
    plot_tracking(pres, fig_dir / f"tracking_narma-l2_{pcase}.png")
    plot_tracking(comp[("pi", first)], fig_dir / f"tracking_pi_{first}.png")
    plot_tracking(comp[("nmpc", first)], fig_dir / f"tracking_nmpc_{first}.png")
    v["theta_fig"] = f"figures/tracking_narma-l2_{pcase}.png"
    v["pi_fig"], v["nmpc_fig"] = f"figures/tracking_pi_{first}.png", f"figures/tracking_nmpc_{first}.png"
    lag, lag_rmse = _theta_lag(pres)
    v["theta_case"] = pcase
    v["theta_rmse"] = _f(float(np.mean(pres.summary["theta_rmse"])))
    v["theta_lag"], v["theta_lag_rmse"] = str(lag), _f(lag_rmse)
    th = pres.data["theta_hat"][:, 0]
    v["theta_min"], v["theta_max"] = f"{th.min():.3f}", f"{th.max():.3f}"
    tt = pres.data["theta_true"][:, 0]
    v["theta_true_min"], v["theta_true_max"] = f"{tt.min():.3f}", f"{tt.max():.3f}"


def _grid(c: _Context) -> None:
    """The K × λ × iterations grid: NARMA-L2 vs GPC gaps, chatter and settling along K and λ."""
    k, cfg, cases, fig_dir, v, say, es = c.k, c.cfg, c.cases, c.fig_dir, c.v, c.say, c.scale
    say("grid")
    grid = run_grid(k, replace(cfg.grid, cases=tuple(cases), steps=cfg.steps, seed=cfg.seed, extra_settings={**PAPER, **cfg.grid.extra_settings}),
                    progress=say)
    v["grid_runs"] = str(len(grid))
    v["grid_K"] = ", ".join(str(x) for x in cfg.grid.horizons)
    v["grid_lam"] = ", ".join(f"{x:g}" for x in cfg.grid.lam_factors)
    v["grid_it"] = ", ".join(str(x) for x in cfg.grid.iterations)
    v["grid_tables"] = "\n".join(f"### {case}\n\n{_grid_table(grid, case)}" for case in cases)
    _plot_chatter(grid, fig_dir / "study_chatter.png")
    v["chatter_fig"] = "figures/study_chatter.png"
    by = {(r["controller"], r["case"], r["K"], r["lam_factor"], r["iterations"]): r for r in grid}
    gaps = []
    for (ctrl, case, K, lf, it), r in by.items():
        if ctrl == "narma-l2" and ("gpc", case, K, lf, it) in by:
            g = by[("gpc", case, K, lf, it)]
            gaps.append((100 * (g["J"] - r["J"]) / g["J"], case, K, lf, it))
    best = max(gaps, key=lambda x: x[0])
    worst = min(gaps, key=lambda x: x[0])
    v["grid_gap_max"] = f"{best[0]:+.2f} % ({best[1]}, K = {best[2]}, λ×{best[3]:g}, {best[4]} iteration{'s' if best[4] > 1 else ''})"
    v["grid_gap_min"] = f"{worst[0]:+.2f} % ({worst[1]}, K = {worst[2]}, λ×{worst[3]:g}, {worst[4]} iteration{'s' if worst[4] > 1 else ''})"
    v["grid_gap_absmax"] = f"{max(abs(x[0]) for x in gaps):.2f} %"
    it_max = max(cfg.grid.iterations)
    multi = [abs(x[0]) for x in gaps if x[4] == it_max]
    v["grid_gap_multi_it"] = f"{max(multi):.3f} %" if multi else "-"
    v["grid_it_max"] = str(it_max)
    Ks = sorted(cfg.grid.horizons)
    verdict = []
    for ctrl in ("gpc", "narma-l2"):
        falls, total = 0, 0
        for case in cases:
            for lf in cfg.grid.lam_factors:
                seq = [by[(ctrl, case, K, lf, 1)]["chatter"] for K in Ks if (ctrl, case, K, lf, 1) in by]
                if len(seq) >= 2:
                    total += 1
                    falls += int(seq[-1] < seq[0])
        verdict.append((ctrl, falls, total))
        v[f"chatter_falls.{ctrl}"] = f"{falls} of {total}"
    lf1 = 1.0 if 1.0 in cfg.grid.lam_factors else cfg.grid.lam_factors[0]
    for ctrl in ("gpc", "narma-l2"):
        for case in cases:
            seq = [by[(ctrl, case, K, lf1, 1)] for K in Ks if (ctrl, case, K, lf1, 1) in by]
            v[f"chatter_seq.{ctrl}.{case}"] = " → ".join(f"{r['chatter']:.2f}" for r in seq)
            v[f"rev_seq.{ctrl}.{case}"] = " → ".join(str(r["reversals"]) for r in seq)
            v[f"J_seq.{ctrl}.{case}"] = " → ".join(f"{r['J']:.3f}" for r in seq)
            v[f"settle_seq.{ctrl}.{case}"] = " → ".join(f"{es * r['settle_err']:.1f}" for r in seq)
            v[f"settlepre_seq.{ctrl}.{case}"] = " → ".join(f"{es * r['settle_err_before_preview']:.1f}" for r in seq)
            lam_seq = [by[(ctrl, case, Ks[0], lf, 1)] for lf in sorted(cfg.grid.lam_factors) if (ctrl, case, Ks[0], lf, 1) in by]
            v[f"J_lam_seq.{ctrl}.{case}"] = " → ".join(f"{r['J']:.3f}" for r in lam_seq)
    v["grid_K_seq"] = " → ".join(str(K) for K in Ks)
    v["lam_ref"] = f"{lf1:g}"


def _mechanism(c: _Context) -> None:
    """Where the Gauss-Newton correction starts and ends, per sample (NARMA-L2 vs GPC)."""
    k, cfg, cases, comp, fig_dir, v, say, first = c.k, c.cfg, c.cases, c.comp, c.fig_dir, c.v, c.say, c.first
    say("mechanism")
    mech: dict[tuple[str, int], dict[str, float]] = {}
    for case in cases:
        for K in cfg.mechanism_horizons:
            res = comp[("narma-l2", case)] if K == 1 else run_closed_loop(
                RunConfig(model=k.model, controller="narma-l2", case=case, steps=cfg.steps, seed=cfg.seed, settings={**PAPER, "horizon": K}), kernels=k)
            m = gn_mechanism(res)
            mech[(case, K)] = summarize_mechanism(m)
            if case == first and K == cfg.mechanism_horizons[0]:
                _plot_mechanism(m, res, fig_dir / f"mechanism_{case}_K{K}.png")
                v["mech_fig"] = f"figures/mechanism_{case}_K{K}.png"
    v["mechanism_table"] = _mechanism_table(mech)
    v["mech_case"], v["mech_K"] = first, str(cfg.mechanism_horizons[0])
    m0 = mech[(first, cfg.mechanism_horizons[0])]
    for key in ("start_gap_median", "start_gap_max", "end_gap_median", "end_gap_max", "subopt_narma_max", "subopt_gpc_max", "subopt_narma_median", "subopt_gpc_median", "start_reduction_median"):
        v[f"m0.{key}"] = _e(m0[key])
    v["mech_end_gap_max_all"] = _e(max(m["end_gap_max"] for (c, K), m in mech.items() if K == cfg.mechanism_horizons[0]))
    v["mech_subopt_max_all_K1"] = _e(max(max(m["subopt_narma_max"], m["subopt_gpc_max"]) for (c, K), m in mech.items() if K == cfg.mechanism_horizons[0]))
    Kl = cfg.mechanism_horizons[-1]
    v["mech_Klong"] = str(Kl)
    v["mech_subopt_narma_max_Klong"] = _e(max(m["subopt_narma_max"] for (c, K), m in mech.items() if K == Kl))
    v["mech_subopt_gpc_max_Klong"] = _e(max(m["subopt_gpc_max"] for (c, K), m in mech.items() if K == Kl))


def _ablations(c: _Context) -> None:
    """RK-NARMA-L2 without its correction, from the unclipped u*, expanded about u[n−1]."""
    k, cfg, cases, comp, v, say = c.k, c.cfg, c.cases, c.comp, c.v, c.say
    say("ablations")
    abl_rows = []
    for case in cases:
        abl_rows.append({**row_of(comp[("narma-l2", case)]), "variant": "RK-NARMA-L2 (as specified)"})
        for a in cfg.ablations:
            ctrl, tuning = (a, {}) if a != "narma-l2-previous" else ("narma-l2", {"expand_about": "previous"})
            res = run_closed_loop(RunConfig(model=k.model, controller=ctrl, case=case, steps=cfg.steps, seed=cfg.seed, settings={**PAPER, **tuning}), kernels=k)
            abl_rows.append({**row_of(res), "variant": {"narma-l2-uncorrected": "no correction term: u = clip(u*)",
                                                       "narma-l2-unclipped": "correction from the unclipped u*",
                                                       "narma-l2-previous": "u* expanded about u[n−1]"}.get(a, a)})
            key = f"abl.{a}.{case}"
            v[f"{key}.J"] = _f(res.summary["J"])
            v[f"{key}.vsG"] = _pct(res.summary["J"], comp[("gpc", case)].summary["J"])
        abl_rows.append({**row_of(comp[("gpc", case)]), "variant": "RK-GPC (as specified)"})
    v["ablation_table"] = _rows_table(abl_rows, lambda r: r["variant"])


def _nmpc_horizons(c: _Context) -> None:
    """NMPC over its horizons."""
    k, cfg, cases, comp, v, say = c.k, c.cfg, c.cases, c.comp, c.v, c.say
    say("nmpc horizons")
    nm_rows = []
    for case in [c for c in cfg.nmpc_cases if c in cases]:
        for K in cfg.nmpc_horizons:
            res = comp[("nmpc", case)] if K == 1 else run_closed_loop(
                RunConfig(model=k.model, controller="nmpc", case=case, steps=cfg.steps, seed=cfg.seed, settings={**PAPER, "horizon": K}), kernels=k)
            nm_rows.append({**row_of(res), "variant": f"NMPC K = {K}"})
            v[f"nmpcK.{case}.{K}.J"] = _f(res.summary["J"])
            v[f"nmpcK.{case}.{K}.tmed"] = f"{res.summary['t_ctrl_median_us'] / 1e3:.2f}"
    v["nmpc_table"] = _rows_table(nm_rows, lambda r: r["variant"])


def _pi_variants(c: _Context) -> None:
    """The SIMC PI baseline's tuning and variants; the EKF's output error."""
    k, cfg, cases, comp, v, say, sc, tun, es = c.k, c.cfg, c.cases, c.comp, c.v, c.say, c.sc, c.tun, c.scale
    say("pi variants")
    from rkctl.baselines.pi import simc_tuning

    tun0 = simc_tuning(k, sc.x0, sc.u_init, list(tun.get("theta0", [])))
    v["pi_tuning"] = "\n".join(
        ["| loop | gain k | τ [s] | θ [s] | τc [s] | Kc | τI [s] | Tt [s] |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
        + [f"| {k.outputs[i].name} ← {k.inputs[i].name} | {m.gain:.4g} | {m.tau:.1f} | {m.delay:.2f} | {tun0.tau_c[i]:.1f} | {tun0.Kc[i]:.4g} | {tun0.tau_i[i]:.1f} | {tun0.tau_t[i]:.1f} |"
           for i, m in enumerate(tun0.models)]
    ) + "\n"
    v["pi_rga11"] = f"{tun0.rga[0, 0]:.2f}"
    pi_rows = []
    for ratio in cfg.pi_tau_c_ratios:
        tcs = [(m.delay + 0.5 * k.Ts) if ratio == 0 else ratio * m.tau for m in tun0.models]
        label = "SIMC tight: τc = θ + Ts/2" if ratio == 0 else f"τc = τ/{1 / ratio:g}" + (" (default)" if abs(ratio - 0.1) < 1e-12 else "")
        for case in cases:
            res = run_closed_loop(RunConfig(model=k.model, controller="pi", case=case, steps=cfg.steps, seed=cfg.seed, settings={**PAPER, "pi_tau_c": tcs}), kernels=k)
            pi_rows.append({**row_of(res), "variant": f"{label} ({', '.join(f'{t:.1f}' for t in tcs)} s)"})
            v[f"pi.{ratio:g}.{case}.J"] = _f(res.summary["J"])
            v[f"pi.{ratio:g}.{case}.settle"] = f"{es * res.summary['worst_error_after_settle']:.2f}"
    if "noise" in cases:
        res = run_closed_loop(RunConfig(model=k.model, controller="pi", case="noise", steps=cfg.steps, seed=cfg.seed, settings={**PAPER, "R": [1e-12] * k.nm}), kernels=k)
        pi_rows.append({**row_of(res), "variant": "default τc, raw measurement (EKF R = 1e-12 m², x̂ ≈ y)"})
        v["pi_raw.noise.J"], v["pi_raw.noise.J_track"], v["pi_raw.noise.J_du"] = _f(res.summary["J"]), _f(res.summary["J_track"]), _f(res.summary["J_du"])
        v["pi_raw.noise.settle"] = f"{es * res.summary['worst_error_after_settle']:.2f}"
        d = comp[("pi", "noise")].summary
        v["pi_ekf.noise.J_track"], v["pi_ekf.noise.J_du"] = _f(d["J_track"]), _f(d["J_du"])
    v["pi_table"] = _rows_table(pi_rows, lambda r: r["variant"])
    # how far the EKF's output estimate is from the true output, in the cases without noise
    from rkctl.baselines.symbolic import symbolic_model

    g = symbolic_model(k, check=False).output
    est_err = []
    for case in cases:
        d = comp[("pi", case)].data
        yhat = np.array([np.asarray(g(d["x_hat"][n], d["u"][n - 1])).ravel() for n in range(2, len(d["t"]))])
        est_err.append((case, float(np.max(np.abs(yhat - d["y"][2:])))))
    v["ekf_vs_true_mm"] = ", ".join(f"{c} {es * e:.2f} mm" for c, e in est_err)


@dataclass
class _Context:
    """What the report's sections share: the model, the settings, the comparison runs, the values filled in."""

    k: Kernels
    cfg: ReportConfig
    cases: list[str]
    fig_dir: Path
    say: Callable[[str], None]
    sc: Any
    tun: Any
    paper: bool
    first: str
    scale: float
    v: dict[str, str] = field(default_factory=dict)
    comp: dict[tuple[str, str], RunResult] = field(default_factory=dict)


def measure(kernels: Kernels, cfg: ReportConfig, fig_dir: str | Path, progress: Callable[[str], None] | None = None) -> dict[str, str]:
    """Run everything and return the template's values (formatted strings); figures into ``fig_dir``.

    Parameters
    ----------
    kernels : Kernels
        The model's kernels.
    cfg : ReportConfig
        What to run.
    fig_dir : path
        Folder for the figures.
    progress : callable, optional
        ``progress(message)`` at the start of each section.

    Errors and settling figures are printed in the outputs' unit scaled by
    :func:`rkctl.studies.results.error_scale` (mm for levels in m).
    """
    t_start = time.perf_counter()
    fig_dir = Path(fig_dir)
    fig_dir.mkdir(parents=True, exist_ok=True)
    sc = scenario_from_manifest(kernels.manifest)
    cases = [c for c in sc.cases if c in cfg.grid.cases] or list(sc.cases)
    c = _Context(kernels, cfg, cases, fig_dir, progress or (lambda s: None), sc, kernels.manifest.settings,
                 kernels.model == "tts" and sc.name == "TTS-A", cases[0], error_scale(kernels)[0])
    v = c.v
    v["model"], v["scenario"], v["steps"] = kernels.model, sc.name, str(cfg.steps or sc.steps)
    v["cases"] = ", ".join(cases)
    v["lam_default"] = _e(float(np.mean(c.tun.get("lam", [float("nan")]))))
    v["casadi_version"] = kernels.manifest.casadi_version
    for section in (_comparison, families_section, bound_section, remedy_section, _grid, _mechanism, _ablations, _nmpc_horizons, _pi_variants):
        section(c)
    v["elapsed_s"] = f"{time.perf_counter() - t_start:.0f}"
    return v


def first_case(cases: Sequence[str]) -> str:
    """The nominal case if there is one, else the first."""
    return "nominal" if "nominal" in cases else cases[0]


def render(template: str, values: Mapping[str, str]) -> str:
    """Fill ``{{name}}`` placeholders; a name without a value raises ``ValueError``."""
    missing = sorted({m.group(1) for m in _PLACEHOLDER.finditer(template)} - set(values))
    if missing:
        raise ValueError(f"template: no measured value for {', '.join(missing)}")
    return _PLACEHOLDER.sub(lambda m: values[m.group(1)], template)


def generate_report(
    kernels: Kernels,
    out: str | Path = "docs/reproduction.md",
    *,
    cfg: ReportConfig | None = None,
    template: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, str]:
    """Measure, render the template and write ``out`` (figures into ``<out dir>/figures``); returns the values."""
    out = Path(out)
    text = Path(template or TEMPLATE).read_text()
    values = measure(kernels, cfg or ReportConfig(), out.parent / "figures", progress)
    write_text(out, render(text, values))
    return values
