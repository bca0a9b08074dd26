"""The kernels a Runge-Kutta model-based controller needs, as CasADi Functions.

Every derivative is exact, none is a finite difference: CasADi's algorithmic
differentiation gives the ODE partials ∂f/∂x, ∂f/∂u, ∂f/∂θ, and the chain
rule through the four RK4 stages is written out as the paper does in
eq. (24)-(28) (∂/∂x), (32)-(33) (∂/∂θ) and (35)-(36) (∂/∂u); see
:func:`codegen.rk4.rk4_step_sensitivity`. The tests check it against CasADi's
AD through the whole step and against central differences.

Outputs are grouped so that each phase of a control step is one call:

========================  ====================================================
kernel                    use
========================  ====================================================
``step``                  x⁺, y⁺ (eq. 14-17)
``step_jac``              x⁺, A = ∂x⁺/∂x, B = ∂x⁺/∂u, ∂x⁺/∂θ
``measure``               m = h(x, u) and H = ∂h/∂x (EKF update, eq. 21-22)
``ekf_predict``           EKF prediction + estimator Jacobian + predicted
                          measurement in one call (eq. 20, 22, 30)
``predict_K``             ŷ[n+1..n+K] with u held, ∂ŷ/∂u[n] (eq. 18, 34-36),
                          one kernel per K = 1..Kmax
``plant_step``            the *true* plant: exact ODE (ε = 0), all parameters
                          as inputs, RK4 sub-steps, states clipped to bounds
                          (emitted to a separate file; simulation only)
========================  ====================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import casadi as ca

from rkctl.plant import Plant, Signal
from .rk4 import rk4_step, rk4_step_sensitivity, rk4_substeps

__all__ = ["Port", "Kernel", "ModelSymbols", "model_symbols", "controller_kernels", "plant_kernel", "plant_kernels"]


@dataclass(frozen=True)
class Port:
    """One input or output of a kernel: dense, column-major, ``rows x cols`` doubles."""

    name: str
    rows: int
    cols: int
    unit: str
    description: str

    @property
    def size(self) -> int:
        return self.rows * self.cols

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "shape": [self.rows, self.cols],
            "unit": self.unit,
            "description": self.description,
        }


@dataclass(frozen=True)
class Kernel:
    """A CasADi Function plus the documentation that goes into header and manifest."""

    key: str
    function: ca.Function
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]
    doc: str

    @property
    def symbol(self) -> str:
        return self.function.name()

    def constant_outputs(self) -> dict[str, list[float]]:
        """Outputs that do not depend on any input (e.g. H = I), with their values.

        The runtime folds these into its traced algebra (structural zeros and
        ones then cost nothing).
        """
        f = self.function
        out: dict[str, list[float]] = {}
        ins = f.sx_in()
        exprs = f.call(ins)
        for i, p in enumerate(self.outputs):
            if not any(ca.depends_on(exprs[i], v) for v in ins if v.numel() > 0):
                val = ca.Function("c", ins, [exprs[i]])(*[ca.DM.zeros(v.sparsity()) for v in ins])
                out[p.name] = [float(v) for v in ca.DM(val).full().ravel(order="F")]
        return out

    def as_dict(self) -> dict:
        d = {
            "symbol": self.symbol,
            "doc": self.doc,
            "inputs": [p.as_dict() for p in self.inputs],
            "outputs": [p.as_dict() for p in self.outputs],
        }
        const = self.constant_outputs()
        if const:
            d["constant_outputs"] = const
        return d


def _unit(signals: Sequence[Signal]) -> str:
    units = [s.unit for s in signals]
    return units[0] if len(set(units)) == 1 else ", ".join(units)


def _ratio(num: str, den: str) -> str:
    return f"({num})/({den})" if ("," in num or "," in den) else f"{num}/({den})" if "/" in den else f"{num}/{den}"


@dataclass(frozen=True)
class ModelSymbols:
    """Symbols and expressions of the controller model RK_model (eq. 17).

    ``step(x, u)`` is one RK4 step of the smoothed ODE with θ symbolic and the
    other parameters fixed at their nominal values.
    """

    plant: Plant
    theta_names: tuple[str, ...]
    eps: float
    x: ca.SX
    u: ca.SX
    theta: ca.SX

    def params(self, theta: ca.SX) -> dict[str, object]:
        values: dict[str, object] = dict(self.plant.nominal)
        for i, name in enumerate(self.theta_names):
            values[name] = theta[i]
        return values

    def rhs(self, x: ca.SX, u: ca.SX, theta: ca.SX) -> ca.SX:
        return self.plant.f(x, u, self.params(theta), self.eps)

    def step(self, x: ca.SX, u: ca.SX, theta: ca.SX | None = None) -> ca.SX:
        th = self.theta if theta is None else theta
        return rk4_step(lambda xx, uu: self.rhs(xx, uu, th), x, u, self.plant.Ts)

    def ode_jacobians(self) -> ca.Function:
        """``(x, u, θ) -> (f, ∂f/∂x, ∂f/∂u, ∂f/∂θ)`` of the smoothed ODE, by AD."""
        f = self.rhs(self.x, self.u, self.theta)
        jac = [ca.densify(ca.jacobian(f, v)) for v in (self.x, self.u, self.theta)]
        return ca.Function("ode_jac", [self.x, self.u, self.theta], [f, *jac])

    def step_sensitivity(self, x: ca.SX, u: ca.SX, theta: ca.SX, S: ca.SX, wrt: Sequence[str]) -> tuple[ca.SX, ca.SX]:
        """One RK4 step and ∂x_next/∂z for z = the blocks ``wrt`` (eq. 24-28, 33, 36).

        ``wrt`` lists blocks among ``"x"`` (the initial state), ``"u"`` and
        ``"theta"``; ``S`` is ∂x/∂z at the start of the step.
        """
        oj = self.ode_jacobians()
        nx = self.plant.nx

        def fjac(xs: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
            f, fx, fu, fth = oj(xs, u, theta)
            blocks = {"x": ca.DM.zeros(nx, nx), "u": fu, "theta": fth}
            return f, fx, ca.horzcat(*[blocks[b] for b in wrt])

        return rk4_step_sensitivity(fjac, x, S, self.plant.Ts)


def model_symbols(plant: Plant, theta: Sequence[str], eps: float) -> ModelSymbols:
    """Create the symbols x, u, θ of the controller model."""
    for name in theta:
        plant.parameter(name)
    return ModelSymbols(
        plant=plant,
        theta_names=tuple(theta),
        eps=float(eps),
        x=ca.SX.sym("x", plant.nx),
        u=ca.SX.sym("u", plant.nu),
        theta=ca.SX.sym("theta", len(theta)),
    )


def controller_kernels(ms: ModelSymbols, kmax: int) -> list[Kernel]:
    """All kernels of the controller model, in a fixed order."""
    plant = ms.plant
    if not isinstance(kmax, int) or kmax < 1:
        raise ValueError(f"kmax: maximum prediction horizon must be an integer >= 1 [samples], got {kmax!r}")
    name = plant.name
    x, u, th = ms.x, ms.u, ms.theta
    nx, nu, ny, nm, nth = plant.nx, plant.nu, plant.ny, plant.nm, len(ms.theta_names)
    ux, uu, uy, um = _unit(plant.states), _unit(plant.inputs), _unit(plant.outputs), _unit(plant.measurements)
    uth = ", ".join(plant.parameter(n).unit for n in ms.theta_names)

    p_x = Port("x", nx, 1, ux, "state x[n] (" + ", ".join(s.name for s in plant.states) + ")")
    p_u = Port("u", nu, 1, uu, "input u[n], held over the sample (" + ", ".join(s.name for s in plant.inputs) + ")")
    p_th = Port("theta", nth, 1, uth, "uncertain parameters (" + ", ".join(ms.theta_names) + ")")
    p_xn = Port("x_next", nx, 1, ux, "x[n+1] after one RK4 step of length Ts")
    p_A = Port("A", nx, nx, _ratio(ux, ux), "dx_next/dx (EKF transition matrix, eq. 22-28)")
    p_B = Port("B", nx, nu, _ratio(ux, uu), "dx_next/du")
    p_P = Port("dtheta", nx, nth, _ratio(ux, uth), "dx_next/dtheta (estimator Jacobian, eq. 30-33)")

    xn = ms.step(x, u)
    yn = plant.g(xn, u)
    eye, zx = ca.DM.eye(nx), ca.DM.zeros
    xs, S = ms.step_sensitivity(x, u, th, ca.horzcat(eye, zx(nx, nu), zx(nx, nth)), ("x", "u", "theta"))
    A, B, P = S[:, :nx], S[:, nx:nx + nu], S[:, nx + nu:]
    m = plant.h(x, u)
    H = ca.densify(ca.jacobian(m, x))
    xe, Se = ms.step_sensitivity(x, u, th, ca.horzcat(eye, zx(nx, nth)), ("x", "theta"))
    mn = plant.h(xe, u)
    # H at x_next: the Jacobian of h at a free point, evaluated at x_next.
    Hn = ca.substitute(H, x, xe)
    yfun = plant.g(x, u)
    gjac = ca.Function("gjac", [x, u], [yfun, ca.densify(ca.jacobian(yfun, x)), ca.densify(ca.jacobian(yfun, u))])

    def fn(key: str, ins: list[Port], in_ex: list[ca.SX], outs: list[Port], out_ex: list[ca.SX]) -> ca.Function:
        return ca.Function(
            f"{name}_{key}", in_ex, out_ex, [p.name for p in ins], [p.name for p in outs]
        )

    kernels: list[Kernel] = []

    def add(key: str, doc: str, ins: list[Port], in_ex: list[ca.SX], outs: list[Port], out_ex: list[ca.SX]) -> None:
        kernels.append(Kernel(key, fn(key, ins, in_ex, outs, out_ex), tuple(ins), tuple(outs), doc))

    p_yn = Port("y_next", ny, 1, uy, "controlled outputs g(x_next, u) (eq. 15)")
    add("step", "One RK4 step of the controller model (eq. 14-17).", [p_x, p_u, p_th], [x, u, th], [p_xn, p_yn], [xn, yn])
    add(
        "step_jac",
        "RK4 step and its exact Jacobians with respect to x, u and theta.",
        [p_x, p_u, p_th],
        [x, u, th],
        [p_xn, p_A, p_B, p_P],
        [xs, A, B, P],
    )
    p_m = Port("m", nm, 1, um, "measurements h(x, u)")
    p_H = Port("H", nm, nx, _ratio(um, ux), "dh/dx (EKF output matrix, eq. 22)")
    add("measure", "Measurement map and its Jacobian (EKF update, eq. 21-22).", [p_x, p_u], [x, u], [p_m, p_H], [m, H])
    add(
        "ekf_predict",
        "EKF prediction phase in one call: x_next = F(x, u, theta), A (eq. 20, 22), "
        "dx_next/dtheta for the estimator (eq. 30), and the predicted measurement "
        "h(x_next, u) with H = dh/dx at x_next (eq. 21).",
        [p_x, p_u, p_th],
        [x, u, th],
        [p_xn, p_A, p_P, Port("m_next", nm, 1, um, "predicted measurement h(x_next, u)"), Port("H_next", nm, nx, _ratio(um, ux), "dh/dx at x_next")],
        [xe, Se[:, :nx], Se[:, nx:], mn, Hn],
    )
    _prediction_kernels(ms, kmax, (p_x, p_u, p_th), gjac, add)
    return kernels


def _prediction_kernels(ms: ModelSymbols, kmax: int, ports: tuple[Port, Port, Port], gjac: ca.Function, add: Any) -> None:
    """``predict_1`` .. ``predict_kmax``: the K-step prediction with u held (eq. 18); dx[n+k]/du[n] carried from step to step (eq. 35-36)."""
    plant = ms.plant
    x, u, th = ms.x, ms.u, ms.theta
    nx, nu, ny = plant.nx, plant.nu, plant.ny
    uy, uu = _unit(plant.outputs), _unit(plant.inputs)
    xk, Sk, Ys, dYs = x, ca.DM.zeros(nx, nu), [], []
    for K in range(1, kmax + 1):
        xk, Sk = ms.step_sensitivity(xk, u, th, Sk, ("u",))
        yk, gx, gu = gjac(xk, u)
        Ys.append(yk)
        dYs.append(ca.mtimes(gx, Sk) + gu)
        Y, dY = ca.vertcat(*Ys), ca.vertcat(*dYs)
        add(
            f"predict_{K}",
            f"{K}-step prediction with u held (eq. 18) and its exact input Jacobian (eq. 34-36). "
            "Y is k-major: y[n+1] (all outputs), then y[n+2], ...",
            list(ports),
            [x, u, th],
            [
                Port("Y", K * ny, 1, uy, f"predicted outputs y[n+1..n+{K}]"),
                Port("dY_du", K * ny, nu, _ratio(uy, uu), "dY/du[n] (eq. 34-36)"),
            ],
            [Y, dY],
        )


def plant_kernels(plant: Plant, n_sub: int) -> list[Kernel]:
    """The true-plant kernels: :func:`plant_kernel` and the output/measurement map."""
    x = ca.SX.sym("x", plant.nx)
    u = ca.SX.sym("u", plant.nu)
    ins = (
        Port("x", plant.nx, 1, _unit(plant.states), "true state"),
        Port("u", plant.nu, 1, _unit(plant.inputs), "input"),
    )
    outs = (
        Port("y", plant.ny, 1, _unit(plant.outputs), "controlled outputs g(x, u)"),
        Port("m", plant.nm, 1, _unit(plant.measurements), "noise-free measurements h(x, u)"),
    )
    f = ca.Function(f"{plant.name}_plant_output", [x, u], [plant.g(x, u), plant.h(x, u)], [p.name for p in ins], [p.name for p in outs])
    return [plant_kernel(plant, n_sub), Kernel("plant_output", f, ins, outs, "True outputs and noise-free measurements.")]


def plant_kernel(plant: Plant, n_sub: int) -> Kernel:
    """The true-plant simulator step: the *exact* ODE (ε = 0), never the controller's model.

    All parameters are inputs, so they may vary with time (e.g. az13(t)); states
    are clipped to their declared bounds after every RK4 sub-step (tank levels
    never below 0); the second output counts, per state, the sub-steps at which
    the clip changed the state, so a run can report a simulator that held a
    state at a bound instead of hiding it.
    """
    x = ca.SX.sym("x", plant.nx)
    u = ca.SX.sym("u", plant.nu)
    p = ca.SX.sym("p", len(plant.parameters))
    pd = {q.name: p[i] for i, q in enumerate(plant.parameters)}
    lo = ca.DM([s.lo for s in plant.states])
    hi = ca.DM([s.hi for s in plant.states])

    clipped = ca.SX.zeros(plant.nx)

    def clip(z: ca.SX) -> ca.SX:
        nonlocal clipped
        clipped = clipped + ca.logic_or(z < lo, z > hi)  # 1 where the bound changed the sub-step's state
        return ca.fmin(ca.fmax(z, lo), hi)

    xn = rk4_substeps(lambda xx, uu: plant.f(xx, uu, pd, 0.0), x, u, plant.Ts, n_sub, clip)
    ux, uu = _unit(plant.states), _unit(plant.inputs)
    ins = (
        Port("x", plant.nx, 1, ux, "true state at t_n"),
        Port("u", plant.nu, 1, uu, "input held on [t_n, t_n + Ts)"),
        Port("p", len(plant.parameters), 1, ", ".join(q.unit for q in plant.parameters), "all parameters (" + ", ".join(q.name for q in plant.parameters) + ")"),
    )
    outs = (Port("x_next", plant.nx, 1, ux, "true state at t_n + Ts"),
            Port("clipped", plant.nx, 1, "-", f"RK4 sub-steps (of {n_sub}) at which each state was clipped to its bounds"))
    f = ca.Function(f"{plant.name}_plant_step", [x, u, p], [xn, clipped], [q.name for q in ins], [q.name for q in outs])
    return Kernel(
        "plant_step",
        f,
        ins,
        outs,
        f"True plant over one sample: exact ODE (eps = 0), {n_sub} RK4 sub-steps, states clipped to their bounds "
        "(and how often).",
    )
