"""Which FMU variable is which model signal: checks of the FMU file and the mapping file.

A mapping file is JSON, one object per group, each from the model's name (as
in the manifest) to the FMU variable's name; every entry is optional::

    {
      "inputs":       {"u1": "pump1.flow", "u2": "pump2.flow"},
      "outputs":      {"y1": "tank1.level"},
      "measurements": {"m1": "tank1.level"},
      "parameters":   {"az13": "pipe13.az"},
      "x0":           {"h1": "tank1.level_start"},
      "states":       {"h1": "tank1.level"},
      "ignore_units": false
    }

An entry is the FMU variable's name, or ``{"name": ..., "scale": a, "offset":
b}`` (rkctl's value = a·FMU value + b, an input written as (u − b)/a) or
``{"name": ..., "unit": "cm"}`` (the FMU's unit, converted to the signal's).
A signal without an entry is looked for under its own name, then under the
group-prefixed name the rkctl plant FMU uses on a clash (:data:`CANDIDATES`).
Inputs, outputs and measurements must all be found; parameters, ``x0`` and
states only when they are used. Where both sides declare a unit and they
differ, the FMU's is converted to the model's (cm -> m: a = 0.01); units that
measure different things are an error (``"ignore_units": true`` takes every
value as it is).
"""

from __future__ import annotations

import json
import math
import os
import xml.etree.ElementTree as ET
import zipfile
import zlib
from pathlib import Path
from typing import Any, Iterable, Mapping

from rkctl.model.manifest import Manifest
from rkctl.fmi.archive import check_archive
from rkctl.fmi.units import conversion
from rkctl.fmi.variables import GROUP_PREFIX
from rkctl.fmi.variables import fmi_unit

__all__ = ["GROUPS", "CANDIDATES", "REAL_TYPES", "Conversion", "load_mapping", "read_fmu", "match_variables"]

#: The FMU variable types a signal can be: FMI 2.0's Real and FMI 3.0's Float64.
REAL_TYPES = ("Real", "Float64")

#: Mapping group -> (manifest group, required, allowed FMU causalities).
GROUPS = {
    "inputs": ("inputs", True, ("input",)),
    "outputs": ("outputs", True, ("output", "local")),
    "measurements": ("measurements", True, ("output", "local")),
    "parameters": ("parameters", False, ("parameter",)),
    "x0": ("states", False, ("parameter",)),
    "states": ("states", False, ("output", "local")),
}

#: Default FMU names of a model signal, tried in order.
CANDIDATES = {
    **{g: (lambda n, p=GROUP_PREFIX[g]: [n, f"{p}.{n}"]) for g in ("inputs", "outputs", "measurements", "parameters")},
    "x0": lambda n: [f"x0.{n}"],
    "states": lambda n: [f"x.{n}"],
}


def load_mapping(mapping: str | os.PathLike | Mapping[str, Any] | None) -> dict[str, Any]:
    """The mapping as a dict (from a JSON file or a mapping); malformed ones raise ``ValueError``."""
    if mapping is None:
        return {}
    where = "mapping"
    if isinstance(mapping, (str, os.PathLike)):
        where = f"mapping file {os.fspath(mapping)!r}"
        try:
            mapping = json.loads(Path(mapping).read_text())
        except OSError as exc:
            raise ValueError(f"{where}: cannot read it ({exc.strerror})") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"{where}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(mapping, Mapping):
        raise ValueError(f"{where}: expected a JSON object with groups {', '.join(GROUPS)}, got {type(mapping).__name__}")
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        if key == "ignore_units":
            if not isinstance(value, bool):
                raise ValueError(f"{where}: ignore_units must be true or false, got {value!r}")
            out[key] = value
        elif key not in GROUPS:
            raise ValueError(f"{where}: unknown group {key!r} (groups: {', '.join(GROUPS)}, ignore_units)")
        elif not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
            raise ValueError(f"{where}: {key} must map model names to FMU variable names")
        else:
            out[key] = {k: _entry(v, f"{where}: {key}.{k}") for k, v in value.items()}
    return out


#: (scale, offset, unit) of a mapping entry: rkctl value = scale·FMU value + offset; unit: the FMU's, to convert from.
Conversion = tuple[float, float, "str | None"]


def _entry(value: Any, where: str) -> tuple[str, float | None, float | None, str | None]:
    """(FMU name, scale, offset, unit) of one mapping entry (None: not given)."""
    if isinstance(value, str):
        return value, None, None, None
    if not isinstance(value, Mapping) or not isinstance(value.get("name"), str):
        raise ValueError(f"{where}: expected an FMU variable name, or {{\"name\": ..., \"scale\": ..., \"offset\": ...}} or "
                         f"{{\"name\": ..., \"unit\": ...}}, got {value!r}")
    unknown = sorted(set(value) - {"name", "scale", "offset", "unit"})
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)} (allowed: name, scale, offset, unit)")
    nums = []
    for key in ("scale", "offset"):
        v = value.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (key == "scale" and v == 0)):
            raise ValueError(f"{where}.{key}: expected a finite number{' other than 0' if key == 'scale' else ''}, got {v!r}")
        nums.append(float(v) if v is not None else None)
    unit = value.get("unit")
    if unit is not None and (not isinstance(unit, str) or (nums[0] is not None or nums[1] is not None)):
        raise ValueError(f"{where}: give unit (a text, converted) or scale/offset, not both")
    return value["name"], nums[0], nums[1], unit


def read_fmu(path: str | os.PathLike) -> Any:
    """The model description of an FMI 2.0 or 3.0 co-simulation FMU with a binary for this platform.

    Raises one ``ValueError`` for a missing or corrupt file, another FMI
    version, no co-simulation interface or no binary for this platform.
    """
    import fmpy
    from fmpy import read_model_description

    where = f"FMU {os.fspath(path)!r}"
    if not os.path.isfile(path):
        raise ValueError(f"{where}: no such file")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{where}: not a valid FMU (not a ZIP archive, or a corrupt one)")
    check_archive(path)  # limits and member paths, before anything is read from it
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            if "modelDescription.xml" not in names:
                raise ValueError(f"{where}: not a valid FMU (no modelDescription.xml)")
            if zf.testzip() is not None:
                raise ValueError(f"{where}: corrupt ZIP archive (a member fails its CRC check)")
            version = ET.fromstring(zf.read("modelDescription.xml")).get("fmiVersion")
        if version != "2.0" and not (version or "").startswith("3."):
            raise ValueError(f"{where}: fmiVersion {version!r}; FmuPlant runs FMI 2.0 and 3.0 co-simulation FMUs")
        md = read_model_description(os.fspath(path), validate=False)
    except ValueError:
        raise
    except (zipfile.BadZipFile, zlib.error, ET.ParseError, EOFError, OSError) as exc:
        raise ValueError(f"{where}: corrupt FMU ({' '.join(str(exc).split())})") from None
    except Exception as exc:  # FMPy raises plain Exceptions for XML it cannot read
        raise ValueError(f"{where}: unreadable modelDescription.xml ({' '.join(str(exc).split())})") from None
    if md.coSimulation is None:
        raise ValueError(f"{where}: no co-simulation interface; FmuPlant needs a co-simulation FMU (FMI 2.0 or 3.0)")
    folder = fmpy.platform_tuple if version.startswith("3.") else fmpy.platform
    lib = f"binaries/{folder}/{md.coSimulation.modelIdentifier}{fmpy.sharedLibraryExtension}"
    if lib not in names:
        raise ValueError(f"{where}: no binary for this platform ({lib}); rebuild it from the FMU's sources/ (docs/fmi.md)")
    return md


def _unit(v: Any) -> str | None:
    unit = v.unit if v.unit is not None else (v.declaredType.unit if v.declaredType is not None else None)
    return fmi_unit(unit)


def match_variables(md: Any, manifest: Manifest, mapping: Mapping[str, Any], used: Iterable[str] = ()) -> tuple[dict[str, list[Any]], list[str]]:
    """FMU variables per group (None where not found) and the list of problems; conversions in ``found["conversions"]``.

    Parameters
    ----------
    md : fmpy ModelDescription
    manifest : Manifest
    mapping : dict
        From :func:`load_mapping`.
    used : iterable of str
        Parameter names that will be set (they must be found).
    """
    variables = {v.name: v for v in md.modelVariables}
    ignore_units = mapping.get("ignore_units", False)
    used = set(used)
    found: dict[str, list[Any]] = {}
    conversions: dict[str, list[tuple[float, float]]] = {}
    problems: list[str] = []
    for group, (mgroup, required, causalities) in GROUPS.items():
        sigs = manifest.parameters if mgroup == "parameters" else manifest.signals(mgroup)
        names = [s.name for s in sigs]
        explicit = mapping.get(group, {})
        for key in explicit:
            if key not in names:
                problems.append(f"mapping {group}.{key}: model '{manifest.model}' has no such {mgroup[:-1]} ({', '.join(names)})")
        found[group], conversions[group] = [], []
        for s in sigs:
            label = f"{group[:-1] if group.endswith('s') else group} {s.name}" + (f" [{s.unit}]" if fmi_unit(s.unit) else "")
            entry = explicit.get(s.name)
            tried = [entry[0]] if entry is not None else CANDIDATES[group](s.name)
            var = next((variables[n] for n in tried if n in variables), None)
            problem, conv = None, (1.0, 0.0)
            if var is None:
                problem = f"{label}: no FMU variable {' or '.join(repr(n) for n in tried)}"
            elif var.type not in REAL_TYPES or var.causality not in causalities or getattr(var, "dimensions", None):
                shape = " array" if getattr(var, "dimensions", None) else ""
                problem = (f"{label}: FMU variable {var.name!r} is {var.causality} {var.type}{shape}, "
                           f"expected a scalar Real (Float64 in FMI 3.0) {' or '.join(causalities)}")
            else:
                conv, problem = _conversion(entry, _unit(var), s.unit, ignore_units, label, var.name)
            if problem is not None:
                var = None
                if required or s.name in explicit or (group == "parameters" and s.name in used):
                    problems.append(problem)  # optional groups fail only where they are used
            found[group].append(var)
            conversions[group].append(conv)
    found["conversions"] = conversions  # type: ignore[assignment]
    return found, problems


def _conversion(entry: Any, fmu_unit: str | None, unit: str, ignore_units: bool, label: str, name: str) -> tuple[tuple[float, float], str | None]:
    """((scale, offset), problem) of one matched variable: the mapping's, else from the declared units."""
    scale, offset, given = (entry[1], entry[2], entry[3]) if entry is not None else (None, None, None)
    if scale is not None or offset is not None:
        return (scale if scale is not None else 1.0, offset or 0.0), None
    declared = given or fmu_unit
    model = fmi_unit(unit)
    if ignore_units or not declared or not model or declared == model:
        return (1.0, 0.0), None
    factor = conversion(declared, model)
    if factor is None:
        return (1.0, 0.0), (f"{label}: FMU variable {name!r} has unit {declared!r}, which does not convert to {model!r} "
                            "(give a scale and offset, or set \"ignore_units\": true if that is intended)")
    return (factor, 0.0), None
