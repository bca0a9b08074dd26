"""Parameter values from elsewhere (``rkctl codegen --parameters FILE``): identified values in place of the plant file's.

The plant file keeps declaring every parameter (unit, bounds, description);
the values given replace its nominal ones, so every kernel, the simulator's
defaults and the manifest carry them. Where a replaced parameter is one of
the plant's default θ, the declared initial estimate ``theta0`` follows it
(the adaptive estimator starts from the calibrated value). Everything the plant
file computes from its own nominal values (a scenario's steady state, a move
penalty) stays as the file computes it. The manifest records, per parameter,
where its value came from (``parameter_sources``).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Mapping

from rkctl.plant import Parameter, Plant, PlantError

__all__ = ["apply_parameters"]


def apply_parameters(plant: Plant, values: Mapping[str, float] | None, source: Mapping[str, object] | None = None) -> tuple[Plant, dict | None]:
    """``plant`` with ``values`` in place of its nominal parameter values, and the manifest's ``parameter_sources``.

    Parameters
    ----------
    plant : Plant
        The declaration.
    values : mapping or None
        Parameter name -> value [the parameter's unit]; None or empty: the plant unchanged (and no record).
    source : mapping, optional
        Where the values come from (e.g. ``{"file": "identified.json", "sha256": ...}``), recorded per parameter.

    Raises
    ------
    PlantError
        An unknown parameter, a value that is not a finite number or lies outside the declared bounds.
    """
    if not values:
        return plant, None
    declared = {q.name: q for q in plant.parameters}
    for name, v in values.items():
        if name not in declared:
            raise PlantError(f"parameters: {name!r} is not a parameter of plant '{plant.name}' (declared: {', '.join(declared)})")
        q = declared[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise PlantError(f"parameters: {name} must be a finite number [{q.unit}], got {v!r}")
        if not q.lo <= v <= q.hi:
            raise PlantError(f"parameters: {name} = {v:g} [{q.unit}] lies outside its declared bounds [{q.lo:g}, {q.hi:g}]")
    params = [Parameter(q.name, float(values.get(q.name, q.value)), q.unit, q.lo, q.hi, q.description) for q in plant.parameters]
    settings = dict(plant.settings)
    if "theta0" in settings and any(n in values for n in plant.theta):
        th0 = list(settings["theta0"]) if isinstance(settings["theta0"], (list, tuple)) else [settings["theta0"]] * len(plant.theta)
        settings["theta0"] = [float(values.get(n, v)) for n, v in zip(plant.theta, th0)]
    record = {}
    for q in plant.parameters:
        if q.name in values:
            record[q.name] = {**dict(source or {}), "value": float(values[q.name]), "plant_file_value": float(q.value)}
        else:
            record[q.name] = {"file": "plant file", "value": float(q.value)}
    return replace(plant, parameters=params, settings=settings), record
