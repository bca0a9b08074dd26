"""Checks on the data a plant file declares: settings, scenarios and faults.

Part of :func:`codegen.validate.validate`: the same values reach the
manifest and, at run time, :mod:`rkctl.runner` / :mod:`rkctl.sim.scenario`, so a
wrong dimension is reported here, at generation time, with the field's path
(``scenarios.QT-A.cases.noise.noise_std``), instead of deep inside a run.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any, Mapping, Sequence

import numpy as np

from rkctl.plant import Plant, PlantError, Signal

__all__ = ["check_settings", "check_scenarios", "check_faults", "check_safety", "check_point", "FALLBACKS"]

#: What a rig client does with the command of a sample it cannot control (``safety.fallback``).
FALLBACKS = ("safe", "hold")

_CASE_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


def _json(value: object, where: str) -> None:
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise PlantError(f"{where}: must be JSON data (dicts, lists, strings, finite numbers) ({exc})") from None


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _mapping(value: object, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise PlantError(f"{where}: expected a dict, got {type(value).__name__}")
    return value


def _covariance(value: object, n: int, where: str, unit: str, *, diagonal: bool) -> None:
    """Scalar, (n,) variances or an (n, n) matrix; positive (definite)."""
    arr = np.asarray(value, dtype=float)
    shapes = f"a scalar, {n} variances" + ("" if diagonal else f" or an {n}x{n} matrix")
    if arr.ndim == 0 or arr.shape == (n,):
        if np.any(arr <= 0):
            raise PlantError(f"{where}: variances must be > 0 [{unit}], got {np.ravel(arr).tolist()}")
    elif arr.shape == (n, n) and not diagonal:
        if not np.allclose(arr, arr.T, rtol=1e-12, atol=0.0) or np.linalg.eigvalsh(0.5 * (arr + arr.T)).min() <= 0:
            raise PlantError(f"{where}: the {n}x{n} matrix must be symmetric positive definite [{unit}]")
    else:
        raise PlantError(f"{where}: expected {shapes} [{unit}], got shape {arr.shape}")


def _vector(value: object, n: int, where: str, unit: str) -> list[float]:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.shape != (n,):
        raise PlantError(f"{where}: expected a scalar or {n} values [{unit}], got shape {arr.shape}")
    return arr.tolist()


def _unit(signals: Sequence[Signal]) -> str:
    units = sorted({s.unit for s in signals})
    return units[0] if len(units) == 1 else "/".join(units)


def check_settings(plant: Plant, settings: object, where: str, *, theta_default: bool, theta: Sequence[str] | None = None) -> None:
    """The declared settings, checked by their rows (:mod:`rkctl.settings.table`), as the runtime will check them.

    ``theta0`` is checked only when θ is the plant's default (``theta_default``):
    with another θ chosen at generation time the caller passes its own.
    """
    from rkctl.settings import Settings

    from .fused_header import plant_signals  # the signals the runtime checks against

    t = dict(_mapping(settings, where))
    _json(t, where)
    if not theta_default:
        t.pop("theta0", None)
    names = list(plant.theta if theta is None else theta)
    try:
        Settings.from_layers(plant_signals(plant, names, 1 << 30), {}, t, names=(where,))
    except ValueError as exc:
        raise PlantError(f"{where}: {exc}") from None


def _positive_reference(values: Sequence[Any], where: str, outputs: Sequence[Signal]) -> None:
    for s, v in zip(outputs, values):
        if not _is_number(v) or v <= 0:
            raise PlantError(f"{where}: {s.name} = {v!r} [{s.unit}] must be a finite number > 0 (the index J of eq. 45 divides by r; use index 'scaled')")


def check_point(name: str, values: object, signals: Sequence[Signal]) -> list[float]:
    """``values``: one finite number per signal, within its bounds; ``PlantError`` naming ``name`` otherwise."""
    n = len(signals)
    names = ", ".join(s.name for s in signals)
    try:
        vals = [float(v) for v in values]  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise PlantError(f"{name}: expected {n} numbers ({names}), got {values!r}") from None
    if len(vals) != n:
        raise PlantError(f"{name}: has {len(vals)} entries, expected {n} ({names})")
    for s, v in zip(signals, vals):
        if not math.isfinite(v):
            raise PlantError(f"{name}: {s.name} = {v} must be finite [{s.unit}]")
        if not s.lo <= v <= s.hi:
            raise PlantError(f"{name}: {s.name} = {v} [{s.unit}] lies outside its bounds [{s.lo}, {s.hi}]")
    return vals


def _check_case(plant: Plant, name: str, case: object, where: str, theta: Sequence[str]) -> None:
    from rkctl.sim.scenario import param_function  # the run-time parser: one definition of the forms

    c = _mapping(case, where)
    if "description" in c and not isinstance(c["description"], str):
        raise PlantError(f"{where}.description: must be a string")
    channels = {s.name: s for s in plant.measurements}
    for ch, sigma in _mapping(c.get("noise_std", {}), f"{where}.noise_std").items():
        if ch not in channels:
            raise PlantError(f"{where}.noise_std: unknown measurement channel {ch!r} (channels: {', '.join(channels)})")
        if not _is_number(sigma) or sigma < 0:
            raise PlantError(f"{where}.noise_std.{ch}: standard deviation must be a finite number >= 0 [{channels[ch].unit}], got {sigma!r}")
    params = {q.name for q in plant.parameters}
    for pname, spec in _mapping(c.get("true_params", {}), f"{where}.true_params").items():
        if pname not in params:
            raise PlantError(f"{where}.true_params: {pname!r} is not a declared parameter (declared: {', '.join(sorted(params))})")
        try:
            param_function(pname, spec)
        except ValueError as exc:
            raise PlantError(f"{where}.{exc}") from None
    if "settings" in c:
        check_settings(plant, c["settings"], f"{where}.settings", theta_default=list(theta) == list(plant.theta))


def check_scenarios(plant: Plant, theta: Sequence[str]) -> None:
    """Every declared scenario: steps, x0, u_init, reference and cases fit the plant."""
    scenarios = _mapping(plant.scenarios, "scenarios")
    _json(scenarios, "scenarios")
    outputs = {s.name: s for s in plant.outputs}
    for name, sc in scenarios.items():
        where = f"scenarios.{name}"
        if not isinstance(name, str) or not name:
            raise PlantError(f"scenarios: names must be non-empty strings, got {name!r}")
        d = _mapping(sc, where)
        for key in ("steps", "x0", "u_init", "reference"):
            if key not in d:
                raise PlantError(f"{where}.{key}: required field is missing")
        steps = d["steps"]
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 3:
            raise PlantError(f"{where}.steps: number of samples must be an integer >= 3, got {steps!r}")
        check_point(f"{where}.x0", d["x0"], plant.states)
        check_point(f"{where}.u_init", d["u_init"], plant.inputs)
        ref = _mapping(d["reference"], f"{where}.reference")
        if "initial" not in ref:
            raise PlantError(f"{where}.reference.initial: required field is missing ({plant.ny} values, one per output)")
        init = ref["initial"]
        if not isinstance(init, (list, tuple)) or len(init) != plant.ny:
            raise PlantError(f"{where}.reference.initial: expected {plant.ny} values ({', '.join(outputs)}), got {init!r}")
        index = d.get("index", "eq45" if d.get("paper") else "scaled")
        if index not in ("eq45", "scaled"):
            raise PlantError(f"{where}.index: expected 'eq45' (the paper's index, relative to r) or 'scaled', got {index!r}")
        eq45 = index == "eq45"
        if eq45:
            _positive_reference(init, f"{where}.reference.initial", plant.outputs)
        for i, ch in enumerate(ref.get("changes", [])):
            cw = f"{where}.reference.changes[{i}]"
            if not isinstance(ch, (list, tuple)) or len(ch) != 3:
                raise PlantError(f"{cw}: expected [time [s], output name, value], got {ch!r}")
            t, out, value = ch
            if not _is_number(t) or not 0 <= t < steps * plant.Ts:
                raise PlantError(f"{cw}: time {t!r} must be in [0, {steps * plant.Ts:g}) s (steps * Ts)")
            if out not in outputs:
                raise PlantError(f"{cw}: unknown output {out!r} (outputs: {', '.join(outputs)})")
            if eq45:
                _positive_reference([value], cw, [outputs[out]])
            elif not _is_number(value):
                raise PlantError(f"{cw}: value {value!r} must be a finite number [{outputs[out].unit}]")
        if "paper" in d and not isinstance(d["paper"], bool):
            raise PlantError(f"{where}.paper: must be True or False")
        if "settle_s" in d and not (_is_number(d["settle_s"]) and d["settle_s"] > 0):
            raise PlantError(f"{where}.settle_s: settling window must be a finite number > 0 [s], got {d['settle_s']!r}")
        bands = _mapping(d.get("bands", {}), f"{where}.bands")
        for key, what in (("bands", "settling band"), ("recovery_bands", "recovery band")):
            for out, band in _mapping(d.get(key, {}), f"{where}.{key}").items():
                if out not in outputs:
                    raise PlantError(f"{where}.{key}: unknown output {out!r} (outputs: {', '.join(outputs)})")
                if not (_is_number(band) and band > 0):
                    raise PlantError(f"{where}.{key}.{out}: {what} must be a finite number > 0 [{outputs[out].unit}], got {band!r}")
        for q in plant.outputs:
            if q.name not in bands and not (math.isfinite(q.hi - q.lo) and q.hi > q.lo):
                raise PlantError(f"{where}.bands.{q.name}: output {q.name} has no finite range, so its settling band must be declared [{q.unit}]")
        cases = _mapping(d.get("cases", {"nominal": {}}), f"{where}.cases")
        if not cases:
            raise PlantError(f"{where}.cases: at least one case is required (e.g. {{'nominal': {{}}}})")
        for cname, case in cases.items():
            if not isinstance(cname, str) or not _CASE_NAME.match(cname):
                raise PlantError(f"{where}.cases: case name {cname!r} must be letters, digits, '_', '.', '-' (it names files)")
            _check_case(plant, cname, case, f"{where}.cases.{cname}", theta)


def check_faults(plant: Plant) -> None:
    """Faults are JSON data (their kinds are checked at run time by :mod:`rkctl.sim.faults`)."""
    _json(_mapping(plant.faults, "faults"), "faults")


def check_safety(plant: Plant) -> dict[str, Any] | None:
    """The safety declaration, normalised for the manifest (None when empty); ``PlantError`` naming the field otherwise.

    ``fallback`` (a missed deadline) and ``lost_connection`` (default: as
    ``fallback``) must be one of :data:`FALLBACKS`; ``u_safe`` one finite value
    per input within its bounds [input units]; ``description`` a string.
    """
    s = _mapping(plant.safety, "safety")
    if not s:
        return None
    _json(s, "safety")
    unknown = sorted(set(s) - {"fallback", "lost_connection", "u_safe", "description"})
    if unknown:
        raise PlantError(f"safety: unknown key(s) {', '.join(map(str, unknown))} (allowed: description, fallback, lost_connection, u_safe)")
    for key in ("fallback", "u_safe"):
        if key not in s:
            raise PlantError(f"safety.{key}: required field is missing")
    for key in ("fallback", "lost_connection"):
        if key in s and s[key] not in FALLBACKS:
            raise PlantError(f"safety.{key}: must be 'safe' (send u_safe) or 'hold' (hold the last good command), got {s[key]!r}")
    if isinstance(s["u_safe"], (str, bytes)) or not isinstance(s["u_safe"], Sequence):
        raise PlantError(f"safety.u_safe: expected {plant.nu} numbers ({', '.join(q.name for q in plant.inputs)}), got {s['u_safe']!r}")
    u_safe = check_point("safety.u_safe", s["u_safe"], plant.inputs)
    description = s.get("description", "")
    if not isinstance(description, str):
        raise PlantError("safety.description: must be a string")
    return {"fallback": s["fallback"], "lost_connection": s.get("lost_connection", s["fallback"]), "u_safe": u_safe, "description": description}
