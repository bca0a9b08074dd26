"""The whole controller step: C loop, fused step from Python, object mode; callgrind; Cortex-M4 size and float run.

All timings replay the measurements of the TTS-A closed loops (the controller
sees exactly what it saw in closed loop, so its work per step is the real one),
in this process, one after the other:

- (a) C: ``embedded/test/bench_step.c``, the library step in a C loop (-O3, as rkctl.model.build);
- (b) fused: :meth:`rkctl.control.fused.FusedController.make_step` from Python;
- (c) object: RKEKF.predict + update, RKEstimator.update, controller.make_step.

Instruction counts come from valgrind's callgrind on (a); flash/RAM from
``make -C embedded size``; the float-vs-double comparison from the closed loop
on QEMU's mps2-an386 (skipped, with a note, without the toolchain).
"""

from __future__ import annotations

import re
import shutil
import statistics
import subprocess
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

import rkctl
from embedded import harness as H
from rkctl.control.registry import PAPER_CONTROLLERS
from rkctl.control.fused import FusedController
from rkctl.metrics import performance_index
from rkctl.loop import ClosedLoop

from .timing import fmt_ns

ROUNDS = 15
STEP_FN = {"narma-l2": "narma_l2_step", "gpc": "gpc_step"}


def _inputs(run: H.CRun) -> tuple[list[list[float]], list[list[float]]]:
    """The measurements and reference previews the controller saw in the Python closed loop."""
    res = run.result
    K = res.settings["horizon"]
    M = res.data["m"].tolist()
    R = [res.scenario.preview(n, K) for n in range(res.scenario.steps)]
    return M, R


def _fused_ns(kernels: rkctl.Kernels, run: H.CRun) -> float:
    res, sc = run.result, run.result.scenario
    f = FusedController(kernels, run.controller, settings=res.settings, x0=sc.x0, u_init=sc.u_init)
    M, R = _inputs(run)
    step = f.make_step
    times = []
    for _ in range(ROUNDS):
        f.reset()
        t0 = time.perf_counter_ns()
        for m, r in zip(M, R):
            step(m, r)
        times.append((time.perf_counter_ns() - t0) / len(M))
    assert np.array_equal(np.array(f.u_prev), res.data["u"][-1])  # the replay is the closed loop
    return statistics.median(times)


def _object_ns(kernels: rkctl.Kernels, run: H.CRun) -> float:
    sc, st = run.result.scenario, run.result.settings
    M, R = _inputs(run)
    times = []
    for _ in range(ROUNDS):
        loop = ClosedLoop(kernels, run.controller, st, x0=sc.x0, u_init=sc.u_init)
        step = loop.step
        t0 = time.perf_counter_ns()
        for m, r in zip(M, R):
            step(m, r)
        times.append((time.perf_counter_ns() - t0) / len(M))
    return statistics.median(times)


def _callgrind_ir(build: Path, cases: Path, fn: str, steps: int) -> float | None:
    """Instructions per step inside ``fn`` (callgrind --toggle-collect), or None without valgrind."""
    if shutil.which("valgrind") is None:
        return None
    out = build / f"callgrind.{fn}.out"
    subprocess.run(["valgrind", "--tool=callgrind", f"--toggle-collect={fn}", f"--callgrind-out-file={out}",
                    str(build / "host" / "bench_step"), "1"], capture_output=True, text=True, check=True)
    total = next(int(line.split()[1]) for line in out.read_text().splitlines() if line.startswith(("summary:", "totals:")))
    return total / steps


def _qemu_float(kernels: rkctl.Kernels, build: Path, cases: Path, runs: list[H.CRun], model: str) -> list[str]:
    ok, why = H.toolchain()
    if not ok:
        return [f"Float vs double on the emulated Cortex-M4: not measured ({why})."]
    H.make("m4-double", build, cases, model=model)
    H.make("m4-float", build, cases, model=model)
    t0 = time.perf_counter()
    with ThreadPoolExecutor(2) as pool:
        procs = list(pool.map(lambda v: H.run_qemu(build / f"m4-{v}" / "closed_loop.elf", timeout=1800), ("double", "float")))
    wall = time.perf_counter() - t0
    double, single = (H.parse_output(p.stdout) for p in procs)
    umax = np.asarray(kernels.u_hi)
    lines = [
        f"Closed loop on QEMU `{H.QEMU_MACHINE}` (Cortex-M4, semihosting), true plant in double on the target; "
        f"both variants emulated in parallel in {wall:.0f} s.",
        "Deviation of the float build from the double build (which equals the host and the Python runtime bit for bit):",
        "",
        "| run | double = Python | max abs(du)/umax | max abs(dx_hat) [m] | max abs(dtheta) | J double | J float | dJ/J |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in runs:
        d, f, ref = H.columns(kernels, double[r.name]), H.columns(kernels, single[r.name]), r.result.data
        same = all(np.array_equal(d[k], ref[k]) for k in ("u", "x_hat", "theta_hat"))
        Jd = r.result.summary["J"]
        Jf = performance_index(ref["r"], f["y"], f["u"], kernels.u_hi, ref["theta_true"], f["theta_hat"])["J"]
        lines.append(
            f"| {r.name} | {'bit-equal' if same else 'DIFFERS'} | {np.max(np.abs(f['u'] - d['u']) / umax):.1e} | "
            f"{np.max(np.abs(f['x_hat'] - d['x_hat'])):.1e} | {np.max(np.abs(f['theta_hat'] - d['theta_hat'])):.1e} | "
            f"{Jd:.4f} | {Jf:.4f} | {(Jf - Jd) / Jd:+.2e} |"
        )
    return lines


def _m4_instructions(build: Path, runs: list[H.CRun], model: str) -> list[str]:
    """Instructions per step on the emulated Cortex-M4 (QEMU -icount; SysTick calibrated on 100,000 nop)."""
    ok, why = H.toolchain()
    if not ok:
        return [f"Cortex-M4 instruction counts: not measured ({why})."]
    only = [r for r in runs if r.case == "nominal"]
    cases = H.write_cases(build / "m4bench" / "cases.h", only)
    H.make("m4-bench", build / "m4bench", cases, model=model)
    lines = ["| casadi_real | " + " | ".join(f"{r.controller} [instructions/step]" for r in only) + " |",
             "|---|" + "---:|" * len(only)]
    names = {r.name for r in only}  # bench_step.elf also prints its per-sample ("wcet") lines: bench/wcet.py
    for v in ("double", "float"):
        out = H.run_qemu(build / "m4bench" / f"m4-{v}" / "bench_step.elf", icount=True, timeout=1800).stdout.splitlines()
        per_tick = 100_000 / float(out[0].split()[1])
        ticks = {ln.split()[0]: float(ln.split()[1]) for ln in out[1:] if ln.split() and ln.split()[0] in names}
        lines.append(f"| {v} | " + " | ".join(f"{ticks[r.name] * per_tick:,.0f}" for r in only) + " |")
    return lines


def _size_lines(build: Path, model: str) -> list[str]:
    ok, why = H.toolchain()
    if not ok:
        return [f"Cortex-M4 flash/RAM: not measured ({why})."]
    out = H.make("size", build, model=model).stdout
    lines = ["| casadi_real | library (rkctl_ctrl.o) | NARMA-L2 step | GPC step | both objects (text) | controller struct (RAM) | stack of a NARMA-L2 step |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for v in ("double", "float"):
        block = out.split(f"casadi_real = {v}")[1].split("==")[0]
        lib = int(re.search(r"^\s*(\d+)\s+\d+\s+\d+\s+\d+\s+\w+\s+\S*rkctl_ctrl\.o", block, re.M).group(1))
        total = int(re.search(r"^\s*(\d+)\s+\d+\s+\d+\s+\d+\s+\w+\s+\(TOTALS\)", block, re.M).group(1))
        stack = {m.group(1): int(m.group(2)) for m in re.finditer(r"^\s+(\w+)\s+(\d+)$", block.split("stack (bytes")[1], re.M)}
        ram = int(re.search(r"static\) (\d+) bytes", block).group(1))
        gen = H.EMBEDDED.parent / "generated" / model  # as H.make builds it
        steps = H.step_listing(block, gen / f"{model}_ctrl.c", [f"{model}_ctrl_narma_l2", f"{model}_ctrl_gpc"])
        (n_flash, n_stack), (g_flash, _) = steps[f"{model}_ctrl_narma_l2"], steps[f"{model}_ctrl_gpc"]
        st = n_stack + stack["step"] + stack[f"{model}_narma_l2_step"]
        lines.append(f"| {v} | {lib:,} B | {n_flash:,} B | {g_flash:,} B | {total:,} B | {ram} B | {st} B |")
    return lines


def run(model: str = "tts") -> str:
    kernels = rkctl.load(model)
    runs = H.python_runs(kernels)
    with tempfile.TemporaryDirectory() as tmp:
        build = Path(tmp)
        cases = H.write_cases(build / "cases.h", runs)
        H.make("bench", build, cases, model=model)
        out = subprocess.run([str(build / "host" / "bench_step"), str(ROUNDS)], capture_output=True, text=True, check=True).stdout
        c_ns = {line.split()[0]: float(line.split()[1]) for line in out.splitlines()}
        rows = []
        for r in runs:
            rows.append((r, c_ns[r.name], _fused_ns(kernels, r), _object_ns(kernels, r), r.result.summary["t_ctrl_median_us"]))
        one = {}
        for ctl in PAPER_CONTROLLERS:
            only = [r for r in runs if r.name == f"{ctl}/nominal"]
            sub = build / f"cg-{ctl}"
            cg_cases = H.write_cases(sub / "cases.h", only)
            H.make("bench", sub, cg_cases, model=model)
            build_fn = f"{model}_{STEP_FN[ctl]}"
            one[ctl] = _callgrind_ir(sub, cg_cases, build_fn, 2 * len(only[0].ref))  # record pass + one replay
        sizes = _size_lines(build, model)
        qemu = _qemu_float(kernels, build, cases, runs, model)
        m4_insn = _m4_instructions(build, runs, model)
    lines = [
        "## Embedded controller step",
        "",
        "One whole sample step (EKF predict + update, estimator, NARMA-L2/GPC, Gauss-Newton correction, clipping,",
        f"fallback), replaying each TTS-A closed loop (1200 samples), median of {ROUNDS} rounds, all in this run.",
        "(a) C: `embedded/` library step in a C loop; (b) fused: `FusedController.make_step` from Python (`mode=\"fused\"`);",
        "(c) object: RKEKF + RKEstimator + controller objects (`mode=\"object\"`); (r) the object step as the runner timed it in closed loop.",
        "",
        "| run | (a) C [ns] | (b) fused [ns] | (c) object [ns] | (r) runner [us] | c/b | c/a | b/a |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r, a, b, c, rr in rows:
        lines.append(f"| {r.name} | {fmt_ns(a)} | {fmt_ns(b)} | {fmt_ns(c)} | {rr:.1f} | {c / b:.1f} | {c / a:.1f} | {b / a:.2f} |")
    worst_a = max(a for _, a, _, _, _ in rows)
    worst_b = max(b for _, _, b, _, _ in rows)
    lines += [
        "",
        f"Targets: C step <= 1 us: worst **{worst_a / 1000:.2f} us** ({'met' if worst_a <= 1000 else 'NOT met'}); "
        f"fused step from Python <= 2 us: worst **{worst_b / 1000:.2f} us** ({'met' if worst_b <= 2000 else 'NOT met'}).",
        "",
        "Instructions per step (valgrind callgrind, `--toggle-collect=<step>`, host build -O3, x86-64): "
        + ", ".join(f"{ctl} **{v:,.0f}**" if v is not None else f"{ctl}: valgrind not installed" for ctl, v in one.items()) + ".",
        "",
        "Cortex-M4 (`-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -O2`, arm-none-eabi-size; flash = text,",
        "there is no initialised or zeroed static data in the library; the controller struct is the application's static variable;",
        "stack: generated step + library step + wrapper, from -fstack-usage). Double is software floating point on this FPU.",
        "",
        *sizes,
        "",
        "Instructions per step executed on the emulated Cortex-M4 (QEMU `-icount shift=0`: one virtual ns per instruction,",
        "read with SysTick and calibrated on 100,000 `nop`; TTS-A nominal replay). Instructions, not cycles: QEMU models no",
        "timing, and on silicon VDIV/VSQRT take 14 cycles and flash adds wait states; double is software floating point here",
        "(newlib's bit-by-bit sqrt dominates), so use casadi_real = float on an M4F.",
        "",
        *m4_insn,
        "",
        *qemu,
        "",
    ]
    return "\n".join(lines)
