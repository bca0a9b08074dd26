"""A generated model linearised at an operating point, as python-control ``StateSpace`` systems.

- continuous: A = ∂f/∂x, B = ∂f/∂u of the controller model's ODE (CasADi AD of
  the plant declaration, with the model's smoothing ε and θ);
- discrete (dt = Ts): A = ∂x[n+1]/∂x[n], B = ∂x[n+1]/∂u[n] from the generated
  ``step_jac`` kernel, the exact Jacobians of the RK4 step every controller uses;
- both: C = ∂g/∂x, D = ∂g/∂u of the controlled outputs y = g(x, u).

States, inputs and outputs carry the plant's names; every matrix is in the
plant's units (e.g. A in 1/s, B in m/(s·m³/s) for the three-tank), listed in
:attr:`Linearization.units`. Where no operating point is given it is the
steady state :func:`rkctl.trim` finds for the given inputs, else for the
declared nominal inputs.

python-control is an optional extra: ``pip install 'rkctl[control]'``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rkctl.analysis.ode import as_kernels, model_ode, vector
from rkctl.analysis.trim import OperatingPoint, theta_values, trim
from rkctl.model.kernels import Kernels

__all__ = ["Linearization", "linearize", "INSTALL_HINT"]

INSTALL_HINT = "linearize needs python-control: pip install 'rkctl[control]'"


@dataclass(frozen=True)
class Linearization:
    """The continuous and discrete linear models of a generated model at one operating point.

    Attributes
    ----------
    continuous : control.StateSpace
        dx/dt = A (x − x0) + B (u − u0), y − y0 = C (x − x0) + D (u − u0) [plant units, t in s].
    discrete : control.StateSpace
        The same for one sample, dt = Ts: x[n+1] − x0 = A (x[n] − x0) + B (u[n] − u0) (the RK4 step's Jacobians).
    point : OperatingPoint
        Where: x0, u0, y0, θ and the residual max |f(x0, u0, θ)| (0 at a steady state).
    units : dict
        Unit of each state, input and output, by name.
    """

    continuous: Any
    discrete: Any
    point: OperatingPoint
    units: dict[str, str]


def linearize(model: str | Kernels, x: Any = None, u: Any = None, theta: Any = None, *, y: Any = None,
              cache_dir: Any = None) -> Linearization:
    """Linearise ``model`` at an operating point: python-control ``StateSpace`` objects, continuous and discrete (dt = Ts).

    Parameters
    ----------
    model : str or Kernels
        A generated model's name or folder, or its loaded kernels.
    x : array_like (nx,), optional
        States of the operating point [state units]; with ``u`` any point
        (a steady state or not), without it the steady state for ``u``.
    u : array_like (nu,), optional
        Inputs of the operating point [input units] (default: the steady state's
        for ``y``, else the declared nominal inputs).
    theta : array_like (nθ,), optional
        Uncertain parameters [parameter units] (default: their nominal values).
    y : array_like (ny,), optional
        Outputs to trim for [output units], when neither x nor u is given.
    cache_dir : path, optional
        Library cache root (when ``model`` is a name).

    Returns
    -------
    Linearization

    Raises
    ------
    ValueError
        Wrong sizes or non-finite values (naming the argument and its unit), an
        x without u, y together with x or u, or no steady state (:func:`rkctl.trim`).
    RuntimeError
        python-control is not installed.
    """
    try:
        import control as ct
    except ImportError:
        raise RuntimeError(INSTALL_HINT) from None
    k = as_kernels(model, cache_dir)
    point = _operating_point(k, x, u, theta, y)
    ode = model_ode(k)
    _, A, B = ode.rhs(point.x, point.u, point.theta)
    _, C, D = ode.output(point.x, point.u)
    jac = k.step_jacobians(point.x, point.u, point.theta)
    names = {"states": [s.name for s in k.states], "inputs": [s.name for s in k.inputs], "outputs": [s.name for s in k.outputs]}
    cont = ct.ss(A, B, C, D, name=f"{k.model}_continuous", **names)
    disc = ct.ss(jac.A, jac.B, C, D, k.Ts, name=f"{k.model}_discrete", **names)
    units = {s.name: s.unit for group in (k.states, k.inputs, k.outputs) for s in group}
    return Linearization(cont, disc, point, units)


def _operating_point(k: Kernels, x: Any, u: Any, theta: Any, y: Any) -> OperatingPoint:
    """(x, u) as given, or the steady state for u, for y, or for the nominal inputs."""
    if y is not None and (x is not None or u is not None):
        raise ValueError("y: outputs to trim for [output units] are given instead of x and u, not with them")
    if x is not None and u is None:
        raise ValueError("x: a state [state units] needs its input u [input units] too (or give u alone: its steady state)")
    th = theta_values(k, theta)
    if x is not None:
        xs = vector(x, k.nx, "x", ", ".join(s.unit for s in k.states))
        us = vector(u, k.nu, "u", ", ".join(s.unit for s in k.inputs))
        ode = model_ode(k)
        return OperatingPoint(xs, us, ode.output(xs, us)[0].ravel(), th, float(np.max(np.abs(ode.rhs(xs, us, th)[0]))))
    if y is not None:
        return trim(k, y=y, theta=th)
    return trim(k, u=u if u is not None else k.manifest.u_nominal, theta=th)
