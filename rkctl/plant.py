"""Declaration of a plant: signals, parameters, ODE and output maps (paper eq. 12-13).

A plant is declared once, in one Python file, as a :class:`Plant`. Its ODE and
output maps are ordinary Python functions written with CasADi operations on
named symbols, e.g. ``x.h1`` or ``p.az13``::

    def ode(x, u, p, sm):
        q13 = p.az13 * p.Sn * sqrt(2 * p.g) * sm.ssqrt(x.h1 - x.h3)
        ...
        return [dh1, dh2, dh3]

``sm`` is a :class:`Smoothing` bound to the smoothing width ε: the controller
model is built with ε > 0 (differentiable everywhere), the true-plant simulator
with ε = 0 (the exact equations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import casadi as ca

__all__ = ["Signal", "Parameter", "Plant", "Smoothing", "PlantError", "Namespace"]


class PlantError(ValueError):
    """A plant declaration is invalid; the message names the offending field."""


@dataclass(frozen=True)
class Signal:
    """A state, input, output or measurement channel.

    Parameters
    ----------
    name : str
        C identifier, unique within its group.
    unit : str
        Physical unit, e.g. ``"m"`` or ``"m^3/s"``.
    lo, hi : float
        Bounds. For inputs: actuator limits, always enforced on commands. For
        states: physical limits the true-plant simulator clips to, and the
        plausibility range of measurements. ``-inf``/``inf`` when unbounded.
    description : str
        One line for documentation.
    display : (str, float), optional
        The unit figures draw it in and the factor to it from ``unit``: drawn
        value = factor × value, e.g. ``("ml/s", 1e6)`` for a flow in m^3/s.
        Default: chosen from the values (:mod:`rkctl.studies.axes`). Data and
        files stay in ``unit``.
    """

    name: str
    unit: str
    lo: float = -math.inf
    hi: float = math.inf
    description: str = ""
    display: tuple[str, float] | None = None


@dataclass(frozen=True)
class Parameter:
    """A physical parameter with its nominal value.

    Parameters
    ----------
    name : str
        C identifier, unique among parameters.
    value : float
        Nominal value, in ``unit``. Parameters not chosen as θ are compiled into
        the kernels as constants with this value.
    unit : str
        Physical unit (``"-"`` for dimensionless).
    lo, hi : float
        Admissible range; the parameter estimator keeps θ̂ inside it.
    description : str
        One line for documentation.
    """

    name: str
    value: float
    unit: str
    lo: float = -math.inf
    hi: float = math.inf
    description: str = ""


class Namespace:
    """Read-only attribute access to named CasADi symbols (``x.h1``).

    Reading a name that is not declared raises a :class:`PlantError` naming it,
    so a typo in an ODE fails at generation time, not in the C.

    Parameters
    ----------
    group : str
        ``x``, ``u`` or ``p`` (for messages).
    names : sequence of str
        Declared names.
    values : sequence
        The CasADi symbols, in the order of ``names``.
    """

    def __init__(self, group: str, names: Sequence[str], values: Sequence[object]):
        object.__setattr__(self, "_group", group)
        object.__setattr__(self, "_items", dict(zip(names, values)))

    def __getattr__(self, name: str) -> object:
        items = object.__getattribute__(self, "_items")
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            return items[name]
        except KeyError:
            group = object.__getattribute__(self, "_group")
            raise PlantError(
                f"{group} '{name}' is used but not declared (declared: {', '.join(items) or 'none'})"
            ) from None

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("plant namespaces are read-only")

    def __getitem__(self, name: str) -> object:
        return self.__getattr__(name)


@dataclass(frozen=True)
class Smoothing:
    """Square roots used by flow laws, exact (ε = 0) or smoothed (ε > 0).

    The smoothed form follows docs/assumptions.md: sgn(d)·√|d| becomes d / (d² + ε²)^(1/4),
    written as ``d / sqrt(sqrt(d*d + eps*eps))`` (``pow(., 0.25)`` is ~4x slower
    in C). It is C-infinity, odd, and within ε/… of the exact root for |d| ≫ ε;
    its derivative at d = 0 is 1/√ε instead of infinity.

    Parameters
    ----------
    eps : float
        Smoothing width, in the unit of the argument (m for tank levels).
    """

    eps: float

    def ssqrt(self, d: object) -> object:
        """Signed square root sgn(d)·√|d| (exact when ε = 0)."""
        if self.eps == 0.0:
            return ca.sign(d) * ca.sqrt(ca.fabs(d))
        return d / ca.sqrt(ca.sqrt(d * d + self.eps * self.eps))

    def sqrt_abs(self, h: object) -> object:
        """√|h| for an outflow through a bottom orifice.

        Exact: √|h|. Smoothed: the same odd form as :meth:`ssqrt` (docs/assumptions.md), which
        equals √h for h ≫ ε ≥ 0 and stays differentiable at an empty tank.
        """
        if self.eps == 0.0:
            return ca.sqrt(ca.fabs(h))
        return self.ssqrt(h)


OdeFn = Callable[[Namespace, Namespace, Namespace, Smoothing], Sequence[object]]
OutFn = Callable[[Namespace, Namespace], Sequence[object]]


@dataclass(frozen=True)
class Plant:
    """A continuous-time plant ẋ = f(x, u, p), y = g(x, u), m = h(x, u) (eq. 12).

    Parameters
    ----------
    name : str
        Model name; a C identifier used as the prefix of every exported symbol.
    states, inputs : sequence of Signal
        x and u with units and bounds (eq. 13).
    parameters : sequence of Parameter
        Every parameter the ODE may read through ``p.<name>``.
    ode : callable
        ``ode(x, u, p, sm) -> list`` of ẋ, one expression per state, in state
        units per second.
    outputs : sequence of Signal
        Controlled outputs y (tracked by the controllers).
    output : callable
        ``output(x, u) -> list`` of y, one expression per output.
    measurements : sequence of Signal
        Measured channels m (used by the EKF update).
    measure : callable
        ``measure(x, u) -> list`` of m, one expression per measurement.
    theta : sequence of str
        Default uncertain parameters θ; may be overridden at generation time.
    Ts : float
        Sample time [s].
    eps : float
        Default smoothing width of the controller model, in state units.
    x_nominal, u_nominal : sequence of float
        An operating point; the ODE must be finite there (checked).
    description : str
        One paragraph for the manifest and the generated header.
    settings : mapping
        Default controller settings for this plant, copied into the manifest:
        ``lam`` (one per input), ``Q``, ``R``, ``P0``, ``theta0``, ``mu``,
        ``delta``, ... (the rows of :mod:`rkctl.settings.table`, ``docs/settings.md``).
    scenarios : mapping
        Named closed-loop scenarios (JSON data: steps, x0, u_init, reference,
        cases); the first is the default (see :mod:`rkctl.sim.scenario`).
    faults : mapping
        Named fault scenarios (JSON data), copied into the manifest for
        ``rkctl run --fault`` (see :mod:`rkctl.sim.faults`).
    kmax : int, optional
        Largest prediction horizon to generate kernels for [samples] (default 5,
        or the declared ``settings["horizon"]`` if larger); ``rkctl codegen --kmax`` overrides it.
    safety : mapping
        What a client of the real plant does when it cannot control it
        (``rkctl connect``, :mod:`rkctl.rig`): ``fallback`` is ``"safe"`` (send
        the safe input) or ``"hold"`` (hold the last good command) for a sample
        that misses its deadline; optional ``lost_connection``, the same choice
        for the samples of a lost connection (default: as ``fallback``);
        ``u_safe`` is the safe input, one value per input within its bounds
        [input units], also sent when a run stops; optional ``description``
        (one line). Empty: none declared.
    source : str
        The plant file it was loaded from (set by the loader; recorded in the manifest).
    """

    name: str
    states: Sequence[Signal]
    inputs: Sequence[Signal]
    parameters: Sequence[Parameter]
    ode: OdeFn
    outputs: Sequence[Signal]
    output: OutFn
    measurements: Sequence[Signal]
    measure: OutFn
    theta: Sequence[str]
    Ts: float
    eps: float
    x_nominal: Sequence[float]
    u_nominal: Sequence[float]
    description: str = ""
    settings: Mapping[str, object] = field(default_factory=dict)
    scenarios: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    faults: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    kmax: int | None = None
    safety: Mapping[str, object] = field(default_factory=dict)
    source: str = field(default="", compare=False)

    # -- sizes -------------------------------------------------------------
    @property
    def nx(self) -> int:
        return len(self.states)

    @property
    def nu(self) -> int:
        return len(self.inputs)

    @property
    def ny(self) -> int:
        return len(self.outputs)

    @property
    def nm(self) -> int:
        return len(self.measurements)

    @property
    def nominal(self) -> Mapping[str, float]:
        """Nominal parameter values by name."""
        return {q.name: float(q.value) for q in self.parameters}

    def parameter(self, name: str) -> Parameter:
        """The declared parameter ``name``; :class:`PlantError` if unknown."""
        for q in self.parameters:
            if q.name == name:
                return q
        raise PlantError(f"theta: '{name}' is not a declared parameter of plant '{self.name}'")

    # -- symbolic evaluation -------------------------------------------------
    def namespaces(
        self, x: ca.SX, u: ca.SX, p: Mapping[str, object]
    ) -> tuple[Namespace, Namespace, Namespace]:
        """Wrap symbol vectors as named namespaces for ``ode``/``output``."""
        xs = Namespace("state", [s.name for s in self.states], [x[i] for i in range(self.nx)])
        us = Namespace("input", [s.name for s in self.inputs], [u[i] for i in range(self.nu)])
        ps = Namespace("parameter", list(p.keys()), list(p.values()))
        return xs, us, ps

    def f(self, x: ca.SX, u: ca.SX, p: Mapping[str, object], eps: float) -> ca.SX:
        """ẋ = f(x, u, p) as an SX column, with smoothing width ``eps``."""
        xs, us, ps = self.namespaces(x, u, p)
        rhs = list(self.ode(xs, us, ps, Smoothing(float(eps))))
        if len(rhs) != self.nx:
            raise PlantError(f"ode: returns {len(rhs)} derivatives, plant has {self.nx} states")
        return ca.vertcat(*rhs)

    def g(self, x: ca.SX, u: ca.SX) -> ca.SX:
        """Controlled outputs y = g(x, u) as an SX column."""
        return self._map(self.output, "output", self.ny, x, u)

    def h(self, x: ca.SX, u: ca.SX) -> ca.SX:
        """Measurements m = h(x, u) as an SX column."""
        return self._map(self.measure, "measure", self.nm, x, u)

    def _map(self, fn: OutFn, label: str, n: int, x: ca.SX, u: ca.SX) -> ca.SX:
        xs, us, _ = self.namespaces(x, u, {})
        out = list(fn(xs, us))
        if len(out) != n:
            raise PlantError(f"{label}: returns {len(out)} values, plant declares {n}")
        return ca.vertcat(*out)
