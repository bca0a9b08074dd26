"""Instruction counts of every controller step on the emulated Cortex-M4: the measured part of the WCET argument.

    python -m bench.wcet [--model tts] [--out FILE]   the markdown table of docs/embedding.md ("Worst-case execution time")

Every sample of every shipped case (the model's scenario, both controllers), replayed as in closed
loop and again with faults injected (``embedded/test/bench_step.c``: missing, infinite and
implausible readings, all channels missing, a jump beyond the gate, unreachable and non-finite
references, a stuck channel, an offset, a dropout run), both precisions, on QEMU's mps2-an386 with
``-icount shift=0`` (``make -C embedded m4-bench``), less the measurement's own loop (the same
loop around a step that does nothing). Needs the Cortex-M4 toolchain and QEMU (``make embedded-deps``).
"""

from __future__ import annotations

import argparse
import re
import sys
from collections import Counter
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import rkctl
from embedded import harness as H
from rkctl.atomic import write_text

#: the bits of RKCTL_FLAG_* (embedded/rkctl_ctrl.h), in order
FLAGS = ("fallback", "ill-conditioned", "saturated", "rejected", "held", "theta at bound", "sensor fault")
#: what ``inject_faults`` in bench_step.c does at sample n (n % 20), and over sample ranges
_EVERY_20 = {3: "m[0] NaN", 7: "all m NaN", 11: "m[-1] inf", 13: "m[0] + 0.2 (gate)", 15: "m[-1] = -5 (range)",
             17: "r = 5 (unreachable)", 19: "r[0] NaN"}
_RANGES = ((200, 260, "m[0] stuck"), (400, 480, "m[1] + 0.05 (offset)"), (600, 612, "m[-1] NaN run (dropout)"))


def fault_at(n: int) -> str:
    """What ``inject_faults`` in bench_step.c did to sample ``n``."""
    what = [_EVERY_20.get(n % 20, "")] + [w for lo, hi, w in _RANGES if lo <= n < hi]
    return ", ".join(w for w in what if w) or "none"


def flag_names(bits: int) -> str:
    return ", ".join(name for i, name in enumerate(FLAGS) if bits >> i & 1) or "none"


def parse(stdout: str, precision: str, nm: int) -> list[dict]:
    """The ``wcet`` lines of one bench_step.elf run, in instructions, less the loop's own (``overhead``)."""
    lines = stdout.splitlines()
    per_tick = 100_000 / float(lines[0].split()[1])
    loop = next(float(ln.split()[1]) for ln in lines if ln.startswith("overhead "))
    # "<run> <ticks per step over the whole replay> <min over rounds> <samples>": the mean, a cross-check
    mean = {p[0]: (float(p[1]) - loop) * per_tick for p in (ln.split() for ln in lines[1:]) if len(p) == 4 and "/" in p[0]}
    rows = []
    for ln in lines:
        p = ln.split()
        if not p or p[0] != "wcet":
            continue
        n = int(p[5])
        vals = [float(v) for v in p[8:]]
        rows.append({"precision": precision, "run": p[1], "variant": p[2], "n": n, "flags": int(p[7]),
                     "median": (float(p[3]) - loop) * per_tick, "max": (float(p[4]) - loop) * per_tick,
                     "min": (float(p[6]) - loop) * per_tick, "m": vals[:nm], "r": vals[nm:],
                     "fault": fault_at(n) if p[2] == "faults" else "none", "mean": mean.get(p[1], float("nan")),
                     "resolution": per_tick})
    return rows


_NODE = re.compile(r'node: \{ title: "([^"]+)" label: "[^"]*?\\n[^"]*?\\n(\d+) bytes \((\w+)\)"')
_EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')


def call_graph(ci_texts: list[str]) -> tuple[dict[str, tuple[int, str]], dict[str, list[str]]]:
    """GCC's -fcallgraph-info=su files: each function's stack (bytes, qualifier) and its calls (with repeats)."""
    nodes: dict[str, tuple[int, str]] = {}
    edges: dict[str, list[str]] = {}
    for text in ci_texts:
        for name, size, qual in _NODE.findall(text):
            nodes[name] = (int(size), qual)
        for src, dst in _EDGE.findall(text):
            edges.setdefault(src, []).append(dst)
    return nodes, edges


def deepest(entry: str, nodes: dict, edges: dict, indirect: str) -> tuple[int, list[str], set[str]]:
    """The deepest stack from ``entry`` (``__indirect_call`` resolved to ``indirect``), its path, and the
    callees outside the graph (libgcc, libm: their frames are not in it). Raises on recursion."""
    externals: set[str] = set()

    def walk(name: str, on_path: tuple[str, ...]) -> tuple[int, list[str]]:
        if name in on_path:
            raise RuntimeError(f"recursion: {' -> '.join(on_path + (name,))}")
        size, qual = nodes[name]
        if qual != "static":
            raise RuntimeError(f"{name}: stack {qual} (not bounded at compile time)")
        best: tuple[int, list[str]] = (0, [])
        for callee in set(edges.get(name, [])):
            callee = indirect if callee == "__indirect_call" else callee
            if callee not in nodes:
                externals.add(callee)
                continue
            best = max(best, walk(callee, on_path + (name,)), key=lambda b: b[0])
        return size + best[0], [name, *best[1]]

    total, path = walk(entry, ())
    return total, path, externals


def static_part(build: Path, model: str) -> list[str]:
    """Per precision and step: the deepest stack path (-fstack-usage via -fcallgraph-info) and what the step calls."""
    out = ["| casadi_real | step | deepest stack path (bytes each) | stack, own code | calls in the generated step (count) |",
           "|---|---|---|---:|---|"]
    for v in ("double", "float"):
        nodes, edges = call_graph([f.read_text() for f in sorted((build / f"m4-{v}").glob("*.ci"))])
        for ctrl in ("narma_l2", "gpc"):
            entry = f"{model}_{ctrl}_step"
            if entry not in nodes:
                continue
            total, path, _ = deepest(entry, nodes, edges, f"{model}_ctrl_{ctrl}")
            fused = path[-1]  # the generated step function (CasADi's f0/f1, or its wrapper where GCC inlined it)
            calls = Counter(c for c in edges.get(fused, []) if c not in nodes)
            out.append(f"| {v} | {entry} | " + " -> ".join(f"{n.split(':')[-1]} ({nodes[n][0]})" for n in path) +
                       f" | {total} | " + (", ".join(f"{k} {c}" for k, c in sorted(calls.items())) or "none (FPU instructions)") + " |")
    return out


def measure(model: str = "tts") -> tuple[list[dict], list[str], rkctl.Kernels]:
    """The rows of every run and variant, the static part's table lines, the model's kernels."""
    kernels = rkctl.load(model)
    runs = H.python_runs(kernels)
    with tempfile.TemporaryDirectory() as tmp:
        build = Path(tmp)
        cases = H.write_cases(build / "cases.h", runs)
        H.make("m4-bench", build, cases, model=model)
        static = static_part(build, model)
        with ThreadPoolExecutor(2) as pool:
            outs = dict(zip(("double", "float"), pool.map(
                lambda v: H.run_qemu(build / f"m4-{v}" / "bench_step.elf", icount=True, timeout=7200), ("double", "float"))))
    rows = []
    for v, proc in outs.items():
        if proc.returncode != 0:
            raise RuntimeError(f"{v}: {proc.stderr[-2000:]}")
        rows.extend(parse(proc.stdout, v, kernels.nm))
    return rows, static, kernels


def _vec(xs: list[float]) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in xs) + "]"


def table(rows: list[dict], kernels: rkctl.Kernels, clock_hz: float = 168e6, cpi: float = 3.0) -> str:
    res = ", ".join(f"{v} {next(r['resolution'] for r in rows if r['precision'] == v):.1f}" for v in ("double", "float"))
    out = [f"Model `{kernels.model}`, Ts = {kernels.Ts:g} s; instructions per step (QEMU -icount), the loop's own subtracted; "
           f"resolution one SysTick tick = {res} instructions. \"mean\" is the replay's total over its samples (a cross-check).", "",
           "| casadi_real | run | inputs | mean | median | max | max / median | min | sample of the max | m, r there | fault there | flags seen |",
           "|---|---|---|---:|---:|---:|---:|---:|---:|---|---|---|"]
    for r in rows:
        mean = f"{r['mean']:,.0f}" if r["variant"] == "nominal" else ""
        out.append(f"| {r['precision']} | {r['run']} | {r['variant']} | {mean} | {r['median']:,.0f} | {r['max']:,.0f} | "
                   f"{r['max'] / r['median']:.3f} | {r['min']:,.0f} | {r['n']} | {_vec(r['m'])}, {_vec(r['r'])} | "
                   f"{r['fault']} | {flag_names(r['flags'])} |")
    out.append("")
    for v in ("double", "float"):
        for ctrl in sorted({r["run"].split("/")[0] for r in rows}):
            mine = [r for r in rows if r["precision"] == v and r["run"].startswith(ctrl + "/")]
            if not mine:
                continue
            worst = max(mine, key=lambda r: r["max"])
            meds = sorted(r["median"] for r in mine if r["variant"] == "nominal")
            med = meds[len(meds) // 2]
            t = worst["max"] * cpi / clock_hz
            out.append(f"- {v}, {ctrl}: worst {worst['max']:,.0f} instructions ({worst['run']}, {worst['variant']}, "
                       f"sample {worst['n']}, fault: {worst['fault']}), {worst['max'] / med:.3f} x the median of the "
                       f"nominal runs ({med:,.0f}); at {clock_hz / 1e6:.0f} MHz and {cpi:g} cycles per instruction "
                       f"{t * 1e3:.3f} ms = {t / kernels.Ts:.3%} of Ts.")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="tts")
    ap.add_argument("--out", default=None, help="write the table here (default: print it)")
    a = ap.parse_args(argv)
    ok, why = H.toolchain()
    if not ok:
        print(f"wcet: {why}", file=sys.stderr)
        return 2
    rows, static, kernels = measure(a.model)
    text = "\n".join(static) + "\n\n" + table(rows, kernels)
    if a.out:
        write_text(a.out, text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
