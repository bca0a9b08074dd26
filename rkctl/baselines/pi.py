"""Decentralised PI baseline: output i <- input i, SIMC-tuned, with anti-windup.

What industry would put on the three-tank rig: one PI loop per controlled
output, paired output i with input i (TTS: h1 <- u1, h2 <- u2; requires
ny == nu). Everything is derived from the generated model, nothing is
plant-specific:

1. **Linearisation** at the scenario's operating point (x0, u_init, θ0):
   A = ∂F/∂x, B = ∂F/∂u from the compiled ``step_jac`` kernel (exact RK4
   Jacobians), C = ∂g/∂x, D = ∂g/∂u by CasADi AD of the declared output map
   (:mod:`rkctl.baselines.symbolic`).
2. **Model per loop**: the step response of the linear model from input i to
   output i (other inputs held), sampled at Ts, is fitted by a first-order
   plus dead time model k·e^{−θs}/(τs + 1) with the two-point method of
   Sundaresan & Krishnaswamy (1977): t₁, t₂ at 35.3 % and 85.3 % of the final
   value, τ = 0.67 (t₂ − t₁), θ = 1.3 t₁ − 0.29 t₂ (θ ≥ 0). The gain k is the
   exact steady-state gain C_i (I − A)⁻¹ B_i + D_ii.
3. **SIMC rule** (Skogestad 2003) for a sampled PI: effective delay
   θ_e = θ + Ts/2 (the hold), Kc = τ / (k (τc + θ_e)),
   τI = min(τ, 4 (τc + θ_e)). The closed-loop time constant τc is the one
   tuning knob; default ``τc = τ/10`` per loop (TTS-A: τ ≈ 158 s, τc ≈ 16 s),
   chosen so that a reference step has settled to a few per cent 60 s later
   (e^(−60/16) ≈ 2 %), the settling spec the tests check. SIMC's "tight"
   choice τc = θ_e would be 0.5 s here: Kc ≈ 0.04 m³/s per metre, i.e. a
   3 cm step asks for 12x the pump range and every step becomes a bang-bang
   transient. The steady-state relative gain array is reported
   so a user can see whether the pairing is sound (TTS: λ₁₁ = 1.34).
4. **Discrete law**, evaluated once per sample and held (ZOH) over [t_n, t_n+1):
   v = Kc e + I,  u = clip(v),  I ← I + Kc Ts/τI · e + Ts/Tt · (u − v)
   (back-calculation anti-windup, tracking time Tt = τI by default). The
   integrator starts bumpless: the first command equals u[−1].
5. **Checks, else a refusal.** SIMC assumes a stable, monotone, first-order
   like loop. The baseline refuses with a one-line reason (a ValueError) when
   the linearisation is not stable (an integrating or oscillating plant),
   when the FOPDT model misses a loop's linear step response by more than
   :data:`FIT_LIMIT` of its gain (a lightly damped or inverse response), or
   when the PI tuned by the default rule, run on the plant's own linear MIMO
   model, is unstable or overshoots a reference step by more than
   :data:`OVERSHOOT_LIMIT` (loops that interact). A τc the user gives is run
   as asked (SIMC's tight τc = θ_e is unstable on the linear TTS model). :meth:`PIGains.describe`
   says how the gains were found and checked.

**Which output the PI sees.** The controlled outputs are taken as
g(x̂[n], u[n−1]) from the RK-EKF estimate, the same information the RK
controllers get, not the raw measurement. With exact measurements (nominal
and parametric cases, R = (1e-4 m)²) the two are the same to 0.1 mm. With
σ = 3 cm noise a raw-measurement PI would pass the noise through Kc straight
to the pumps (Kc·σ is several times the pump range); the EKF is the filter
any industrial loop would have in front of it, so using it keeps the
comparison about the control law. The raw-measurement variant is still
measured (the study runs it by setting R very small, which makes x̂ follow
the measurement) and reported.

The reference the loop aims at is r[n+1], the value the predictive
controllers aim at at sample n (same information for all controllers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from rkctl.control.base import ControlStep, as_initial_command
from rkctl.model.kernels import Kernels
from rkctl.settings import Settings
from rkctl.settings.consumers import settings_of, uses_settings
from rkctl.baselines.symbolic import symbolic_model

__all__ = ["FOPDT", "PIGains", "fit_fopdt", "linearise", "linear_closed_loop", "simc_tuning", "PIController", "FIT_LIMIT", "OVERSHOOT_LIMIT"]

#: Largest miss of the FOPDT model on a loop's linear step response, relative to its gain [-], for the SIMC rule to apply.
FIT_LIMIT = 0.15
#: Largest overshoot of a reference step of the tuned PI on the linear model [-] before the baseline refuses.
OVERSHOOT_LIMIT = 0.5


@dataclass(frozen=True)
class FOPDT:
    """First-order plus dead time model k·e^{−θs}/(τs + 1) of one loop.

    Attributes
    ----------
    gain : float
        k [output unit / input unit].
    tau : float
        Time constant τ [s].
    delay : float
        Dead time θ [s] (without the hold's Ts/2).
    fit_error : float
        Largest |linear step response − this model's| over the fit, relative to the gain [-].
    overshoot : float
        Largest step response above the gain, relative to the gain [-] (0 for a monotone one).
    """

    gain: float
    tau: float
    delay: float
    fit_error: float = 0.0
    overshoot: float = 0.0


@dataclass(frozen=True)
class PIGains:
    """Gains of the decentralised PI and how they were obtained.

    Attributes
    ----------
    Kc : tuple (nu,)
        Proportional gains [input unit / output unit].
    tau_i : tuple (nu,)
        Integral times τI [s].
    tau_t : tuple (nu,)
        Anti-windup tracking times Tt [s].
    tau_c : tuple (nu,)
        Closed-loop time constants τc used by SIMC [s].
    models : tuple of FOPDT
        The fitted model of each loop.
    rga : ndarray (nu, nu)
        Steady-state relative gain array of the linearised plant.
    closed_loop_radius, closed_loop_overshoot : float
        Spectral radius [-] and worst overshoot of a unit reference step [-] of the PI on the linear model
        (:func:`linear_closed_loop`).
    """

    Kc: tuple[float, ...]
    tau_i: tuple[float, ...]
    tau_t: tuple[float, ...]
    tau_c: tuple[float, ...]
    models: tuple[FOPDT, ...]
    rga: np.ndarray
    closed_loop_radius: float = 0.0
    closed_loop_overshoot: float = 0.0

    def describe(self) -> str:
        """One line: how the gains were found and checked."""
        return (f"SIMC from FOPDT fits (worst fit error {100 * max(m.fit_error for m in self.models):.0f} % of the gain), "
                f"linear closed-loop check: spectral radius {self.closed_loop_radius:.4f}, overshoot {100 * self.closed_loop_overshoot:.0f} %")


def linearise(kernels: Kernels, x0: Sequence[float], u0: Sequence[float], theta0: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of the RK4 model at (x0, u0, θ0): x⁺ = A x + B u, y = C x + D u (deviations)."""
    jac = kernels.step_jacobians(x0, u0, theta0)
    sm = symbolic_model(kernels)
    _, C, D = sm.output_jac(list(x0), list(u0))
    return jac.A, jac.B, np.asarray(C.full(), float), np.asarray(D.full(), float)


def _interp_time(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """First time y crosses ``level`` (linear interpolation between samples) [s]."""
    idx = int(np.argmax(y >= level))
    if idx == 0:
        return float(t[0])
    t0, t1, y0, y1 = t[idx - 1], t[idx], y[idx - 1], y[idx]
    return float(t0 + (level - y0) * (t1 - t0) / (y1 - y0))


def fit_fopdt(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, i: int, j: int, Ts: float) -> FOPDT:
    """Two-point FOPDT fit of the linear step response from input j to output i.

    Raises
    ------
    ValueError
        The linearisation is unstable or integrating (ρ(A) ≥ 1), or the
        channel's step response is not monotone enough to fit (gain ≤ 0 or
        the 35 %/85 % points are not reached).
    """
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    if not rho < 1.0:
        raise ValueError(f"kernels: linearisation is not stable (spectral radius {rho:.6g} >= 1); the SIMC first-order rule does not apply")
    n_settle = int(min(200000, math.ceil(12.0 / -math.log(rho)))) + 10 if rho > 0 else 10
    nx = A.shape[0]
    gain = float(C[i] @ np.linalg.solve(np.eye(nx) - A, B[:, j]) + D[i, j])
    if not gain > 0:
        raise ValueError(f"kernels: loop output {i + 1} <- input {j + 1} has steady-state gain {gain:.6g} <= 0; pair differently")
    y = np.empty(n_settle + 1)
    x = np.zeros(nx)
    y[0] = 0.0
    for n in range(1, n_settle + 1):  # the step acts from t = 0; y[n] at t = n·Ts
        x = A @ x + B[:, j]
        y[n] = C[i] @ x + D[i, j]
    t = np.arange(n_settle + 1) * Ts
    if y.max() < 0.853 * gain:
        raise ValueError(f"kernels: loop output {i + 1} <- input {j + 1}: step response does not reach 85 % of its gain")
    t1, t2 = _interp_time(t, y, 0.353 * gain), _interp_time(t, y, 0.853 * gain)
    tau = 0.67 * (t2 - t1)
    delay = max(0.0, 1.3 * t1 - 0.29 * t2)
    model = np.where(t > delay, gain * (1.0 - np.exp(-(t - delay) / tau)), 0.0) if tau > 0 else np.full_like(t, gain)
    fit, over = float(np.max(np.abs(y - model)) / gain), max(0.0, float(y.max() / gain - 1.0))
    if fit > FIT_LIMIT:
        raise ValueError(f"kernels: loop output {i + 1} <- input {j + 1} is not a first-order process (the FOPDT model misses its step response "
                         f"by {100 * fit:.0f} % of the gain, overshoot {100 * over:.0f} %): the SIMC PI baseline does not apply to this plant")
    return FOPDT(gain, tau, delay, fit, over)


def linear_closed_loop(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, Kc: Sequence[float], ki: Sequence[float]
                       ) -> tuple[float, float]:
    """(spectral radius, worst overshoot) of the decentralised PI on the linear model, bounds ignored.

    The sampled loop u = Kc e + I, I ← I + ki e, e = r − y, y = C x + D u, x⁺ = A x + B u, with a unit step of each
    reference in turn: the overshoot is the largest (y_i − 1) of the stepped output, relative to the step [-]
    (inf when the loop is unstable).
    """
    nx, nu = A.shape[0], len(Kc)
    Kd, kid = np.diag(Kc), np.diag(ki)
    M = np.linalg.inv(np.eye(nu) + Kd @ D)  # u = M (Kc (r − C x) + I)
    Acl = np.block([[A - B @ M @ Kd @ C, B @ M], [-kid @ (C - D @ M @ Kd @ C), np.eye(nu) - kid @ D @ M]])
    rho = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    if not rho < 1.0:
        return rho, math.inf
    Br = np.vstack([B @ M @ Kd, kid @ (np.eye(nu) - D @ M @ Kd)])
    n = int(min(200000, math.ceil(12.0 / -math.log(rho)))) + 10 if rho > 0 else 10
    worst = 0.0
    for q in range(nu):
        z, r = np.zeros(nx + nu), np.eye(nu)[q]
        for _ in range(n):
            z = Acl @ z + Br @ r
            u = M @ (Kd @ (r - C @ z[:nx]) + z[nx:])
            worst = max(worst, float((C[q] @ z[:nx] + D[q] @ u) - 1.0))
    return rho, worst


def simc_tuning(
    kernels: Kernels,
    x0: Sequence[float],
    u0: Sequence[float],
    theta0: Sequence[float],
    *,
    tau_c: float | Sequence[float] | None = None,
    tau_c_ratio: float = 0.1,
    tau_t: float | Sequence[float] | None = None,
) -> PIGains:
    """SIMC PI gains for the pairing output i <- input i at the operating point.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels (ny == nu).
    x0, u0, theta0 : sequence
        Operating point: state [state units], input [input units], θ.
    tau_c : float or sequence (nu,), optional
        Closed-loop time constants τc [s]; default ``tau_c_ratio``·τ per loop.
    tau_c_ratio : float
        τc/τ when ``tau_c`` is not given (default 0.1).
    tau_t : float or sequence (nu,), optional
        Anti-windup tracking times Tt [s]; default τI.
    """
    if kernels.ny != kernels.nu:
        raise ValueError(f"kernels: decentralised PI pairs output i with input i and needs ny == nu; model '{kernels.model}' has ny={kernels.ny}, nu={kernels.nu}")
    if not tau_c_ratio > 0:
        raise ValueError(f"tau_c_ratio: must be > 0, got {tau_c_ratio}")
    nu, Ts = kernels.nu, kernels.Ts
    A, B, C, D = linearise(kernels, x0, u0, theta0)
    models = tuple(fit_fopdt(A, B, C, D, i, i, Ts) for i in range(nu))
    if tau_c is None:
        tc = [tau_c_ratio * m.tau for m in models]
    else:
        tc = list(np.broadcast_to(np.asarray(tau_c, float), (nu,)))
        if not all(math.isfinite(v) and v > 0 for v in tc):
            raise ValueError(f"tau_c: closed-loop time constants must be finite and > 0 [s], got {tau_c!r}")
    Kc, ti = [], []
    for m, c in zip(models, tc):
        theta_e = m.delay + 0.5 * Ts
        Kc.append(m.tau / (m.gain * (c + theta_e)))
        ti.append(min(m.tau, 4.0 * (c + theta_e)))
    if tau_t is None:
        tt = list(ti)
    else:
        tt = list(np.broadcast_to(np.asarray(tau_t, float), (nu,)))
        if not all(math.isfinite(v) and v > 0 for v in tt):
            raise ValueError(f"tau_t: anti-windup tracking times must be finite and > 0 [s], got {tau_t!r}")
    nx = A.shape[0]
    G = C @ np.linalg.solve(np.eye(nx) - A, B) + D
    rga = G * np.linalg.inv(G).T
    rho, over = linear_closed_loop(A, B, C, D, Kc, [kc * Ts / t for kc, t in zip(Kc, ti)])
    if tau_c is None and (not rho < 1.0 or over > OVERSHOOT_LIMIT):  # a τc given by the user is run as asked (describe() says how it fares)
        what = f"unstable (spectral radius {rho:.4g})" if not rho < 1.0 else f"overshoots a reference step by {100 * over:.0f} %"
        raise ValueError(f"kernels: the SIMC PI tuned for model '{kernels.model}' is {what} on the plant's own linearisation (the loops "
                         f"interact: RGA diagonal {', '.join(f'{v:.2f}' for v in np.diag(rga))}); the PI baseline does not apply to this plant")
    return PIGains(tuple(Kc), tuple(ti), tuple(tt), tuple(float(v) for v in tc), models, rga, rho, over)


@uses_settings("pi")
class PIController:
    """Decentralised discrete PI with back-calculation anti-windup (see module doc).

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels (ny == nu).
    u_init : array_like (nu,)
        u[−1] [input units]; the integrators start there (bumpless).
    x0 : array_like (nx,), optional
        The operating point the gains are tuned at (SIMC, :func:`simc_tuning` with ``pi_tau_c`` and ``theta0``) [state units];
        needed unless ``gains`` is given.
    gains : PIGains, optional
        Gains of one's own (then ``x0``, ``pi_tau_c`` and ``theta0`` are not used).
    settings : Settings, optional
        Resolved settings (default: the plant's declared ones); the rate limits
        ``du_max`` apply with the bounds. Output scales do not apply: a decentralised PI has no objective.

    Attributes
    ----------
    K : int
        1: the loop uses r[n+1] only.
    last : ControlStep
        ``ustar`` = the unsaturated PI output v, ``du`` = u − v (what the
        bounds removed), so the task-share columns show saturation; no
        correction term exists.
    """

    name = "pi"

    def __init__(self, kernels: Kernels, *, u_init: object, x0: object = None, gains: PIGains | None = None,
                 settings: Settings | None = None, **overrides: object):
        if kernels.ny != kernels.nu:
            raise ValueError(f"kernels: decentralised PI needs ny == nu; model '{kernels.model}' has ny={kernels.ny}, nu={kernels.nu}")
        self.kernels = kernels
        self.settings = st = settings_of(kernels.manifest, settings, overrides, ("du_max",))
        if gains is None:
            if x0 is None:
                raise ValueError("x0: the operating point [state units] to tune the PI gains at (or pass gains=)")
            gains = simc_tuning(kernels, x0, u_init, st.theta0, tau_c=st.pi_tau_c)
        self.gains = tuning = gains
        self.K = 1
        self.lo, self.hi = list(kernels.u_lo), list(kernels.u_hi)
        self.u_prev: list[float] = as_initial_command(u_init, kernels)
        self.du_max = st.du_max
        self._integral: list[float] | None = None
        self._output = symbolic_model(kernels, check=False).output
        Ts = kernels.Ts
        self._ki = [kc * Ts / ti for kc, ti in zip(tuning.Kc, tuning.tau_i)]
        self._kt = [min(1.0, Ts / tt) for tt in tuning.tau_t]
        self.last: ControlStep | None = None

    @property
    def integral(self) -> list[float] | None:
        """The integrators' states [input units] (None before the first step)."""
        return None if self._integral is None else list(self._integral)

    def outputs(self, x_hat: Sequence[float]) -> list[float]:
        """Controlled outputs g(x̂, u[n−1]) [output units]."""
        return [float(v) for v in np.asarray(self._output(list(x_hat), self.u_prev)).ravel()]

    def make_step(self, x_hat: Sequence[float], theta: Sequence[float], r_preview: Sequence[float]) -> list[float]:
        """u[n] from x̂[n] and r[n+1] (θ̂ is not used); within bounds, finite.

        Parameters
        ----------
        x_hat : sequence (nx,)
            EKF state estimate [state units].
        theta : sequence (nθ,)
            Parameter estimate (ignored: the PI has no model).
        r_preview : sequence (>= ny,)
            r[n+1], ... [output units]; only r[n+1] is used.
        """
        k = self.kernels
        nu = k.nu
        if len(r_preview) < k.ny:
            raise ValueError(f"r_preview: expected at least ny = {k.ny} values (r[n+1]), got {len(r_preview)}")
        y = self.outputs(x_hat)
        e = [float(r_preview[i]) - y[i] for i in range(nu)]
        Kc = self.gains.Kc
        if self._integral is None:  # bumpless start: the first command is u[−1]
            self._integral = [self.u_prev[j] - Kc[j] * e[j] for j in range(nu)]
        v = [Kc[j] * e[j] + self._integral[j] for j in range(nu)]
        fallback = not all(math.isfinite(vj) for vj in v)
        if fallback:
            v = list(self.u_prev)
            self._integral = list(self.u_prev)
        up, dm = self.u_prev, self.du_max  # the bounds, narrowed by the rate limit (inf: none)
        u = [min(max(v[j], self.lo[j], up[j] - dm[j]), self.hi[j], up[j] + dm[j]) for j in range(nu)]
        if not fallback:  # back-calculation also unwinds what the rate limit held back
            self._integral = [self._integral[j] + self._ki[j] * e[j] + self._kt[j] * (u[j] - v[j]) for j in range(nu)]
        self.last = ControlStep(
            tuple(u), tuple(v), tuple(u[j] - v[j] for j in range(nu)),
            tuple(uj <= lo or uj >= hi for uj, lo, hi in zip(u, self.lo, self.hi)), False, fallback,
        )
        self.u_prev = u
        return u


def build(kernels: Kernels, settings: Settings, x0: Sequence[float], u_init: Sequence[float]) -> PIController:
    """Registry factory (:mod:`rkctl.control.registry`): SIMC PI tuned at the operating point (x0, u_init, θ0).

    Parameters
    ----------
    kernels : Kernels
        The model.
    settings : Settings
        Resolved settings (``theta0``, ``pi_tau_c`` [s], ``du_max``).
    x0 : sequence (nx,)
        Operating point [state units].
    u_init : sequence (nu,)
        u[−1] and the operating input [input units].
    """
    return PIController(kernels, u_init=u_init, x0=x0, settings=settings)
