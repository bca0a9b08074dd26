"""The fit: weighted least squares by multiple shooting over the RK4 step, solved by constrained Gauss-Newton.

Unknowns: the estimated parameters θ (scaled, z = θ / scale) and, per
experiment, a node state s[n] at every sample (its first one is the initial
state x(0), estimated too). The problem is

    min ½ Σ_e Σ_n ‖w ∘ (m_e[n] − h(s_e[n], u_e[n−1]))‖²
    s.t. s_e[n+1] = F(s_e[n], u_e[n], θ),  lo ≤ θ ≤ hi,

with w = 1/σ per measurement channel (the declared noise R = σ²; missing
values have weight 0). Each iteration linearises it at the nodes and
eliminates the node deviations by the condensing recursion
(:mod:`rkctl.identify.problem`), which leaves a dense least-squares problem in
(ds_e[0], dz) only: nx per experiment plus p unknowns, whatever the number of
samples. The step is a Levenberg-Marquardt step of that problem with the
parameter bounds held by an active set; it updates every node, so the
defects close as the fit converges (the lifted Gauss-Newton method of
multiple shooting). A step is accepted when it lowers the merit
½‖r‖² + ν·Σ|d|/scale (ν adapts to the defects' multipliers); otherwise the
damping grows and the step is halved.

The nodes start at the data: a free simulation of the model at the start
parameters, moved onto the measurements wherever they say something
(the least-norm correction through ∂h/∂x), so measured states start at their
measurements and unmeasured ones where the model puts them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from rkctl.identify.experiment import Chunks, Experiment
from rkctl.identify.problem import FitModel

__all__ = ["FitOptions", "FitResult", "fit"]


@dataclass(frozen=True)
class FitOptions:
    """Stopping rules of the Gauss-Newton iteration.

    Attributes
    ----------
    max_iterations : int
        Iterations before giving up.
    tol : float
        Converged when a full Gauss-Newton step changes the estimates by less than √tol
        standard errors (its decrement δᵀJᵀJδ below tol·s², s² the reduced χ²) and the mean
        defect is below 1e-7 of the state ranges.
    mu0 : float
        Initial Marquardt damping (relative to the diagonal of JᵀJ).
    """

    max_iterations: int = 80
    tol: float = 1e-3
    mu0: float = 1e-4


@dataclass
class FitResult:
    """A converged (or not) fit.

    Attributes
    ----------
    model : FitModel
        What was fitted.
    experiments : tuple of Experiment
        The data.
    sigma : ndarray (nm,)
        The noise standard deviations the residuals are weighted by [measurement units].
    theta : ndarray (p,)
        Estimates [parameter units], in the order of ``model.estimate``.
    x0 : ndarray (E, nx)
        Estimated initial states, one row per experiment [state units].
    jacobian : ndarray (n_obs, E·nx + p)
        ∂(weighted residuals)/∂(x0 of each experiment, θ) at the estimate, in physical units [1/unit].
    simulated : tuple of ndarray (N_e, nm)
        The model's measurements from x0 with θ (free simulation) [measurement units].
    states : tuple of ndarray (N_e, nx)
        The model's states of that simulation [state units].
    cost : float
        ½ Σ (w ∘ residual)² at the estimate [-].
    n_obs : int
        Number of measured values.
    iterations : int
        Gauss-Newton iterations.
    converged : bool
        The stopping rule was met.
    message : str
        Why it stopped.
    seconds : float
        Wall time of the solve [s].
    at_bound : tuple of bool
        Per parameter: the estimate sits at a declared bound.
    """

    model: FitModel
    experiments: tuple[Experiment, ...]
    sigma: np.ndarray
    theta: np.ndarray
    x0: np.ndarray
    jacobian: np.ndarray
    simulated: tuple[np.ndarray, ...]
    states: tuple[np.ndarray, ...]
    cost: float
    n_obs: int
    iterations: int
    converged: bool
    message: str
    seconds: float
    at_bound: tuple[bool, ...] = field(default_factory=tuple)

    @property
    def residuals(self) -> tuple[np.ndarray, ...]:
        """Measured minus simulated per experiment, (N_e, nm) [measurement units]; NaN where missing."""
        return tuple(e.m - s for e, s in zip(self.experiments, self.simulated))


def _state_scale(model: FitModel) -> np.ndarray:
    """Per state: its declared range, else 1 [state units] (the merit's defect scale)."""
    out = []
    for s in model.plant.states:
        span = s.hi - s.lo
        out.append(span if np.isfinite(span) and span > 0 else 1.0)
    return np.array(out)


def _initial_nodes(work: Chunks, z: np.ndarray, x0: np.ndarray, onto_data: bool = True) -> None:
    """Nodes from a free simulation at z, moved onto the measurements (least-norm, through ∂h/∂x)."""
    X, _ = work.simulate(z, x0)
    work.S[: work.N] = X
    if not onto_data:
        work.S[work.N:] = work.S[work.N - 1]
        return
    h, H = work.measure(work.S)
    w = work.W[: work.N]
    resid = w * (work.Md[: work.N] - h)
    WH = w[:, :, None] * H
    dx = np.einsum("nij,nj->ni", np.linalg.pinv(WH, rcond=1e-10), resid)
    work.S[: work.N] += dx
    work.S[work.N:] = work.S[work.N - 1]


def _assemble(works: Sequence[Chunks], nx: int, p: int) -> tuple[np.ndarray, np.ndarray]:
    """The condensed least-squares problem: J (rows, E·nx + p) and g (rows), from the last linearisation."""
    E = len(works)
    Js, gs = [], []
    for e, w in enumerate(works):
        rows = w.rows[: w.N]  # (N, ncol, nm)
        keep = w.W[: w.N] > 0  # (N, nm)
        R = rows.transpose(0, 2, 1)[keep]  # (obs, ncol)
        J = np.zeros((R.shape[0], E * nx + p))
        J[:, e * nx:(e + 1) * nx] = R[:, :nx]
        J[:, E * nx:] = R[:, nx:nx + p]
        Js.append(J)
        gs.append(R[:, -1])
    return np.vstack(Js), np.concatenate(gs)


def _bounded_step(JtJ: np.ndarray, Jtg: np.ndarray, mu: float, z: np.ndarray, lo: np.ndarray, hi: np.ndarray, off: int) -> np.ndarray:
    """The damped Gauss-Newton step with z + dz held in [lo, hi] by an active set (parameters sit after ``off`` unknowns)."""
    n = len(Jtg)
    d = np.diag(JtJ).copy()
    d[d <= 0] = 1.0
    A = JtJ + mu * np.diag(d)
    fixed: dict[int, float] = {}
    for _ in range(len(z) + 1):
        free = [i for i in range(n) if i not in fixed]
        step = np.zeros(n)
        for i, v in fixed.items():
            step[i] = v
        rhs = Jtg[free] - A[np.ix_(free, list(fixed))] @ np.array(list(fixed.values())) if fixed else Jtg[free]
        step[free] = np.linalg.solve(A[np.ix_(free, free)], rhs)
        new = z + step[off:]
        viol = np.maximum(lo - new, new - hi)
        viol[[i - off for i in fixed]] = -np.inf
        j = int(np.argmax(viol))
        if viol[j] <= 0:
            return step
        fixed[off + j] = float(np.clip(new[j], lo[j], hi[j]) - z[j])
    return step


def _current(works: Sequence[Chunks], xscale: np.ndarray) -> tuple[float, float]:
    """(½‖r‖², Σ|d|/scale) at the last linearisation."""
    f = sum(0.5 * float(np.sum(w.R[: w.N] ** 2)) for w in works)
    h = sum(float(np.sum(np.abs(w.D[: w.N - 1]) / xscale)) for w in works)
    return f, h


def _node_steps(works: Sequence[Chunks], step: np.ndarray, nx: int) -> list[np.ndarray]:
    """The node changes of the full step, M[n]·[ds0; dz; 1] per experiment (N, nx)."""
    E = len(works)
    out = []
    for e, w in enumerate(works):
        v = np.concatenate([step[e * nx:(e + 1) * nx], step[E * nx:], [1.0]])
        out.append(np.einsum("nkj,k->nj", w.Ms[: w.N], v))
    return out


def fit(
    model: FitModel,
    experiments: Sequence[Experiment],
    sigma: Sequence[float],
    theta0: Sequence[float],
    *,
    x0: Sequence[Sequence[float]] | None = None,
    fixed: Mapping[str, float] | None = None,
    nodes: Sequence[np.ndarray] | None = None,
    init: str = "data",
    options: FitOptions = FitOptions(),
) -> FitResult:
    """Fit ``model.estimate`` and the initial states to the experiments.

    Parameters
    ----------
    model : FitModel
        The compiled fit functions (:func:`rkctl.identify.problem.fit_model`).
    experiments : sequence of Experiment
        One or more experiments; θ is shared, each has its own initial state.
    sigma : sequence of float (nm,)
        Measurement noise standard deviation per channel [measurement units] (R = σ²).
    theta0 : sequence of float (p,)
        Start [parameter units]; clipped into the declared bounds.
    x0 : sequence of (nx,), optional
        Per experiment, where the unmeasured states start [state units] (default:
        the plant's nominal point); the measured ones start at their measurements.
    fixed : mapping, optional
        Estimated parameters held at a value instead [parameter units] (profile likelihood).
    nodes : sequence of ndarray (N_e, nx), optional
        Start nodes per experiment [state units] (a warm start, e.g. :attr:`FitResult.states`); replaces ``x0``.
    init : {"data", "simulation"}
        Without ``nodes``: start the nodes at the measurements (default), or on the free
        simulation from ``x0`` with ``theta0`` (a warm start from a close estimate).
    options : FitOptions
        Stopping rules.
    """
    t_start = time.perf_counter()
    exps = tuple(experiments)
    if not exps:
        raise ValueError("experiments: give at least one")
    nx, p, E = model.nx, model.p, len(exps)
    sig = np.asarray(sigma, float)
    if sig.shape != (model.nm,) or not np.all(np.isfinite(sig)) or np.any(sig <= 0):
        raise ValueError(f"sigma: expected {model.nm} finite noise levels > 0 [measurement units], got {sigma!r}")
    lo, hi = _scaled_bounds(model)
    for name, value in (fixed or {}).items():
        if name not in model.estimate:
            raise ValueError(f"fixed: {name!r} is not an estimated parameter ({', '.join(model.estimate)})")
        i = model.estimate.index(name)
        lo[i] = hi[i] = float(value) / model.scale[i]
    z = np.clip(np.asarray(theta0, float) / model.scale, lo, hi)
    works = [Chunks(model, e, sig) for e in exps]
    if nodes is not None:
        for w, S in zip(works, nodes):
            w.S[: w.N] = S
            w.S[w.N:] = S[-1]
    else:
        starts = np.tile(np.asarray(model.plant.x_nominal, float), (E, 1)) if x0 is None else np.asarray(x0, float)
        for w, xs in zip(works, starts):
            _initial_nodes(w, z, xs, onto_data=init == "data")
    z, iters, converged, message = _iterate(works, z, lo, hi, model, options)
    return _result(model, exps, sig, works, z, lo, hi, iters, converged, message, time.perf_counter() - t_start)


def _scaled_bounds(model: FitModel) -> tuple[np.ndarray, np.ndarray]:
    qs = [model.plant.parameter(n) for n in model.estimate]
    return np.array([q.lo for q in qs]) / model.scale, np.array([q.hi for q in qs]) / model.scale


def _acceptable(ft: float, ht: float, f: float, h: float, filt: list[tuple[float, float]], pred: float, feasible: float,
                gamma: float = 1e-5) -> bool:
    """Filter test with a switch to Armijo's rule near feasibility.

    Far from feasibility (mean defect above ``feasible``), the trial (cost,
    defect) pair must improve on the current one and on every pair in the
    filter; near it, where the step is an optimality step, the cost must fall
    by at least 1e-4 of the decrease ``pred`` the linear model predicts and
    the defects stay small.
    """
    if not (np.isfinite(ft) and np.isfinite(ht)):
        return False
    if h <= feasible and pred > 0:
        return ft <= f - 1e-4 * pred and ht <= 10 * max(h, feasible)
    for fi, hi in [(f, h), *filt]:
        if not (ht <= (1 - gamma) * hi or ft <= fi - gamma * hi):
            return False
    return True


def _set_trial(works: list[Chunks], base: list[np.ndarray], ds: list[np.ndarray], zt: np.ndarray, alpha: float, single: bool, nx: int) -> None:
    """Nodes of the trial step and its linearisation: the lifted step, or (single shooting) a free simulation."""
    for w, S0, d in zip(works, base, ds):
        if single:
            X, _ = w.simulate(zt, S0[0] + alpha * d[0])
            w.S[: w.N] = X
        else:
            w.S[: w.N] = S0[: w.N] + alpha * d
        w.S[w.N:] = w.S[w.N - 1]
        w.linearize(zt)


def _iterate(works: list[Chunks], z: np.ndarray, lo: np.ndarray, hi: np.ndarray, model: FitModel,
             options: FitOptions) -> tuple[np.ndarray, int, bool, str]:
    """The Gauss-Newton iterations with a filter line search; nodes are updated in place.

    Every trial point is linearised at once (its cost and defects come with
    it), so an accepted step costs one pass over the data. Once the defects
    are nearly closed (mean below 1e-4 of the state ranges) and a step moves
    the estimates by less than one standard error, or after a third of the
    iterations, the nodes are put on the free simulation and the last steps
    are single shooting (Armijo's rule on the cost): near a kink of the
    smoothed square root the lifted steps can cycle at a fraction of a
    standard error.
    Converged when a full step's Gauss-Newton decrement δᵀJᵀJδ is below
    ``tol``·s² (a step far below one standard error) with the defects closed.
    Returns (z, iterations, converged, message).
    """
    nx, E = model.nx, len(works)
    xscale = _state_scale(model)
    n_nodes = sum(w.N for w in works)
    n_obs = max(sum(int((w.W[: w.N] > 0).sum()) for w in works), 1)
    feasible = 1e-7 * n_nodes
    mu, single = options.mu0, False
    filt: list[tuple[float, float]] = []
    for w in works:
        w.linearize(z)
    for it in range(1, options.max_iterations + 1):
        J, g = _assemble(works, nx, model.p)
        f, h = _current(works, xscale)
        JtJ = J.T @ J
        step = _bounded_step(JtJ, J.T @ g, mu, z, lo, hi, E * nx)
        lin = g - J @ step
        pred = f - 0.5 * float(lin @ lin)  # the linear model's decrease of ½‖r‖² (its defects closed)
        ds = _node_steps(works, step, nx)
        base = [w.S.copy() for w in works]
        alpha = 1.0
        for _ in range(30):
            zt = z + alpha * step[E * nx:]
            _set_trial(works, base, ds, zt, alpha, single, nx)
            ft, ht = _current(works, xscale)
            if _acceptable(ft, ht, f, h, filt, alpha * pred, feasible):
                break
            alpha *= 0.5
        else:
            for w, S0 in zip(works, base):
                w.S[:] = S0
            return z, it, False, "the line search found no acceptable step"
        if ft > f:  # a step that bought feasibility with cost: never come back to this pair
            filt.append((f, h))
        z = zt
        mu = max(mu * 0.3, 1e-12) if alpha == 1.0 else min(mu * 10.0, 1e6)
        decrement = float(step @ JtJ @ step)
        s2 = max(2.0 * ft / n_obs, 1e-300)
        if alpha == 1.0 and decrement < options.tol * s2 and ht < feasible:
            return z, it, True, "converged"
        if not single and ((ht < 1e3 * feasible and decrement < s2) or it >= options.max_iterations // 3):
            single = True
            _set_trial(works, [w.S.copy() for w in works], [np.zeros((w.N, nx)) for w in works], z, 0.0, True, nx)
    return z, options.max_iterations, False, f"not converged in {options.max_iterations} iterations"


def _result(model: FitModel, exps: tuple[Experiment, ...], sig: np.ndarray, works: list[Chunks], z: np.ndarray,
            lo: np.ndarray, hi: np.ndarray, iters: int, converged: bool, message: str, seconds: float) -> FitResult:
    """Free simulations from the estimated x0 and the single-shooting Jacobian at the estimate, in physical units."""
    nx, p, E = model.nx, model.p, len(works)
    x0 = np.array([w.S[0].copy() for w in works])
    sims, states, cost, n_obs = [], [], 0.0, 0
    for w in works:  # nodes on the free trajectory: the condensed rows are then the single-shooting Jacobian
        X, mm = w.simulate(z, w.S[0])
        w.S[: w.N] = X
        w.S[w.N:] = X[-1]
        w.linearize(z)
        sims.append(mm)
        states.append(X)
        cost += 0.5 * float(np.sum(w.R[: w.N] ** 2))
        n_obs += int((w.W[: w.N] > 0).sum())
    J, _ = _assemble(works, nx, p)
    J[:, E * nx:] /= model.scale  # ∂r/∂θ = ∂r/∂z / scale
    theta = z * model.scale
    at = tuple(bool(abs(v - a) <= 1e-9 * max(1, abs(a)) or abs(v - b) <= 1e-9 * max(1, abs(b))) for v, a, b in zip(z, lo, hi))
    return FitResult(model, exps, sig, theta, x0, J, tuple(sims), tuple(states), cost, n_obs, iters, converged, message, seconds, at)
