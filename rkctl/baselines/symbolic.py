"""The controller model RK_model as CasADi expressions, for the baselines.

The generated C kernels are the model every controller uses at run time. The
nonlinear-MPC baseline (:mod:`rkctl.baselines.nmpc`) needs the same model as CasADi
expressions (IPOPT wants exact first and second derivatives), and the PI
baseline (:mod:`rkctl.baselines.pi`) needs the output map's Jacobian. Both are rebuilt
here from the plant declaration the manifest names (``plant_source``, else
the shipped plant with the model's name) with the manifest's θ names and
smoothing width ε, through the same :func:`rkctl.codegen.kernel_specs.model_symbols` the
generator used, and then *checked* against the compiled ``step`` and
``predict_1`` kernels: a plant file edited after generation raises
``ValueError`` instead of silently giving the baseline another model.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import casadi as ca
import numpy as np

from rkctl.model.kernels import Kernels

__all__ = ["SymbolicModel", "symbolic_model", "load_declared_plant"]

_REPO = Path(__file__).resolve().parents[2]
#: Largest relative mismatch between the rebuilt model and the compiled kernels.
MATCH_RTOL = 1e-9


def load_declared_plant(kernels: Kernels):
    """The :class:`rkctl.plant.Plant` the kernels were generated from.

    Tries the manifest's ``plant_source`` (a path relative to the repository,
    or absolute), then the shipped plant named like the model.
    """
    from rkctl.codegen import load_plant

    src = kernels.manifest.plant_source
    if src:
        path = Path(src)
        path = path if path.is_absolute() else _REPO / path
        if path.is_file():
            return load_plant(str(path))
    return load_plant(kernels.model)


@dataclass(frozen=True)
class SymbolicModel:
    """RK_model of one generated model as CasADi Functions.

    Attributes
    ----------
    step : casadi.Function
        ``(x, u, θ) -> x⁺``: one RK4 step of length Ts (eq. 14-17).
    output : casadi.Function
        ``(x, u) -> y``: controlled outputs g(x, u) (eq. 15).
    output_jac : casadi.Function
        ``(x, u) -> (y, ∂g/∂x, ∂g/∂u)``.
    nx, nu, ny, ntheta : int
    """

    step: ca.Function
    output: ca.Function
    output_jac: ca.Function
    nx: int
    nu: int
    ny: int
    ntheta: int

    def predict_expr(self, x: ca.SX, u: ca.SX, theta: ca.SX, K: int) -> ca.SX:
        """ŷ[n+1..n+K] with u held over the horizon (eq. 18), k-major, as in ``predict_K``."""
        ys = []
        xk = x
        for _ in range(K):
            xk = self.step(xk, u, theta)
            ys.append(self.output(xk, u))
        return ca.vertcat(*ys)


def _check(model: SymbolicModel, kernels: Kernels, points: Sequence[tuple[list[float], list[float], list[float]]]) -> None:
    """Compare the rebuilt model with the compiled ``predict_1`` kernel (outputs and ∂ŷ/∂u)."""
    x, u, th = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu), ca.SX.sym("t", model.ntheta)
    y1 = model.predict_expr(x, u, th, 1)
    f = ca.Function("chk", [x, u, th], [y1, ca.jacobian(y1, u)])
    for xs, us, ts in points:
        Y, dY = kernels.predict(xs, us, ts, 1)
        Ys, dYs = (np.asarray(v.full(), float) for v in f(xs, us, ts))
        for a, b, what in ((Y.ravel(), Ys.ravel(), "outputs"), (dY.reshape(model.ny, model.nu), dYs, "dY/du")):
            scale = max(1.0, float(np.max(np.abs(a))))
            if not np.allclose(a, b, rtol=MATCH_RTOL, atol=MATCH_RTOL * scale):
                raise ValueError(
                    f"kernels: the plant declaration of model '{kernels.model}' no longer matches its generated C "
                    f"({what} differ by {float(np.max(np.abs(a - b))):.3g}); regenerate with 'rkctl codegen'"
                )


def symbolic_model(kernels: Kernels, *, check: bool = True) -> SymbolicModel:
    """Rebuild RK_model of ``kernels`` in CasADi and check it against the compiled kernels.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels; their manifest names the plant, θ and ε.
    check : bool
        Compare with ``predict_1`` at the nominal point and a perturbed one.

    Raises
    ------
    ValueError
        The declaration does not reproduce the compiled kernels.
    """
    from rkctl.codegen.kernel_specs import model_symbols

    plant = load_declared_plant(kernels)
    ms = model_symbols(plant, tuple(kernels.theta_names), kernels.eps)
    x, u, th = ms.x, ms.u, ms.theta
    step = ca.Function("rk_step", [x, u, th], [ms.step(x, u, th)])
    g = plant.g(x, u)
    output = ca.Function("rk_output", [x, u], [g])
    output_jac = ca.Function("rk_output_jac", [x, u], [g, ca.densify(ca.jacobian(g, x)), ca.densify(ca.jacobian(g, u))])
    model = SymbolicModel(step, output, output_jac, plant.nx, plant.nu, plant.ny, len(kernels.theta_names))
    if (model.nx, model.nu, model.ny) != (kernels.nx, kernels.nu, kernels.ny):
        raise ValueError(f"kernels: plant declaration of '{kernels.model}' has other sizes than its generated C; regenerate")
    if check:
        x0, u0 = list(kernels.manifest.x_nominal), list(kernels.manifest.u_nominal)
        th0 = [plant.parameter(n).value for n in kernels.theta_names]
        if len(x0) == kernels.nx and len(u0) == kernels.nu:
            x1 = [v * 1.05 + 1e-3 for v in x0]
            u1 = [v * 0.9 for v in u0]
            _check(model, kernels, [(x0, u0, th0), (x1, u1, [t * 1.1 for t in th0])])
    return model
