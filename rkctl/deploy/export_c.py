"""``rkctl export-c``: everything a firmware project needs from one model, in one folder.

:func:`export_c` writes, for a generated model (shipped or the user's):

- ``<model>_ctrl.c/.h``: the fused controller step and the settings struct (``codegen/fused_trace.py``, ``codegen/params_c.py``);
- ``rkctl_ctrl.c/.h``: the static-memory controller library (``embedded/``);
- ``<model>.c/.h``: the separate kernels (RK4 step, Jacobians, predictions) and
  ``<model>_plant.c/.h``: the exact plant simulator, neither needed in firmware;
- ``manifest.json``: names, units, bounds, settings;
- ``Makefile``: ``lib<model>_ctrl.a`` for the host, or with
  ``CROSS=arm-none-eabi-`` for a Cortex-M4, and a closed-loop example program;
- ``CMakeLists.txt``: the same library (a target ``<model>_ctrl`` that carries
  its include folder and definitions) and example, for CMake projects;
- ``example.c``: the controller against the simulated plant over the model's
  first scenario;
- ``README.md``: the API, the units and the memory footprint.

It needs no checkout and no compiler: the sources come from the installed
package (``rkctl/_data``) or the checkout, the templates from
``rkctl/deploy/templates``. The output depends only on the model and this
version of rkctl.
"""

from __future__ import annotations

import math
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from rkctl.atomic import atomic_path, write_text
from rkctl.control.registry import FUSED, label
from rkctl.model.manifest import Manifest
from rkctl.model.store import load_manifest
from rkctl.settings import C_FIELDS, ModelSignals
from rkctl.resources import resource_dir
from rkctl.sim.scenario import scenario_from_manifest

__all__ = ["export_c", "ram_bytes", "ABIS", "EXPORTED_FILES"]

TEMPLATES = Path(__file__).resolve().parent / "templates"
EMBEDDED_FILES = ("rkctl_ctrl.h", "rkctl_ctrl.c")
#: Files written besides the model's generated sources (see :func:`export_c`).
EXPORTED_FILES = ("Makefile", "CMakeLists.txt", "README.md", "example.c", "manifest.json", *EMBEDDED_FILES)


@dataclass(frozen=True)
class Abi:
    """Sizes and alignments (bytes) of the C types in the controller struct."""

    name: str
    pointer: int
    ulong: int
    long_long_align: int


#: Cortex-M4 (AAPCS, ILP32) and a 64-bit host (LP64: x86-64, AArch64).
ABIS = {"cortex-m4": Abi("Cortex-M4", 4, 4, 8), "host64": Abi("64-bit host (LP64)", 8, 8, 8)}


def _align(offset: int, a: int) -> int:
    return (offset + a - 1) // a * a


def _struct(fields: Sequence[tuple[int, int, int]]) -> tuple[int, int]:
    """(size, align) of a C struct of (element size, element align, count) members, in order."""
    off, al = 0, 1
    for size, align, count in fields:
        off = _align(off, align) + size * count
        al = max(al, align)
    return _align(off, al), al


def _sizes(man: Manifest) -> dict[str, int]:
    """The RKCTL_* sizes of the generated header: NX .. NSTATUS and the work sizes SZ_* (largest over the steps)."""
    header = (man.directory / man.sources["controller"]["h"]).read_text()
    prefix = f"{man.model.upper()}_CTRL_"
    out = {}
    for key in ("NX", "NU", "NY", "NM", "NTHETA", "K", "NP", "NSTATUS", "FDI_MEM"):
        m = re.search(rf"^#define {prefix}{key} (\d+)", header, re.M)
        if not m:
            raise ValueError(f"{man.directory}: {prefix}{key} not found in the generated controller header; regenerate the model")
        out[key] = int(m.group(1))
    for sz in ("ARG", "RES", "IW", "W"):
        vals = [int(v) for v in re.findall(rf"^#define {man.model}_ctrl_\w+_SZ_{sz} (\d+)", header, re.M)]
        if not vals:
            raise ValueError(f"{man.directory}: no _SZ_{sz} in the generated controller header; regenerate the model")
        out[f"SZ_{sz}"] = max(vals)
    return out


def ram_bytes(model: str | os.PathLike | Manifest, real: str = "double", abi: str = "cortex-m4") -> int:
    """``sizeof(<model>_ctrl)``: all the RAM the controller takes (the struct of embedded/rkctl_ctrl.h).

    Computed from the generated sizes with the C layout rules of ``abi``
    (:data:`ABIS`); the tests compare it with the compilers' ``sizeof``.

    Parameters
    ----------
    model : name, folder or Manifest
    real : {"double", "float"}
        ``casadi_real``.
    abi : {"cortex-m4", "host64"}
    """
    man = model if isinstance(model, Manifest) else load_manifest(model)
    if real not in ("double", "float"):
        raise ValueError(f"real: expected double or float, got {real!r}")
    if abi not in ABIS:
        raise ValueError(f"abi: expected one of {', '.join(ABIS)}, got {abi!r}")
    a, n = ABIS[abi], _sizes(man)
    r = 8 if real == "double" else 4
    R = (r, r)
    nx, nu, nm, nth = n["NX"], n["NU"], n["NM"], n["NTHETA"]
    nf = n["FDI_MEM"]
    diag = _struct([(*R, nu), (*R, nu), (1, 1, nm), (1, 1, nm), (1, 1, nth), (4, 4, 1)])  # ustar du meas sensor held flags
    size, _ = _struct([
        (*R, nx), (*R, nx * nx), (*R, nth), (*R, nu), (*R, nf), (a.ulong, a.ulong, 1),  # x_hat P theta u_prev fdi samples
        (diag[0], diag[1], 1), (*R, nm), (a.ulong, a.ulong, 1),  # last mask ready
        (*R, n["NP"]), (*R, 1), (*R, nx), (*R, nx * nx), (*R, nth), (*R, nu), (*R, n["NSTATUS"]), (*R, nf),  # p first out_*
        (a.pointer, a.pointer, n["SZ_ARG"]), (a.pointer, a.pointer, n["SZ_RES"]),
        (8, a.long_long_align, n["SZ_IW"] + 1), (*R, n["SZ_W"] + 1),
    ])
    return size


# -- README ----------------------------------------------------------------------------------
def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        return f"{v:.6g}"
    return str(v)


def _units(signals: Sequence[Any]) -> str:
    units = [s.unit for s in signals]
    return units[0] if len(set(units)) == 1 else ", ".join(units)


def _signal_rows(man: Manifest) -> list[str]:
    rows = ["| group | name | unit | range | description |", "|---|---|---|---|---|"]
    groups = [("state", "states"), ("input", "inputs"), ("output", "outputs"), ("measurement", "measurements")]
    for group_label, key in groups:
        for s in man.signals(key):
            rows.append(f"| {group_label} | `{s.name}` | {s.unit} | {_fmt(s.lo)} .. {_fmt(s.hi)} | {s.description} |")
    for p in man.theta_info:
        rows.append(f"| θ (estimated) | `{p.name}` | {p.unit} | {_fmt(p.lo)} .. {_fmt(p.hi)} | {p.description}; nominal {_fmt(p.value)} |")
    return rows


_LENGTH = {"scalar": "1", "states": "NX", "states2": "NX*NX", "inputs": "NU", "outputs": "NY", "meas": "NM", "theta": "NTHETA"}


def _settings_rows(man: Manifest, model: str) -> list[str]:
    """The fields of ``<model>_ctrl_params``, from the settings rows (:mod:`rkctl.settings.table`)."""
    info = man.controller
    defaults = info.defaults if info else {}
    signals = ModelSignals.from_manifest(man)
    rows = [f"| field of `{model}_ctrl_params` | length | unit | meaning | default | error |", "|---|---|---|---|---|---|"]
    for r in C_FIELDS:
        d = defaults.get(r.name)
        if d is None:
            dflt = "must be set"
        elif len(d) <= 4:
            dflt = ", ".join(_fmt(v) for v in d)
        else:
            dflt = f"{len(d)} values (`{model.upper()}_CTRL_DEFAULT_{r.name.upper()}`)"
        err = f"`{r.c_error}`" if r.c is not None and r.c.kind != "none" else "—"
        rows.append(f"| `{r.name}` | {_LENGTH[r.shape]} | {r.unit_for(signals)} | {r.doc} | {dflt} | {err} |")
    return rows


def _footprint_rows(man: Manifest) -> list[str]:
    rows = ["| `casadi_real` | Cortex-M4 | 64-bit host |", "|---|---:|---:|"]
    for real in ("double", "float"):
        rows.append(f"| {real} | {ram_bytes(man, real, 'cortex-m4')} B | {ram_bytes(man, real, 'host64')} B |")
    return rows


def _api_rows(model: str, steps: Sequence[str]) -> list[str]:
    rows = [
        f"- `void {model}_ctrl_default_params({model}_ctrl_params *p)`: the plant's declared settings "
        f"(the `{model.upper()}_CTRL_DEFAULT_*` macros); a setting the plant does not declare is NaN and must be set.",
        f"- `int {model}_ctrl_init({model}_ctrl *c, const {model}_ctrl_params *p)`: checks every setting, then "
        "x̂ = x0, P = P0, θ̂ = θ0, u[−1] = u_init. Returns 0 or the `RKCTL_ERR_*` code of the first invalid setting.",
    ]
    names = {key: label(name) for name, key in FUSED.items()}
    for i, step in enumerate(steps):
        sig = f"`int {model}_{step}_step({model}_ctrl *c, const casadi_real *m, const casadi_real *r_next, casadi_real *u_out)`"
        if i == 0:
            rows.append(
                f"- {sig}: one {names[step]} sample: `m[NM]` = m[n] (NaN/inf = missing), `r_next[K·NY]` = r[n+1..n+K] "
                "(k-major), `u_out[NU]` = u[n], always finite and within [u_lo, u_hi]. Returns the step's `RKCTL_FLAG_*` (≥ 0) "
                "or an `RKCTL_ERR_*` (< 0; `u_out` then holds u[n−1] if the controller is ready)."
            )
        else:
            rows.append(f"- {sig}: the same for {names[step]}. Use one of the steps with a given struct.")
    rows.append(f"- `const char *{model}_ctrl_error_name(int code)`: the code's name, a static string.")
    return rows


def _readme(man: Manifest, steps: Sequence[str], sizes: Mapping[str, int]) -> str:
    model = man.model
    names = {key: label(name) for name, key in FUSED.items()}
    text = (TEMPLATES / "README.md.in").read_text()
    import rkctl

    subst = {
        "MODEL": model,
        "DESCRIPTION": man.description,
        "VERSION": rkctl.__version__,
        "CASADI": man.casadi_version,
        "HASH": man.content_hash[:16],
        "CONTROLLERS": " and ".join(names[s] for s in steps),
        "STEP": steps[0],
        "TS": _fmt(man.Ts),
        "SIZES": ", ".join(f"{k} = {sizes[k]}" for k in ("NX", "NU", "NY", "NM", "NTHETA", "K")),
        "API": "\n".join(_api_rows(model, steps)),
        "SIGNALS": "\n".join(_signal_rows(man)),
        "SETTINGS": "\n".join(_settings_rows(man, model)),
        "FOOTPRINT": "\n".join(_footprint_rows(man)),
        "ITERATIONS": str(man.controller.iterations),
    }
    return _fill(text, subst)


def _fill(text: str, subst: Mapping[str, str]) -> str:
    def repl(m: re.Match) -> str:
        key = m.group(1)
        if key not in subst:
            raise KeyError(f"template placeholder @{key}@ has no value")
        return subst[key]

    return re.sub(r"@([A-Z_0-9]+)@", repl, text)


# -- example.c -------------------------------------------------------------------------------
def _c_list(values: Sequence[float]) -> str:
    return ", ".join(repr(float(v)) for v in values)


def _example(man: Manifest, step: str) -> str:
    """example.c: the scenario's initial state, nominal plant and reference as constants."""
    ny = len(man.signals("outputs"))
    if not man.scenarios:
        raise ValueError(f"model '{man.model}' declares no scenario: export-c needs one for example.c (add SCENARIOS to the plant)")
    sc = scenario_from_manifest(man)
    x0, steps = sc.x0, sc.steps
    segs: list[tuple[int, list[float]]] = []
    for n, row in enumerate(sc.reference.tolist()):  # the reference as piecewise-constant segments
        if not segs or row != segs[-1][1]:
            segs.append((n, row))
    scenario = f"the first {steps} samples of scenario {sc.name} ({sc.description})"
    params = man.parameters
    subst = {
        "MODEL": man.model,
        "CONTROLLER": {key: label(name) for name, key in FUSED.items()}[step],
        "STEP": step,
        "SCENARIO": scenario,
        "N_STEPS": str(steps),
        "N_SEG": str(len(segs)),
        "X0": _c_list(x0),
        "X_UNITS": _units(man.signals("states")),
        "Y_UNITS": _units(man.signals("outputs")),
        "P_TRUE": _c_list([p.value for p in params]),
        "P_NAMES": "(" + ", ".join(f"{p.name} [{p.unit}]" for p in params) + ")",
        "REF_N": ", ".join(str(n) for n, _ in segs),
        "REF_V": ", ".join("{" + _c_list(v) + "}" for _, v in segs),
    }
    assert all(len(v) == ny for _, v in segs)
    return _fill((TEMPLATES / "example.c.in").read_text(), subst)


# -- export ----------------------------------------------------------------------------------
def export_c(model: str | os.PathLike, out_dir: str | os.PathLike) -> Path:
    """Write the C of one model's controller, a Makefile and a CMakeLists.txt, an example and a README into ``out_dir``.

    Parameters
    ----------
    model : str or path
        A model name (``"tts"``: shipped, or under ``$RKCTL_GENERATED_DIR`` /
        the user folder) or a generated folder, as for :func:`rkctl.load`.
    out_dir : path
        Created if missing; the files listed in the module docstring are
        overwritten, nothing else in it is touched.

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    ValueError
        Unknown model, or a model without a fused controller step (generated
        by an rkctl older than the fused mode) or without a scenario.
    """
    man = load_manifest(model)
    man.verify()
    sources = man.sources
    info = man.controller
    if info is None:
        raise ValueError(f"model '{man.model}' has no fused controller step; regenerate it with 'rkctl codegen'")
    steps = [key for key in FUSED.values() if key in info.functions]
    sizes = _sizes(man)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir: {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    for group in ("controller", "kernels", "plant"):
        for fname in sources[group].values():
            _copy(man.directory / fname, out / fname)
    _copy(man.directory / "manifest.json", out / "manifest.json")
    embedded = resource_dir("embedded")
    for fname in EMBEDDED_FILES:
        _copy(embedded / fname, out / fname)
    for name in ("Makefile", "CMakeLists.txt"):
        write_text(out / name, _fill((TEMPLATES / f"{name}.in").read_text(), {"MODEL": man.model}))
    write_text(out / "example.c", _example(man, steps[0]))
    write_text(out / "README.md", _readme(man, steps, sizes))
    return out


def _copy(src: Path, dst: Path) -> None:
    """Copy a file atomically (whole or not at all)."""
    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)
