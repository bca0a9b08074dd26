"""The report's sections on families of seeds: Table 2 as a distribution, and the estimation bound of the noise case.

Each section reads the report's shared context (the model, the configuration,
the seed-0 comparison runs) and fills the template's values; the studies
themselves are :mod:`rkctl.studies.families` and :mod:`rkctl.studies.bound`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from rkctl.control.registry import PAPER_CONTROLLERS
from rkctl.studies.bound import bound_table, estimation_bound, nis_table
from rkctl.settings.presets import PAPER
from rkctl.studies.families import family_note, family_stats, family_table, run_family, spread
from rkctl.studies.bands import plot_bands
from rkctl.studies.remedy import SIGMA_THETA, remedy_study, remedy_table, resolved
from rkctl.studies.reproduce import PAPER_TABLE2

__all__ = ["families_section", "bound_section", "remedy_section", "plot_bound_bands"]


def families_section(c: Any) -> None:
    """Table 2 over ``cfg.family_seeds`` noise seeds, per case and controller (seed 0 from the comparison)."""
    n = c.cfg.family_seeds
    c.say("families")
    fam = run_family(c.k, range(n), c.cases, PAPER_CONTROLLERS, steps=c.cfg.steps, settings=PAPER, threads=2)
    seed0 = {key: c.comp[key].summary for key in fam}
    c.v["family_seeds"] = str(n)
    c.v["family_note"] = family_note(fam, c.cases, PAPER_CONTROLLERS)
    c.v["family_table"] = family_table(fam, seed0, c.cases, PAPER_CONTROLLERS, paper=PAPER_TABLE2 if c.paper else None,
                                       scale=c.scale, unit="mm" if c.scale == 1e3 else "output units")
    for (ctrl, case), runs in fam.items():
        st = family_stats(runs)
        c.v[f"fam.{ctrl}.{case}.worst_median"] = f"{c.scale * st['worst']['median']:.1f}"
        c.v[f"fam.{ctrl}.{case}.worst_p90"] = f"{c.scale * st['worst']['p90']:.1f}"
        c.v[f"fam.{ctrl}.{case}.share"] = f"{100 * st['share_above']:.0f} %"
        c.v[f"fam.{ctrl}.{case}.J_median"] = f"{st['J']['median']:.3f}"


def bound_section(c: Any) -> None:
    """The RK-EKF beside a smoother, a consistent filter and the PCRB over ``cfg.bound_seeds`` seeds of the noise case."""
    case = "noise" if "noise" in c.cases else c.cases[0]
    c.say("estimation bound")
    b = estimation_bound(c.k, range(c.cfg.bound_seeds), case=case, steps=c.cfg.steps, threads=2)
    v, f = c.v, c.scale
    v["bound_case"], v["bound_seeds"], v["bound_floor"] = case, str(c.cfg.bound_seeds), f"{f * b['floor_std']:g}"
    v["bound_table"] = bound_table(b, scale=f)
    v["nis_table"] = nis_table(b, [s.name for s in c.k.measurements])
    for key in ("ekf", "ekf_rts", "consistent", "consistent_rts", "pcrb"):
        v[f"bound.{key}.rms"] = f"{f * spread([r[key][0] for r in b['rows']])['median']:.2f}"
        v[f"bound.{key}.worst"] = f"{f * spread([r[key][1] for r in b['rows']])['median']:.2f}"
    v["bound.replay_gap"] = f"{max(r['replay_gap'] for r in b['rows']):.1g}"
    v["bound.P0"] = f"{b['rows'][0]['P0'][0]:.2g}"
    v["bound.noise_var"] = f"{max(b['noise_var']):.2g}"
    plot_bound_bands(b, c.fig_dir / "bound_bands.png", f)
    v["bound_fig"] = "figures/bound_bands.png"


def remedy_section(c: Any) -> None:
    """Estimator settings derived from each case's noise (rkctl.studies.remedy) over the bound's seeds, beside the paper's."""
    cases = [x for x in ("noise", "param") if x in c.cases]
    c.say("remedy")
    res = remedy_study(c.k, range(c.cfg.bound_seeds), cases=cases, threads=2)
    c.v["remedy_table"] = remedy_table(res, scale=c.scale)
    c.v["remedy_sigma_theta"] = f"{SIGMA_THETA:g}"
    best = "derived"  # the users' default (rkctl.settings.presets)
    for case in cases:
        for q in ("median", "p90"):
            p, r = res[("paper", case)]["worst"][q], res[(best, case)]["worst"][q]
            c.v[f"remedy.{case}.{q}"] = f"{100 * (p - r) / p:.0f} %"
        c.v[f"remedy.{case}.Jratio"] = f"{res[(best, case)]['J']['p90'] / res[(best, case)]['J']['median']:.2f}"
        c.v[f"remedy.{case}.delta"] = f"{resolved(c.k, case)['delta']:.2g}"
        c.v[f"remedy.{case}.worst_diff"] = f"{res[(best, case)]['worst']['median'] - res[('paper', case)]['worst']['median']:+.1e}"
        c.v[f"remedy.{case}.J_paper"] = f"{res[('paper', case)]['J']['median']:.4f}"
        c.v[f"remedy.{case}.J"] = f"{res[(best, case)]['J']['median']:.4f}"


def plot_bound_bands(b: Mapping[str, Any], path: Path, scale: float = 1e3) -> None:
    """(a) max over states |x − x̂| of the RK-EKF and of the consistent filter, (b) θ̂: median and 10-90 % band over the seeds."""
    rows = b["rows"]
    plot_bands(rows[0]["series"]["t"], [
        {"title": f"(a) {b['case']} case, {len(rows)} seeds: state estimation error", "log": True,
         "ylabel": "max |x − x̂| [mm]" if scale == 1e3 else "max |x − x̂|",
         "bands": [(scale * np.array([r["series"]["ekf"] for r in rows]), "tab:red", "RK-EKF (the paper's)"),
                   (scale * np.array([r["series"]["consistent"] for r in rows]), "tab:blue", "consistent filter (offline)")]},
        {"title": "(b) the parameter estimate over the same seeds", "ylabel": "θ̂ (first)",
         "bands": [(np.array([r["series"]["theta_hat"] for r in rows]), "tab:green", "θ̂ of the closed loop")]},
    ], path)
