"""Symbolic Runge-Kutta discretisation (paper eq. 14-18)."""

from __future__ import annotations

from typing import Callable

import casadi as ca

__all__ = ["rk4_step", "rk4_step_sensitivity", "rk4_substeps", "predict_held"]

Rhs = Callable[[ca.SX, ca.SX], ca.SX]


def rk4_step(f: Rhs, x: ca.SX, u: ca.SX, h: float) -> ca.SX:
    """One classical RK4 step of length ``h`` with u held (eq. 14, 16).

    Parameters
    ----------
    f : callable
        ``f(x, u) -> ẋ``, symbolic, in state units per second.
    x, u : SX
        State at the start of the step and the held input.
    h : float
        Step length [s] (Ts in the paper).
    """
    k1 = h * f(x, u)
    k2 = h * f(x + 0.5 * k1, u)
    k3 = h * f(x + 0.5 * k2, u)
    k4 = h * f(x + k3, u)
    return x + (k1 + 2 * k2 + 2 * k3 + k4) * (1.0 / 6.0)


FJac = Callable[[ca.SX], tuple[ca.SX, ca.SX, ca.SX]]


def rk4_step_sensitivity(fjac: FJac, x: ca.SX, S: ca.SX, h: float) -> tuple[ca.SX, ca.SX]:
    """One RK4 step and its sensitivity, stage by stage (eq. 24-28, 32-33, 35-36).

    Let z be the variables we differentiate with respect to (any of x[n], u,
    θ) and S = ∂x/∂z at the start of the step. For each stage s with state
    x_s and sensitivity S_s,

        K_s = h f(x_s),   ∂K_s/∂z = h (∂f/∂x · S_s + ∂f/∂z|direct),

    with x_2 = x + K_1/2, S_2 = S + ∂K_1/∂z / 2, and so on, exactly as the
    paper writes eq. (24)-(28) for z = x, (33) for z = θ and (36) for z = u.
    The partials of f come from CasADi's AD of the ODE; the chain through the
    stages is written out. It is the same derivative as AD through the whole
    step, with about a third of the divisions in the generated C.

    Parameters
    ----------
    fjac : callable
        ``fjac(x) -> (f, df/dx, df/dz|direct)``: the ODE right-hand side at
        state ``x`` with the other arguments fixed, its state Jacobian
        (nx x nx), and its direct Jacobian with respect to z (nx x nz; zero
        columns for the entries of z that are initial states).
    x : SX
        State at the start of the step.
    S : SX
        ∂x/∂z at the start of the step (nx x nz).
    h : float
        Step length [s].

    Returns
    -------
    x_next, S_next : SX
        State after the step and ∂x_next/∂z.
    """

    def stage(xs: ca.SX, Ss: ca.SX) -> tuple[ca.SX, ca.SX]:
        fv, fx, fz = fjac(xs)
        return h * fv, h * (ca.mtimes(fx, Ss) + fz)

    k1, d1 = stage(x, S)
    k2, d2 = stage(x + 0.5 * k1, S + 0.5 * d1)
    k3, d3 = stage(x + 0.5 * k2, S + 0.5 * d2)
    k4, d4 = stage(x + k3, S + d3)
    sixth = 1.0 / 6.0
    return x + (k1 + 2 * k2 + 2 * k3 + k4) * sixth, S + (d1 + 2 * d2 + 2 * d3 + d4) * sixth


def rk4_substeps(
    f: Rhs, x: ca.SX, u: ca.SX, h: float, n: int, clip: Callable[[ca.SX], ca.SX] | None = None
) -> ca.SX:
    """``n`` RK4 sub-steps of length ``h / n`` over one sample, u held.

    ``clip`` (optional) is applied after every sub-step, e.g. to keep tank
    levels non-negative in the true-plant simulator.
    """
    if n < 1:
        raise ValueError(f"n: number of sub-steps must be >= 1, got {n}")
    for _ in range(n):
        x = rk4_step(f, x, u, h / n)
        if clip is not None:
            x = clip(x)
    return x


def predict_held(
    step: Callable[[ca.SX, ca.SX], ca.SX], g: Callable[[ca.SX, ca.SX], ca.SX], x: ca.SX, u: ca.SX, K: int
) -> tuple[ca.SX, list[ca.SX]]:
    """K-step prediction with u[n] held over the horizon (eq. 18).

    Returns the stacked outputs ŷ[n+1..n+K] = g(x̂[n+k], u[n]) (k-major: all
    outputs of k = 1, then k = 2, ...) and the list of predicted states.
    """
    ys, xs = [], []
    for _ in range(K):
        x = step(x, u)
        xs.append(x)
        ys.append(g(x, u))
    return ca.vertcat(*ys), xs
