"""Drive the C closed-loop tests of the controller library from Python.

Used by ``tests/test_embedded.py`` and ``bench/embedded.py``:

1. :func:`python_runs` runs the Python runtime (:func:`rkctl.runner.run_closed_loop`)
   and collects what a C run needs to repeat it: the resolved settings (as the
   fields of ``<model>_ctrl_params``), the true initial state, the true-plant
   parameters per sample, the measurement noise per sample (drawn from the
   same seeded generator) and the reference;
2. :func:`write_cases` writes them as a C header (``RKCTL_CASES_HEADER``);
3. :func:`make` builds a target of ``embedded/Makefile`` (host, sanitizers,
   Cortex-M4), :func:`run_host` / :func:`run_qemu` run it, and
   :func:`parse_output` reads its trajectories back.

The C program simulates the true plant itself (generated ``<model>_plant.c``),
so it is a real closed loop: a controller that computed a different u would
see a different plant response.
"""

from __future__ import annotations

import math
import re
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from rkctl.control.fused import FusedController
from rkctl.settings import C_FIELDS
from rkctl.model.kernels import Kernels
from rkctl.runner import RunConfig, RunResult, run_closed_loop
from rkctl.sim.sensors import Sensors
from rkctl.sim.simulator import PlantSimulator

__all__ = [
    "EMBEDDED", "SETTINGS_ORDER", "CRun", "python_runs", "write_cases", "write_script", "make", "run_host", "run_qemu",
    "parse_output", "max_rel_dev", "toolchain", "QEMU_MACHINE", "step_listing",
]

EMBEDDED = Path(__file__).resolve().parent
#: Fields of <model>_ctrl_params, in declaration order (the settings rows: rkctl.settings.C_FIELDS).
SETTINGS_ORDER = tuple(r.name for r in C_FIELDS)
QEMU_MACHINE = "mps2-an386"
#: Debian packages of the cross toolchain and the emulator (`make embedded-deps`).
PACKAGES = ("gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "qemu-system-arm")


@dataclass
class CRun:
    """One Python closed-loop run and the inputs for repeating it in C."""

    name: str
    controller: str
    case: str
    result: RunResult
    settings: dict
    x0: list[float]
    plant_p: np.ndarray  # (1 or N, n_plant_params)
    noise: np.ndarray | None  # (N, nm)
    ref: np.ndarray  # (N, ny)


def python_runs(kernels: Kernels, controllers: Sequence[str] = ("narma-l2", "gpc"), cases: Sequence[str] | None = None,
                steps: int | None = None, seed: int = 0, cache_dir: Path | None = None) -> list[CRun]:
    """Run the Python runtime (object mode) and collect the C inputs, one :class:`CRun` per run."""
    runs = []
    man = kernels.manifest
    for controller in controllers:
        for case in cases or [c["name"] for c in man.scenarios[man.default_scenario]["cases"]]:
            cfg = RunConfig(model=kernels.model, controller=controller, case=case, steps=steps, seed=seed)
            res = run_closed_loop(cfg, kernels=kernels, cache_dir=cache_dir)
            sc, N, Ts = res.scenario, res.scenario.steps, kernels.Ts
            c = sc.case(case)
            fused = FusedController(kernels, controller, settings=res.settings, x0=sc.x0, u_init=sc.u_init, cache_dir=cache_dir)
            sim = PlantSimulator(kernels.manifest, sc.x0, params=c.param_functions(), cache_dir=cache_dir)
            rows = np.array([sim.params_at(n * Ts + 0.5 * Ts) for n in range(N)])
            plant_p = rows if np.any(rows != rows[0]) else rows[:1]
            noise = None
            if any(v > 0 for v in c.noise_std.values()):
                sens = Sensors(kernels.measurements, c.noise_std, seed=seed)
                noise = np.array([sens.measure(n * Ts, [0.0] * kernels.nm) for n in range(N)])  # exactly s * v
            runs.append(CRun(f"{controller}/{case}", controller, case, res, fused.c_params(), list(sc.x0), plant_p, noise,
                             np.asarray(sc.reference[:N], float)))
    return runs


def _c_array(name: str, values: Sequence[float] | np.ndarray) -> str:
    vals = []
    for v in np.asarray(values, float).ravel():
        v = float(v)
        vals.append("INFINITY" if v == math.inf else "(-INFINITY)" if v == -math.inf else "NAN" if v != v else repr(v))
    lines = [", ".join(vals[i:i + 6]) for i in range(0, len(vals), 6)]
    return f"static const double {name}[{len(vals)}] = {{\n  " + ",\n  ".join(lines) + "\n};\n"


def write_cases(path: Path, runs: Sequence[CRun]) -> Path:
    """Write the runs as the C header the test programs include (``RKCTL_CASES_HEADER``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n_plant = runs[0].plant_p.shape[1]
    out = ["/* Closed-loop test runs, written by embedded/harness.py from the Python runtime. Do not edit. */",
           "#include <math.h>", f"#define CASES_NRUNS {len(runs)}", f"#define CASES_NPLANT {n_plant}", ""]
    for i, r in enumerate(runs):
        flat = []
        for key in SETTINGS_ORDER:
            v = r.settings[key]
            flat.extend(v if isinstance(v, list) else [v])
        out.append(_c_array(f"run{i}_settings", flat))
        out.append(_c_array(f"run{i}_x0", r.x0))
        out.append(_c_array(f"run{i}_plant_p", r.plant_p))
        if r.noise is not None:
            out.append(_c_array(f"run{i}_noise", r.noise))
        out.append(_c_array(f"run{i}_ref", r.ref))
    out.append("static const case_run CASES[CASES_NRUNS] = {")
    for i, r in enumerate(runs):
        noise = f"run{i}_noise" if r.noise is not None else "0"
        out.append(f'  {{"{r.name}", {int(r.controller == "gpc")}, {len(r.ref)}, run{i}_settings, run{i}_x0, '
                   f"run{i}_plant_p, {len(r.plant_p)}, {noise}, run{i}_ref}},")
    out.append("};")
    text = "\n".join(out) + "\n"
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path


def write_script(path: Path, settings: dict, m: np.ndarray, r: np.ndarray, mask: np.ndarray, gpc: bool) -> Path:
    """A scripted input sequence for ``test/api_check.c`` (``RKCTL_SCRIPT_HEADER``)."""
    flat = []
    for key in SETTINGS_ORDER:
        v = settings[key]
        flat.extend(v if isinstance(v, list) else [v])
    text = "\n".join([
        "/* Scripted inputs for embedded/test/api_check.c, written by embedded/harness.py. Do not edit. */",
        "#include <math.h>", f"#define SCRIPT_STEPS {len(m)}", f"#define SCRIPT_GPC {int(gpc)}",
        _c_array("script_settings", flat), _c_array("script_m", m), _c_array("script_r", r), _c_array("script_mask", mask),
    ]) + "\n"
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path


def make(target: str, build: Path, cases: Path | None = None, *, script: Path | None = None, model: str = "tts",
         generated: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """``make -C embedded <target>`` into ``build``; raises with the compiler output on failure."""
    gen = Path(generated) if generated else EMBEDDED.parent / "generated" / model
    cmd = ["make", "-s", "-C", str(EMBEDDED), target, f"MODEL={model}", f"GEN={gen}", f"BUILD={Path(build).resolve()}"]
    if cases is not None:
        cmd.append(f"CASES={Path(cases).resolve()}")
    if script is not None:
        cmd.append(f"SCRIPT={Path(script).resolve()}")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stdout}\n{proc.stderr}")
    return proc


def run_host(exe: Path, *, wrapper: Sequence[str] = (), timeout: float = 600, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run a host test program (optionally under ``wrapper``, e.g. valgrind)."""
    return subprocess.run([*wrapper, str(exe)], capture_output=True, text=True, timeout=timeout, env=env)


def run_qemu(elf: Path, *, timeout: float = 600, icount: bool = False) -> subprocess.CompletedProcess:
    """Run a Cortex-M4 ELF on QEMU's mps2-an386 board; semihosting carries stdout.

    ``icount``: ``-icount shift=0``, the virtual clock advances one step per
    executed instruction (for ``bench_step.elf``'s instruction counts).
    """
    cmd = ["qemu-system-arm", "-M", QEMU_MACHINE, "-nographic", "-monitor", "none", "-serial", "none",
           *(["-icount", "shift=0"] if icount else []),
           "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def parse_output(text: str) -> dict[str, np.ndarray]:
    """Trajectories by run name: rows ``n u.. x_hat.. theta.. y.. flags``; raises if a run did not finish."""
    runs: dict[str, list[list[float]]] = {}
    cur = None
    done = False
    for line in text.splitlines():
        if line.startswith("run "):
            cur = line[4:].strip()
            runs[cur] = []
        elif line.startswith("end "):
            name, errors = line[4:].rsplit(" ", 1)
            if name != cur or int(errors) != 0:
                raise RuntimeError(f"C run {name} reported {errors} errors")
            cur = None
        elif line.startswith("done "):
            done = int(line.split()[1]) == 0
        elif cur is not None and line.strip():
            runs[cur].append([float(v) for v in line.split()])
        elif line.startswith("init failed"):
            raise RuntimeError(f"C run {cur}: {line}")
    if not done:
        raise RuntimeError(f"C program did not finish cleanly; output ends with: {text[-500:]!r}")
    return {k: np.array(v) for k, v in runs.items()}


def columns(kernels: Kernels, table: np.ndarray) -> dict[str, np.ndarray]:
    """Split a parsed run into named columns (u, xhat, theta_hat, y, flags)."""
    nu, nx, nth, ny = kernels.nu, kernels.nx, kernels.ntheta, kernels.ny
    o = np.cumsum([1, nu, nx, nth, ny]).tolist()
    return {"n": table[:, 0], "u": table[:, o[0]:o[1]], "x_hat": table[:, o[1]:o[2]], "theta_hat": table[:, o[2]:o[3]],
            "y": table[:, o[3]:o[4]], "flags": table[:, o[4]]}


def max_rel_dev(a: np.ndarray, b: np.ndarray, scale: Sequence[float] | float) -> float:
    """max |a − b| / max(|b|, scale): relative deviation, with ``scale`` (a signal's range) near zero."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    den = np.maximum(np.abs(b), np.asarray(scale, float))
    return float(np.max(np.abs(a - b) / den)) if a.size else 0.0


def step_listing(block: str, c_source: Path, symbols: Sequence[str]) -> dict[str, tuple[int, int]]:
    """Flash and stack [bytes] of each exported step in one ``make size`` block.

    A generated step ``<model>_ctrl_<name>`` only calls CasADi's body
    ``casadi_f<i>`` (``<model>_ctrl_f<i>``); GCC may inline that body into it or
    keep it as a separate, renamed copy (``.isra.0``, ``.constprop.0``). Both
    are counted: the wrapper's entry and every entry of its body.

    Parameters
    ----------
    block : str
        The listing of one precision (between ``casadi_real = ...`` and the next ``==``).
    c_source : path
        The generated ``<model>_ctrl.c`` (which body each step calls).
    symbols : sequence of str
        The exported steps, e.g. ``tts_ctrl_narma_l2``.
    """
    text = Path(c_source).read_text()
    prefix = symbols[0].rsplit("_ctrl_", 1)[0] + "_ctrl_"
    body = {m.group(1): f"{prefix}f{m.group(2)}" for m in re.finditer(r"CASADI_SYMBOL_EXPORT int (\w+)\([^)]*\)\{\s*return casadi_f(\d+)\(", text)}
    head, _, tail = block.partition("stack (bytes")
    fn = {m.group(1): int(m.group(2)) for m in re.finditer(r"^\s+(\S+)\s+(\d+)$", head.split("RAM:")[0], re.M)}
    st = {m.group(1): int(m.group(2)) for m in re.finditer(r"^\s+(\S+)\s+(\d+)$", tail, re.M)}

    def total(table: dict[str, int], sym: str) -> int:
        names = [sym, *(n for n in table if sym in body and (n == body[sym] or n.startswith(body[sym] + ".")))]
        return sum(table.get(n, 0) for n in dict.fromkeys(names))

    return {sym: (total(fn, sym), total(st, sym)) for sym in symbols}


def toolchain() -> tuple[bool, str]:
    """(available, reason): the Cortex-M4 cross compiler with newlib, and qemu-system-arm."""
    missing = [t for t in ("arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm") if shutil.which(t) is None]
    if missing:
        return False, (f"{', '.join(missing)} not found: the Cortex-M4 toolchain is not installed; "
                       f"run `make embedded-deps` (apt-get install {' '.join(PACKAGES)})")
    probe = subprocess.run(["arm-none-eabi-gcc", "-print-file-name=librdimon.a", "-mcpu=cortex-m4", "-mthumb",
                            "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"], capture_output=True, text=True)
    if not os.path.isabs(probe.stdout.strip()):
        return False, "newlib (librdimon.a) for arm-none-eabi not found: apt-get install libnewlib-arm-none-eabi"
    return True, ""
