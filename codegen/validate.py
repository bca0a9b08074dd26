"""Checks on a :class:`~rkctl.plant.Plant` before any C is emitted.

Every failure raises :class:`~rkctl.plant.PlantError` with a message that
starts with the offending field (``states[2].name: ...``,
``scenarios.QT-A.x0: ...``), so a user editing a plant file knows where to
look. The rules, in the order they are checked:

1. required fields present (``None`` counts as missing), of the right kind;
2. names are valid C identifiers (and Python attribute names), unique in
   their group; bounds are numbers with lo <= hi; actuator bounds finite;
3. θ names declared, unique, and appearing in the ODE;
4. nominal point of the right dimensions and inside the bounds;
5. the maps evaluate symbolically: a parameter, state or input used but not
   declared, a wrong number of returned expressions, a Python function that
   cannot take CasADi symbols (``math.sqrt``) are reported with the map's name;
6. ODE (smoothed and exact), outputs and measurements finite at the nominal
   point, and the smoothed ODE's Jacobian finite there (the EKF needs it);
7. settings and scenarios: JSON data with finite numbers and the plant's
   dimensions (:mod:`rkctl.codegen.validate_data`);
8. the safety declaration: a known fallback and a safe input within the
   input bounds.
"""

from __future__ import annotations

import keyword
import math
import re
from typing import Any, Sequence

import casadi as ca

from rkctl.plant import Parameter, Plant, PlantError, Signal

from .validate_data import check_faults, check_point, check_safety, check_scenarios, check_settings

__all__ = ["validate", "check_identifier", "REQUIRED_FIELDS"]

_C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if "
    "inline int long register restrict return short signed sizeof static struct switch typedef "
    "union unsigned void volatile while _Bool _Complex _Imaginary".split()
)

#: Fields every plant declares (the others have defaults).
REQUIRED_FIELDS = (
    "name", "states", "inputs", "parameters", "ode", "outputs", "output", "measurements", "measure",
    "theta", "Ts", "eps", "x_nominal", "u_nominal",
)


def check_identifier(value: object, field: str) -> str:
    """Return ``value`` if it is a valid C identifier (and Python name), else raise."""
    if not isinstance(value, str) or not _C_IDENT.match(value):
        raise PlantError(f"{field}: {value!r} is not a valid C identifier (letters, digits, '_'; not starting with a digit)")
    if value in _C_KEYWORDS or keyword.iskeyword(value):
        raise PlantError(f"{field}: {value!r} is a reserved word in C or Python")
    if value.startswith("__"):
        raise PlantError(f"{field}: {value!r} starts with '__' (reserved in C and for Python internals)")
    return value


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_signals(group: str, signals: object) -> None:
    if isinstance(signals, (str, Signal)) or not isinstance(signals, (list, tuple)):
        raise PlantError(f"{group}: expected a list of rkctl.plant.Signal, got {type(signals).__name__}")
    if len(signals) < 1:
        raise PlantError(f"{group}: at least 1 entry required")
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
            if not _is_number(v) or math.isnan(v):
                raise PlantError(f"{group}.{s.name}.{bound}: must be a number [{s.unit}], got {v!r}")
        if s.lo > s.hi:
            raise PlantError(f"{group}.{s.name}: bounds lo={s.lo} > hi={s.hi} [{s.unit}]")
        if s.display is not None:
            d = s.display
            if not (isinstance(d, tuple) and len(d) == 2 and isinstance(d[0], str) and d[0] and _is_number(d[1])
                    and math.isfinite(d[1]) and d[1] > 0):
                raise PlantError(f"{group}.{s.name}.display: expected (unit, factor from {s.unit}), a name and a finite number > 0, "
                                 f"e.g. ('ml/s', 1e6), got {d!r}")


def _check_inputs(inputs: Sequence[Signal]) -> None:
    for s in inputs:
        if not (math.isfinite(s.lo) and math.isfinite(s.hi)) or not s.lo < s.hi:
            raise PlantError(
                f"inputs.{s.name}: actuator bounds must be finite with lo < hi [{s.unit}], got [{s.lo}, {s.hi}] "
                "(commands are clipped to them and the index J normalises moves by them)"
            )


def _check_parameters(params: object) -> None:
    if isinstance(params, (str, Parameter)) or not isinstance(params, (list, tuple)):
        raise PlantError(f"parameters: expected a list of rkctl.plant.Parameter, got {type(params).__name__}")
    seen: set[str] = set()
    for i, q in enumerate(params):
        if not isinstance(q, Parameter):
            raise PlantError(f"parameters[{i}]: expected a Parameter, got {type(q).__name__}")
        check_identifier(q.name, f"parameters[{i}].name")
        if q.name in seen:
            raise PlantError(f"parameters: duplicate name '{q.name}'")
        seen.add(q.name)
        if not isinstance(q.unit, str) or not q.unit:
            raise PlantError(f"parameters.{q.name}.unit: a unit string is required (use '-' if dimensionless)")
        if not _is_number(q.value) or not math.isfinite(q.value):
            raise PlantError(f"parameters.{q.name}.value: must be a finite number [{q.unit}], got {q.value!r}")
        for bound in ("lo", "hi"):
            v = getattr(q, bound)
            if not _is_number(v) or math.isnan(v):
                raise PlantError(f"parameters.{q.name}.{bound}: must be a number [{q.unit}], got {v!r}")
        if q.lo > q.hi:
            raise PlantError(f"parameters.{q.name}: bounds lo={q.lo} > hi={q.hi} [{q.unit}]")
        if not q.lo <= q.value <= q.hi:
            raise PlantError(f"parameters.{q.name}.value: {q.value} [{q.unit}] lies outside its bounds [{q.lo}, {q.hi}]")


def _check_theta(plant: Plant, theta: object) -> list[str]:
    if isinstance(theta, str) or not isinstance(theta, (list, tuple)):
        raise PlantError(f"theta: expected a list of parameter names, e.g. ['{theta}'], got {theta!r}")
    th = list(theta)
    if not th:
        raise PlantError("theta: at least one uncertain parameter is required")
    if len(set(th)) != len(th):
        raise PlantError(f"theta: duplicate names in {th}")
    for name in th:
        if not isinstance(name, str):
            raise PlantError(f"theta: names must be strings, got {name!r}")
        plant.parameter(name)
    return th


def _evaluate(label: str, build: Any) -> ca.SX:
    """Build a map's expression; turn any failure into a PlantError naming the map."""
    try:
        return build()
    except PlantError as exc:
        msg = str(exc)
        raise PlantError(msg if msg.startswith(f"{label}:") else f"{label}: {msg}") from None
    except Exception as exc:  # a user function that cannot take CasADi symbols
        hint = " (use casadi functions such as casadi.sqrt, not math.*)" if "SX" in str(exc) or "must be real" in str(exc) else ""
        raise PlantError(f"{label}: raised {type(exc).__name__}: {exc}{hint}") from None


def _nan_hint(expr: ca.SX) -> str:
    """Python's math functions turn a CasADi symbol into a NaN constant: say so."""
    if "nan" in str(expr):
        return "; it holds a NaN constant: math.* on a CasADi symbol gives NaN, use casadi functions (casadi.sqrt, ...)"
    return ""


def _bad(values: Any, names: Sequence[str]) -> list[str]:
    return [names[i] for i, v in enumerate(ca.DM(values).full().ravel(order="F")) if not math.isfinite(v)]


def _check_maps(plant: Plant, theta: Sequence[str], x0: list[float], u0: list[float]) -> None:
    x = ca.SX.sym("x", plant.nx)
    u = ca.SX.sym("u", plant.nu)
    p = {q.name: ca.SX.sym(q.name) for q in plant.parameters}
    pv = ca.vertcat(*p.values())
    pnom = [q.value for q in plant.parameters]
    xnames = [s.name for s in plant.states]
    for eps, label in ((plant.eps, "smoothed"), (0.0, "exact")):
        rhs = _evaluate("ode", lambda: plant.f(x, u, p, eps))
        if rhs.shape != (plant.nx, 1):
            raise PlantError(f"ode: must return {plant.nx} scalar expressions (one per state), got shape {rhs.shape}")
        bad = _bad(ca.Function("f", [x, u, pv], [rhs])(x0, u0, pnom), xnames)
        if bad:
            raise PlantError(f"ode: the {label} model is not finite at the nominal point (d{', d'.join(bad)}/dt){_nan_hint(rhs)}")
        if label == "smoothed":
            jac = ca.jacobian(rhs, ca.vertcat(x, u, pv))
            val = ca.Function("J", [x, u, pv], [jac])(x0, u0, pnom).full()
            rows = [xnames[i] for i in range(plant.nx) if not all(math.isfinite(v) for v in val[i])]
            if rows:
                raise PlantError(
                    f"ode: the Jacobian of the smoothed model is not finite at the nominal point (rows d{', d'.join(rows)}/dt); "
                    "use sm.ssqrt/sm.sqrt_abs for square roots, or eps > 0"
                )
            for name in theta:
                if not ca.depends_on(rhs, p[name]):
                    raise PlantError(f"theta: '{name}' does not appear in the ODE, so df/dtheta = 0 and it cannot be estimated")
    for label, fn, sigs in (("output", plant.g, plant.outputs), ("measure", plant.h, plant.measurements)):
        expr = _evaluate(label, lambda fn=fn: fn(x, u))
        if expr.shape != (len(sigs), 1):
            raise PlantError(f"{label}: must return {len(sigs)} scalar expressions, got shape {expr.shape}")
        bad = _bad(ca.Function("g", [x, u], [expr])(x0, u0), [s.name for s in sigs])
        if bad:
            raise PlantError(f"{label}: not finite at the nominal point ({', '.join(bad)}){_nan_hint(expr)}")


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
        raise PlantError(f"PLANT: expected a rkctl.plant.Plant, got {type(plant).__name__}")
    for field_name in REQUIRED_FIELDS:
        if getattr(plant, field_name, None) is None:
            raise PlantError(f"{field_name}: required field is missing")
    check_identifier(plant.name, "name")
    for group in ("states", "inputs", "outputs", "measurements"):
        _check_signals(group, getattr(plant, group))
    _check_inputs(plant.inputs)
    _check_parameters(plant.parameters)
    for fn in ("ode", "output", "measure"):
        if not callable(getattr(plant, fn)):
            raise PlantError(f"{fn}: must be a function")
    if not _is_number(plant.Ts) or not math.isfinite(plant.Ts) or plant.Ts <= 0:
        raise PlantError(f"Ts: sample time must be a positive finite number [s], got {plant.Ts!r}")
    if not _is_number(plant.eps) or not math.isfinite(plant.eps) or plant.eps < 0:
        raise PlantError(f"eps: smoothing width must be finite and >= 0 [state units], got {plant.eps!r}")
    th = _check_theta(plant, plant.theta if theta is None else theta)
    if theta is not None:
        _check_theta(plant, plant.theta)
    x0 = check_point("x_nominal", plant.x_nominal, plant.states)
    u0 = check_point("u_nominal", plant.u_nominal, plant.inputs)
    _check_maps(plant, th, x0, u0)
    check_settings(plant, plant.settings, "settings", theta_default=list(th) == list(plant.theta))
    check_scenarios(plant, th)
    check_faults(plant)
    check_safety(plant)
