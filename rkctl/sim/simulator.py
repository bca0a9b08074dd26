"""The true plant: exact ODE, zero-order-hold input, accurate integration.

This is the only place the *true* equations run, and they come from a separate
generated library (``<model>_plant.c``): the exact ODE (ε = 0) with all
parameters as inputs, integrated by RK4 sub-steps (40 per sample by default,
one-sample error < 1e-6 m against CVODES), states clipped to their declared
bounds after every sub-step (tank levels never below 0). The estimators and
controllers never call it.

Parameters may vary with time: each is a constant or a function of t [s],
evaluated at the middle of the sample (second order in the parameter's rate).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Mapping, Sequence, Union

import casadi as ca
import numpy as np

from rkctl.model.build import build_library
from rkctl.model.kernels import KernelCall
from rkctl.model.manifest import Manifest
from rkctl.model.store import load_manifest
from rkctl.model.checks import as_vector

__all__ = ["PlantSimulator", "ParamValue", "plant_parameters", "parameter_values", "parameter_table", "initial_state"]

ParamValue = Union[float, Callable[[float], float]]


class PlantSimulator:
    """Simulator of the true plant, do-mpc style: ``x = sim.make_step(u)``.

    Parameters
    ----------
    model : str or path
        Generated model name or folder (e.g. ``"tts"``).
    x0 : array_like (nx,)
        Initial true state [state units].
    params : mapping, optional
        Overrides of the nominal parameters: ``{"az13": 0.6}`` or
        ``{"az13": lambda t: 0.52 + 0.28 * math.sin(0.0133 * math.pi * t)}``
        (t in s). Unknown names raise ``ValueError``.
    t0 : float
        Time of ``x0`` [s].
    cache_dir : path, optional
        Library cache root.

    Attributes
    ----------
    x : ndarray (nx,)
        True state at :attr:`t`.
    t : float
        Current time [s].
    clipped : list of float
        Per state, the RK4 sub-steps of the last :meth:`make_step` at which the
        simulator clipped it to its declared bounds (0 for every state before
        the first step). A state the ODE would take past a bound (a tank below
        empty, a velocity beyond its declared range) is held there; runs count
        the samples where it happened (``summary["clipped"]``).
    """

    def __init__(
        self,
        model: str | Path | Manifest,
        x0: object,
        *,
        params: Mapping[str, ParamValue] | None = None,
        t0: float = 0.0,
        cache_dir: str | Path | None = None,
    ):
        self.manifest = model if isinstance(model, Manifest) else load_manifest(model)
        lib = build_library(self.manifest, "plant", Path(cache_dir) if cache_dir is not None else None)
        kinfo = self.manifest.plant_kernels
        self._step = KernelCall(ca.external(kinfo["plant_step"]["symbol"], str(lib))).fast
        self._output = KernelCall(ca.external(kinfo["plant_output"]["symbol"], str(lib))).fast
        self.states = self.manifest.signals("states")
        self.inputs = self.manifest.signals("inputs")
        self.nx, self.nu = len(self.states), len(self.inputs)
        self.ny = len(self.manifest.signals("outputs"))
        self.Ts = self.manifest.Ts
        self.parameter_names = [p.name for p in self.manifest.parameters]
        self._params: dict[str, ParamValue] = plant_parameters(self.manifest, params)
        self._x = initial_state(self.manifest, x0)
        self.clipped: list[float] = [0.0] * self.nx
        t = float(t0) if isinstance(t0, (int, float)) and not isinstance(t0, bool) else math.nan
        if not math.isfinite(t):
            raise ValueError(f"t0: time of x0 must be a finite number [s], got {t0!r}")
        self.t = t
        self.params_at(self.t + 0.5 * self.Ts)  # a parameter function that is broken at the start fails here, not in the loop

    @property
    def x(self) -> np.ndarray:
        """True state x(t), shape (nx,) [state units] (a copy)."""
        return np.array(self._x)

    @property
    def state(self) -> list[float]:
        """True state x(t) as a list [state units] (a copy; cheaper than :attr:`x`)."""
        return list(self._x)

    def reset(self, x0: object) -> list[float]:
        """Put the true plant at state ``x0`` [state units] (checked against the declared bounds); returns it as a list."""
        self._x = initial_state(self.manifest, x0)
        return list(self._x)

    def params_at(self, t: float) -> list[float]:
        """All parameter values at time t [s], in manifest order."""
        return parameter_values(self.manifest, self._params, t)

    def param(self, name: str, t: float) -> float:
        """One parameter's value at time t [s]."""
        v = self._params[name]
        return float(v(t)) if callable(v) else v

    def outputs(self, u: Sequence[float] | None = None) -> tuple[list[float], list[float]]:
        """True controlled outputs y and noise-free measurements m at the current state."""
        uu = [0.0] * self.nu if u is None else list(u)
        out = self._output(*self._x, *uu)
        return out[: self.ny], out[self.ny:]

    def make_step(self, u: Sequence[float]) -> list[float]:
        """Advance one sample with u held (ZOH); returns the new true state.

        Parameters
        ----------
        u : sequence (nu,)
            Actuator command [input units]; values beyond the input bounds are
            saturated by the actuator (clipped), non-finite values raise.
        """
        uu = []
        for i, v in enumerate(u):
            v = float(v)
            if not math.isfinite(v):
                raise ValueError(f"u: non-finite actuator command {v} for {self.inputs[i].name} [{self.inputs[i].unit}]")
            uu.append(min(max(v, self.inputs[i].lo), self.inputs[i].hi))
        if len(uu) != self.nu:
            raise ValueError(f"u: expected {self.nu} inputs, got {len(uu)}")
        p = self.params_at(self.t + 0.5 * self.Ts)
        out = self._step(*self._x, *uu, *p)
        self._x, self.clipped = out[: self.nx], out[self.nx:]
        self.t += self.Ts
        return self._x


def plant_parameters(manifest: Manifest, params: Mapping[str, ParamValue] | None = None) -> dict[str, ParamValue]:
    """Every true-plant parameter: the nominal values with ``params`` over them, checked.

    Parameters
    ----------
    manifest : Manifest
        The generated model (its parameters, nominal values and units).
    params : mapping, optional
        Overrides: a finite number [the parameter's unit] or a function of t [s] per name.

    Raises
    ------
    ValueError
        ``params`` is not a mapping, names an unknown parameter, or gives a value that is not finite.
    """
    out: dict[str, ParamValue] = {p.name: p.value for p in manifest.parameters}
    if params is not None and not isinstance(params, Mapping):
        raise ValueError(f"params: expected a mapping of parameter names to values or functions of t [s], got {type(params).__name__}")
    for name, value in (params or {}).items():
        if name not in out:
            raise ValueError(f"params: unknown parameter {name!r} (known: {', '.join(p.name for p in manifest.parameters)})")
        if not callable(value):
            try:
                v = float(value) if not isinstance(value, bool) else math.nan
            except (TypeError, ValueError):
                v = math.nan
            if not math.isfinite(v):
                unit = next(p.unit for p in manifest.parameters if p.name == name)
                raise ValueError(f"params: {name} must be a finite number [{unit}] or a function of t [s], got {value!r}")
            value = v
        out[name] = value
    return out


def parameter_values(manifest: Manifest, params: Mapping[str, ParamValue], t: float) -> list[float]:
    """All parameter values at time t [s], in manifest order (each checked finite).

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    params : mapping
        Every parameter in manifest order, a number or a function of t [s] (:func:`plant_parameters`).
    t : float
        Time [s].
    """
    out = []
    for name, v in params.items():  # manifest order (plant_parameters)
        val = float(v(t)) if callable(v) else v
        if not math.isfinite(val):
            unit = next(p.unit for p in manifest.parameters if p.name == name)
            raise ValueError(f"params: {name}(t={t} s) is not finite ({val}) [{unit}]")
        out.append(val)
    return out


def parameter_table(manifest: Manifest, params: Mapping[str, ParamValue], steps: int, *, t0: float = 0.0) -> np.ndarray:
    """The parameters :meth:`PlantSimulator.make_step` uses over ``steps`` samples, one row per sample.

    Row n holds the values at the middle of sample n, ``t_n + Ts/2``, with
    ``t_n`` accumulated as the simulator does (``t += Ts`` per sample), so
    each row equals the simulator's to the last bit.

    Parameters
    ----------
    manifest : Manifest
        The generated model (Ts [s]).
    params : mapping
        Every parameter, a number or a function of t [s] (:func:`plant_parameters`).
    steps : int
        Number of samples.
    t0 : float
        Time of the first sample [s].

    Returns
    -------
    ndarray, shape (steps, n_p)
        Parameter values [parameter units], manifest order.
    """
    Ts = manifest.Ts
    if not any(callable(v) for v in params.values()):
        row = parameter_values(manifest, params, t0)
        return np.tile(np.array(row, dtype=float), (steps, 1))
    out = np.empty((steps, len(manifest.parameters)))
    t = float(t0)
    for n in range(steps):
        out[n] = parameter_values(manifest, params, t + 0.5 * Ts)
        t += Ts
    return out


def initial_state(manifest: Manifest, x0: object) -> list[float]:
    """The true plant's initial state, checked against the states' bounds [state units].

    Parameters
    ----------
    manifest : Manifest
        The generated model (its states and their bounds).
    x0 : array_like (nx,)
        Initial true state [state units].
    """
    states = manifest.signals("states")
    x = as_vector(x0, len(states), "x0", states)
    for i, s in enumerate(states):
        if not s.lo <= x[i] <= s.hi:
            raise ValueError(f"x0: {s.name} = {x[i]} [{s.unit}] lies outside its bounds [{s.lo}, {s.hi}]")
    return x
