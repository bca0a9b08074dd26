"""D-optimal input design: the schedule that maximises the information about the named parameters.

The information the measurements m[0..N−1] carry about θ, with the initial
state x(0) a nuisance the fit estimates too, is the Fisher matrix of
(x(0), θ) from the exact sensitivities of the RK4 step,

    S[n+1] = ∂x⁺/∂x · S[n] + [0  ∂x⁺/∂θ],   S[0] = [I 0],
    F = Σ_n (W H S[n])ᵀ (W H S[n]),   W = diag(1/σ),

reduced to θ by its Schur complement F_θ = F_θθ − F_θx F_xx⁻¹ F_xθ. The design
maximises log det F_θ over piecewise-constant inputs (one level per clock
period Tc = 0.44/f_hi, the PRBS clock of the same band) within u0 ± a, the
input bounds and the rate limits, keeping the predicted states inside their
bounds (a margin of 2 % of the range, twice the open-loop player's stop margin). Parameters enter as relative changes
(θ = θ_nom·(1 + δ)), so log det F_θ does not depend on their units. The
optimiser is IPOPT with exact gradients (CasADi's reverse mode through the
whole experiment) and a limited-memory Hessian, started from the PRBS of
the same design; its result is never worse than that start at the design point.

The design states what it expects: the 95 % interval widths 2·1.96·√(F_θ⁻¹)ᵢᵢ
at the nominal parameters, and the same for the PRBS it started from.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Sequence

import casadi as ca
import numpy as np

from rkctl.identify.excite import Design, Schedule, prbs
from rkctl.identify.problem import compile_functions, parameter_scale
from rkctl.identify.uncertainty import Z95
from rkctl.plant import Plant

__all__ = ["optimal", "fisher_information", "predicted_widths"]


def _step_info(plant: Plant, estimate: Sequence[str], sigma: np.ndarray, eps: float) -> ca.Function:
    """(x, S, F, u, u_prev) -> (x⁺, S⁺, F + (WHS)ᵀ(WHS)), S: ∂x/∂(x0, δ), δ: relative parameter changes."""
    from rkctl.codegen.kernel_specs import model_symbols

    ms = model_symbols(plant, estimate, eps)
    nx, p = plant.nx, len(estimate)
    nom = np.array([plant.parameter(n).value for n in estimate], float)
    sc = np.array([parameter_scale(plant.parameter(n)) for n in estimate])
    x, u, up = ms.x, ms.u, ca.SX.sym("up", plant.nu)
    d = ca.SX.sym("d", p)
    S = ca.SX.sym("S", nx, nx + p)
    F = ca.SX.sym("F", nx + p, nx + p)
    xn = ms.step(x, u, ca.DM(nom) + ca.DM(sc) * d)
    A, P = ca.jacobian(xn, x), ca.jacobian(xn, d)
    WH = ca.mtimes(ca.diag(ca.DM(1.0 / sigma)), ca.jacobian(plant.h(x, up), x))
    G = ca.mtimes(WH, S)
    Sn = ca.horzcat(ca.mtimes(A, S[:, :nx]), ca.mtimes(A, S[:, nx:]) + P)
    f = ca.Function("info", [x, S, F, u, up, d], [xn, Sn, F + ca.mtimes(G.T, G)])
    return f, nom, sc


def _schur(F: ca.MX, nx: int) -> ca.MX:
    Fxx, Fxt, Ftt = F[:nx, :nx], F[:nx, nx:], F[nx:, nx:]
    return Ftt - ca.mtimes(Fxt.T, ca.solve(Fxx, Fxt))


def fisher_information(plant: Plant, estimate: Sequence[str], u: np.ndarray, x0: Sequence[float], sigma: Sequence[float],
                       *, eps: float | None = None, u_before: Sequence[float] | None = None) -> np.ndarray:
    """F_θ of an experiment at the plant's nominal parameters, per relative parameter change [-].

    Parameters
    ----------
    plant : Plant
        The declaration (nominal parameters: the design point).
    estimate : sequence of str
        The parameters.
    u : ndarray (N, nu)
        The inputs [input units].
    x0 : sequence (nx,)
        Initial state [state units].
    sigma : sequence (nm,)
        Measurement noise standard deviations [measurement units].
    eps : float, optional
        Smoothing width [state units] (default: the plant's).
    u_before : sequence (nu,), optional
        u[−1] [input units] (default u[0]).
    """
    f, _, _ = _step_info(plant, estimate, np.asarray(sigma, float), plant.eps if eps is None else eps)
    nx, p = plant.nx, len(estimate)
    U = np.asarray(u, float)
    Up = np.vstack([U[:1] if u_before is None else np.asarray(u_before, float)[None, :], U[:-1]])
    acc = f.mapaccum("acc", len(U), 3)
    _, _, Fs = acc(np.asarray(x0, float), np.hstack([np.eye(nx), np.zeros((nx, p))]), np.zeros((nx + p, nx + p)), U.T, Up.T, np.zeros(p))
    F = np.array(Fs[:, -(nx + p):])
    Fxx, Fxt, Ftt = F[:nx, :nx], F[:nx, nx:], F[nx:, nx:]
    return Ftt - Fxt.T @ np.linalg.solve(Fxx, Fxt)


def predicted_widths(F: np.ndarray, theta: Sequence[float]) -> np.ndarray:
    """95 % interval widths 2·1.96·√(F⁻¹)ᵢᵢ from a Fisher matrix in relative changes, in parameter units.

    Parameters
    ----------
    F : ndarray (p, p)
        Fisher matrix of the relative changes (:func:`fisher_information`) [-].
    theta : sequence (p,)
        The parameters' scales (their nominal values) [parameter units].
    """
    return 2 * Z95 * np.sqrt(np.diag(np.linalg.inv(F))) * np.abs(np.asarray(theta, float))


def _objective(plant: Plant, estimate: Sequence[str], d: Design, x0: Sequence[float], sig: np.ndarray, eps: float,
               Tc: int, margin: float, rho: float) -> ca.Function:
    """V (nu·K levels, column-major) -> −log det F_θ + ρ·(state excursions beyond the margin, relative, squared)."""
    f, _, _ = _step_info(plant, estimate, sig, eps)
    N, nu, nx, p = d.N, len(d.names), plant.nx, len(estimate)
    K = -(-N // Tc)
    v = ca.MX.sym("v", nu * K)
    V = ca.reshape(v, nu, K)
    U = ca.mtimes(V, ca.DM(np.kron(np.eye(K), np.ones((1, Tc)))[:, :N]))
    Up = ca.horzcat(ca.DM(d.u0), U[:, :N - 1])
    X, _, Fs = f.mapaccum("acc", N, 3)(ca.DM(x0), ca.DM(np.hstack([np.eye(nx), np.zeros((nx, p))])),
                                       ca.DM.zeros(nx + p, nx + p), U, Up, ca.DM.zeros(p))
    pen = 0
    for i, s in enumerate(plant.states):
        if math.isfinite(s.lo) and math.isfinite(s.hi):
            span = s.hi - s.lo
            over = ca.fmax(0, X[i, :] - (s.hi - margin * span)) / span
            under = ca.fmax(0, (s.lo + margin * span) - X[i, :]) / span
            pen = pen + ca.sumsqr(over) + ca.sumsqr(under)
    obj = -ca.log(ca.det(_schur(Fs[:, -(nx + p):], nx))) + rho * pen
    return ca.Function(f"{plant.name}_design", [v], [obj], ["v"], ["J"])


def _rate_constraints(d: Design, K: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows of D·v within ±du_max: consecutive levels of each input (v column-major, nu x K)."""
    nu = len(d.names)
    rows, lim = [], []
    for j in range(nu):
        if math.isfinite(d.du_max[j]):
            for k in range(K - 1):
                r = np.zeros(nu * K)
                r[k * nu + j], r[(k + 1) * nu + j] = -1.0, 1.0
                rows.append(r)
                lim.append(d.du_max[j])
    return (np.array(rows) if rows else np.zeros((0, nu * K))), np.array(lim)


def optimal(plant: Plant, estimate: Sequence[str], d: Design, x0: Sequence[float], sigma: Sequence[float], *,
            eps: float | None = None, max_iter: int = 300, margin: float = 0.02, rho: float = 1e4,
            cache_dir: str | Path | None = None) -> Schedule:
    """The D-optimal schedule (see the module docstring).

    Parameters
    ----------
    plant : Plant
        The declaration (nominal parameters: the design point).
    estimate : sequence of str
        Parameters to learn about.
    d : Design
        Operating point, amplitude, band (its f_hi gives the clock), duration, rate limits, seed (the PRBS start).
    x0 : sequence (nx,)
        Where the experiment starts [state units].
    sigma : sequence (nm,)
        Measurement noise standard deviations [measurement units] (the declared R).
    eps : float, optional
        Smoothing width [state units] (default: the plant's).
    max_iter : int
        IPOPT iterations.
    margin : float
        Predicted states stay this fraction of their range inside their bounds [-].
    rho : float
        Weight of the squared relative state excursions beyond the margin [-].
    cache_dir : path, optional
        Library cache root of the compiled objective.
    """
    t0 = time.perf_counter()
    eps = plant.eps if eps is None else float(eps)
    start = prbs(d)
    Tc = max(1, int(round(start.info["clock_period_s"] / d.Ts)))
    N, nu = d.N, len(d.names)
    K = -(-N // Tc)
    sig = np.asarray(sigma, float)
    obj = _objective(plant, estimate, d, x0, sig, eps, Tc, margin, rho)
    lib = compile_functions(f"{plant.name}_design", [obj, obj.reverse(1)], cache_dir)
    ext = ca.external(obj.name(), str(lib))
    v = ca.MX.sym("v", nu * K)
    D, lim = _rate_constraints(d, K)
    nlp = {"x": v, "f": ext(v)}
    if len(lim):
        nlp["g"] = ca.mtimes(ca.DM(D), v)
    solver = ca.nlpsol("design", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": max_iter,
                                                "ipopt.tol": 1e-6, "ipopt.hessian_approximation": "limited-memory",
                                                "ipopt.sb": "yes"})
    v0 = start.u[::Tc][:K].T.ravel(order="F")
    lo = np.tile(d.u0 - d.amplitude, K)
    hi = np.tile(d.u0 + d.amplitude, K)
    args = {"x0": v0, "lbx": lo, "ubx": hi}
    if len(lim):
        args.update(lbg=-lim, ubg=lim)
    sol = solver(**args)
    Vopt = np.clip(np.array(sol["x"]).ravel(), lo, hi).reshape(K, nu)
    u = np.repeat(Vopt, Tc, axis=0)[:N]
    return _designed(plant, estimate, d, x0, sig, eps, start, u, Tc, solver.stats()["return_status"], time.perf_counter() - t0)


def _designed(plant: Plant, estimate: Sequence[str], d: Design, x0: Sequence[float], sig: np.ndarray, eps: float,
              start: Schedule, u: np.ndarray, Tc: int, status: str, seconds: float) -> Schedule:
    """The schedule with what it predicts beside the PRBS it started from (the start if it is no better)."""
    _, nom, sc = _step_info(plant, estimate, sig, eps)
    F_opt = fisher_information(plant, estimate, u, x0, sig, eps=eps, u_before=d.u0)
    F_prbs = fisher_information(plant, estimate, start.u, x0, sig, eps=eps, u_before=d.u0)
    if not np.linalg.slogdet(F_opt)[1] >= np.linalg.slogdet(F_prbs)[1]:  # never worse than the start
        u, F_opt, status = start.u, F_prbs, status + " (no better than the PRBS start: kept it)"
    info = {
        "estimate": list(estimate), "clock_period_s": Tc * d.Ts, "design_point": dict(zip(estimate, nom.tolist())),
        "sigma": sig.tolist(), "x0": [float(v) for v in x0],
        "predicted_width": dict(zip(estimate, predicted_widths(F_opt, sc).tolist())),
        "prbs_width": dict(zip(estimate, predicted_widths(F_prbs, sc).tolist())),
        "predicted_corr_max": _max_corr(F_opt), "prbs_corr_max": _max_corr(F_prbs),
        "log_det_gain": float(np.linalg.slogdet(F_opt)[1] - np.linalg.slogdet(F_prbs)[1]),
        "solver": status, "seconds": seconds,
    }
    return Schedule(np.arange(d.N) * d.Ts, u, "optimal", d, info)


def _max_corr(F: np.ndarray) -> float:
    C = np.linalg.inv(F)
    s = np.sqrt(np.diag(C))
    R = C / np.outer(s, s)
    return float(np.max(np.abs(R - np.eye(len(s))))) if len(s) > 1 else 0.0
