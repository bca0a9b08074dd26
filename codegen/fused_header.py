"""The C header macros and manifest entry of the fused controller step (``<model>_ctrl.h``).

Sizes, the layout of the settings vector ``p`` and of the ``status`` output,
the settings struct and its defaults (:mod:`rkctl.codegen.params_c`), and the binding
macros ``RKCTL_*`` that configure the controller library
``embedded/rkctl_ctrl.h`` for this model. The step itself: :mod:`rkctl.codegen.fused_trace`.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import casadi as ca
import numpy as np

from rkctl.algebra.fdi import GLOBAL as FDI_GLOBAL, MEMORY as FDI_MEMORY, STATES as FDI_STATES, memory_size as fdi_memory_size
from rkctl.model.manifest import ParameterInfo, SignalInfo
from rkctl.plant import Plant
from rkctl.settings import C_FIELDS, ModelSignals, Settings
from rkctl.settings.targets import c_values, p_layout

from .fused_trace import status_layout
from .kernel_specs import Kernel
from .params_c import c_num
from .steps_sx import FusedSettings

__all__ = ["declared_settings", "default_parameters", "plant_signals", "header_block", "manifest_section"]


def plant_signals(plant: Plant, theta: Sequence[str], kmax: int) -> ModelSignals:
    """The signals a :class:`~rkctl.settings.Settings` is checked against, from the plant declaration."""
    def info(group: Sequence[Any]) -> tuple[SignalInfo, ...]:
        return tuple(SignalInfo(s.name, s.unit, s.lo, s.hi, s.description) for s in group)

    params = tuple(ParameterInfo(p.name, p.unit, p.lo, p.hi, p.description, float(p.value)) for p in (plant.parameter(n) for n in theta))
    slowest = slowest_time_constant(plant)
    return ModelSignals(plant.name, info(plant.states), info(plant.inputs), info(plant.outputs), info(plant.measurements), params, kmax,
                        math.inf if slowest is None else slowest / float(plant.Ts))


def slowest_time_constant(plant: Plant) -> float | None:
    """The slowest stable time constant −1/Re(λ) of the linearised ODE at the default scenario's start (else the
    nominal point), nominal parameters [s], to 6 digits; None when no mode is stable (the manifest's ``slowest_s``)."""
    first = next(iter(plant.scenarios.values()), {})
    fits = len(first.get("x0", ())) == plant.nx and len(first.get("u_init", ())) == plant.nu  # else validation names it
    x0, u0 = (first["x0"], first["u_init"]) if fits else (plant.x_nominal, plant.u_nominal)
    x, u = ca.SX.sym("x", plant.nx), ca.SX.sym("u", plant.nu)
    A = ca.Function("A", [x, u], [ca.jacobian(plant.f(x, u, dict(plant.nominal), plant.eps), x)])(x0, u0)
    tau = [-1.0 / v.real for v in np.linalg.eigvals(np.array(A, dtype=float)) if v.real < 0]
    return float(f"{max(tau):.6g}") if tau else None  # 6 digits: the same bytes whatever the LAPACK


def declared_settings(plant: Plant, theta: Sequence[str]) -> dict[str, Any]:
    """The plant's declared settings for this choice of θ (the manifest's): a declared ``theta0`` that does not
    fit θ (generated with ``--theta``) becomes the chosen parameters' nominal values."""
    declared = dict(plant.settings)
    th0 = declared.get("theta0")
    if th0 is not None and len(th0) != len(theta):
        declared["theta0"] = [float(plant.parameter(n).value) for n in theta]
    return declared


def default_parameters(plant: Plant, theta: Sequence[str], kmax: int) -> dict[str, list[float]]:
    """Default values of the C parameter struct: the plant's declared settings, resolved by :class:`rkctl.settings.Settings`.

    Settings the plant does not declare (and the runtime has no default for)
    are NaN, which ``<model>_ctrl_init`` rejects naming the field; θ̂[0]
    defaults to the parameters' nominal values when the declared ``theta0``
    does not fit the chosen θ.
    """
    declared = declared_settings(plant, theta)
    if "theta0" not in declared:
        declared["theta0"] = [float(plant.parameter(n).value) for n in theta]
    t = Settings.from_layers(plant_signals(plant, theta, kmax), declared)
    return c_values(t, [float(x) for x in plant.x_nominal], [float(u) for u in plant.u_nominal])


def _c_max(names: Sequence[str]) -> str:
    """A constant expression for the largest of some integer macros."""
    out = names[0]
    for n in names[1:]:
        out = f"(({out} > {n}) ? {out} : {n})"
    return out


def header_block(plant: Plant, theta: Sequence[str], settings: FusedSettings, fused: Sequence[Kernel]) -> str:
    """Macros of ``<model>_ctrl.h``: sizes, ``p`` layout, status layout, the settings struct, library binding."""
    name = plant.name
    P = f"{name.upper()}_CTRL"
    nth = len(theta)
    signals = plant_signals(plant, theta, settings.kmax)
    layout = p_layout(signals)
    status = status_layout(plant, theta)
    L = [
        "#include <math.h> /* INFINITY, NAN in the defaults below */",
        "",
        "/* Sizes. */",
        f"#define {P}_NX {plant.nx}",
        f"#define {P}_NU {plant.nu}",
        f"#define {P}_NY {plant.ny}",
        f"#define {P}_NM {plant.nm}",
        f"#define {P}_NTHETA {nth}",
        f"#define {P}_K {settings.horizon} /* prediction horizon [samples], fixed in the generated step */",
        f"#define {P}_ITERATIONS {settings.iterations} /* Gauss-Newton iterations per sample, fixed */",
        f"#define {P}_EXPAND_ABOUT_PREVIOUS {int(settings.expand_about == 'previous')} /* NARMA-L2 Taylor point: 0 = u[n] = 0 (eq. 5), 1 = u[n-1] */",
        f"#define {P}_TS {c_num(plant.Ts)} /* sample time [s] */",
        f"#define {P}_NP {sum(b['size'] for b in layout)} /* length of the settings vector p */",
        f"#define {P}_NSTATUS {len(status)} /* length of the status output */",
        f"#define {P}_FDI_MEM {fdi_memory_size(plant.nm)} /* length of the sensor FDI memory fdi_prev / fdi_mem */",
        "",
        f"/* Sensor FDI memory: {len(FDI_MEMORY)} entries per channel (channel i at {len(FDI_MEMORY)}*i), at these offsets, "
        f"then {len(FDI_GLOBAL)} shared ({', '.join(FDI_GLOBAL)}) from {len(FDI_MEMORY)}*NM; "
        "the state code: " + ", ".join(f"{i} {n}" for i, n in enumerate(FDI_STATES)) + ". */",
        f"#define {P}_FDI_STRIDE {len(FDI_MEMORY)}",
        *[f"#define {P}_FDI_{n.upper()} {i}" for i, n in enumerate(FDI_MEMORY)],
        "",
        "/* Layout of the settings vector p (offset, then length): */",
    ]
    for b in layout:
        L.append(f"#define {P}_P_{b['name'].upper()} {b['offset']} /* {b['size']}: {b['description']} [{b['unit']}] */")
    L += ["", "/* Layout of the status output (each entry 0 or 1): */"]
    for i, s in enumerate(status):
        L.append(f"#define {P}_S_{s.upper()} {i}")
    L.append("")
    have = {k.key for k in fused}
    errors = sorted({r.c_error for r in C_FIELDS if r.c is not None and r.c.kind != "none"})
    L += [
        "/*",
        " * Binding for the controller library embedded/rkctl_ctrl.h (one model per",
        " * translation unit): its types and functions get the prefix '" + name + "_'.",
        " */",
        "#ifndef RKCTL_MODEL",
        f'#define RKCTL_MODEL "{name}"',
        f"#define RKCTL_PREFIX(id) {name}_##id",
        *[f"#define RKCTL_{s} {P}_{s}" for s in ("NX", "NU", "NY", "NM", "NTHETA", "K", "NP", "NSTATUS", "FDI_MEM", "FDI_STRIDE", "PARAMS_N")],
        *[f"#define RKCTL_FDI_{n.upper()} {P}_FDI_{n.upper()}" for n in FDI_MEMORY],
        *[f"#define RKCTL_P_{b['name'].upper()} {P}_P_{b['name'].upper()}" for b in layout],
        *[f"#define {e} {P}_{e[len('RKCTL_'):]}" for e in errors],
        f"#define RKCTL_S_ILL_CONDITIONED {P}_S_ILL_CONDITIONED",
        f"#define RKCTL_S_ALL_FINITE {P}_S_ALL_FINITE",
        "#define RKCTL_S_MEAS 2 /* then (finite, in_range, in_gate) per channel */",
        f"#define RKCTL_S_HELD {2 + 3 * plant.nm}",
        *[f"#define RKCTL_SZ_{w} {_c_max([f'{k.symbol}_SZ_{w}' for k in fused])} /* largest over the fused steps */"
          for w in ("ARG", "RES", "IW", "W")],
        f"#define RKCTL_HAS_NARMA_L2 {int('narma_l2' in have)}",
        f"#define RKCTL_HAS_GPC {int('gpc' in have)}",
    ]
    for key in ("narma_l2", "gpc"):
        if key in have:
            L.append(f"#define RKCTL_{key.upper()}_FN {name}_ctrl_{key}")
    L += ["#endif /* RKCTL_MODEL */"]
    return "\n".join(L) + "\n"


def manifest_section(plant: Plant, theta: Sequence[str], settings: FusedSettings, fused: Sequence[Kernel]) -> dict[str, Any]:
    """The manifest's ``controller`` entry: fixed settings, p and status layouts, defaults, functions."""
    return {
        **settings.as_dict(),
        "params": p_layout(plant_signals(plant, theta, settings.kmax)),
        "status": status_layout(plant, theta),
        "defaults": {k: [v if math.isfinite(v) else str(v) for v in vals] for k, vals in default_parameters(plant, theta, settings.kmax).items()},
        "functions": {k.key: k.as_dict() for k in fused},
    }
