"""Identification side by side: rkctl's fit and scipy.optimize.least_squares on single shooting, same data.

The data are those of the seed study (bench/identify_cases.py, case tts-3mm:
the three-tank's five outflow coefficients and h(0), 1200 samples of a PRBS
on the true-plant simulator, 3 mm noise, true parameters within ±30 % of
nominal). Two starts per seed: 50 % off (every parameter at 0.5x or 1.5x
nominal, alternating) and far (log-uniform in [0.2x, 5x], clipped into the
bounds). A fit converges when it ends within 0.05 standard errors of rkctl's
fit from the truth; coverage is that of each tool's own Gauss-Newton 95 %
interval (J from its last Jacobian, scaled by the reduced χ²).

The peer, written here as a user would write it: the same RK4 step (the
model rkctl fits, from the same plant file), unrolled over the experiment by
CasADi's ``mapaccum`` and evaluated by CasADi's virtual machine with its exact
forward-mode Jacobian; ``least_squares(method="trf", x_scale="jac")`` within
the declared bounds, h(0) started at the first measurement. mopeds (on the
package index, CasADi/IDAS based) installs with ``rkctl[bench]`` but has no
adapter here yet: not measured.
"""

from __future__ import annotations

import statistics
import time

import casadi as ca
import numpy as np

from bench.identify_cases import CASES, trial
from rkctl.identify.fit import fit
from rkctl.identify.problem import fit_model, parameter_scale
from rkctl.identify.uncertainty import Z95, gauss_newton

SEEDS = 20


def _scipy_problem(plant, estimate, eps, N):
    """(residual, jacobian) of single shooting over (x0, θ/scale) for one experiment, as CasADi VM functions."""
    from rkctl.codegen.kernel_specs import model_symbols

    ms = model_symbols(plant, estimate, eps)
    scale = np.array([parameter_scale(plant.parameter(n)) for n in estimate])
    z = ca.SX.sym("z", len(estimate))
    step = ca.Function("f", [ms.x, ms.u, z], [ms.step(ms.x, ms.u, z * ca.DM(scale))])
    v = ca.MX.sym("v", plant.nx + len(estimate))
    U, M, W = ca.MX.sym("U", plant.nu, N), ca.MX.sym("M", plant.nm, N), ca.MX.sym("W", plant.nm, 1)
    X = step.mapaccum("sim", N - 1)(v[:plant.nx], U[:, :N - 1], ca.repmat(v[plant.nx:], 1, N - 1))
    Xall = ca.horzcat(v[:plant.nx], X)
    r = ca.vec((M - Xall) * ca.repmat(W, 1, N))  # both plants' tests here measure the states directly (H = I)
    return ca.Function("r", [v, U, M, W], [r]), ca.Function("J", [v, U, M, W], [ca.jacobian(r, v)]), scale


def _scipy_fit(fr, fj, scale, e, sigma, start, lo, hi):
    from scipy.optimize import least_squares

    W = 1.0 / np.asarray(sigma)
    args = (e.u.T, e.m.T, W)
    v0 = np.concatenate([e.m[0], start / scale])
    lb = np.concatenate([np.full(len(e.m[0]), -np.inf), lo / scale])
    ub = np.concatenate([np.full(len(e.m[0]), np.inf), hi / scale])
    t0 = time.perf_counter()
    sol = least_squares(lambda v: np.array(fr(v, *args)).ravel(), v0, jac=lambda v: np.array(fj(v, *args)),
                        bounds=(lb, ub), method="trf", x_scale="jac")
    sec = time.perf_counter() - t0
    J = sol.jac
    s2 = float(sol.fun @ sol.fun) / (len(sol.fun) - len(v0))
    se = np.sqrt(np.diag(s2 * np.linalg.inv(J.T @ J)))[len(e.m[0]):] * scale
    return sol.x[len(e.m[0]):] * scale, se, sec, bool(sol.success)


def run() -> str:
    try:
        import scipy  # noqa: F401  (rkctl[bench])
    except ModuleNotFoundError:
        return "## Identification\n\nNot measured: scipy is not installed (`pip install 'rkctl[bench]'`, `make bench-deps`).\n"
    case = CASES["tts-3mm"]
    plant = case.load()
    model = fit_model(plant, case.estimate)
    sig = [case.sigma] * plant.nm
    lo = np.array([plant.parameter(n).lo for n in case.estimate])
    hi = np.array([plant.parameter(n).hi for n in case.estimate])
    nom = np.array([plant.parameter(n).value for n in case.estimate])
    half = np.clip(nom * np.where(np.arange(len(nom)) % 2 == 0, 0.5, 1.5), lo, hi)
    fr, fj, scale = _scipy_problem(plant, case.estimate, model.eps, int(case.duration / plant.Ts))
    res = {(tool, s): {"ok": 0, "t": [], "cover": []} for tool in ("rkctl", "scipy") for s in ("50 % off", "far")}
    for seed in range(SEEDS):
        t = trial(case, seed)
        ref = fit(model, t.experiments, sig, t.true, x0=[case.x0])
        se_ref = gauss_newton(ref).se
        for label, start in (("50 % off", half), ("far", t.start)):
            r = fit(model, t.experiments, sig, start, x0=[case.x0])
            gse = gauss_newton(r).se
            _add(res[("rkctl", label)], r.theta, gse, r.seconds, r.converged, ref.theta, se_ref, t.true)
            th, se, sec, ok = _scipy_fit(fr, fj, scale, t.experiments[0], sig, start, lo, hi)
            _add(res[("scipy", label)], th, se, sec, ok, ref.theta, se_ref, t.true)
    lines = ["## Identification: rkctl against scipy least_squares (single shooting)", "",
             f"Three-tank, az13, az32, az10, az20, az30 and h(0), 1200 samples, 3 mm noise, {SEEDS} seeds (bench/identify.py).", "",
             "| tool | start | converged | median solve [ms] | coverage of its GN 95 % interval [%] (per parameter) |",
             "|---|---|---:|---:|---|"]
    for (tool, label), v in res.items():
        cov = 100 * np.mean(v["cover"], axis=0)
        lines.append(f"| {tool} | {label} | {v['ok']}/{SEEDS} | {statistics.median(v['t']) * 1e3:.0f} | "
                     + ", ".join(f"{n} {c:.0f}" for n, c in zip(case.estimate, cov)) + " |")
    r_ms = statistics.median(res[("rkctl", "far")]["t"])
    s_ms = statistics.median(res[("scipy", "far")]["t"])
    lines += ["", f"Median solve from the far start: scipy / rkctl = {s_ms / r_ms:.1f}x. mopeds: not measured (no adapter yet).", ""]
    return "\n".join(lines)


def _add(acc, theta, se, sec, ok, ref, se_ref, true):
    acc["t"].append(sec)
    acc["ok"] += bool(ok and np.all(np.abs(theta - ref) <= 0.05 * se_ref))
    acc["cover"].append(np.abs(theta - true) <= Z95 * se)


if __name__ == "__main__":
    print(run())
