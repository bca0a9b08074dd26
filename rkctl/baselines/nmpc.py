"""Nonlinear MPC baseline: the exact minimiser of objective (37), by IPOPT, every sample.

RK-NARMA-L2 and RK-GPC take *one* Gauss-Newton step (eq. 39-41) on

    F(u) = Σ_{k=1..K} Σ_q (r_q[n+k] − ŷ_q[n+k](u))² + Σ_r λ_r (u_r − u_r[n−1])²,

with u held over the horizon (eq. 18) and ŷ from the RK4 controller model at
(x̂[n], θ̂[n]). This controller solves the same problem to convergence,

    min_u F(u)   subject to   u_lo <= u <= u_hi,

with CasADi's ``nlpsol("ipopt")`` on the *same* model: RK_model is rebuilt in
CasADi from the plant declaration with the manifest's θ and ε and checked
against the compiled kernels (:mod:`rkctl.baselines.symbolic`); θ, x̂, u[n−1] and the
reference preview are NLP parameters, so the problem is built once. IPOPT
gets exact gradients and Hessians by AD.

Numerics (documented choices):

- The decision variable is scaled to v = (u − u_lo)/(u_hi − u_lo) ∈ [0, 1] and
  the objective by 1/Σ_r λ_r (u_hi − u_lo)²; unscaled, F is O(1e-6) on the
  TTS and IPOPT's absolute tolerances would stop far from the optimum.
- Warm start from u[n−1] (the previous optimum).
- After IPOPT, a short projected-Newton polish with the exact Hessian
  (inputs within 1e-9 scaled of a bound snapped onto it, at most three
  steps, each kept only if F falls): an interior-point method stops *near*
  an active bound and at its tolerance; the polish takes the answer to the
  rounding level of F without changing which minimiser IPOPT found.
- Printing is suppressed; the per-step wall time is the whole solve,
  measured by the runner like every other controller (milliseconds).

Unlike the Gauss-Newton controllers the horizon is not limited to the
generated kernels' ``kmax``: the study uses it to show what a longer horizon
buys.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from rkctl.control.base import ControlStep, as_initial_command

from rkctl.model.kernels import Kernels
from rkctl.settings import Settings
from rkctl.settings.consumers import settings_of, uses_settings
from rkctl.baselines.symbolic import SymbolicModel, symbolic_model

__all__ = ["NMPCController", "SolveStats", "MAX_HORIZON"]

#: Largest horizon accepted [samples] (the NLP is built symbolically, K steps deep).
MAX_HORIZON = 200
#: Distance to a bound (scaled units) under which the solution is snapped onto it when that helps.
SNAP = 1e-9
#: Newton refinement steps after IPOPT (each kept only if F decreases).
POLISH_STEPS = 3


@dataclass(frozen=True)
class SolveStats:
    """IPOPT's report of one solve."""

    success: bool
    status: str
    iterations: int
    objective: float  #: F(u[n]) of eq. (37), unscaled [output unit²]


@uses_settings("nmpc")
class NMPCController:
    """IPOPT on eq. (37) with the RK4 model, input held over the horizon.

    The horizon may exceed the generated kernels' kmax (up to :data:`MAX_HORIZON`);
    ``nmpc_tol`` None is IPOPT's tolerance 1e-12 on the scaled problem.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the controller model (its declaration is rebuilt in CasADi).
    u_init : array_like (nu,)
        u[−1] [input units].
    settings : Settings, optional
        Resolved settings (default: the plant's declared ones); keyword settings below override them.
    max_iter : int
        IPOPT iteration limit per sample.
    model : SymbolicModel, optional
        An already rebuilt model (saves the rebuild and check).

    Attributes
    ----------
    last : ControlStep
        ``ustar`` = the warm start u[n−1], ``du`` = u[n] − u[n−1];
        ``ill_conditioned`` is set when IPOPT did not report success.
    stats : SolveStats
        Of the last solve.
    """

    name = "nmpc"

    def __init__(self, kernels: Kernels, *, u_init: object, settings: Settings | None = None, max_iter: int = 200,
                 model: SymbolicModel | None = None, **overrides: object):
        self.settings = st = settings_of(kernels.manifest, settings, overrides, self.SETTINGS)  # type: ignore[attr-defined]
        if st.horizon > MAX_HORIZON:
            raise ValueError(f"horizon: NMPC prediction horizon must be an integer in 1..{MAX_HORIZON} [samples], got {st.horizon!r}")
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise ValueError(f"max_iter: IPOPT iteration limit must be an integer >= 1, got {max_iter!r}")
        tol = 1e-12 if st.nmpc_tol is None else st.nmpc_tol
        self.kernels = kernels
        self.K = st.horizon
        nu, ny = kernels.nu, kernels.ny
        self.lam, self.y_scale, self.du_max = st.lam, st.y_scale, st.du_max
        self.lo, self.hi = list(kernels.u_lo), list(kernels.u_hi)
        self.u_prev: list[float] = as_initial_command(u_init, kernels)
        self.model = model if model is not None else symbolic_model(kernels)
        finite = all(math.isfinite(a) and math.isfinite(b) for a, b in zip(self.lo, self.hi))
        self._off = np.array(self.lo if finite else [0.0] * nu)
        self._span = np.array([b - a for a, b in zip(self.lo, self.hi)] if finite else [1.0] * nu)
        self._fscale = 1.0 / sum(l * s * s for l, s in zip(self.lam, self._span)) if finite else 1.0
        self._vlo = [(a - o) / s for a, o, s in zip(self.lo, self._off, self._span)]
        self._vhi = [(b - o) / s for b, o, s in zip(self.hi, self._off, self._span)]

        x = ca.SX.sym("x", kernels.nx)
        th = ca.SX.sym("theta", kernels.ntheta)
        up = ca.SX.sym("u_prev", nu)
        r = ca.SX.sym("r", self.K * ny)
        v = ca.SX.sym("v", nu)
        u = ca.DM(self._off) + ca.DM(self._span) * v
        F = self._objective_expr(x, th, u, up, r)
        self._F = ca.Function("nmpc_objective", [x, th, v, up, r], [F])
        opts = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": float(tol),
            "ipopt.max_iter": int(max_iter),
        }
        fs = self._fscale * F
        pp = ca.vertcat(x, th, up, r)
        self._fgh = ca.Function("nmpc_fgh", [v, pp], [fs, ca.gradient(fs, v), ca.hessian(fs, v)[0]])
        self._solver = ca.nlpsol("nmpc", "ipopt", {"x": v, "p": ca.vertcat(x, th, up, r), "f": self._fscale * F}, opts)
        self.last: ControlStep | None = None
        self.stats: SolveStats | None = None

    def _objective_expr(self, x: ca.SX, th: ca.SX, u: ca.SX, up: ca.SX, r: ca.SX) -> ca.SX:
        Y = self.model.predict_expr(x, u, th, self.K)
        if all(s == 1.0 for s in self.y_scale):  # the paper's objective, as it always was
            F = ca.sumsqr(r - Y)
        else:
            ny = self.kernels.ny
            w = ca.DM([1.0 / (self.y_scale[i % ny] ** 2) for i in range(self.K * ny)])
            F = ca.dot(w, (r - Y) ** 2)
        for j in range(self.kernels.nu):
            F = F + self.lam[j] * (u[j] - up[j]) ** 2
        return F

    def _to_v(self, u: Sequence[float]) -> list[float]:
        return [(uj - o) / s for uj, o, s in zip(u, self._off, self._span)]

    def _to_u(self, v: Sequence[float]) -> list[float]:
        return [min(max(float(o + s * vj), lo), hi) for vj, o, s, lo, hi in zip(v, self._off, self._span, self.lo, self.hi)]

    def objective(self, x_hat: Sequence[float], theta: Sequence[float], u: Sequence[float], u_prev: Sequence[float], r_preview: Sequence[float]) -> float:
        """F(u) of eq. (37) with this controller's model and horizon [output unit²]."""
        return float(self._F(list(x_hat), list(theta), self._to_v(u), list(u_prev), list(r_preview)))

    def make_step(self, x_hat: Sequence[float], theta: Sequence[float], r_preview: Sequence[float]) -> list[float]:
        """u[n] = argmin F(u) over the input box, from x̂[n], θ̂[n] and r[n+1..n+K].

        Parameters
        ----------
        x_hat : sequence (nx,)
            State estimate [state units].
        theta : sequence (nθ,)
            Parameter estimate.
        r_preview : sequence (K·ny,)
            r[n+1], ..., r[n+K], k-major [output units].

        Returns
        -------
        list of float
            u[n], finite and within the input bounds.
        """
        k = self.kernels
        if len(r_preview) != self.K * k.ny:
            raise ValueError(f"r_preview: expected K*ny = {self.K * k.ny} values (r[n+1..n+{self.K}]), got {len(r_preview)}")
        up = list(self.u_prev)
        p = [*x_hat, *theta, *up, *r_preview]
        vlo, vhi = self._box(up)
        sol = self._solver(x0=self._to_v(up), p=p, lbx=vlo, ubx=vhi)
        st = self._solver.stats()
        v = [float(a) for a in np.asarray(sol["x"]).ravel()]
        fallback = not all(math.isfinite(a) for a in v)
        if fallback:
            u = [min(max(a, lo), hi) for a, lo, hi in zip(up, self.lo, self.hi)]
        else:
            v = self._polish(v, p, vlo, vhi)
            u = self._to_u(v)
        F = self.objective(x_hat, theta, u, up, r_preview)
        self.stats = SolveStats(bool(st.get("success", False)), str(st.get("return_status", "")), int(st.get("iter_count", -1)), F)
        self.last = ControlStep(
            tuple(u), tuple(up), tuple(a - b for a, b in zip(u, up)),
            tuple(a <= lo or a >= hi for a, lo, hi in zip(u, self.lo, self.hi)),
            not self.stats.success, fallback,
        )
        self.u_prev = u
        return u

    def _box(self, up: Sequence[float]) -> tuple[list[float], list[float]]:
        """The input box of this sample in scaled units: the bounds, narrowed by the rate limits around u[n−1]."""
        if all(math.isinf(d) for d in self.du_max):
            return self._vlo, self._vhi
        lo = self._to_v([max(a, b - d) for a, b, d in zip(self.lo, up, self.du_max)])
        hi = self._to_v([min(a, b + d) for a, b, d in zip(self.hi, up, self.du_max)])
        return lo, hi

    def _polish(self, v: list[float], p: list[float], lo: list[float], hi: list[float]) -> list[float]:
        """Projected Newton steps on IPOPT's answer (exact Hessian), kept only where F falls.

        IPOPT stops at its tolerance, and an interior-point iterate sits just
        inside an active bound. Inputs within :data:`SNAP` of a bound are put
        on it; then up to :data:`POLISH_STEPS` Newton steps on the inputs that
        are not held by an active bound, projected onto the box, each accepted
        only if the objective decreases. This takes the answer to the
        rounding level of F without changing which minimiser IPOPT found.
        """
        nu = len(v)
        best = [min(max(a, l), h) for a, l, h in zip(v, lo, hi)]
        for j in range(nu):
            for b in (lo[j], hi[j]):
                if abs(best[j] - b) <= SNAP:
                    best[j] = b
        fbest, g, H = self._fgh(best, p)
        fbest = float(fbest)
        fv = float(self._fgh(v, p)[0])
        if fv < fbest:
            best, fbest = [min(max(a, l), h) for a, l, h in zip(v, lo, hi)], fv
        for _ in range(POLISH_STEPS):
            _, g, H = self._fgh(best, p)
            g, H = np.asarray(g, float).ravel(), np.asarray(H, float)
            free = [j for j in range(nu) if not ((best[j] <= lo[j] and g[j] > 0) or (best[j] >= hi[j] and g[j] < 0))]
            if not free:
                break
            Hf = H[np.ix_(free, free)]
            try:
                step = -np.linalg.solve(Hf, g[free])
            except np.linalg.LinAlgError:
                break
            trial = list(best)
            for i, j in enumerate(free):
                trial[j] = min(max(best[j] + float(step[i]), lo[j]), hi[j])
            ft = float(self._fgh(trial, p)[0])
            if not ft < fbest:
                break
            best, fbest = trial, ft
        return best


def build(kernels: Kernels, settings: Settings, x0: Sequence[float], u_init: Sequence[float]) -> NMPCController:
    """Registry factory (:mod:`rkctl.control.registry`): NMPC with the resolved settings (λ, K, y_scale, du_max, nmpc_tol).

    Parameters
    ----------
    kernels : Kernels
        The model.
    settings : Settings
        Resolved settings.
    x0 : sequence (nx,)
        The scenario's initial state [state units] (not used).
    u_init : sequence (nu,)
        u[−1] [input units].
    """
    return NMPCController(kernels, u_init=u_init, settings=settings)
