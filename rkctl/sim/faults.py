"""Fault scenarios: generic fault kinds; each plant declares its named faults.

Nothing here knows a particular plant. A plant file declares named faults in
the ``faults=`` field of its :class:`rkctl.plant.Plant` (JSON data, copied
into ``manifest["faults"]``), each one of these kinds:

``parameter``
    A true-plant parameter changes at ``time`` [s]: to ``value`` [its unit],
    or to ``fraction`` [-] times the value it would have had without the fault
    (so it composes with a case that already varies the parameter). With
    ``ramp`` > 0 [s] the change is linear over [time, time + ramp]; 0 is a step.
    Only the true plant sees it; the controller model keeps its nominal value
    (or its estimate, if the parameter is in θ).
``actuator``
    The same mechanics for an actuator-efficiency parameter of the plant
    (e.g. a pump that delivers k·u of its command u); a separate kind so the
    report can say which faults are actuator faults.
``sensor_bias``
    Measurement ``channel`` reads ``bias`` [its unit] too high from ``time``
    on, for ``duration`` [s] (default: to the end of the run).
``sensor_dropout``
    ``channel`` reads NaN for ``duration`` [s] from ``time`` (default: to the
    end); the EKF skips missing values and keeps predicting.
``sensor_stuck``
    ``channel`` holds the last value it read before ``time`` (noise included),
    for ``duration`` [s] (default: to the end).

Every entry may have a ``description`` (one line: the physics) and a ``time``
(default onset [s], overridden by ``rkctl run --fault-time``). Example::

    "clog13": {"kind": "parameter", "parameter": "az13", "fraction": 0.4, "time": 150.0,
               "description": "pipe 1-3 partly clogged: az13 steps to 40 % of nominal"}

A :class:`Fault` acts through the two hooks of :func:`rkctl.runner.run_closed_loop`:
true-plant parameter functions of t and sensor-fault callables
``f(t, values) -> values`` (:mod:`rkctl.sim.sensors`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any, Callable, Mapping, Sequence

from rkctl.model.manifest import Manifest, SignalInfo

__all__ = ["Fault", "KINDS", "declared_faults", "fault_from_manifest", "parse_fault", "SensorBias", "SensorDropout", "SensorStuck"]

ParamValue = Any  # float or callable t -> float

#: Fault kinds and the keys each accepts (besides ``kind``, ``description``, ``time``).
KINDS: dict[str, tuple[str, ...]] = {
    "parameter": ("parameter", "value", "fraction", "ramp"),
    "actuator": ("parameter", "value", "fraction", "ramp"),
    "sensor_bias": ("channel", "bias", "duration"),
    "sensor_dropout": ("channel", "duration"),
    "sensor_stuck": ("channel", "duration"),
}
_PARAMETER_KINDS = ("parameter", "actuator")


@dataclass(frozen=True)
class Fault:
    """One fault: what fails, when, and how.

    Attributes
    ----------
    name : str
        The plant's name for it (``rkctl run --fault NAME``).
    kind : str
        One of :data:`KINDS`.
    target : str
        Parameter name (parameter, actuator) or measurement channel (sensor kinds).
    unit : str
        Unit of the target.
    time : float
        Onset t_f [s].
    value, fraction : float or None
        Parameter kinds: value after the fault [unit], or factor on the
        pre-fault value [-]; exactly one is set.
    ramp : float
        Parameter kinds: duration of the linear change [s] (0: a step).
    bias : float
        ``sensor_bias``: offset added to the reading [unit].
    duration : float
        Sensor kinds: how long the fault lasts [s] (inf: to the end).
    description : str
        One line of physics.
    """

    name: str
    kind: str
    target: str
    unit: str
    time: float
    value: float | None = None
    fraction: float | None = None
    ramp: float = 0.0
    bias: float = 0.0
    duration: float = math.inf
    description: str = ""

    @property
    def is_sensor_fault(self) -> bool:
        return self.kind.startswith("sensor_")

    def with_time(self, time: float) -> "Fault":
        """The same fault with onset ``time`` [s] (finite, >= 0)."""
        return replace(self, time=_number(time, f"fault time of {self.name!r}", "s", lo=0.0))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (inf duration as None)."""
        d = asdict(self)
        d["duration"] = None if math.isinf(self.duration) else self.duration
        return d

    def plant_params(self, params: Mapping[str, ParamValue], nominal: Mapping[str, float]) -> dict[str, ParamValue]:
        """True-plant parameters with this fault applied (a new mapping; sensor faults: unchanged).

        Parameters
        ----------
        params : mapping
            Parameter overrides without the fault (constants or functions of t [s]).
        nominal : mapping
            Nominal values of every plant parameter.
        """
        out = dict(params)
        if self.kind in _PARAMETER_KINDS:
            base = params.get(self.target, nominal[self.target])
            out[self.target] = _FaultedParameter(base, self.value, self.fraction, self.time, self.ramp)
        return out

    def sensor_faults(self, channels: Sequence[SignalInfo]) -> list[Callable[[float, list[float]], list[float]]]:
        """Fresh sensor-fault callables for one run (a stuck sensor keeps state); [] for plant faults."""
        if not self.is_sensor_fault:
            return []
        i = [c.name for c in channels].index(self.target)
        end = self.time + self.duration
        if self.kind == "sensor_bias":
            return [SensorBias(i, self.bias, self.time, end)]
        if self.kind == "sensor_dropout":
            return [SensorDropout(i, self.time, end)]
        return [SensorStuck(i, self.time, end)]


class _FaultedParameter:
    """p(t): the pre-fault value until t_f, then (after an optional ramp) the faulted value."""

    def __init__(self, base: ParamValue, value: float | None, fraction: float | None, t_f: float, ramp: float):
        self.base, self.value, self.fraction, self.t_f, self.ramp = base, value, fraction, t_f, ramp

    def __call__(self, t: float) -> float:
        b = float(self.base(t)) if callable(self.base) else float(self.base)
        if t < self.t_f:
            return b
        target = self.value if self.value is not None else self.fraction * b
        if self.ramp > 0.0 and t < self.t_f + self.ramp:
            return b + (target - b) * (t - self.t_f) / self.ramp
        return target


class SensorBias:
    """Adds ``bias`` to channel ``index`` for t in [start, end) [s]."""

    def __init__(self, index: int, bias: float, start: float, end: float):
        self.index, self.bias, self.start, self.end = index, bias, start, end

    def __call__(self, t: float, values: list[float]) -> list[float]:
        if self.start <= t < self.end:
            values = list(values)
            values[self.index] = values[self.index] + self.bias
        return values


class SensorDropout:
    """Channel ``index`` reads NaN for t in [start, end) [s]."""

    def __init__(self, index: int, start: float, end: float):
        self.index, self.start, self.end = index, start, end

    def __call__(self, t: float, values: list[float]) -> list[float]:
        if self.start <= t < self.end:
            values = list(values)
            values[self.index] = math.nan
        return values


class SensorStuck:
    """Channel ``index`` holds its last reading before ``start`` for t in [start, end) [s].

    One instance per run: it remembers the last healthy reading. If the first
    reading it sees is already at t >= start, that reading is the one held.
    """

    def __init__(self, index: int, start: float, end: float):
        self.index, self.start, self.end = index, start, end
        self.held: float | None = None

    def __call__(self, t: float, values: list[float]) -> list[float]:
        if self.start <= t < self.end:
            if self.held is None:
                self.held = values[self.index]
            values = list(values)
            values[self.index] = self.held
        elif t < self.start:
            self.held = values[self.index]
        return values


# --------------------------------------------------------------------------- parsing
def _number(value: Any, what: str, unit: str, *, lo: float = -math.inf, lo_open: bool = False, allow_inf: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{what}: expected a number [{unit}], got {value!r}")
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not (allow_inf and v > 0)):
        raise ValueError(f"{what}: must be finite [{unit}], got {v}")
    if v < lo or (lo_open and v == lo):
        raise ValueError(f"{what}: must be {'>' if lo_open else '>='} {lo} [{unit}], got {v}")
    return v


def parse_fault(name: str, spec: Mapping[str, Any], manifest: Manifest) -> Fault:
    """Validate one declared fault against the plant's parameters and channels.

    Raises ``ValueError`` naming the fault, the offending key and its unit.
    """
    where = f"fault {name!r}"
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where}: expected a mapping with a 'kind', got {spec!r}")
    kind = spec.get("kind")
    if kind not in KINDS:
        raise ValueError(f"{where}: kind must be one of {', '.join(KINDS)}, got {kind!r}")
    allowed = {"kind", "description", "time", *KINDS[kind]}
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)} for kind {kind!r} (allowed: {', '.join(sorted(allowed))})")
    time = _number(spec.get("time", 0.0), f"{where}: time", "s", lo=0.0)
    description = str(spec.get("description", ""))
    if kind in _PARAMETER_KINDS:
        params = {p.name: p for p in manifest.parameters}
        target = spec.get("parameter")
        if target not in params:
            raise ValueError(f"{where}: parameter must be one of {', '.join(params)}, got {target!r}")
        p = params[target]
        if ("value" in spec) == ("fraction" in spec):
            raise ValueError(f"{where}: give exactly one of 'value' [{p.unit}] or 'fraction' [-] for {target}")
        value = fraction = None
        if "value" in spec:
            value = _number(spec["value"], f"{where}: value", p.unit)
            after = value
        else:
            fraction = _number(spec["fraction"], f"{where}: fraction", "-", lo=0.0)
            after = fraction * p.value
        if not p.lo <= after <= p.hi:
            raise ValueError(f"{where}: {target} = {after} [{p.unit}] after the fault lies outside its declared range [{p.lo}, {p.hi}]")
        ramp = _number(spec.get("ramp", 0.0), f"{where}: ramp", "s", lo=0.0)
        return Fault(name, kind, target, p.unit, time, value=value, fraction=fraction, ramp=ramp, description=description)
    channels = {c.name: c for c in manifest.signals("measurements")}
    target = spec.get("channel")
    if target not in channels:
        raise ValueError(f"{where}: channel must be one of the measurements {', '.join(channels)}, got {target!r}")
    unit = channels[target].unit
    duration = _number(spec.get("duration", math.inf), f"{where}: duration", "s", lo=0.0, lo_open=True, allow_inf=True)
    bias = 0.0
    if kind == "sensor_bias":
        if "bias" not in spec:
            raise ValueError(f"{where}: sensor_bias needs 'bias' [{unit}]")
        bias = _number(spec["bias"], f"{where}: bias", unit)
    return Fault(name, kind, target, unit, time, bias=bias, duration=duration, description=description)


def declared_faults(manifest: Manifest) -> dict[str, Fault]:
    """Every fault the plant declares, validated, in declaration order.

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    """
    return {name: parse_fault(name, spec, manifest) for name, spec in manifest.faults.items()}


def fault_from_manifest(manifest: Manifest, name: str, *, time: float | None = None) -> Fault:
    """The plant's fault ``name``, optionally with another onset ``time`` [s].

    Raises ``ValueError`` for an unknown name (listing the declared ones) or a
    malformed declaration.

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    name : str
        A declared fault.
    time : float, optional
        Onset [s] (default: the declared one).
    """
    specs = manifest.faults
    if name not in specs:
        have = ", ".join(specs) if specs else "none declared"
        raise ValueError(f"fault: unknown fault {name!r} for model '{manifest.model}' (known: {have})")
    fault = parse_fault(name, specs[name], manifest)
    return fault if time is None else fault.with_time(time)
