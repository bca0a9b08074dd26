"""`python -m bench --out BENCHMARKS.md`: run every benchmark section in one process."""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys

import casadi


#: Benchmark sections, in order: each is a module bench/<name>.py with run() -> Markdown.
SECTIONS = ["kernels", "controller", "embedded", "rig", "batch", "sweep", "identify", "overhead"]


def _cpu() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench")
    ap.add_argument("--out", default="BENCHMARKS.md")
    ap.add_argument("--only", nargs="*", default=None, help="section names to run")
    args = ap.parse_args(argv)
    import importlib

    sections = []
    for name in SECTIONS:
        try:
            module = importlib.import_module(f"bench.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"bench.{name}":
                raise
            continue
        sections.append((name, module.run))
    head = [
        "# Benchmarks",
        "",
        "Written by `make bench`; every number below comes from one run on the machine described here.",
        "Medians over repeated rounds; ratios are between numbers of the same run.",
        "",
        f"- date: {datetime.date.today().isoformat()}",
        f"- CPU: {_cpu()} ({os.cpu_count()} logical cores)",
        f"- Python {platform.python_version()}, CasADi {casadi.__version__}, {platform.system()} {platform.machine()}",
        "",
    ]
    body = []
    for name, fn in sections:
        if args.only and name not in args.only:
            continue
        print(f"bench: {name} ...", file=sys.stderr)
        body.append(fn())
    with open(args.out, "w") as fh:
        fh.write("\n".join(head + body))
    print(f"bench: wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
