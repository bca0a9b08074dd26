"""Checks on a :class:`~codegen.plant.Plant` before any C is emitted.

Every failure raises :class:`~codegen.plant.PlantError` with a message that names
the field, so a user editing a plant file knows where to look.
"""

from __future__ import annotations

import json
import keyword
import math
import re
from typing import Sequence

import casadi as ca

from .plant import Parameter, Plant, PlantError, Signal

__all__ = ["validate", "check_identifier"]

_C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if "
    "inline int long register restrict return short signed sizeof static struct switch typedef "
    "union unsigned void volatile while _Bool _Complex _Imaginary".split()
)


def check_identifier(value: object, field: str) -> str:
    """Return ``value`` if it is a valid C identifier (and Python name), else raise."""
    if not isinstance(value, str) or not _C_IDENT.match(value):
        raise PlantError(f"{field}: {value!r} is not a valid C identifier")
    if value in _C_KEYWORDS or keyword.iskeyword(value):
        raise PlantError(f"{field}: {value!r} is a reserved word in C or Python")
    return value


def _check_signals(group: str, signals: Sequence[Signal], *, min_len: int = 1) -> None:
    if signals is None or len(signals) < min_len:
        raise PlantError(f"{group}: at least {min_len} entr{'y' if min_len == 1 else 'ies'} required")
    seen: set[str] = set()
    for i, s in enumerate(signals):
        if not isinstance(s, Signal):
            raise PlantError(f"{group}[{i}]: expected a Signal, got {type(s).__name__}")
        check_identifier(s.name, f"{group}[{i}].name")
        if s.name in seen:
            raise PlantError(f"{group}: duplicate name '{s.name}'")
        seen.add(s.name)
        if not isinstance(s.unit, str) or not s.unit:
            raise PlantError(f"{group}.{s.name}.unit: a unit string is required (use '-' if dimensionless)")
        for bound in ("lo", "hi"):
            v = getattr(s, bound)
            if not isinstance(v, (int, float)) or math.isnan(v):
                raise PlantError(f"{group}.{s.name}.{bound}: must be a number, got {v!r}")
        if s.lo > s.hi:
            raise PlantError(f"{group}.{s.name}: bounds lo={s.lo} > hi={s.hi} [{s.unit}]")


def _check_parameters(params: Sequence[Parameter]) -> None:
    seen: set[str] = set()
    for i, q in enumerate(params):
        if not isinstance(q, Parameter):
            raise PlantError(f"parameters[{i}]: expected a Parameter, got {type(q).__name__}")
        check_identifier(q.name, f"parameters[{i}].name")
        if q.name in seen:
            raise PlantError(f"parameters: duplicate name '{q.name}'")
        seen.add(q.name)
        if not isinstance(q.value, (int, float)) or not math.isfinite(q.value):
            raise PlantError(f"parameters.{q.name}.value: must be a finite number [{q.unit}], got {q.value!r}")
        if q.lo > q.hi:
            raise PlantError(f"parameters.{q.name}: bounds lo={q.lo} > hi={q.hi} [{q.unit}]")
        if not q.lo <= q.value <= q.hi:
            raise PlantError(
                f"parameters.{q.name}.value: {q.value} [{q.unit}] lies outside its bounds [{q.lo}, {q.hi}]"
            )


def _check_vector(name: str, values: Sequence[float], n: int, unit_hint: str) -> list[float]:
    try:
        vals = [float(v) for v in values]
    except (TypeError, ValueError):
        raise PlantError(f"{name}: expected {n} numbers [{unit_hint}]") from None
    if len(vals) != n:
        raise PlantError(f"{name}: has {len(vals)} entries, expected {n} [{unit_hint}]")
    if not all(math.isfinite(v) for v in vals):
        raise PlantError(f"{name}: entries must be finite [{unit_hint}]")
    return vals


def validate(plant: Plant, theta: Sequence[str] | None = None) -> None:
    """Validate a plant declaration; raise :class:`PlantError` on the first problem.

    Parameters
    ----------
    plant : Plant
        The declaration to check.
    theta : sequence of str, optional
        θ chosen at generation time (default: ``plant.theta``).
    """
    if not isinstance(plant, Plant):
        raise PlantError(f"PLANT: expected a codegen.Plant, got {type(plant).__name__}")
    check_identifier(plant.name, "name")
    _check_signals("states", plant.states)
    _check_signals("inputs", plant.inputs)
    _check_signals("outputs", plant.outputs)
    _check_signals("measurements", plant.measurements)
    _check_parameters(plant.parameters)
    for fn in ("ode", "output", "measure"):
        if not callable(getattr(plant, fn)):
            raise PlantError(f"{fn}: must be a function")
    if not isinstance(plant.Ts, (int, float)) or not math.isfinite(plant.Ts) or plant.Ts <= 0:
        raise PlantError(f"Ts: sample time must be a positive finite number [s], got {plant.Ts!r}")
    if not isinstance(plant.eps, (int, float)) or not math.isfinite(plant.eps) or plant.eps < 0:
        raise PlantError(f"eps: smoothing width must be finite and >= 0 [state units], got {plant.eps!r}")
    th = list(plant.theta if theta is None else theta)
    if not th:
        raise PlantError("theta: at least one uncertain parameter is required")
    if len(set(th)) != len(th):
        raise PlantError(f"theta: duplicate names in {th}")
    for name in th:
        plant.parameter(name)
    for field_name in ("tuning", "scenarios", "faults"):
        try:
            json.dumps(getattr(plant, field_name), allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise PlantError(f"{field_name}: must be JSON data with finite numbers ({exc})") from None
    x0 = _check_vector("x_nominal", plant.x_nominal, plant.nx, "state units")
    u0 = _check_vector("u_nominal", plant.u_nominal, plant.nu, "input units")

    # Evaluate the maps symbolically once: this catches undeclared names
    # (Namespace raises), wrong output counts, and non-finite values.
    x = ca.SX.sym("x", plant.nx)
    u = ca.SX.sym("u", plant.nu)
    p = {q.name: ca.SX.sym(q.name) for q in plant.parameters}
    for eps, label in ((plant.eps, "smoothed"), (0.0, "exact")):
        rhs = plant.f(x, u, p, eps)
        fun = ca.Function("f", [x, u, ca.vertcat(*p.values())], [rhs])
        val = fun(x0, u0, [q.value for q in plant.parameters]).full().ravel()
        bad = [plant.states[i].name for i, v in enumerate(val) if not math.isfinite(v)]
        if bad:
            raise PlantError(
                f"ode: the {label} model is not finite at the nominal point (d{', d'.join(bad)}/dt)"
            )
    for label, expr, sigs in (("output", plant.g(x, u), plant.outputs), ("measure", plant.h(x, u), plant.measurements)):
        val = ca.Function("g", [x, u], [expr])(x0, u0).full().ravel()
        bad = [sigs[i].name for i, v in enumerate(val) if not math.isfinite(v)]
        if bad:
            raise PlantError(f"{label}: not finite at the nominal point ({', '.join(bad)})")
