"""The fit's model: the plant's RK4 step with the estimated parameters free, its exact derivatives, compiled.

The step is the one the generator emits for the controller
(:meth:`rkctl.codegen.kernel_specs.ModelSymbols.step`: one classical RK4 step
of length Ts of the plant's ODE), built here with the *estimated* parameters
as symbols and every other parameter fixed, and with the square roots of the
flow laws smoothed ten times less than in the controller (:data:`EPS_DIVISOR`).
CasADi's algorithmic differentiation gives ∂x⁺/∂x and ∂x⁺/∂θ exactly.

The functions work on chunks of :data:`CHUNK` samples (CasADi ``mapaccum`` /
``map``: loops in C, not unrolled), so one compiled library serves an
experiment of any length. The C is generated with ``casadi.CodeGenerator``
and compiled into rkctl's library cache keyed by the bytes of the source
(:func:`rkctl.model.build.build_source`): a second fit of the same plant and
parameter set loads the cached library.

Per sample n, with node states s[n], inputs u[n] and the measurement model
m[n] = h(s[n], u[n−1]) (the measurement is read with the command held over the
last sample, as :class:`rkctl.sim.plant_io.SimulatedPlant` does):

- defect d[n] = F(s[n], u[n], θ) − s[n+1] (multiple shooting);
- weighted residual r[n] = w ∘ (m[n] − h(s[n], u[n−1])), w = 1/σ (0: missing);
- the condensing recursion of the Gauss-Newton step: with
  ds[n] = X[n] ds[0] + Y[n] dz + c[n], M[n] = [X[n] Y[n] c[n]] and
  M[n+1] = [A X, A Y + ∂F/∂z, A c + d[n]], A = ∂F/∂s.
"""

from __future__ import annotations

import hashlib
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from rkctl.model.build import build_source
from rkctl.plant import Parameter, Plant

__all__ = ["CHUNK", "EPS_DIVISOR", "FitModel", "fit_model", "with_values", "parameter_scale", "compile_functions"]

#: Samples per call of a compiled chunk function.
CHUNK = 100
#: The fit smooths its square roots this many times less than the controller's model: the controller's
#: ε biases a flow through a small level difference d by about −(ε/d)²/4 (−1 % for the quadruple tank's
#: upper tanks at 0.5 cm with ε = 0.1 cm, more than its 95 % intervals), a tenth of it by 1e-4.
EPS_DIVISOR = 10.0


def with_values(plant: Plant, values: Mapping[str, float]) -> Plant:
    """``plant`` with the nominal values of some parameters replaced (e.g. identified ones).

    Parameters
    ----------
    plant : Plant
        The declaration.
    values : mapping
        Parameter name -> value [the parameter's unit]; unknown names raise ``ValueError``.
    """
    known = {q.name for q in plant.parameters}
    bad = [n for n in values if n not in known]
    if bad:
        raise ValueError(f"parameters: {', '.join(bad)} not declared by plant '{plant.name}' (declared: {', '.join(sorted(known))})")
    params = [Parameter(q.name, float(values.get(q.name, q.value)), q.unit, q.lo, q.hi, q.description) for q in plant.parameters]
    return replace(plant, parameters=params)


def parameter_scale(q: Parameter) -> float:
    """The scale the fit divides a parameter by: |nominal|, else its declared range, else 1 [the parameter's unit]."""
    if q.value != 0:
        return abs(float(q.value))
    span = q.hi - q.lo
    return float(span) if np.isfinite(span) and span > 0 else 1.0


@dataclass
class FitModel:
    """The compiled chunk functions of one plant and one set of estimated parameters.

    Attributes
    ----------
    plant : Plant
        The declaration, with the fixed parameters at the values the fit uses.
    estimate : tuple of str
        The estimated parameters, in the order of z.
    scale : ndarray (p,)
        θ = scale ∘ z [parameter units].
    eps : float
        Smoothing width of the model's square roots [state units].
    nx, nu, nm, p : int
        Sizes.
    library : Path
        The compiled library (in the cache).
    functions : dict
        ``lin``, ``eval``, ``sim``, ``meas``: the loaded chunk functions.
    chunk : int
        Samples per call [samples].
    """

    plant: Plant
    estimate: tuple[str, ...]
    scale: np.ndarray
    eps: float
    nx: int
    nu: int
    nm: int
    p: int
    library: Path
    functions: dict[str, ca.Function]
    chunk: int = CHUNK

    @property
    def ncol(self) -> int:
        """Columns of the condensing matrix M: nx (ds[0]) + p (dz) + 1 (c)."""
        return self.nx + self.p + 1


def _symbolic(plant: Plant, estimate: Sequence[str], scale: np.ndarray, eps: float, chunk: int) -> list[ca.Function]:
    """The chunk functions ``lin``, ``evaluate``, ``simulate`` (see the module docstring)."""
    from rkctl.codegen.kernel_specs import model_symbols

    ms = model_symbols(plant, estimate, eps)
    nx, nu, nm, p = plant.nx, plant.nu, plant.nm, len(estimate)
    x, u, z = ms.x, ms.u, ca.SX.sym("z", p)
    up, xs = ca.SX.sym("up", nu), ca.SX.sym("xs", nx)
    md, w = ca.SX.sym("md", nm), ca.SX.sym("w", nm)
    M = ca.SX.sym("M", nx, nx + p + 1)
    xn = ms.step(x, u, z * ca.DM(scale))
    A, P = ca.jacobian(xn, x), ca.jacobian(xn, z)
    d = xn - xs
    Mn = ca.horzcat(ca.mtimes(A, M[:, :nx]), ca.mtimes(A, M[:, nx:nx + p]) + P, ca.mtimes(A, M[:, -1]) + d)
    mm = plant.h(x, up)
    WH = ca.mtimes(ca.diag(w), ca.jacobian(mm, x))
    r = w * (md - mm)
    rows = ca.horzcat(ca.mtimes(WH, M[:, :-1]), r - ca.mtimes(WH, M[:, -1]))
    name = plant.name
    step = ca.Function("step", [M, x, xs, u, z, up, md, w], [Mn, d, rows, r])
    ev = ca.Function("ev", [x, xs, u, z, up, md, w], [d, r])
    sim = ca.Function("sim", [x, u, z, up], [xn, mm])

    S = ca.MX.sym("S", nx, chunk + 1)
    U, Up = ca.MX.sym("U", nu, chunk), ca.MX.sym("Up", nu, chunk)
    Z, M0 = ca.MX.sym("Z", p), ca.MX.sym("M0", nx, nx + p + 1)
    Md, W = ca.MX.sym("Md", nm, chunk), ca.MX.sym("W", nm, chunk)
    Macc, D, Rows, R = step.mapaccum("acc", chunk)(M0, S[:, :chunk], S[:, 1:], U, Z, Up, Md, W)  # Macc: M[n+1], n in the chunk
    ncol = nx + p + 1
    Mend, Ms = Macc[:, (chunk - 1) * ncol:], ca.horzcat(M0, Macc[:, :(chunk - 1) * ncol])
    lin = ca.Function(f"{name}_id_lin", [M0, S, U, Z, Up, Md, W], [Mend, Ms, D, Rows, R],
                      ["M0", "S", "U", "z", "Up", "Md", "W"], ["M_end", "M", "D", "rows", "r"])
    D2, R2 = ev.map(chunk)(S[:, :chunk], S[:, 1:], U, Z, Up, Md, W)
    evaluate = ca.Function(f"{name}_id_eval", [S, U, Z, Up, Md, W], [D2, R2], ["S", "U", "z", "Up", "Md", "W"], ["D", "r"])
    x0 = ca.MX.sym("x0", nx)
    Xn, Mm = sim.mapaccum("sim", chunk)(x0, U, Z, Up)
    simulate = ca.Function(f"{name}_id_sim", [x0, U, Z, Up], [Xn, Mm], ["x0", "U", "z", "Up"], ["X_next", "m"])
    meas = ca.Function("meas", [x, up], [mm, ca.jacobian(mm, x)])
    Mh, Hh = meas.map(chunk)(S[:, :chunk], Up)
    measure = ca.Function(f"{name}_id_meas", [S, Up], [Mh, Hh], ["S", "Up"], ["m", "H"])
    return [lin, evaluate, simulate, measure]


def fit_model(
    plant: Plant,
    estimate: Sequence[str],
    *,
    eps: float | None = None,
    cache_dir: str | Path | None = None,
    chunk: int = CHUNK,
) -> FitModel:
    """Build (or load from the cache) the compiled fit functions of ``plant`` for the parameters ``estimate``.

    Parameters
    ----------
    plant : Plant
        The declaration; parameters not estimated are fixed at their nominal values
        (:func:`with_values` sets others).
    estimate : sequence of str
        Names of the estimated parameters (declared, distinct, at least one).
    eps : float, optional
        Smoothing width of the square roots [state units] (default: the plant's ε / :data:`EPS_DIVISOR`).
    cache_dir : path, optional
        Library cache root (default: rkctl's cache).
    chunk : int
        Samples per call [samples].
    """
    names = tuple(estimate)
    if not names:
        raise ValueError("estimate: name at least one parameter to estimate")
    if len(set(names)) != len(names):
        raise ValueError(f"estimate: a parameter is named twice ({', '.join(names)})")
    for n in names:
        plant.parameter(n)
    eps = float(plant.eps / EPS_DIVISOR if eps is None else eps)
    if not eps >= 0:
        raise ValueError(f"eps: smoothing width must be >= 0 [state units], got {eps}")
    scale = np.array([parameter_scale(plant.parameter(n)) for n in names])
    functions = _symbolic(plant, names, scale, eps, chunk)
    library = compile_functions(f"{plant.name}_identify", functions, cache_dir)
    loaded = {f.name().removeprefix(f"{plant.name}_id_"): ca.external(f.name(), str(library)) for f in functions}
    return FitModel(plant, names, scale, eps, plant.nx, plant.nu, plant.nm, len(names), library, loaded, chunk)


def compile_functions(basename: str, functions: Sequence[ca.Function], cache_dir: str | Path | None = None) -> Path:
    """C for ``functions`` (CasADi's code generator) compiled into the library cache, keyed by the source's bytes.

    Parameters
    ----------
    basename : str
        File stem of the generated C (a C identifier).
    functions : sequence of casadi.Function
        The functions; their names are the exported symbols.
    cache_dir : path, optional
        Library cache root (default: rkctl's cache).

    Returns
    -------
    Path
        The shared library (load each function with ``casadi.external(name, path)``).
    """
    cg = ca.CodeGenerator(f"{basename}.c", {"with_header": False})
    for f in functions:
        cg.add(f)
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + "/")
        src = Path(tmp) / f"{basename}.c"
        digest = hashlib.sha256(src.read_bytes()).hexdigest()[:16]
        named = Path(tmp) / f"{basename}_{digest}.c"
        src.rename(named)
        return build_source(named, "identify", Path(cache_dir) if cache_dir is not None else None)
