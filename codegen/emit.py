"""Emit C99 sources, headers and the manifest for a plant (``make codegen``).

Output, in ``<out>/<model>/``:

- ``<model>.c`` / ``<model>.h``: the controller-model kernels (see
  :mod:`rkctl.codegen.kernel_specs`), everything an embedded controller needs;
- ``<model>_plant.c`` / ``<model>_plant.h``: the true-plant simulator step,
  kept in its own files so a controller build never links the truth model;
- ``<model>_ctrl.c`` / ``<model>_ctrl.h``: the whole controller sample step
  (EKF, estimator, NARMA-L2 or GPC, correction, safety) as one fused function
  per controller (:mod:`rkctl.codegen.fused_trace`), for ``embedded/rkctl_ctrl.h`` and the
  runtime's fast mode (:mod:`rkctl.control.fused`);
- ``<model>_objects.c`` / ``<model>_objects.h``: the object-mode steps, one function per
  object (EKF predict and update, sensor monitor, estimator, controllers;
  :mod:`rkctl.codegen.object_trace`), which the runtime's classes call instead of
  their traced Python;
- ``manifest.json``: names, argument order, shapes, units, θ, ε, Ts, CasADi
  version and a content hash (:mod:`rkctl.model.manifest`).

The output is deterministic: no time stamps or absolute paths, so running the
generator twice gives identical files.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path
from typing import Any, Mapping, Sequence

import casadi as ca

from rkctl.atomic import write_text
from rkctl.model.manifest import FORMAT, MANIFEST_NAME, content_hash, dumps

from .fused_trace import fused_kernels
from .misra_c import misra_casadi
from .fused_header import declared_settings, default_parameters, header_block, manifest_section, plant_signals, slowest_time_constant
from .object_trace import manifest_section as objects_section, object_kernels
from .params_c import params_header, params_source
from .steps_sx import fused_settings
from .kernel_specs import Kernel, controller_kernels, model_symbols, plant_kernels
from .parameters import apply_parameters
from rkctl.plant import Parameter, Plant, Signal
from .validate import check_identifier, validate
from .validate_data import check_safety

__all__ = ["GENERATOR", "generate", "DEFAULT_KMAX", "DEFAULT_NSUB"]

GENERATOR = "rkctl codegen 0.1.0"
DEFAULT_KMAX = 5
DEFAULT_NSUB = 40

# CasADi emits work-vector parameters that some functions do not use; -Wextra
# -Werror would reject them. Mark them used, so the file is warning-free with
# any C99 compiler (no pragmas).
_FN_DEF = re.compile(
    r"^(static int casadi_f\d+\(const casadi_real\*\* arg, casadi_real\*\* res, "
    r"casadi_int\* iw, casadi_real\* w, int mem\) \{)$",
    re.M,
)
_RELEASE = re.compile(r"^(CASADI_SYMBOL_EXPORT void \w+_release\(int mem\) \{)$", re.M)


def _banner(model: str, what: str, source: str) -> str:
    return (
        "/*\n"
        f" * {what}\n"
        " *\n"
        f" * GENERATED FILE - DO NOT EDIT. Produced by {GENERATOR} with CasADi {ca.__version__}\n"
        f" * from the plant declaration {source}. Regenerate with `make codegen`.\n"
        " *\n"
        f" * Every exported symbol starts with '{model}_'. All arrays are dense,\n"
        " * column-major doubles (casadi_real; define casadi_real=float for single\n"
        " * precision). No dynamic allocation; work sizes are the _SZ_* macros.\n"
        " */\n"
    )


def _doc_block(kernels: Sequence[Kernel]) -> str:
    lines = ["/*", " * Functions. Call as  int f(const casadi_real** arg, casadi_real** res,",
             " *   casadi_int* iw, casadi_real* w, int mem)  with arg/res arrays of",
             " *   f_SZ_ARG/f_SZ_RES pointers, iw/w of f_SZ_IW/f_SZ_W elements, mem = 0.",
             " *   Returns 0 on success. A NULL res[i] skips that output.", " *"]
    for k in kernels:
        lines.append(f" * {k.symbol}: {k.doc}")
        for i, p in enumerate(k.inputs):
            lines.append(f" *   arg[{i}] {p.name:<8} {p.rows}x{p.cols:<4} [{p.unit}]  {p.description}")
        for i, p in enumerate(k.outputs):
            lines.append(f" *   res[{i}] {p.name:<8} {p.rows}x{p.cols:<4} [{p.unit}]  {p.description}")
        lines.append(" *")
    lines.append(" */")
    return "\n".join(lines) + "\n"


def _casadi_sources(basename: str, kernels: Sequence[Kernel]) -> tuple[str, str]:
    cg = ca.CodeGenerator(f"{basename}.c", {"with_header": True})
    for k in kernels:
        cg.add(k.function)
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + "/")
        c = Path(tmp, f"{basename}.c").read_text()
        h = Path(tmp, f"{basename}.h").read_text()
    return c, h


def _postprocess_c(c: str, banner: str, basename: str) -> str:
    c = _FN_DEF.sub(r"\1\n  (void)arg; (void)res; (void)iw; (void)w; (void)mem;", c)
    c = _RELEASE.sub(r"\1\n  (void)mem;", c)
    return banner + f'\n#include "{basename}.h"\n\n' + c


def _postprocess_h(h: str, banner: str, basename: str, macros: dict[str, str], docs: str, tail: str = "") -> str:
    guard = f"{basename.upper()}_H"
    mac = "".join(f"#define {k} {v}\n" for k, v in macros.items())
    end = f"\n{tail}" if tail else ""
    return f"{banner}\n#ifndef {guard}\n#define {guard}\n\n{mac}\n{docs}\n{h}{end}\n#endif /* {guard} */\n"


def _signal(s: Signal) -> dict:
    from rkctl.model.manifest import SignalInfo

    display = (s.display[0], float(s.display[1])) if s.display is not None else None
    return SignalInfo(s.name, s.unit, float(s.lo), float(s.hi), s.description, display=display).to_dict()


def _param(q: Parameter) -> dict:
    from rkctl.model.manifest import ParameterInfo

    return ParameterInfo(q.name, q.unit, float(q.lo), float(q.hi), q.description, float(q.value)).to_dict()


def _write_if_changed(path: Path, text: str) -> None:
    if not path.exists() or path.read_text() != text:
        write_text(path, text)


def resolve_kmax(plant: Plant, kmax: int | None) -> int:
    """The largest horizon to generate [samples]: ``--kmax``, else the plant's ``kmax``, else max(5, declared horizon)."""
    if kmax is None:
        kmax = plant.kmax
    if kmax is None:
        horizon = plant.settings.get("horizon", 1)
        kmax = max(DEFAULT_KMAX, horizon) if isinstance(horizon, int) and not isinstance(horizon, bool) else DEFAULT_KMAX
    if isinstance(kmax, bool) or not isinstance(kmax, int) or kmax < 1:
        raise ValueError(f"kmax: largest prediction horizon must be an integer >= 1 [samples] (plant file kmax or --kmax), got {kmax!r}")
    return kmax


def _groups(name: str, eps: float, theta: Sequence[str], n_sub: int, kernels: Sequence[Kernel], sim: Sequence[Kernel],
            fused: Sequence[Kernel], objects: Sequence[Kernel], ctrl_settings: Any) -> dict:
    """The source groups: group -> (file base name, kernels, what the files hold)."""
    groups = {
        "kernels": (name, kernels, f"Runge-Kutta controller-model kernels of plant '{name}' (eps = {eps:g}, theta = {', '.join(theta)})."),
        "plant": (f"{name}_plant", sim, f"True-plant simulator of '{name}' (exact ODE, {n_sub} RK4 sub-steps). For simulation and testing only."),
    }
    if fused:
        groups["controller"] = (
            f"{name}_ctrl", fused,
            f"Fused controller steps of plant '{name}': EKF + estimator + controller + correction + safety in one call "
            f"(K = {ctrl_settings.horizon}, {ctrl_settings.iterations} Gauss-Newton iteration(s)). Use with embedded/rkctl_ctrl.h.",
        )
    groups["objects"] = (
        f"{name}_objects", objects,
        f"Object-mode steps of plant '{name}': one function per runtime object (EKF predict/update, sensor monitor, "
        f"estimator, controllers with K = {ctrl_settings.horizon}, {ctrl_settings.iterations} iteration(s)), settings as inputs.",
    )
    return groups


def _group_sources(groups: dict, plant: Plant, theta: Sequence[str], eps: float, kmax: int, ctrl_settings: Any, signals: Any,
                   src: str) -> dict[str, str]:
    """The C file and header of every source group (kernels, plant, controller, objects), by file name."""
    name = plant.name
    files: dict[str, str] = {}
    prefix = name.upper()
    for group, (base, ks, what) in groups.items():
        c, h = _casadi_sources(base, ks)
        banner = _banner(name, what, src)
        macros = {f"{prefix}_NX": str(plant.nx), f"{prefix}_NU": str(plant.nu)}
        if group == "controller":
            # type-generic sqrt/fabs (C99 <tgmath.h>): sqrtf when casadi_real is float, so a
            # single-precision build never falls back to (software) double on an FPU-less-double MCU
            c = c.replace("#include <math.h>\n", "#include <math.h>\n#include <tgmath.h>\n", 1)
            files[f"{base}.c"] = misra_casadi(_postprocess_c(c, banner, base), base) + params_source(name, signals)
            files[f"{base}.h"] = _postprocess_h(h, banner, base, {}, header_block(plant, theta, ctrl_settings, ks) + "\n" + _doc_block(ks),
                                                params_header(name, signals, default_parameters(plant, theta, kmax)))
            continue
        if group == "objects":
            files[f"{base}.c"] = _postprocess_c(c, banner, base)
            files[f"{base}.h"] = _postprocess_h(h, banner, base, {}, _doc_block(ks))
            continue
        if group == "kernels":
            macros.update({
                f"{prefix}_NY": str(plant.ny), f"{prefix}_NM": str(plant.nm),
                f"{prefix}_NTHETA": str(len(theta)), f"{prefix}_KMAX": str(kmax),
                f"{prefix}_TS": repr(float(plant.Ts)), f"{prefix}_EPS": repr(eps),
            })
        else:
            macros[f"{prefix}_NP"] = str(len(plant.parameters))
        files[f"{base}.c"] = _postprocess_c(c, banner, base)
        files[f"{base}.h"] = _postprocess_h(h, banner, base, macros, _doc_block(ks))

    return files


def _manifest(plant: Plant, theta: Sequence[str], eps: float, kmax: int, n_sub: int, src: str, groups: dict, model_file: str,
              kernels: Sequence[Kernel], sim: Sequence[Kernel]) -> dict:
    """The manifest, without the controller and objects sections and the content hash."""
    name = plant.name
    return {
        "format": FORMAT,
        "model": name,
        "description": plant.description,
        "generator": GENERATOR,
        "plant_source": src,
        "casadi_version": ca.__version__,
        "Ts": float(plant.Ts),
        "eps": eps,
        "kmax": kmax,
        "n_sub_plant": n_sub,
        "theta": theta,
        "states": [_signal(s) for s in plant.states],
        "inputs": [_signal(s) for s in plant.inputs],
        "outputs": [_signal(s) for s in plant.outputs],
        "measurements": [_signal(s) for s in plant.measurements],
        "parameters": [_param(q) for q in plant.parameters],
        "x_nominal": [float(v) for v in plant.x_nominal],
        "u_nominal": [float(v) for v in plant.u_nominal],
        "slowest_s": slowest_time_constant(plant),
        "settings": declared_settings(plant, theta),
        # cases as a list: JSON objects are written with sorted keys, and the
        # declared order of cases is the order of the tables and figures
        "scenarios": {
            k: {**dict(v), "cases": [{"name": c, **dict(cv)} for c, cv in dict(v.get("cases", {"nominal": {}})).items()]}
            for k, v in plant.scenarios.items()
        },
        "default_scenario": next(iter(plant.scenarios), None),
        "faults": {k: dict(v) for k, v in plant.faults.items()},
        "safety": check_safety(plant),
        "sources": {g: {"c": f"{b}.c", "h": f"{b}.h"} for g, (b, _, _) in groups.items()},
        "symbolic_model": model_file,
        "kernels": {k.key: k.as_dict() for k in kernels},
        "plant_kernels": {k.key: k.as_dict() for k in sim},
    }


def _check_widths(eps: float, n_sub: int) -> None:
    """``eps`` >= 0 [state units] and ``n_sub`` an integer >= 1, or ``ValueError`` naming them."""
    if eps < 0 or eps != eps:
        raise ValueError(f"eps: smoothing width must be >= 0 [state units], got {eps}")
    if not isinstance(n_sub, int) or n_sub < 1:
        raise ValueError(f"n_sub: simulator sub-steps per sample must be an integer >= 1, got {n_sub!r}")


def _model_function(name: str, ms: Any, plant: Plant) -> str:
    """The controller model as a serialised CasADi Function, for the baselines (PI, NMPC) that need it
    symbolically: a generated folder is then self-contained, no plant file needed."""
    x, u, th = ms.x, ms.u, ms.theta
    return ca.Function(f"{name}_rk_model", [x, u, th], [ms.step(x, u, th), plant.g(x, u)],
                       ["x", "u", "theta"], ["x_next", "y"]).serialize() + "\n"


def generate(
    plant: Plant,
    out_root: Path | str,
    *,
    theta: Sequence[str] | None = None,
    eps: float | None = None,
    kmax: int | None = None,
    n_sub: int = DEFAULT_NSUB,
    source: str = "",
    parameters: Mapping[str, float] | None = None,
    parameters_source: Mapping[str, object] | None = None,
) -> Path:
    """Generate C kernels, the plant simulator and the manifest for ``plant``.

    Parameters
    ----------
    plant : Plant
        The plant declaration (validated first; nothing is written on error).
    out_root : path
        Folder that receives ``<plant.name>/``.
    theta : sequence of str, optional
        Uncertain parameters θ (default: ``plant.theta``).
    eps : float, optional
        Smoothing width ε of the controller model [state units] (default:
        ``plant.eps``; 0 gives the exact, non-smooth model).
    kmax : int, optional
        Generate prediction kernels for K = 1..kmax [samples]; overrides the
        plant's ``kmax`` (default: the plant's, else the larger of 5 and its
        declared horizon).
    n_sub : int
        RK4 sub-steps per sample of the true-plant simulator.
    source : str
        Where the declaration came from, recorded in headers and manifest.
    parameters : mapping, optional
        Parameter values in place of the plant file's nominal ones [parameter units]
        (``rkctl codegen --parameters``, :mod:`rkctl.codegen.parameters`).
    parameters_source : mapping, optional
        Where ``parameters`` come from (file name, SHA-256), recorded in the manifest.

    Returns
    -------
    Path
        The model folder.
    """
    plant, parameter_sources = apply_parameters(plant, parameters, parameters_source)
    theta = list(plant.theta if theta is None else theta)
    eps = float(plant.eps if eps is None else eps)
    validate(plant, theta)
    _check_widths(eps, n_sub)
    name = check_identifier(plant.name, "name")
    src = source or plant.source or f"<{name}>"

    kmax = resolve_kmax(plant, kmax)
    ms = model_symbols(plant, theta, eps)
    kernels = controller_kernels(ms, kmax)
    sim = plant_kernels(plant, n_sub)
    ctrl_settings = fused_settings(plant, kmax)
    signals = plant_signals(plant, theta, kmax)
    fused = fused_kernels(ms, kernels, ctrl_settings, signals)
    objects = object_kernels(ms, kernels, ctrl_settings, signals)

    out = Path(out_root) / name
    out.mkdir(parents=True, exist_ok=True)
    groups = _groups(name, eps, theta, n_sub, kernels, sim, fused, objects, ctrl_settings)
    files = _group_sources(groups, plant, theta, eps, kmax, ctrl_settings, signals, src)
    model_file = f"{name}_model.casadi"
    files[model_file] = _model_function(name, ms, plant)

    manifest = _manifest(plant, theta, eps, kmax, n_sub, src, groups, model_file, kernels, sim)
    manifest.update({} if parameter_sources is None else {"parameter_sources": parameter_sources})  # plain plant files: as they were
    if fused:
        manifest["controller"] = manifest_section(plant, theta, ctrl_settings, fused)
    manifest["objects"] = objects_section(ctrl_settings, objects)
    manifest["content_hash"] = content_hash(manifest, {k: v.encode() for k, v in files.items()})
    for fname, text in files.items():
        _write_if_changed(out / fname, text)
    _write_if_changed(out / MANIFEST_NAME, dumps(manifest))
    return out
