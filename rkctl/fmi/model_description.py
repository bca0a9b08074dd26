"""modelDescription.xml, fmu_config.h and the GUID of one FMU (FMI 2.0 or 3.0 co-simulation).

The GUID is a hash of everything that goes into the FMU (the XML and the
configuration header without the GUID, and every source file), so the same
export gives the same GUID and a changed model, setting or wrapper a new one;
the binary checks it in ``fmi2Instantiate`` / ``fmi3InstantiateCoSimulation``
(where FMI 3.0 calls it the instantiationToken).
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from typing import Mapping

from rkctl.fmi.units import base_unit
from rkctl.fmi.variables import FmuSpec
from rkctl.fmi.variables import c_double
from rkctl.fmi.variables import fmi_unit
from rkctl.fmi.variables import xml_double

__all__ = ["model_description", "build_description", "config_header", "TYPE_NAMES", "fmu_guid", "default_stop_time", "LOG_CATEGORIES", "FMPY_MAX_INTERVALS"]

#: Log categories (the logger's ``category`` argument): errors and warnings are always reported.
LOG_CATEGORIES = {
    "logStatusError": "errors: invalid calls, settings or values (always reported)",
    "logStatusWarning": "warnings, e.g. a non-finite controller command replaced by the previous one (always reported)",
    "logAll": "informational messages (only with debug logging on)",
}

_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"


def _bool(v: bool) -> str:
    return "true" if v else "false"


#: FMI version -> the names of the two variable types (rkctl's Real and Integer).
TYPE_NAMES = {2: {"Real": "Real", "Integer": "Integer"}, 3: {"Real": "Float64", "Integer": "Int32"}}

# Co-simulation capabilities, all false: neither FMU takes any step size (the plant whole multiples of Ts, the
# controller Ts itself), interpolates inputs, has output derivatives, state get/set, derivatives or, in FMI 3.0,
# event mode, clocks or intermediate updates.
_CS_FALSE = {
    2: ("needsExecutionTool", "canHandleVariableCommunicationStepSize", "canInterpolateInputs", "canRunAsynchronuously",
        "canBeInstantiatedOnlyOncePerProcess", "canNotUseMemoryManagementFunctions", "canGetAndSetFMUstate",
        "canSerializeFMUstate", "providesDirectionalDerivative"),
    3: ("needsExecutionTool", "canBeInstantiatedOnlyOncePerProcess", "canGetAndSetFMUState", "canSerializeFMUState",
        "providesDirectionalDerivative", "providesAdjointDerivatives", "providesPerElementDependencies",
        "canHandleVariableCommunicationStepSize", "providesIntermediateUpdate", "mightReturnEarlyFromDoStep",
        "canReturnEarlyAfterIntermediateUpdate", "hasEventMode", "providesEvaluateDiscreteStates"),
}


def model_description(spec: FmuSpec, guid: str, generation_tool: str) -> str:
    """The ``modelDescription.xml`` text of ``spec``, in its FMI version (``spec.fmi_version``).

    The variables, units, start values and dependencies are the same in both
    versions; FMI 3.0 names the types Float64/Int32, gives each variable a value
    reference unique across types, adds the independent variable ``time``
    (value reference 0), calls the GUID the instantiationToken and lists the
    sources in ``sources/buildDescription.xml`` (:func:`build_description`).

    Parameters
    ----------
    spec : FmuSpec
    guid : str
        ``{8-4-4-4-12}`` hex GUID (:func:`fmu_guid`).
    generation_tool : str
        E.g. ``"rkctl 0.1.0"``.
    """
    v3 = spec.fmi_version == 3
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": f"{spec.fmi_version}.0", "modelName": spec.identifier, ("instantiationToken" if v3 else "guid"): guid,
        "description": spec.description, "generationTool": generation_tool, "variableNamingConvention": "structured",
        **({} if v3 else {"numberOfEventIndicators": "0"}),
    })
    cs = ET.SubElement(root, "CoSimulation", {"modelIdentifier": spec.identifier, **{k: "false" for k in _CS_FALSE[spec.fmi_version]},
                                              "maxOutputDerivativeOrder": "0"})
    if not v3:
        files = ET.SubElement(cs, "SourceFiles")
        for name in spec.compile:
            ET.SubElement(files, "File", {"name": name})
    units = sorted({u for u in (fmi_unit(v.unit) for v in spec.variables) if u} | ({"s"} if v3 else set()))  # time [s]
    if units:
        ud = ET.SubElement(root, "UnitDefinitions")
        for u in units:
            bu = base_unit(u)
            el = ET.SubElement(ud, "Unit", {"name": u})
            if bu:
                ET.SubElement(el, "BaseUnit", bu)
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", {"name": name, "description": text})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": xml_double(default_stop_time(spec)), "stepSize": xml_double(spec.Ts)})
    _variables(ET.SubElement(root, "ModelVariables"), spec)
    _structure(ET.SubElement(root, "ModelStructure"), spec)
    ET.indent(root, "  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _variables(mv: ET.Element, spec: FmuSpec) -> None:
    """The ModelVariables: FMI 2.0 ScalarVariable with a type child, FMI 3.0 one element per variable named by its type."""
    v3 = spec.fmi_version == 3
    vrs = spec.value_references()
    if v3:
        ET.SubElement(mv, "Float64", {"name": "time", "valueReference": "0", "description": "simulation time", "causality": "independent",
                                      "variability": "continuous", "unit": "s"})
    for v in spec.variables:
        attrs = {"name": v.name, "valueReference": str(vrs[v.name]), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial is not None:
            attrs["initial"] = v.initial
        t: dict[str, str] = {}
        if v.type == "Real" and fmi_unit(v.unit):
            t["unit"] = str(fmi_unit(v.unit))
        if v.start is not None:
            t["start"] = xml_double(v.start) if v.type == "Real" else str(int(v.start))
        if v.lo is not None:
            t["min"] = xml_double(v.lo)
        if v.hi is not None:
            t["max"] = xml_double(v.hi)
        if v3:
            ET.SubElement(mv, TYPE_NAMES[3][v.type], {**attrs, **t})
        else:
            ET.SubElement(ET.SubElement(mv, "ScalarVariable", attrs), v.type, t)


def _structure(ms: ET.Element, spec: FmuSpec) -> None:
    """The ModelStructure: the outputs, their dependencies and the initial unknowns (FMI 2.0 by index, FMI 3.0 by value reference)."""
    outs = [v for v in spec.variables if v.causality == "output"]
    if spec.fmi_version == 3:
        vrs = spec.value_references()
        ref = {v.name: str(vrs[v.name]) for v in spec.variables}
        key, output, initial = "valueReference", (lambda: ET.SubElement(ms, "Output")), (lambda: ET.SubElement(ms, "InitialUnknown"))
    else:
        ref = {v.name: str(i + 1) for i, v in enumerate(spec.variables)}
        o = ET.SubElement(ms, "Outputs") if outs else None
        iu = ET.SubElement(ms, "InitialUnknowns") if outs else None
        key, output, initial = "index", (lambda: ET.SubElement(o, "Unknown")), (lambda: ET.SubElement(iu, "Unknown"))
    for v in outs:
        el = output()
        el.set(key, ref[v.name])
        if v.depends is not None:
            el.set("dependencies", " ".join(ref[n] for n in v.depends))
    for v in outs:  # at initialisation they depend on the parameters and inputs (all)
        initial().set(key, ref[v.name])


def build_description(spec: FmuSpec) -> str:
    """``sources/buildDescription.xml`` (FMI 3.0): the C files to compile, in ``spec.compile`` order."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    bc = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": spec.identifier})
    fs = ET.SubElement(bc, "SourceFileSet", {"language": "C99"})
    for name in spec.compile:
        ET.SubElement(fs, "SourceFile", {"name": name})
    ET.indent(root, "  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


#: FMPy's ``simulate`` takes the DefaultExperiment's stepSize as its output interval, doubled while the experiment holds more than this many.
FMPY_MAX_INTERVALS = 1000


def default_stop_time(spec: FmuSpec) -> float:
    """DefaultExperiment stopTime [s]: the scenario's length, at most 1000 samples, so that ``fmpy simulate`` steps by Ts.

    Parameters
    ----------
    spec : FmuSpec
    """
    return min(spec.stop_time, FMPY_MAX_INTERVALS * spec.Ts)


def config_header(spec: FmuSpec, guid: str) -> str:
    """``fmu_config.h``: what binds ``rkctl/fmi/c/fmu_common.c`` and the model wrapper to ``spec``."""
    index, base = spec.type_index(), spec.type_base()
    reals, ints = spec.of_type("Real"), spec.of_type("Integer")

    def arr(items: list[str]) -> str:
        return "{" + ", ".join(items or ["0"]) + "}"

    lines = [
        f"/* Configuration of the FMU {spec.identifier}: variables by value reference and the model binding.",
        " * GENERATED by rkctl.fmi.export - do not edit (re-export instead). */",
        "#ifndef RKCTL_FMU_CONFIG_H",
        "#define RKCTL_FMU_CONFIG_H",
        "",
        "#include <math.h> /* INFINITY, NAN */",
        "",
        f"#define FMU_FMI_VERSION {spec.fmi_version} /* the FMI API compiled in: fmu_fmi{spec.fmi_version}.c */",
        f'#define FMU_MODEL_IDENTIFIER "{spec.identifier}"',
        f'#define FMU_GUID "{guid}"',
        f"#define FMU_TS {c_double(spec.Ts)} /* sample time [s] */",
        f"#define FMU_MAX_SAMPLES_PER_STEP {spec.max_samples} /* samples per DoStep: 0 = any whole number */",
        f"#define FMU_REAL_BASE {base['Real']} /* value reference of the first {TYPE_NAMES[spec.fmi_version]['Real']} */",
        f"#define FMU_INT_BASE {base['Integer']} /* value reference of the first {TYPE_NAMES[spec.fmi_version]['Integer']} */",
        f"#define FMU_NR {len(reals)}",
        f"#define FMU_NI {len(ints)}",
        f"#define FMU_NI_ALLOC {max(1, len(ints))}",
        f"#define FMU_REAL_START {arr([c_double(v.start if v.start is not None else 0.0) for v in reals])}",
        f"#define FMU_REAL_KIND {arr([str(v.c_kind) for v in reals])}",
        f"#define FMU_REAL_FINITE {arr(['1' if v.finite else '0' for v in reals])}",
        f"#define FMU_REAL_NAMES {arr([f'{chr(34)}{v.name}{chr(34)}' for v in reals])}",
        f"#define FMU_INT_START {arr([str(int(v.start or 0)) for v in ints])}",
        f"#define FMU_INT_KIND {arr([str(v.c_kind) for v in ints] or ['4'])}",
        f"#define FMU_INT_NAMES {arr([f'{chr(34)}{v.name}{chr(34)}' for v in ints] or [chr(34) * 2])}",
        "",
        "/* Index (into its type's array) of the first variable of each group. */",
        *(f"#define FMU_VR_{g} {index[name]} /* {name} */" for g, name in spec.groups.items()),
        "",
        "/* Model binding. */",
        *(f"#define {k} {v}" for k, v in spec.config.items()),
        "",
        "#endif /* RKCTL_FMU_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


def fmu_guid(spec: FmuSpec, sources: Mapping[str, bytes], generation_tool: str) -> str:
    """The deterministic GUID of an FMU: SHA-256 of its XML, configuration and sources."""
    h = hashlib.sha256()
    h.update(model_description(spec, _PLACEHOLDER, generation_tool).encode())
    h.update(config_header(spec, _PLACEHOLDER).encode())
    if spec.fmi_version == 3:
        h.update(build_description(spec).encode())
    for name in sorted(sources):
        h.update(b"\0" + name.encode() + b"\0" + sources[name])
    d = h.hexdigest().upper()
    return "{" + "-".join([d[:8], d[8:12], d[12:16], d[16:20], d[20:32]]) + "}"
