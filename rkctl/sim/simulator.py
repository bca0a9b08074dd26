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

__all__ = ["PlantSimulator", "ParamValue"]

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
        self._nominal = {p.name: p.value for p in self.manifest.parameters}
        self._params: dict[str, ParamValue] = dict(self._nominal)
        if params is not None and not isinstance(params, Mapping):
            raise ValueError(f"params: expected a mapping of parameter names to values or functions of t [s], got {type(params).__name__}")
        for name, value in (params or {}).items():
            if name not in self._nominal:
                raise ValueError(f"params: unknown parameter {name!r} (known: {', '.join(self.parameter_names)})")
            if not callable(value):
                try:
                    v = float(value) if not isinstance(value, bool) else math.nan
                except (TypeError, ValueError):
                    v = math.nan
                if not math.isfinite(v):
                    unit = next(p.unit for p in self.manifest.parameters if p.name == name)
                    raise ValueError(f"params: {name} must be a finite number [{unit}] or a function of t [s], got {value!r}")
                value = v
            self._params[name] = value
        self._x = as_vector(x0, self.nx, "x0", self.states)
        for i, s in enumerate(self.states):
            if not s.lo <= self._x[i] <= s.hi:
                raise ValueError(f"x0: {s.name} = {self._x[i]} [{s.unit}] lies outside its bounds [{s.lo}, {s.hi}]")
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

    def params_at(self, t: float) -> list[float]:
        """All parameter values at time t [s], in manifest order."""
        out = []
        for name in self.parameter_names:
            v = self._params[name]
            val = float(v(t)) if callable(v) else v
            if not math.isfinite(val):
                unit = next(p.unit for p in self.manifest.parameters if p.name == name)
                raise ValueError(f"params: {name}(t={t} s) is not finite ({val}) [{unit}]")
            out.append(val)
        return out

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
        self._x = self._step(*self._x, *uu, *p)
        self.t += self.Ts
        return self._x
