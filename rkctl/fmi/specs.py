"""What the plant FMU and the controller FMU of a generated model contain.

:func:`plant_spec` and :func:`controller_spec` read the manifest and return an
:class:`~rkctl.fmi.variables.FmuSpec`: the variables (see
:mod:`rkctl.fmi.variables` for the names), the C sources and the macros of
``fmu_config.h`` that bind the hand-written wrappers (``rkctl/fmi/c/``) to the
model's generated C.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from rkctl.algebra.fdi import STATES as FDI_STATES
from rkctl.model.manifest import FusedInfo, Manifest
from rkctl.model.manifest import SignalInfo
from rkctl.sim.scenario import scenario_from_manifest
from rkctl.sim.simulator import PlantSimulator
from rkctl.fmi.variables import FmuSpec
from rkctl.fmi.variables import Variable
from rkctl.fmi.variables import c_double
from rkctl.fmi.variables import finite_or_none
from rkctl.resources import resource_dir
from rkctl.fmi.variables import plain_names
from rkctl.settings import C_FIELDS, ModelSignals
from rkctl.settings.targets import FlatEntry, flat_entries

__all__ = ["plant_spec", "controller_spec", "CONTROLLER_KEYS", "C_DIR", "EMBEDDED_DIR", "FMI_VERSIONS", "HEADERS", "CORE"]

#: Runtime controller name -> key of the fused step (manifest controller.functions) and FMU suffix.
CONTROLLER_KEYS = {"narma-l2": "narma_l2", "gpc": "gpc"}
#: The hand-written FMU wrappers and the FMI headers.
C_DIR = Path(__file__).resolve().parent / "c"
#: The static-memory controller library (a source checkout's embedded/).
EMBEDDED_DIR = resource_dir("embedded")  # the installed copy, else the checkout's


#: FMI versions the FMUs are exported in.
FMI_VERSIONS = (2, 3)
#: FMI version -> the standard headers (rkctl/fmi/c/fmiheaders/).
HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
           3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
#: FMI version -> the C files of the FMI functions, shared by both FMUs: the core, then that version's API.
CORE = {2: ("fmu_common.c", "fmu_values.c", "fmu_fmi2.c"), 3: ("fmu_common.c", "fmu_values.c", "fmu_fmi3.c", "fmu_fmi3_stubs.c")}


def _core_sources(fmi_version: int) -> dict[str, Path]:
    """The core's C files, fmu_common.h and the standard headers of ``fmi_version`` (file name in sources/ -> path)."""
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version: expected one of {', '.join(map(str, FMI_VERSIONS))}, got {fmi_version!r}")
    return {**{f: C_DIR / f for f in (*CORE[fmi_version], "fmu_common.h")},
            **{h: C_DIR / "fmiheaders" / h for h in HEADERS[fmi_version]}}


@dataclass(frozen=True)
class _Start:
    """Start values: the default scenario's, else the manifest's nominal point."""

    x0: list[float]        # state [state units]
    u0: list[float]        # input u[-1] [input units]
    ref0: list[float] | None  # reference r[0] [output units]; None: the outputs at x0
    stop_time: float       # the scenario's length [s]
    origin: str            # where they come from, for the descriptions


def _start(man: Manifest) -> _Start:
    if man.scenarios:
        sc = scenario_from_manifest(man)
        return _Start(list(sc.x0), list(sc.u_init), sc.reference[0].tolist(), sc.steps * man.Ts, f"scenario {sc.name}")
    x0, u0 = list(man.x_nominal), list(man.u_nominal)
    return _Start(x0, u0, None, 300 * man.Ts, "nominal point")


def _c_array(values: Sequence[float]) -> str:
    return "{" + ", ".join(c_double(v) for v in values) + "}"


def _unit(s: SignalInfo) -> str:
    return f" [{s.unit}]" if s.unit not in ("", "-") else ""


def plant_spec(man: Manifest, fmi_version: int = 2) -> FmuSpec:
    """The plant FMU: ``<model>_plant.c`` with every parameter tunable and x0 fixed (FMI ``fmi_version``: 2 or 3)."""
    states, inputs = man.signals("states"), man.signals("inputs")
    outputs, meas = man.signals("outputs"), man.signals("measurements")
    params = man.parameters
    step = man.plant_kernels["plant_step"]["symbol"]
    output = man.plant_kernels["plant_output"]["symbol"]
    n_p = man.plant_kernels["plant_step"]["inputs"][2]["shape"][0]
    if n_p != len(params):
        raise ValueError(f"model '{man.model}': {step} takes {n_p} parameters, the manifest declares {len(params)}; regenerate it")
    n_sub = man.n_sub_plant
    st = _start(man)
    x0, u0, origin = st.x0, st.u0, st.origin
    names = plain_names({"inputs": [s.name for s in inputs], "outputs": [s.name for s in outputs],
                         "measurements": [s.name for s in meas], "parameters": [p.name for p in params]})
    V: list[Variable] = []
    for s, n, v in zip(inputs, names["inputs"], u0):
        V.append(Variable(n, "input", f"{s.description}{_unit(s)}; held over each sample, clipped to [{s.lo}, {s.hi}]",
                          s.unit, v, lo=finite_or_none(s.lo), hi=finite_or_none(s.hi), finite=True))
    for s, n in zip(outputs, names["outputs"]):
        V.append(Variable(n, "output", f"controlled output: {s.description}{_unit(s)}", s.unit, depends=()))
    for s, n in zip(meas, names["measurements"]):
        V.append(Variable(n, "output", f"noise-free measurement: {s.description}{_unit(s)}", s.unit, depends=()))
    for p, n in zip(params, names["parameters"]):
        V.append(Variable(n, "tunable", f"{p.description}{_unit(p)} (declared range [{p.lo}, {p.hi}])", p.unit, p.value,
                          lo=finite_or_none(p.lo), hi=finite_or_none(p.hi), finite=True))
    for s, v in zip(states, x0):
        V.append(Variable(f"x0.{s.name}", "fixed", f"initial {s.description}{_unit(s)} (default: {origin})", s.unit, v,
                          lo=finite_or_none(s.lo), hi=finite_or_none(s.hi), finite=True))
    for s in states:
        V.append(Variable(f"x.{s.name}", "local", f"true state: {s.description}{_unit(s)}", s.unit))
    first = {"U": V[0].name, "Y": V[len(inputs)].name, "M": V[len(inputs) + len(outputs)].name,
             "P": V[len(inputs) + len(outputs) + len(meas)].name, "X0": f"x0.{states[0].name}", "X": f"x.{states[0].name}"}
    src = man.sources["plant"]
    sources = {src["c"]: man.directory / src["c"], src["h"]: man.directory / src["h"], **_core_sources(fmi_version),
               "fmu_plant.c": C_DIR / "fmu_plant.c"}
    config = {
        "PLANT_HEADER": f'"{src["h"]}"', "PLANT_STEP": step, "PLANT_OUTPUT": output,
        **{f"PLANT_{f}_SZ_{w}": f"{sym}_SZ_{w}" for f, sym in (("STEP", step), ("OUTPUT", output)) for w in ("ARG", "RES", "IW", "W")},
        "PLANT_NX": str(len(states)), "PLANT_NU": str(len(inputs)), "PLANT_NP": str(len(params)),
        "PLANT_X_LO": _c_array([s.lo for s in states]), "PLANT_X_HI": _c_array([s.hi for s in states]),
        "PLANT_U_LO": _c_array([s.lo for s in inputs]), "PLANT_U_HI": _c_array([s.hi for s in inputs]),
    }
    return FmuSpec(
        identifier=f"{man.model}_plant",
        description=(f"True plant of '{man.model}' ({man.description}): exact ODE, "
                     f"{n_sub} RK4 sub-steps per sample of Ts = {man.Ts} s, states clipped to their bounds "
                     "(rkctl.sim.simulator.PlantSimulator). Communication steps: whole multiples of Ts."),
        variables=V, groups=first, config=config, sources=sources,
        compile=[*CORE[fmi_version], "fmu_plant.c", src["c"]], Ts=man.Ts, stop_time=st.stop_time, max_samples=0,
        fmi_version=fmi_version,
    )


def controller_spec(man: Manifest, controller: str = "narma-l2", *, cache_dir: str | Path | None = None,
                    fmi_version: int = 2) -> FmuSpec:
    """The controller FMU: the fused ``controller`` step of ``<model>_ctrl.c`` in ``embedded/rkctl_ctrl.c`` (FMI ``fmi_version``).

    ``cache_dir`` is the rkctl library cache used to evaluate the plant once, for
    the measurements' start values (the noise-free measurement at the start state).
    """
    if controller not in CONTROLLER_KEYS:
        raise ValueError(f"controller: expected one of {', '.join(CONTROLLER_KEYS)}, got {controller!r}")
    key = CONTROLLER_KEYS[controller]
    functions = _fused(man).functions
    if key not in functions:
        raise ValueError(f"controller: model '{man.model}' has no fused {controller} step (has {', '.join(functions)})")
    for f in ("rkctl_ctrl.c", "rkctl_ctrl.h"):
        if not (EMBEDDED_DIR / f).is_file():
            raise ValueError(f"the controller library {EMBEDDED_DIR / f} is missing (a broken install)")
    states, inputs = man.signals("states"), man.signals("inputs")
    outputs, meas, theta = man.signals("outputs"), man.signals("measurements"), man.theta_info
    d, K = _fused(man).defaults, _fused(man).horizon
    iterations = _fused(man).iterations
    st = _start(man)
    x0, u0, origin = st.x0, st.u0, st.origin
    y0, m0 = PlantSimulator(man, x0, cache_dir=cache_dir).outputs(u0)  # noise-free, at the start state
    ref0 = st.ref0 if st.ref0 is not None else y0
    fixed = ["flags", "K", "iterations", *(r.name for r in C_FIELDS if r.shape == "scalar")]
    names = plain_names({"measurements": [s.name for s in meas], "inputs": [s.name for s in inputs]}, fixed)
    m_names = names["measurements"]
    r_names = [f"r[{k}].{s.name}" for k in range(1, K + 1) for s in outputs]
    V: list[Variable] = []
    for s, n, v in zip(meas, m_names, m0):
        V.append(Variable(n, "input", f"measurement y[n]: {s.description}{_unit(s)}; NaN or inf = missing", s.unit, v))
    for k in range(1, K + 1):
        for s, v in zip(outputs, ref0):
            V.append(Variable(f"r[{k}].{s.name}", "input", f"reference r[n+{k}] of {s.name}{_unit(s)}", s.unit, v))
    every = tuple(m_names + r_names)
    for s, n in zip(inputs, names["inputs"]):
        V.append(Variable(n, "output", f"command u[n]: {s.description}{_unit(s)}, within [u_lo, u_hi]", s.unit, discrete=True, depends=every))
    for s in states:
        V.append(Variable(f"x_hat.{s.name}", "output", f"EKF state estimate x_hat[n]: {s.description}{_unit(s)}", s.unit,
                          discrete=True, depends=tuple(m_names)))
    for p in theta:
        V.append(Variable(f"theta_hat.{p.name}", "output", f"parameter estimate theta_hat[n]: {p.description}{_unit(p)}", p.unit,
                          discrete=True, depends=tuple(m_names)))

    entries = [e for e in flat_entries(ModelSignals.from_manifest(man)) if e.row.fmu is not None]
    for e in entries:  # the settings struct's fields, in flat order (rkctl.settings.table): a contiguous block of Reals
        origin_note = f" (default: {origin})" if e.row.kind == "initial" else ""
        V.append(Variable(e.label, e.row.fmu, f"{e.row.doc}{origin_note} [{e.unit}]", e.unit, float(d[e.row.name][e.index])))
    V.append(Variable("flags", "output", "RKCTL_FLAG_* of the step: 1 fallback, 2 ill-conditioned, 4 saturated, "
                      "8 measurement rejected, 16 parameter held, 32 parameter at a bound, 64 sensor fault",
                      type="Integer", depends=every))
    for s, n in zip(meas, m_names):
        V.append(Variable(f"sensor.{n}", "output", f"sensor FDI state of {s.name} after the step: "
                          + ", ".join(f"{i} {st}" for i, st in enumerate(FDI_STATES)), type="Integer", depends=tuple(m_names)))
    V.append(Variable("K", "constant", "prediction horizon [samples] (fixed in the generated step)", start=K, type="Integer"))
    V.append(Variable("iterations", "constant", "Gauss-Newton iterations per sample (fixed)", start=iterations, type="Integer"))
    groups = {"MEAS": m_names[0], "REF": r_names[0], "U": names["inputs"][0], "X_HAT": f"x_hat.{states[0].name}",
              "THETA_HAT": f"theta_hat.{theta[0].name}", "PARAMS": entries[0].label, "FLAGS": "flags", "SENSOR": f"sensor.{m_names[0]}"}
    src = man.sources["controller"]
    sources = {src["c"]: man.directory / src["c"], src["h"]: man.directory / src["h"],
               "rkctl_ctrl.c": EMBEDDED_DIR / "rkctl_ctrl.c", "rkctl_ctrl.h": EMBEDDED_DIR / "rkctl_ctrl.h",
               **_core_sources(fmi_version), **{f: C_DIR / f for f in ("fmu_controller.c", "fmu_ctrl_lib.c")}}
    config = {"RKCTL_MODEL_HEADER": f'"{src["h"]}"', "FMU_CTRL_STEP": f"RKCTL_PREFIX({key}_step)",
              # parameter k of the FMU is entry FMU_PARAM_ENTRIES[k] of the settings struct (<model>_ctrl_params_entry)
              "FMU_N_PARAMS": str(len(entries)), "FMU_PARAM_ENTRIES": "{" + ", ".join(str(_flat_index(e, man)) for e in entries) + "}"}
    label = {"narma-l2": "RK-NARMA-L2", "gpc": "RK-GPC"}[controller]
    return FmuSpec(
        identifier=f"{man.model}_{key}",
        description=(f"{label} controller of '{man.model}' (rkctl): RK-EKF + RK parameter estimator + {label} with "
                     f"Gauss-Newton correction (K = {K}), one sample of Ts = {man.Ts} s per communication step; "
                     "u[n] is computed from the inputs m[n], r[n+1..n+K] at the communication point."),
        variables=V, groups=groups, config=config, sources=sources,
        compile=[*CORE[fmi_version], "fmu_controller.c", "fmu_ctrl_lib.c", src["c"]], Ts=man.Ts, stop_time=st.stop_time,
        max_samples=1, fmi_version=fmi_version,
    )


def _flat_index(entry: FlatEntry, man: Manifest) -> int:
    """The entry's index in the settings struct's flat order."""
    return flat_entries(ModelSignals.from_manifest(man)).index(entry)


def _fused(man: Manifest) -> FusedInfo:
    """The model's fused controller steps; ``ValueError`` when it has none."""
    info = man.controller
    if info is None:
        raise ValueError(f"model '{man.model}' has no fused controller step; regenerate it ('rkctl codegen')")
    return info
