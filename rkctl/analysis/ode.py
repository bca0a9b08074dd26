"""The controller model's continuous ODE as CasADi functions, for trim and linearisation.

The generated C holds the RK4 step and its exact Jacobians, not the ODE
itself. Trim (ẋ = 0) and the continuous linearisation need ẋ = f(x, u, θ):
it is rebuilt from the plant declaration the manifest names (as
:mod:`rkctl.baselines.symbolic` does), with the model's smoothing ε and its θ,
and checked against the compiled ``step`` kernel: an RK4 step of the rebuilt
ODE must give the kernel's x[n+1], or the declaration has changed since the C
was generated.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import casadi as ca
import numpy as np

from rkctl.model.kernels import Kernels
from rkctl.model.store import load

__all__ = ["ModelOde", "model_ode", "as_kernels", "vector"]

#: Largest relative mismatch between an RK4 step of the rebuilt ODE and the compiled step kernel.
MATCH_RTOL = 1e-9


def as_kernels(model: str | Kernels, cache_dir: Any = None) -> Kernels:
    """``model`` loaded (a generated model's name or folder), or the kernels given."""
    if isinstance(model, Kernels):
        return model
    if not isinstance(model, str):
        raise ValueError(f"model: expected a generated model's name or folder, or rkctl.Kernels, got {type(model).__name__}")
    return load(model, cache_dir=cache_dir)


def vector(value: Any, n: int, name: str, unit: str) -> np.ndarray:
    """``value`` as a finite float array of ``n`` entries; ValueError naming ``name`` and its unit otherwise."""
    arr = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    if arr.size != n:
        raise ValueError(f"{name}: expected {n} value{'s' if n != 1 else ''} [{unit}], got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: every value must be finite [{unit}], got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class ModelOde:
    """ẋ = f(x, u, θ) and y = g(x, u) of a generated model's controller model, with their Jacobians.

    Attributes
    ----------
    kernels : Kernels
        The generated model.
    f : casadi.Function
        ``(x, u, θ) -> (ẋ, ∂f/∂x, ∂f/∂u)`` [state units/s, 1/s, state units/(s·input unit)].
    g : casadi.Function
        ``(x, u) -> (y, ∂g/∂x, ∂g/∂u)`` [output units, ...].
    """

    kernels: Kernels
    f: ca.Function
    g: ca.Function

    def rhs(self, x: Sequence[float], u: Sequence[float], theta: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ẋ [state units/s], ∂f/∂x and ∂f/∂u at (x, u, θ)."""
        return tuple(np.asarray(v.full(), float) for v in self.f(x, u, theta))  # type: ignore[return-value]

    def output(self, x: Sequence[float], u: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """y [output units], ∂g/∂x and ∂g/∂u at (x, u)."""
        return tuple(np.asarray(v.full(), float) for v in self.g(x, u))  # type: ignore[return-value]


def _rk4(f: ca.Function, x: ca.SX, u: ca.SX, th: ca.SX, h: float) -> ca.SX:
    k1 = f(x, u, th)[0]
    k2 = f(x + h / 2 * k1, u, th)[0]
    k3 = f(x + h / 2 * k2, u, th)[0]
    k4 = f(x + h * k3, u, th)[0]
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def model_ode(kernels: Kernels) -> ModelOde:
    """The continuous controller model of ``kernels`` (smoothing ε and θ as generated), checked against its C.

    Parameters
    ----------
    kernels : Kernels
        A loaded model; its manifest names the plant declaration, θ and ε.

    Raises
    ------
    ValueError
        The plant declaration cannot be found or no longer matches the generated step kernel.
    """
    from rkctl.baselines.symbolic import load_declared_plant
    from rkctl.codegen.kernel_specs import model_symbols

    plant = load_declared_plant(kernels)
    ms = model_symbols(plant, tuple(kernels.theta_names), kernels.eps)
    x, u, th = ms.x, ms.u, ms.theta
    xdot = ms.rhs(x, u, th)
    f = ca.Function("ode", [x, u, th], [xdot, ca.densify(ca.jacobian(xdot, x)), ca.densify(ca.jacobian(xdot, u))])
    y = plant.g(x, u)
    g = ca.Function("out", [x, u], [y, ca.densify(ca.jacobian(y, x)), ca.densify(ca.jacobian(y, u))])
    if (plant.nx, plant.nu, plant.ny) != (kernels.nx, kernels.nu, kernels.ny):
        raise ValueError(f"model: the plant declaration of '{kernels.model}' has other sizes than its generated C; regenerate it")
    step = ca.Function("step", [x, u, th], [_rk4(f, x, u, th, kernels.Ts)])
    x0, u0 = np.asarray(kernels.manifest.x_nominal, float), np.asarray(kernels.manifest.u_nominal, float)
    th0 = np.asarray([p.value for p in kernels.theta_info], float)
    for xs, us, ts in ((x0, u0, th0), (x0 * 1.05 + 1e-3, u0 * 0.9, th0 * 1.1)):
        want = kernels.step(xs, us, ts)[0]
        got = np.asarray(step(xs, us, ts).full(), float).ravel()
        if not np.allclose(got, want, rtol=MATCH_RTOL, atol=MATCH_RTOL * max(1.0, float(np.max(np.abs(want))))):
            raise ValueError(f"model: the plant declaration of '{kernels.model}' no longer matches its generated C "
                             f"(x[n+1] differs by {float(np.max(np.abs(got - want))):.3g}); regenerate it with 'rkctl codegen'")
    return ModelOde(kernels, f, g)
