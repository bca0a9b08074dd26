"""`python -m bench.identify_study [--seeds N] [--doc docs/identify.md]`: the identification targets over many seeds.

For each case of bench/identify_cases.py: fits from far starts (converged =
the fit met its stopping rule and ended within 0.05 standard errors of the
fit started at the truth), the coverage of the Gauss-Newton and the
profile-likelihood 95 % intervals per parameter, their median relative
widths, the largest correlation, and the median solve time. Then the
D-optimal design against the PRBS of the same bounds, a closed-loop log
(RK-NARMA-L2, noise case), the closed-loop index J with the identified model
against J with the true model, and ``rkctl identify`` end to end. Failures
lead every table. ``--doc`` rewrites the block between the study markers of
that file.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.identify_cases import CASES, Case, simulate, trial
from rkctl.identify.fit import fit
from rkctl.identify.problem import fit_model
from rkctl.identify.profile import profile_intervals
from rkctl.identify.uncertainty import gauss_newton

BEGIN, END = "<!-- identify-study:begin -->", "<!-- identify-study:end -->"


def seed_study(case: Case, seeds: int) -> dict:
    """Convergence, coverage, widths, correlation and time of ``seeds`` fits of ``case``."""
    plant = case.load()
    model = fit_model(plant, case.estimate)
    sig = [case.sigma] * plant.nm
    rows = []
    for seed in range(seeds):
        t = trial(case, seed)
        x0 = [case.x0] * len(t.experiments)
        r = fit(model, t.experiments, sig, t.start, x0=x0)
        ref = fit(model, t.experiments, sig, t.true, x0=x0)
        gn = gauss_newton(r)
        same = bool(r.converged and np.all(np.abs(r.theta - ref.theta) <= 0.05 * gn.se))
        pi = profile_intervals(r, gn).interval
        gi = gn.interval
        rows.append({"seed": seed, "converged": same, "seconds": r.seconds, "iterations": r.iterations,
                     "gn": ((gi[:, 0] <= t.true) & (t.true <= gi[:, 1])).tolist(),
                     "pl": ((pi[:, 0] <= t.true) & (t.true <= pi[:, 1])).tolist(),
                     "width": ((gi[:, 1] - gi[:, 0]) / t.true).tolist(),
                     "corr": float(np.nanmax(np.abs(gn.corr - np.eye(model.p))))})
    return {"case": case, "rows": rows}


def _seed_table(results: list[dict]) -> list[str]:
    out = ["| case | seeds | not converged (worst seed) | median solve [ms] (max) | coverage GN [%] | coverage profile [%] | "
           "median 95 % width [% of θ] | median largest corr |", "|---|---:|---|---:|---|---|---|---:|"]
    for res in results:
        case, rows = res["case"], res["rows"]
        bad = [r["seed"] for r in rows if not r["converged"]]
        ms = [r["seconds"] * 1e3 for r in rows]
        cg = 100 * np.mean([r["gn"] for r in rows], axis=0)
        cp = 100 * np.mean([r["pl"] for r in rows], axis=0)
        w = 100 * np.median([r["width"] for r in rows], axis=0)

        def per(v, fmt):
            return ", ".join(f"{n} {fmt.format(x)}" for n, x in zip(case.estimate, v))

        out.append(f"| {case.name} | {len(rows)} | {len(bad)}" + (f" (seed {bad[0]})" if bad else "") +
                   f" | {statistics.median(ms):.0f} ({max(ms):.0f}) | {per(cg, '{:.0f}')} | {per(cp, '{:.0f}')} | "
                   f"{per(w, '{:.2g}')} | {statistics.median(r['corr'] for r in rows):.3f} |")
    return out


def optimal_study(case: Case, seeds: int) -> list[str]:
    """The D-optimal design at nominal against the seeds' PRBS: widths, correlations, predicted against obtained."""
    from rkctl.identify.optimal import optimal

    plant = case.load()
    model = fit_model(plant, case.estimate)
    sig = [case.sigma] * plant.nm
    t0 = time.perf_counter()
    design = optimal(plant, case.estimate, case.design(0), case.x0, sig)
    t_design = time.perf_counter() - t0
    pred = np.array([design.info["predicted_width"][n] for n in case.estimate])
    nom = np.array([plant.parameter(n).value for n in case.estimate])
    ratio, corr_o, corr_p, pred_err, rel_err = [], [], [], [], []
    for seed in range(seeds):
        tp = trial(case, seed)
        to = trial(case, seed, inputs=[design.u])
        wp, wo = [], []
        for t, w, c in ((tp, wp, corr_p), (to, wo, corr_o)):
            r = fit(model, t.experiments, sig, t.start, x0=[case.x0])
            gn = gauss_newton(r)
            w.extend(2 * 1.959963984540054 * gn.se)
            c.append(float(np.max(np.abs(gn.corr - np.eye(model.p)))))
        ratio.append(np.array(wo) / np.array(wp))
        pred_err.append(pred / np.array(wo) - 1)
        rel_err.append((pred / nom) / (np.array(wo) / to.true) - 1)  # widths relative to θ: design point against truth
    med_ratio = np.median(ratio, axis=0)
    err = np.abs(np.array(pred_err))
    rerr = np.abs(np.array(rel_err))
    return [f"D-optimal design for {case.name} ({design.info['solver']}, {t_design:.0f} s, clock {design.info['clock_period_s']:g} s), "
            f"{seeds} seeds with the same true parameters as the PRBS seeds:", "",
            "| | " + " | ".join(case.estimate) + " |", "|---|" + "---:|" * len(case.estimate),
            "| median width, optimal / PRBS | " + " | ".join(f"{v:.2f}" for v in med_ratio) + " |",
            "| predicted / obtained width − 1, median (worst) | " + " | ".join(
                f"{m:+.0%} ({w:.0%})" for m, w in zip(np.median(pred_err, axis=0), err.max(axis=0))) + " |", "",
            f"Median of the per-parameter width ratios {np.median(med_ratio):.2f}; largest correlation median "
            f"{np.median(corr_o):.3f} (PRBS {np.median(corr_p):.3f}); predicted widths within 30 % of the obtained "
            f"in {100 * np.mean(err < 0.3):.0f} % of (seed, parameter) pairs, relative widths (width/θ, design point "
            f"against the true θ) in {100 * np.mean(rerr < 0.3):.0f} %.", ""]


def closed_loop_log(seeds: int) -> list[str]:
    """Identify the three-tank's five coefficients from logs of RK-NARMA-L2 runs (TTS-A, noise case)."""
    from rkctl.identify.experiment import Experiment
    from rkctl.identify.uncertainty import identifiability
    from rkctl.runner import RunConfig, run_closed_loop

    case = CASES["tts-3cm"]
    plant = case.load()
    model = fit_model(plant, case.estimate)
    out, conv = [], 0
    widths, poor = [], {}
    for seed in range(seeds):
        t = trial(case, seed, inputs=[])
        res = run_closed_loop(RunConfig(model="tts", controller="narma-l2", case="noise", seed=seed),
                              plant_params=dict(zip(case.estimate, t.true)))
        d = res.data
        e = Experiment("narma", d["t"], d["u"], d["m"])
        r = fit(model, [e], [0.03, 0.03, 0.03], t.start, x0=[case.x0])
        ref = fit(model, [e], [0.03, 0.03, 0.03], t.true, x0=[case.x0])
        gn = gauss_newton(r)
        conv += bool(r.converged and np.all(np.abs(r.theta - ref.theta) <= 0.05 * gn.se))
        widths.append(2 * 1.959963984540054 * gn.se / t.true)
        for n in identifiability(r, weak=0.1).poorly_determined:
            poor[n] = poor.get(n, 0) + 1
    w = 100 * np.median(widths, axis=0)
    out.append(f"Closed-loop logs (RK-NARMA-L2, TTS-A noise case: 3 cm on m1, m2, m3 exact; {seeds} seeds): {conv}/{seeds} fits "
               "converged from the far start to the fit from the truth; median 95 % widths " +
               ", ".join(f"{n} {v:.2g} %" for n, v in zip(case.estimate, w)) + "; parameters in a direction with a relative "
               "standard error above 10 %: " + (", ".join(f"{n} ({k}/{seeds})" for n, k in poor.items()) or "none") + ".")
    return out + [""]


def end_to_end() -> list[str]:
    """``rkctl identify`` as a user runs it (a second time: warm cache), with and without figures."""
    case = CASES["tts-3mm"]
    t = trial(case, 0)
    from rkctl.identify.schedule import write_schedule

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        write_schedule(t.schedules[0], d / "u.csv", "tts")
        params = [f"--true-param={n}={v}" for n, v in zip(case.estimate, t.true)]
        subprocess.run([sys.executable, "-m", "rkctl", "run", "--plant", "tts", "--controller", "open-loop", "--input", str(d / "u.csv"),
                        "--case", "nominal", "--out", str(d / "log"), "--no-plots", "--quiet", *params], check=True, capture_output=True)
        _add_noise(d / "log" / "trajectory.csv", case.sigma)
        cmd = [sys.executable, "-m", "rkctl", "identify", "--plant", "tts", "--data", str(d / "log" / "trajectory.csv"),
               "--estimate", ",".join(case.estimate), "--noise", str(case.sigma), "--out", str(d / "id"), "--quiet"]
        subprocess.run(cmd, check=True, capture_output=True)
        times = {}
        for label, extra in (("with figures", []), ("without figures", ["--no-plots"])):
            wall, cpu = [], []
            for _ in range(3):
                t0 = time.perf_counter()
                p = subprocess.run(["/usr/bin/time", "-f", "%U %S", *cmd, *extra], check=True, capture_output=True, text=True)
                wall.append(time.perf_counter() - t0)
                u, s = p.stderr.strip().splitlines()[-1].split()
                cpu.append(float(u) + float(s))
            times[label] = (statistics.median(wall), statistics.median(cpu))
    return ["`rkctl identify` end to end (tts, 5 parameters, 1200 samples, profile intervals, warm cache; median of 3): " +
            "; ".join(f"{k} {w:.2f} s wall, {c:.2f} s CPU" for k, (w, c) in times.items()) + ".", ""]


def _add_noise(path: Path, sigma: float) -> None:
    import csv

    rows = list(csv.reader(open(path)))
    rng = np.random.default_rng(7)
    idx = [i for i, h in enumerate(rows[0]) if h.startswith("m.")]
    for r in rows[1:]:
        for i in idx:
            r[i] = repr(float(r[i]) + sigma * rng.standard_normal())
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.identify_study")
    ap.add_argument("--seeds", type=int, default=60)
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--parts", nargs="*", default=["seeds", "optimal", "closed-loop", "J", "cli"])
    ap.add_argument("--doc", default=None)
    args = ap.parse_args(argv)
    lines: list[str] = [f"Measured by `make identify-study` ({time.strftime('%Y-%m-%d')}), {args.seeds} seeds per case.", ""]
    if "seeds" in args.parts:
        lines += _seed_table([seed_study(CASES[c], args.seeds) for c in args.cases]) + [""]
    if "optimal" in args.parts:
        for c in ("tts-3mm", "qt"):
            lines += optimal_study(CASES[c], args.seeds)
    if "closed-loop" in args.parts:
        lines += closed_loop_log(min(args.seeds, 20))
    if "J" in args.parts:
        from bench.identify_j import j_study

        lines += j_study(min(args.seeds, 10))
    if "cli" in args.parts:
        lines += end_to_end()
    text = "\n".join(lines)
    print(text)
    if args.doc:
        doc = Path(args.doc).read_text()
        new = re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda m: f"{BEGIN}\n{text}\n{END}", doc, flags=re.S)
        Path(args.doc).write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
