"""Operating points: the steady state of a generated model for given inputs or given outputs.

``trim(model, u=...)`` solves f(x, u, θ) = 0 for x; ``trim(model, y=...)``
solves f(x, u, θ) = 0 and g(x, u) = y for x and u together (as many outputs
as inputs). Newton's method on the controller model's ODE (CasADi's
``rootfinder``, exact Jacobians), started from the plant's declared nominal
point; the result is checked: converged, within the states' and inputs'
bounds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import casadi as ca
import numpy as np

from rkctl.analysis.ode import as_kernels, model_ode, vector
from rkctl.model.kernels import Kernels

__all__ = ["OperatingPoint", "trim", "theta_values"]

#: Largest |ẋ| of a steady state, relative to the state scale per second [1/s].
RESIDUAL_TOL = 1e-10


@dataclass(frozen=True)
class OperatingPoint:
    """A steady state of a model: ẋ = f(x, u, θ) ≈ 0.

    Attributes
    ----------
    x : ndarray (nx,)
        States [state units].
    u : ndarray (nu,)
        Inputs [input units].
    y : ndarray (ny,)
        Controlled outputs g(x, u) [output units].
    theta : ndarray (nθ,)
        The uncertain parameters it holds for [parameter units].
    residual : float
        max |f(x, u, θ)| [state units/s].
    """

    x: np.ndarray
    u: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    residual: float


def _units(signals: Sequence[Any]) -> str:
    return ", ".join(s.unit for s in signals)


def theta_values(kernels: Kernels, theta: Any) -> np.ndarray:
    """θ as given, or the declared nominal values of the model's uncertain parameters [parameter units].

    Parameters
    ----------
    kernels : Kernels
        The model.
    theta : array_like or None
        Uncertain parameters [parameter units] (None: their nominal values).
    """
    if theta is None:
        return np.asarray([p.value for p in kernels.theta_info], float)
    return vector(theta, kernels.ntheta, "theta", _units(kernels.theta_info))


def _check_bounds(values: np.ndarray, signals: Sequence[Any], what: str, asked: str) -> None:
    for v, s in zip(values, signals):
        if not s.lo - 1e-12 * max(1.0, abs(s.lo)) <= v <= s.hi + 1e-12 * max(1.0, abs(s.hi)):
            raise ValueError(f"{asked}: the steady state needs {what} {s.name} = {v:.6g} [{s.unit}], outside its bounds "
                             f"[{s.lo:g}, {s.hi:g}]: no operating point there")


def trim(model: str | Kernels, *, u: Any = None, y: Any = None, theta: Any = None, x0: Any = None,
         cache_dir: Any = None) -> OperatingPoint:
    """The steady state of ``model`` for the inputs ``u`` or the outputs ``y`` (exactly one of them).

    Parameters
    ----------
    model : str or Kernels
        A generated model's name or folder, or its loaded kernels.
    u : array_like (nu,), optional
        Inputs to hold [input units]: solve f(x, u, θ) = 0 for x.
    y : array_like (ny,), optional
        Outputs to hold [output units]: solve f = 0, g(x, u) = y for x and u (needs ny = nu).
    theta : array_like (nθ,), optional
        Uncertain parameters [parameter units] (default: their nominal values).
    x0 : array_like (nx,), optional
        Starting guess of the states [state units] (default: the declared nominal point).
    cache_dir : path, optional
        Library cache root (when ``model`` is a name).

    Returns
    -------
    OperatingPoint

    Raises
    ------
    ValueError
        Neither or both of u and y, wrong sizes or non-finite values (naming the
        argument and its unit), no convergence, or a steady state outside the
        declared bounds.
    """
    k = as_kernels(model, cache_dir)
    if (u is None) == (y is None):
        raise ValueError("trim: give exactly one of u [input units] (hold the inputs) or y [output units] (hold the outputs)")
    th = theta_values(k, theta)
    guess_x = vector(x0, k.nx, "x0", _units(k.states)) if x0 is not None else np.asarray(k.manifest.x_nominal, float)
    ode = model_ode(k)
    xs, us = ca.SX.sym("x", k.nx), ca.SX.sym("u", k.nu)
    xdot = ode.f(xs, us, th)[0]
    if u is not None:
        uu = vector(u, k.nu, "u", _units(k.inputs))
        res = ca.Function("res", [xs], [ca.substitute(xdot, us, ca.DM(uu))])
        z = _newton(res, guess_x, "u")
        x, asked = z, "u"
    else:
        yy = vector(y, k.ny, "y", _units(k.outputs))
        if k.ny != k.nu:
            raise ValueError(f"y: holding outputs needs as many outputs as inputs (ny = {k.ny}, nu = {k.nu}); give u instead")
        zs = ca.vertcat(xs, us)
        res = ca.Function("res", [zs], [ca.vertcat(xdot, ode.g(xs, us)[0] - ca.DM(yy))])
        z = _newton(res, np.concatenate([guess_x, np.asarray(k.manifest.u_nominal, float)]), "y")
        x, uu, asked = z[:k.nx], z[k.nx:], "y"
        _check_bounds(uu, k.inputs, "input", asked)
    _check_bounds(x, k.states, "state", asked)
    f0 = ode.rhs(x, uu, th)[0].ravel()
    return OperatingPoint(x=x, u=uu, y=ode.output(x, uu)[0].ravel(), theta=th, residual=float(np.max(np.abs(f0))))


def _newton(res: ca.Function, guess: np.ndarray, asked: str) -> np.ndarray:
    """A root of ``res`` from ``guess`` (Newton, exact Jacobian); ValueError when it does not converge."""
    solver = ca.rootfinder("trim", "newton", res, {"abstol": 1e-14, "max_iter": 100, "error_on_fail": False})
    z = np.asarray(solver(guess).full(), float).ravel()
    r = np.asarray(res(z).full(), float).ravel()
    scale = max(1.0, float(np.max(np.abs(guess))))
    if not (np.all(np.isfinite(z)) and float(np.max(np.abs(r))) <= RESIDUAL_TOL * scale):
        raise ValueError(f"{asked}: no steady state found from the declared nominal point (Newton's residual "
                         f"{float(np.max(np.abs(r))):.3g}); give a starting guess x0 [state units] or other values")
    return z
