"""Horizon, λ and iteration study, and the per-sample Gauss-Newton mechanism.

Two measurements behind ``docs/reproduction.md`` (``make report``):

- :func:`run_grid`: closed-loop runs of RK-NARMA-L2 and RK-GPC over
  K × λ-factor × iterations × case, each summarised by J and its parts, the
  settling error (:func:`rkctl.metrics.tracking_after_steps`), the chattering
  Σ|Δu| and the step time (:func:`row_of`).
- :func:`gn_mechanism`: at every sample of a recorded run, from the *same*
  x̂[n], θ̂[n], u[n−1] and r[n+1..n+K], the two Gauss-Newton starting points
  (NARMA-L2's u*, GPC's u[n−1]), the two end points, and the exact minimiser
  of objective (37) by IPOPT (:class:`rkctl.baselines.nmpc.NMPCController`), with the
  objective at each. This says directly whether the starting point matters.

Nothing here is timed for pass/fail; the step times are reported as measured.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from rkctl.control.registry import PAPER_CONTROLLERS
from rkctl.algebra.correction import objective
from rkctl.control.gpc import GPCController
from rkctl.model.kernels import Kernels
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.runner import RunConfig, RunResult

__all__ = ["GridConfig", "chattering", "settling_error_before_preview", "row_of", "grid_row", "run_grid", "gn_mechanism", "Mechanism", "summarize_mechanism"]


def chattering(u: np.ndarray, u_max: Sequence[float], start: int = 1) -> dict[str, float]:
    """Σ|Δu|/u_max over samples and inputs, and the number of Δu sign reversals.

    A reversal is counted when consecutive moves of one input have opposite
    signs and both exceed 1e-4·u_max (ignores rounding-level wiggles).

    Parameters
    ----------
    u : ndarray (N, nu)
        Applied inputs [input units].
    u_max : sequence (nu,)
        Normalisation [input units].
    """
    du = np.diff(np.asarray(u, float)[start - 1:], axis=0) / np.asarray(u_max, float)
    big = np.abs(du) > 1e-4
    rev = (np.sign(du[1:]) * np.sign(du[:-1]) < 0) & big[1:] & big[:-1]
    return {"chatter": float(np.sum(np.abs(du))), "reversals": int(rev.sum())}


def row_of(res: RunResult) -> dict[str, Any]:
    """One table row: settings, J and parts, settling error [m], chattering, step time [µs]."""
    s, st = res.summary, res.settings
    return {
        "controller": res.config.controller,
        "case": res.config.case,
        "K": int(st["horizon"]),
        "iterations": int(st["iterations"]),
        "lam": float(np.mean(st["lam"])),
        "J": s["J"], "J_track": s["J_track"], "J_du": s["J_du"], "J_theta": s["J_theta"],
        "settle_err": s["worst_error_after_settle"],
        "steady_err": s["steady_state_error"],
        "settle_err_before_preview": settling_error_before_preview(
            res.data["t"], res.data["r"], res.data["y"], res.scenario.changes, float(st["horizon"]) * res.kernels.Ts
        ),
        **chattering(res.data["u"], res.kernels.u_hi),
        "t_median_us": s["t_ctrl_median_us"],
        "t_p99_us": s["t_ctrl_p99_us"],
        "t_max_us": s["t_ctrl_max_after_first_us"],
        "share_mean": s["share_mean"],
    }


@dataclass(frozen=True)
class GridConfig:
    """The study grid (defaults: the issue's).

    Attributes
    ----------
    controllers : tuple of str
    cases : tuple of str
    horizons : tuple of int
        K [samples] (<= the kernels' kmax).
    lam_factors : tuple of float
        Multiples of the plant's default λ.
    iterations : tuple of int
        Gauss-Newton iterations per sample.
    steps : int or None
        Samples per run (None: the scenario's).
    seed : int
    """

    controllers: tuple[str, ...] = PAPER_CONTROLLERS
    cases: tuple[str, ...] = ("nominal", "noise", "param")
    horizons: tuple[int, ...] = (1, 2, 5)
    lam_factors: tuple[float, ...] = (0.1, 1.0, 10.0)
    iterations: tuple[int, ...] = (1, 3)
    steps: int | None = None
    seed: int = 0
    extra_settings: Mapping[str, Any] = field(default_factory=dict)


def grid_row(res: RunResult) -> dict[str, Any]:
    """:func:`row_of`, the row function of the grid's sweep (importable by Dask workers).

    Parameters
    ----------
    res : RunResult
        A finished run.
    """
    return row_of(res)


def run_grid(kernels: Kernels, cfg: GridConfig, progress: Callable[[str], None] | None = None, *, workers: int = 0,
             scheduler: str | None = None) -> list[dict[str, Any]]:
    """Closed-loop runs over the grid, on the sweep engine; one :func:`row_of` per run, plus ``lam_factor``.

    Parameters
    ----------
    kernels : Kernels
        The model's loaded kernels (used by in-process runs; Dask workers load their own).
    cfg : GridConfig
        The grid.
    progress : callable, optional
        ``progress(line)`` after each run.
    workers : int
        0: in this process (default); N: a Dask LocalCluster of N processes (:func:`rkctl.studies.sweep.run_sweep`).
    scheduler : str, optional
        Address of an existing Dask scheduler.
    """
    from rkctl.studies.sweep import Point, run_sweep

    lam0 = np.asarray(kernels.manifest.settings["lam"], float)
    points = []
    for case in cfg.cases:
        for ctrl in cfg.controllers:
            for K in cfg.horizons:
                for lf in cfg.lam_factors:
                    for it in cfg.iterations:
                        over = {**cfg.extra_settings, "horizon": K, "iterations": it, "lam": list(lam0 * lf)}
                        rc = RunConfig(model=kernels.model, controller=ctrl, case=case, steps=cfg.steps, seed=cfg.seed, settings=over)
                        points.append(Point(len(points), rc, axes={"lam_factor": float(lf)}))

    def report(rows: list[dict[str, Any]]) -> None:
        for r in rows:
            progress(f"{r['case']} {r['controller']} K={r['K']} lam x{r['lam_factor']:g} it={r['iterations']}: J={r['J']:.4f}")

    res = run_sweep(points, workers=workers, scheduler=scheduler, chunk_size=1, measure=grid_row, progress=False,
                    on_rows=report if progress else None, kernels=kernels)
    skip = ("index", "lam_factor", "mode", "wall_s")
    return [{**{k: v for k, v in r.items() if k not in skip}, "lam_factor": r["lam_factor"]} for r in res.rows]


@dataclass(frozen=True)
class Mechanism:
    """Per-sample counterfactuals on one recorded run (arrays of length N).

    Distances are ∞-norms normalised by the input range; objectives F are
    eq. (37) [output unit²] with the run's K and λ, evaluated by the compiled
    ``predict_K`` kernel.
    """

    start_gap: np.ndarray  #: |u* − u[n−1]| / u_max: how far apart the two GN starts are
    end_gap: np.ndarray  #: |u_NARMA − u_GPC| / u_max
    narma_to_opt: np.ndarray  #: |u_NARMA − u_opt| / u_max
    gpc_to_opt: np.ndarray  #: |u_GPC − u_opt| / u_max
    F_narma: np.ndarray
    F_gpc: np.ndarray
    F_opt: np.ndarray
    F_start_narma: np.ndarray  #: F at u* (before the correction)
    ustar_clipped: np.ndarray  #: u* hit a bound (bool)
    end_clipped: np.ndarray  #: either GN end point hit a bound (bool)


def gn_mechanism(res: RunResult, *, iterations: int = 1) -> Mechanism:
    """From each sample's x̂, θ̂, u[n−1], r-preview of ``res``: both GN steps and the exact optimum.

    Parameters
    ----------
    res : RunResult
        A recorded run of a controller with the horizon and λ to analyse
        (``res.settings``); its own control law does not matter.
    iterations : int
        Gauss-Newton iterations of the two counterfactual steps.
    """
    from rkctl.baselines.nmpc import NMPCController

    k, sc, st, d = res.kernels, res.scenario, res.settings, res.data
    K, lam = int(st["horizon"]), st["lam"]
    nar = NarmaL2Controller(k, u_init=sc.u_init, lam=lam, horizon=K, iterations=iterations, expand_about=st["expand_about"])
    gpc = GPCController(k, u_init=sc.u_init, lam=lam, horizon=K, iterations=iterations)
    opt = NMPCController(k, u_init=sc.u_init, lam=lam, horizon=K)
    pk = k.predict_call(K)
    span = np.asarray(k.u_hi, float) - np.asarray(k.u_lo, float)
    N = len(d["t"])
    out = {name: np.empty(N) for name in ("start_gap", "end_gap", "narma_to_opt", "gpc_to_opt", "F_narma", "F_gpc", "F_opt", "F_start_narma")}
    clipped_s, clipped_e = np.zeros(N, bool), np.zeros(N, bool)
    for n in range(N):
        up = list(sc.u_init) if n == 0 else [float(v) for v in d["u"][n - 1]]
        x, th, rp = [float(v) for v in d["x_hat"][n]], [float(v) for v in d["theta_hat"][n]], sc.preview(n, K)
        nar.u_prev = gpc.u_prev = opt.u_prev = up
        un, ug, uo = nar.make_step(x, th, rp), gpc.make_step(x, th, rp), opt.make_step(x, th, rp)
        us = list(nar.last.ustar)

        def F(u: Sequence[float]) -> float:
            return objective(pk(*x, *u, *th), u, up, rp, lam, K, k.ny)

        def gap(a: Sequence[float], b: Sequence[float]) -> float:
            return float(np.max(np.abs(np.subtract(a, b)) / span))

        out["start_gap"][n], out["end_gap"][n] = gap(us, up), gap(un, ug)
        out["narma_to_opt"][n], out["gpc_to_opt"][n] = gap(un, uo), gap(ug, uo)
        out["F_narma"][n], out["F_gpc"][n], out["F_opt"][n], out["F_start_narma"][n] = F(un), F(ug), F(uo), F(us)
        clipped_s[n] = any(s_ <= lo or s_ >= hi for s_, lo, hi in zip(us, k.u_lo, k.u_hi))
        clipped_e[n] = any(nar.last.saturated) or any(gpc.last.saturated)
    return Mechanism(**out, ustar_clipped=clipped_s, end_clipped=clipped_e)


def summarize_mechanism(m: Mechanism) -> dict[str, float]:
    """Medians and maxima of the gaps, and the relative suboptimality of each GN end point.

    ``subopt_*`` = (F_GN − F_opt)/F_opt per sample (0 when F_opt is 0);
    ``F_opt_gain_*`` = Σ(F_GN − F_opt) / ΣF_opt over the run.
    """
    def rel(a: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(m.F_opt > 0, (a - m.F_opt) / np.where(m.F_opt > 0, m.F_opt, 1.0), 0.0)

    sn, sg = rel(m.F_narma), rel(m.F_gpc)
    return {
        "start_gap_median": float(np.median(m.start_gap)), "start_gap_max": float(np.max(m.start_gap)),
        "end_gap_median": float(np.median(m.end_gap)), "end_gap_max": float(np.max(m.end_gap)),
        "narma_to_opt_max": float(np.max(m.narma_to_opt)), "gpc_to_opt_max": float(np.max(m.gpc_to_opt)),
        "subopt_narma_median": float(np.median(sn)), "subopt_narma_max": float(np.max(sn)),
        "subopt_gpc_median": float(np.median(sg)), "subopt_gpc_max": float(np.max(sg)),
        "F_opt_gain_narma": float(np.sum(m.F_narma - m.F_opt) / np.sum(m.F_opt)),
        "F_opt_gain_gpc": float(np.sum(m.F_gpc - m.F_opt) / np.sum(m.F_opt)),
        "start_reduction_median": float(np.median(np.where(m.F_start_narma > 0, m.F_narma / np.where(m.F_start_narma > 0, m.F_start_narma, 1.0), 1.0))),
        "ustar_clipped_fraction": float(np.mean(m.ustar_clipped)),
        "end_clipped_fraction": float(np.mean(m.end_clipped)),
        "samples": int(len(m.start_gap)),
    }


def settling_error_before_preview(t: np.ndarray, r: np.ndarray, y: np.ndarray, changes: Sequence[float], lead: float, *, settle: float = 60.0) -> float:
    """Worst |r − y| from ``settle`` s after each change until ``lead`` s before the next [output units].

    :func:`rkctl.metrics.tracking_after_steps` closes each window at the next
    change; a controller with a K-sample reference preview starts moving
    K·Ts before it, which that metric counts as tracking error. This variant
    stops the window ``lead`` s early (lead = K·Ts) to separate the two.
    """
    t = np.asarray(t, float)
    bounds = [0.0, *sorted(changes), float(t[-1]) + (t[1] - t[0] if len(t) > 1 else 1.0)]
    worst = 0.0
    for a, b in zip(bounds[:-1], bounds[1:]):
        win = (t >= a + settle) & (t < b - lead)
        if np.any(win):
            worst = max(worst, float(np.max(np.abs(np.asarray(r)[win] - np.asarray(y)[win]))))
    return worst
