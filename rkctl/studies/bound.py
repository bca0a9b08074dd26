"""How far the RK-EKF is from the best estimate the data allow, over a family of noise seeds.

For each seed the closed loop runs once in C (:func:`rkctl.batch.run`, the
paper's algorithm); on its record (inputs, measurements, true states) this
module computes, offline (:mod:`rkctl.analysis.smoother`):

- **EKF**: the run's own x̂ (recomputed by :func:`~rkctl.analysis.smoother.kalman_pass`
  with the run's settings and θ̂, which reproduces it, to give the priors and
  each channel's normalised innovation squared ν²/s);
- **EKF + RTS**: the RTS smoother on that pass (same model, same Q and R);
- **consistent filter / + RTS**: the same recursion with the noise the
  sensors really add (R_i = σ_i², and a stated floor σ_floor² on a channel
  the case leaves exact), the true θ, and the initial estimate's covariance
  from the first measurement (diag R when every state is measured directly,
  else the run's P0);
- **PCRB**: the posterior Cramér–Rao bound with the same R, along the true
  trajectory, with the EKF's Q and with Q = 0 (the simulated plant has no
  process noise): no causal unbiased estimator has a smaller covariance.

Errors are measured in the windows of the tracking measure: from the
settling time after each reference change until the next change
(``rkctl.metrics.tracking_after_steps``); "rms" is over those samples and
all states, "worst" the largest |x − x̂| there.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from rkctl.analysis.smoother import kalman_pass, pcrb, rts_smooth
from rkctl.model.kernels import Kernels
from rkctl.sim.scenario import scenario_from_manifest
from rkctl.settings.presets import PAPER
from rkctl.studies.families import run_family, spread

__all__ = ["windows", "seed_bound", "estimation_bound", "bound_table", "nis_table", "main", "FLOOR_STD"]

#: Standard deviation given to an exact measurement channel in the references [measurement units] (0.1 mm on TTS).
FLOOR_STD = 1e-4
_CHI2_1_95 = 1.959963984540054**2  #: 95 % quantile of χ²(1): a consistent channel's ν²/s exceeds it 5 % of the time


def windows(t: np.ndarray, changes: Sequence[float], settle: float, lead: float = 0.0) -> np.ndarray:
    """Samples from ``settle`` s after each change (and after 0) until ``lead`` s before the next (boolean, as the tracking measure)."""
    t = np.asarray(t, float)
    bounds = [0.0, *sorted(changes), float(t[-1]) + (t[1] - t[0] if len(t) > 1 else 1.0)]
    w = np.zeros(len(t), bool)
    for a, b in zip(bounds[:-1], bounds[1:]):
        w |= (t >= a + settle) & (t < b - lead)
    return w


def _err(x: np.ndarray, x_hat: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    e = (x - x_hat)[w]
    return float(np.sqrt(np.mean(e**2))), float(np.max(np.abs(e)))


def seed_bound(k: Kernels, data: Mapping[str, np.ndarray], settings: Mapping[str, Any], noise_var: Sequence[float],
               w: np.ndarray) -> dict[str, Any]:
    """Every estimate and the bound on one record: (rms, worst) per estimator, the PCRB's rms σ, the EKF's ν²/s per channel."""
    d, nx = data, k.nx
    Q = np.reshape(settings["Q"], (nx, nx))
    ekf = kalman_pass(k.ekf_predict, d["m"] - d["sensor_bias"], d["u"], d["theta_hat"], d["x_hat"][0],
                      np.reshape(settings["P0"], (nx, nx)), Q, settings["R"], mask=d["accepted"])
    x, out = d["x"], {}
    out["ekf"] = _err(x, d["x_hat"], w)
    out["ekf_rts"] = _err(x, rts_smooth(ekf)[0], w)
    P0 = np.diag(noise_var) if _direct(k, d) else np.reshape(settings["P0"], (nx, nx))
    good = kalman_pass(k.ekf_predict, d["m"], d["u"], d["theta_true"], d["x_hat"][0], P0, Q, noise_var)
    out["consistent"] = _err(x, good.x, w)
    out["series"] = {"ekf": np.max(np.abs(x - d["x_hat"]), axis=1), "consistent": np.max(np.abs(x - good.x), axis=1),
                     "theta_hat": d["theta_hat"][:, 0], "t": d["t"]}
    out["consistent_rts"] = _err(x, rts_smooth(good)[0], w)
    A = np.empty((len(x), nx, nx))
    H = np.empty((len(x), k.nm, nx))
    A[0] = np.eye(nx)
    for n in range(len(x)):
        if n:
            A[n] = k.step_jacobians(x[n - 1], d["u"][n - 1], d["theta_true"][n - 1]).A
        H[n] = k.measure(x[n], d["u"][n - 1] if n else d["u"][0])[1]
    for name, q in (("pcrb", Q), ("pcrb_q100", Q / 100)):
        var = np.diagonal(pcrb(A, H, q, noise_var, P0), axis1=1, axis2=2)[w]
        out[name] = (float(np.sqrt(np.mean(var))), float(np.sqrt(np.max(var))))
    nis = ekf.nis[w]
    out["nis_mean"] = [float(v) for v in np.nanmean(nis, axis=0)]
    out["nis_above"] = [float(v) for v in np.nanmean(nis > _CHI2_1_95, axis=0)]
    out["nis_consistent"] = [float(v) for v in np.nanmean(good.nis[w], axis=0)]
    out["replay_gap"] = float(np.max(np.abs(ekf.x - d["x_hat"])))
    out["R"] = [float(v) for v in settings["R"]]
    out["P0"] = [float(v) for v in np.diag(np.reshape(settings["P0"], (nx, nx)))]
    return out


def _direct(k: Kernels, d: Mapping[str, np.ndarray]) -> bool:
    """Every state measured directly (H = I at the initial state)."""
    return k.nm == k.nx and bool(np.allclose(k.measure(d["x"][0], d["u"][0])[1], np.eye(k.nx)))


def estimation_bound(kernels: Kernels, seeds: Sequence[int], *, case: str = "noise", controller: str = "narma-l2",
                     steps: int | None = None, floor_std: float = FLOOR_STD, settings: Mapping[str, Any] | None = None,
                     threads: int = 1) -> dict[str, Any]:
    """The references over ``seeds``: per seed :func:`seed_bound`, plus the noise variances used.

    Parameters
    ----------
    kernels : Kernels
        The model.
    seeds : sequence of int
        Measurement-noise seeds.
    case, controller : str
        The closed loop that makes the records (the paper's algorithm, ``estimator="paper"``, unless ``settings`` change it).
    steps : int, optional
        Samples per run.
    floor_std : float
        σ given to a channel without noise in the case [measurement units].
    settings : mapping, optional
        Settings of the closed loop.
    threads : int
        C-loop chunks at once.
    """
    sc = scenario_from_manifest(kernels.manifest)
    std = sc.case(case).noise_std
    noise_var = [max(float(std.get(s.name, 0.0)), floor_std) ** 2 for s in kernels.measurements]
    runs = run_family(kernels, seeds, [case], [controller], steps=steps, settings={**PAPER, **(settings or {})}, threads=threads, trajectories=True)
    rows = []
    for r in runs[(controller, case)]:
        w = windows(r.data["t"], sc.changes, sc.settle_s, r.summary["preview_lead_s"])
        rows.append({"seed": r.config.seed, "worst_track": r.summary["worst_error_after_settle"], "J": r.summary["J"],
                     **seed_bound(kernels, r.data, r.summary["settings"], noise_var, w)})
    return {"rows": rows, "noise_var": noise_var, "floor_std": floor_std, "case": case, "controller": controller}


_ROWS = (("ekf", "RK-EKF (the paper's, causal; as run)"),
         ("ekf_rts", "RTS smoother on the RK-EKF's pass (same Q, R, θ̂; non-causal)"),
         ("consistent", "EKF with the sensors' true R, the exact channel at the floor, true θ (causal, offline)"),
         ("consistent_rts", "its RTS smoother (non-causal): the best estimate of this record"),
         ("pcrb", "PCRB, Q as the EKF's (causal bound; σ, not an error)"),
         ("pcrb_q100", "PCRB, Q / 100 (causal bound; σ)"))


def bound_table(b: Mapping[str, Any], scale: float = 1e3, unit: str = "mm") -> str:
    """Markdown: per estimator the rms and worst |x − x̂| over the seeds (median [IQR], p90)."""
    lines = [f"| estimate of x | rms \\|x − x̂\\| median [IQR] [{unit}] | rms p90 | worst \\|x − x̂\\| median [IQR] [{unit}] | worst p90 |",
             "|---|---:|---:|---:|---:|"]
    for key, text in _ROWS:
        rms = spread([r[key][0] for r in b["rows"]])
        worst = spread([r[key][1] for r in b["rows"]])
        lines.append(f"| {text} | {scale * rms['median']:.2f} [{scale * rms['q1']:.2f}, {scale * rms['q3']:.2f}] | {scale * rms['p90']:.2f} | "
                     f"{scale * worst['median']:.2f} [{scale * worst['q1']:.2f}, {scale * worst['q3']:.2f}] | {scale * worst['p90']:.2f} |")
    return "\n".join(lines) + "\n"


def nis_table(b: Mapping[str, Any], names: Sequence[str]) -> str:
    """Markdown: per measurement channel the EKF's mean ν²/s (1 if consistent), the share above χ²(1)'s 95 % point (5 %)."""
    lines = ["| channel | σ of the noise added | EKF's R | mean ν²/s, RK-EKF (median over seeds) | share above 3.84 (5 % if consistent) | "
             "mean ν²/s, consistent filter |", "|---|---:|---:|---:|---:|---:|"]
    rows = b["rows"]
    R = rows[0].get("R") if rows else None
    for i, name in enumerate(names):
        sig = np.sqrt(b["noise_var"][i])
        sig_txt = f"{sig:g}" if sig > b["floor_std"] else f"0 (floor {b['floor_std']:g})"
        lines.append(f"| {name} | {sig_txt} | {R[i] if R else '-'} | {np.median([r['nis_mean'][i] for r in rows]):.3g} | "
                     f"{100 * np.median([r['nis_above'][i] for r in rows]):.1f} % | {np.median([r['nis_consistent'][i] for r in rows]):.3g} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``make bound``: the estimation bound over ``--seeds`` noise seeds into a Markdown page (``--out``)."""
    import argparse
    import time

    from rkctl.atomic import write_text
    from rkctl.model.store import load

    p = argparse.ArgumentParser(prog="python -m rkctl.studies.bound", description="the RK-EKF against the best estimate the data allow")
    p.add_argument("--model", default="tts")
    p.add_argument("--seeds", type=int, default=50)
    p.add_argument("--out", default="docs/estimation_bound.md")
    args = p.parse_args(argv)
    k = load(args.model)
    t0 = time.perf_counter()
    b = estimation_bound(k, range(args.seeds), threads=2)
    text = (f"# Estimation bound: {b['controller']}, {b['case']} case, {args.seeds} seeds\n\nWritten by `make bound` "
            f"(`python -m rkctl.studies.bound`, {time.perf_counter() - t0:.0f} s); see docs/reproduction.md section 1.2 for what each row is.\n\n"
            + bound_table(b) + "\n" + nis_table(b, [s.name for s in k.measurements]))
    write_text(args.out, text)
    print(f"{args.out}: {len(b['rows'])} seeds")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
