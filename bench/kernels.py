"""Kernel call cost: (a) C loop, (b) rkctl runtime path, (b0) bare trigger, (c) SX Function."""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np

import rkctl
from rkctl.codegen import load_plant
from rkctl.codegen.kernel_specs import controller_kernels, model_symbols
from rkctl.model.build import find_compiler

from .timing import fmt_ns, ns_per_call

C_FLAGS = ["-std=c99", "-O3", "-fno-math-errno"]


def _c_bench_source(kernels: rkctl.Kernels, keys: list[str], header: str) -> str:
    """A C program that times each kernel in a loop (inputs perturbed so nothing folds)."""
    lines = [
        "#define _POSIX_C_SOURCE 199309L",
        "#include <stdio.h>", "#include <stdlib.h>", "#include <time.h>",
        f'#include "{header}"',
        "static double now_ns(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec * 1e9 + t.tv_nsec; }",
        "static int cmp(const void *a, const void *b) { double d = *(const double*)a - *(const double*)b; return (d > 0) - (d < 0); }",
        "int main(void) {",
        "  volatile double sink = 0; int r; long i; const long N = 200000; double t[15];",
    ]
    x0 = [0.29, 0.14, 0.1429][: kernels.nx] + [0.1] * max(0, kernels.nx - 3)
    for key in keys:
        info = kernels.manifest.kernels[key]
        sym = info["symbol"]
        ins, outs = info["inputs"], info["outputs"]
        lines.append("  {")
        for j, p in enumerate(ins):
            n = p["shape"][0] * p["shape"][1]
            init = {"x": x0, "u": [0.5 * (lo + hi) for lo, hi in zip(kernels.u_lo, kernels.u_hi)], "theta": [v.value for v in kernels.theta_info]}.get(p["name"], [0.1] * n)
            lines.append(f"    casadi_real in{j}[{n}] = {{{', '.join(repr(float(v)) for v in init)}}};")
        for j, p in enumerate(outs):
            lines.append(f"    casadi_real out{j}[{p['shape'][0] * p['shape'][1]}];")
        lines += [
            f"    const casadi_real *arg[{sym}_SZ_ARG]; casadi_real *res[{sym}_SZ_RES];",
            f"    casadi_int iw[{sym}_SZ_IW + 1]; casadi_real w[{sym}_SZ_W + 1];",
            *[f"    arg[{j}] = in{j};" for j in range(len(ins))],
            *[f"    res[{j}] = out{j};" for j in range(len(outs))],
            "    for (r = 0; r < 15; ++r) {",
            "      double t0 = now_ns();",
            "      for (i = 0; i < N; ++i) {",
            "        in0[0] += (i & 1) ? 1e-9 : -1e-9;",
            f"        {sym}(arg, res, iw, w, 0);",
            "        sink += out0[0];",
            "      }",
            "      t[r] = (now_ns() - t0) / N;",
            "    }",
            "    qsort(t, 15, sizeof t[0], cmp);",
            f'    printf("{key} %.2f\\n", t[7]);',
            "  }",
        ]
    lines += ["  return sink == 12345.0;", "}"]
    return "\n".join(lines) + "\n"


def c_loop_ns(kernels: rkctl.Kernels, keys: list[str]) -> dict[str, float]:
    src_dir = kernels.manifest.directory
    c_file = kernels.manifest.sources["kernels"]["c"]
    with tempfile.TemporaryDirectory() as tmp:
        prog = Path(tmp, "bench.c")
        prog.write_text(_c_bench_source(kernels, keys, kernels.manifest.sources["kernels"]["h"]))
        exe = Path(tmp, "bench")
        subprocess.run([find_compiler(), *C_FLAGS, f"-I{src_dir}", str(prog), str(src_dir / c_file), "-lm", "-o", str(exe)], check=True)
        out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    return {line.split()[0]: float(line.split()[1]) for line in out.splitlines()}


def run(model: str = "tts") -> str:
    kernels = rkctl.load(model)
    keys = ["step", "step_jac", "ekf_predict", "predict_1", "predict_5"]
    a = c_loop_ns(kernels, keys)
    plant = load_plant(model)
    sx = {k.key: k.function for k in controller_kernels(model_symbols(plant, list(kernels.theta_names), kernels.eps), kernels.kmax)}
    x = np.array([0.29, 0.14, 0.1429])
    u = np.array([0.752e-4, 0.167e-4])
    th = np.array([0.52])
    rows = []
    for key in keys:
        kc = kernels.call(key)
        vals = [*x.tolist(), *u.tolist(), *th.tolist()]
        fast = kc.fast
        b = ns_per_call(lambda: fast(*vals))
        b0 = ns_per_call(kc.trigger)
        fn = sx[key]
        c = ns_per_call(lambda: fn(x, u, th), number=2000, repeat=7)
        rows.append((key, a[key], b0, b, c))
    out = [
        "## Kernel calls",
        "",
        f"Model `{model}`; ns per call, median of 15 rounds (C: 200k calls per round; Python: 20k).",
        "(a) C loop, the floor; (b0) bare trigger of the preallocated `Function.buffer()`;",
        "(b) the rkctl runtime path: inputs packed with one `struct.pack_into`, outputs read with one `tolist()`;",
        "(c) the naive path: calling the CasADi SX Function with numpy arrays.",
        "",
        "| kernel | (a) C | (b0) trigger | (b) rkctl | (c) SX | b0/a | b/a | c/b |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for key, av, b0, b, c in rows:
        out.append(f"| `{key}` | {fmt_ns(av)} | {fmt_ns(b0)} | {fmt_ns(b)} | {fmt_ns(c)} | {b0 / av:.2f} | {b / av:.2f} | {c / b:.0f} |")
    # the public array API (validated, numpy in, fresh numpy arrays out) beside the raw call, same run
    api = []
    for key, label, call in (
        ("step", "kernels.step(x, u, theta)", lambda: kernels.step(x, u, th)),
        ("step_jac", "kernels.step_jacobians(x, u, theta)", lambda: kernels.step_jacobians(x, u, th)),
        ("ekf_predict", "kernels.ekf_predict(x, u, theta)", lambda: kernels.ekf_predict(x, u, th)),
        ("predict_1", "kernels.predict(x, u, theta, K=1)", lambda: kernels.predict(x, u, th, 1)),
    ):
        fast, vals = kernels.call(key).fast, [*x.tolist(), *u.tolist(), *th.tolist()]
        raw = ns_per_call(lambda: fast(*vals))
        api.append((label, raw, ns_per_call(call)))
    sj = next(r for r in rows if r[0] == "step_jac")
    sja = api[1]
    out += [
        "",
        "Public array API (numpy float64 inputs validated: shapes, finiteness; fresh arrays returned) beside the raw",
        "`call.fast` of the same kernel, ns per call, this run:",
        "",
        "| call | raw `call.fast` | public API | API/raw |",
        "|---|---:|---:|---:|",
        *[f"| `{label}` | {fmt_ns(r)} | {fmt_ns(a)} | {a / r:.2f} |" for label, r, a in api],
        "",
        f"Target for `step_jacobians`: <= 2 us and <= 2.5 x the raw call: **{sja[2] / 1000:.2f} us, {sja[2] / sja[1]:.2f} x** "
        f"({'met' if sja[2] <= 2000 and sja[2] <= 2.5 * sja[1] else 'NOT met'}).",
        "",
        f"Targets for `step_jac`: (b0) <= 1.5 x (a): **{sj[2] / sj[1]:.2f} x** "
        f"({'met' if sj[2] <= 1.5 * sj[1] else 'NOT met'}); (b) <= 1 us: **{sj[3] / 1000:.2f} us** "
        f"({'met' if sj[3] <= 1000 else 'NOT met'}).",
        "",
    ]
    return "\n".join(out)
