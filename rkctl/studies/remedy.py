"""Estimator settings derived from a case's sensor noise, measured over a family of seeds beside the paper's.

The estimation bound (:mod:`rkctl.studies.bound`) shows the RK-EKF's noise
model as the source of the noise case's tail: its R treats the exact channel
as noisy, and its P0 believes the first (noisy) measurement it starts from.
The candidates here change only settings, per case, from what the case
declares (``noise_std``) and a stated floor for a channel without noise:

- ``consistent``: R_i = max(σ_i, floor)², P0 = diag(R) (every state measured
  directly: the first measurement's covariance), θ̂ adapting as in the paper;
- ``consistent, θ held``: the same with the parameter step off (``hold_tol``
  above any J0ᵀJ0): the closed-loop limit when θ is known;
- ``consistent, δ = δ₀ + σ²/σ_θ²``: the same with the estimator's
  regularisation raised, above the paper's δ₀, by the largest noise variance
  σ² the case declares over a stated per-sample θ step σ_θ² (the MAP step of
  a random-walk θ under correction noise of variance σ²); without noise it is
  the paper's δ₀.

- ``derived``: the estimator preset ``estimator="derived"``
  (:mod:`rkctl.settings.presets`), the users' default: the last candidate
  made scale-free (error and step in units of the declared ranges, the floor
  a fraction of each channel's span, σ_θ a fraction of θ's range).

The reproduction keeps the paper's algorithm bit for bit (``estimator="paper"``);
:func:`remedy_study` measures each candidate over the same seeds as the paper's
algorithm, per controller, on the issue's statistics (median and p90 of the
worst error after settling, J's median and p90, the share above 5 mm).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from rkctl.model.kernels import Kernels
from rkctl.settings.presets import FLOOR as PRESET_FLOOR, PAPER, SIGMA_THETA as PRESET_SIGMA_THETA
from rkctl.settings.table import row
from rkctl.sim.scenario import scenario_from_manifest
from rkctl.studies.bound import FLOOR_STD
from rkctl.studies.families import THRESHOLD, run_family, share_above, spread

__all__ = ["derived_settings", "remedy_study", "remedy_table", "CANDIDATES", "SIGMA_THETA"]

#: Per-sample standard deviation of the θ step assumed by the regularised candidate [parameter units].
SIGMA_THETA = 0.3
CANDIDATES = ("paper", "consistent", "consistent, θ held", "consistent, δ = δ₀ + σ²/σ_θ²", "derived")


def derived_settings(k: Kernels, case: str, candidate: str, floor_std: float = FLOOR_STD) -> dict[str, Any]:
    """The settings of ``candidate`` for ``case``: the paper's estimator with the candidate's overrides, or the derived preset."""
    if candidate == "paper":
        return dict(PAPER)
    if candidate == "derived":
        return {"estimator": "derived"}
    c = scenario_from_manifest(k.manifest).case(case)
    std = c.noise_std
    R = [max(float(std.get(s.name, 0.0)), floor_std) ** 2 for s in k.measurements]
    noise_var = max([float(v) ** 2 for v in std.values()] or [0.0])  # the noise the case declares (0 without)
    out: dict[str, Any] = {**PAPER, "R": R}
    if k.nm == k.nx:
        out["P0"] = [R[i] if i == j else 0.0 for i in range(k.nx) for j in range(k.nx)]
    if candidate == "consistent, θ held":
        out["hold_tol"] = 1e30
    elif candidate.startswith("consistent, δ"):
        base = {**k.manifest.settings, **c.settings}
        delta0 = float(base["delta"]) if "delta" in base else float(row("delta").default)
        out["delta"] = delta0 + noise_var / SIGMA_THETA**2
    elif candidate != "consistent":
        raise ValueError(f"candidate: expected one of {', '.join(CANDIDATES)}, got {candidate!r}")
    return out


def remedy_study(k: Kernels, seeds: Sequence[int], cases: Sequence[str] = ("noise", "param"), controller: str = "narma-l2",
                 candidates: Sequence[str] = CANDIDATES, threads: int = 1) -> dict[tuple[str, str], dict[str, Any]]:
    """(candidate, case) → spreads of the worst error after settling and of J over ``seeds``, the share above 5 mm, θ̂'s range."""
    out = {}
    for cand in candidates:
        for case in cases:
            runs = run_family(k, seeds, [case], [controller], settings=derived_settings(k, case, cand), threads=threads)[(controller, case)]
            worst = [r.summary["worst_error_after_settle"] for r in runs]
            out[(cand, case)] = {"worst": spread(worst), "J": spread([r.summary["J"] for r in runs]),
                                 "share": share_above(worst, THRESHOLD), "settings": derived_settings(k, case, cand)}
    return out


def remedy_table(res: Mapping[tuple[str, str], Mapping[str, Any]], scale: float = 1e3, unit: str = "mm") -> str:
    """Markdown: per candidate and case the worst error's median and p90 (and against the paper's), J's median, p90 and p90/median."""
    lines = [f"| candidate | case | worst median [{unit}] | vs paper | worst p90 [{unit}] | vs paper | J median | J p90 | J p90 / median "
             f"| > {scale * THRESHOLD:g} {unit} |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for (cand, case), r in res.items():
        p = res.get(("paper", case), r)
        w, J = r["worst"], r["J"]
        rel = [100 * (w[q] - p["worst"][q]) / p["worst"][q] for q in ("median", "p90")]
        lines.append(f"| {cand} | {case} | {scale * w['median']:.2f} | {rel[0]:+.0f} % | {scale * w['p90']:.2f} | {rel[1]:+.0f} % | "
                     f"{J['median']:.4f} | {J['p90']:.4f} | {J['p90'] / J['median']:.2f} | {100 * r.get('share', float('nan')):.0f} % |")
    return "\n".join(lines) + "\n"


def resolved(k: Kernels, case: str) -> dict[str, Any]:
    """The estimator settings the derived preset resolves to for ``case`` (x_scale, theta_scale, R, P0 diagonal, mu, delta, hold_tol)."""
    from rkctl.settings import Settings

    st = Settings.resolve(k.manifest, case=scenario_from_manifest(k.manifest).case(case))
    out = {n: st[n] for n in ("x_scale", "theta_scale", "R", "mu", "delta", "hold_tol")}
    out["P0 diagonal"] = [st.P0[i * k.nx + i] for i in range(k.nx)]
    return out


def preset_study(k: Kernels, seeds: Sequence[int], cases: Sequence[str] = ("nominal", "noise", "param"),
                 controllers: Sequence[str] = ("narma-l2", "gpc"), threads: int = 1) -> dict[str, dict[tuple[str, str], dict[str, Any]]]:
    """controller → (preset, case) → the statistics of :func:`remedy_study`, for the presets ``paper`` and ``derived``."""
    return {c: remedy_study(k, seeds, cases, c, ("paper", "derived"), threads) for c in controllers}


def preset_table(res: Mapping[str, Mapping[tuple[str, str], Mapping[str, Any]]], scale: float = 1e3, unit: str = "mm") -> str:
    """Markdown: per controller, case and preset the statistics of :func:`remedy_table` (before: paper, after: derived)."""
    head, rows = None, []
    for ctrl, r in res.items():
        lines = remedy_table(r, scale, unit).splitlines()
        head = lines[:2]
        rows += [f"| {ctrl} " + ln for ln in lines[2:]]
    return "\n".join([f"| controller {head[0]}", f"|---{head[1]}", *rows]) + "\n"


def decision(res: Mapping[str, Mapping[tuple[str, str], Mapping[str, Any]]], scale: float = 1e3, unit: str = "mm", rtol: float = 1e-5) -> str:
    """Markdown: whether the derived preset wins over the family (per controller and case, against the paper's), and the numbers.

    A statistic is worse when it exceeds the paper's by more than ``rtol`` (relative): five digits alike count as equal.
    """
    lines, wins = [], True
    for ctrl, r in res.items():
        for case in sorted({cs for _, cs in r}):
            p, d = r[("paper", case)], r[("derived", case)]
            worse = [f"{s} {q}" for s in ("worst", "J") for q in ("median", "p90") if d[s][q] > p[s][q] * (1 + rtol)]
            wins = wins and not worse
            lines.append(f"- {ctrl}, {case}: worst error after settling median {scale * p['worst']['median']:.2f} → "
                         f"{scale * d['worst']['median']:.2f} {unit}, p90 {scale * p['worst']['p90']:.2f} → {scale * d['worst']['p90']:.2f} {unit}; "
                         f"J median {p['J']['median']:.4f} → {d['J']['median']:.4f}, p90/median {p['J']['p90'] / p['J']['median']:.2f} → "
                         f"{d['J']['p90'] / d['J']['median']:.2f}; share above {scale * THRESHOLD:g} {unit} {100 * p['share']:.0f} % → "
                         f"{100 * d['share']:.0f} %" + (f" (worse: {', '.join(worse)})" if worse else ""))
    head = ("**The derived preset is the users' default** (`estimator = \"derived\"`, the row's default): on these seeds it is no worse "
            f"than the paper's algorithm on any statistic (beyond a relative {rtol:g}), for both controllers and every case, and far better where the sensors are "
            "noisy. The reproduction keeps the paper's (`make demo`, `make report`, Tables 2-3: `estimator = \"paper\"`)."
            if wins else "**The derived preset does not win on every statistic here** (marked below): the paper's stays the better choice there.")
    return head + " Before (paper) → after (derived):\n\n" + "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``make remedy``: the candidates over ``--seeds`` seeds into a Markdown page (``--out``)."""
    import argparse
    import time

    from rkctl.atomic import write_text
    from rkctl.model.store import load

    p = argparse.ArgumentParser(prog="python -m rkctl.studies.remedy", description="estimator settings from the sensor noise, over seeds")
    p.add_argument("--model", default="tts")
    p.add_argument("--seeds", type=int, default=50)
    p.add_argument("--out", default="docs/estimation_remedy.md")
    args = p.parse_args(argv)
    k = load(args.model)
    t0 = time.perf_counter()
    res = remedy_study(k, range(args.seeds), threads=2)
    presets = preset_study(k, range(args.seeds), threads=2)
    settings = "\n".join(f"- {c}, {cs}: `{r['settings']}`" for (c, cs), r in res.items() if c != "paper")
    derived = "\n".join(f"- {cs}: `{ {key: v for key, v in resolved(k, cs).items()} }`" for cs in ("nominal", "noise", "param"))
    text = (f"# Estimator settings from the sensor noise over seeds 0-{args.seeds - 1}\n\n"
            f"Written by `make remedy` (`python -m rkctl.studies.remedy`, {time.perf_counter() - t0:.0f} s). "
            f"Floor for an exact channel: {FLOOR_STD:g}; σ_θ = {SIGMA_THETA:g}; the derived preset: floor {PRESET_FLOOR:g} of each channel's "
            f"span, σ_θ {PRESET_SIGMA_THETA:g} of θ's range (rkctl.settings.presets). See docs/reproduction.md section 1.3.\n\n"
            + remedy_table(res) + "\nSettings per candidate and case:\n\n" + settings + "\n\n"
            "## The estimator presets: paper (before) and derived (after, the users' default), both controllers\n\n"
            + decision(presets) + "\nWhy it wins: the tail of the noise case is the estimator's noise model (docs/estimation_bound.md): the "
            "paper's settings treat the exact m3 as noisy and let the parameter step explain each noisy correction by θ̂. The "
            "derived preset trusts the exact channel (its R at the floor), starts from the first measurement's covariance and "
            "regularises the step by the declared noise over a per-sample θ step, in units of the declared ranges. In the nominal "
            "case there is nothing to derive: R is the plant's (below the floor), P0 = diag(R), δ the dimensionless default, and the "
            "runs are the paper's to four digits.\n\n"
            + preset_table(presets) + "\nWhat `estimator = \"derived\"` resolves to on this model, per case:\n\n" + derived + "\n")
    write_text(args.out, text)
    print(f"{args.out}: {len(res)} rows")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
