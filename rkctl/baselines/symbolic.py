"""The controller model RK_model as CasADi expressions, for the baselines.

The generated C kernels are the model every controller uses at run time. The
nonlinear-MPC baseline (:mod:`rkctl.baselines.nmpc`) needs the same model as CasADi
expressions (IPOPT wants exact first and second derivatives), and the PI
baseline (:mod:`rkctl.baselines.pi`) needs the output map's Jacobian. Both are read
from the serialised CasADi function the generator writes next to the C
(``<model>_model.casadi``, covered by the content hash), so every generated
folder is self-contained. Older folders without it fall back to rebuilding
the model from the plant declaration the manifest names. Either way it is
*checked* against the compiled ``step`` and ``predict_1`` kernels.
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
    """RK_model of ``kernels`` as CasADi functions, checked against the compiled kernels.

    Read from the generated folder (``<model>_model.casadi``, written by the
    generator next to the C), so any generated model works with no plant file
    or checkout; a folder from an older rkctl without that file falls back to
    rebuilding the model from its plant declaration.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels; their manifest names the model file, θ and ε.
    check : bool
        Compare with ``predict_1`` at the nominal point and a perturbed one.

    Raises
    ------
    ValueError
        The model does not reproduce the compiled kernels.
    """
    path = kernels.manifest.symbolic_model
    nx, nu, nth = kernels.nx, kernels.nu, kernels.ntheta
    x, u, th = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("theta", nth)
    if path is not None and path.is_file():
        rk = ca.Function.deserialize(path.read_text().strip())
        x_next, g = rk(x, u, th)
        g = ca.substitute(g, th, ca.DM.zeros(nth))  # y = g(x, u) does not depend on θ
    else:
        from rkctl.codegen.kernel_specs import model_symbols

        plant = load_declared_plant(kernels)
        ms = model_symbols(plant, tuple(kernels.theta_names), kernels.eps)
        x, u, th = ms.x, ms.u, ms.theta
        x_next, g = ms.step(x, u, th), plant.g(x, u)
    step = ca.Function("rk_step", [x, u, th], [x_next])
    output = ca.Function("rk_output", [x, u], [g])
    output_jac = ca.Function("rk_output_jac", [x, u], [g, ca.densify(ca.jacobian(g, x)), ca.densify(ca.jacobian(g, u))])
    ny = int(g.numel())
    model = SymbolicModel(step, output, output_jac, nx, nu, ny, nth)
    if (model.nx, model.nu, model.ny) != (kernels.nx, kernels.nu, kernels.ny):
        raise ValueError(f"kernels: plant declaration of '{kernels.model}' has other sizes than its generated C; regenerate")
    if check:
        x0, u0 = list(kernels.manifest.x_nominal), list(kernels.manifest.u_nominal)
        th0 = [p.value for p in kernels.theta_info]
        if len(x0) == kernels.nx and len(u0) == kernels.nu:
            x1 = [v * 1.05 + 1e-3 for v in x0]
            u1 = [v * 0.9 for v in u0]
            _check(model, kernels, [(x0, u0, th0), (x1, u1, [t * 1.1 for t in th0])])
    return model
