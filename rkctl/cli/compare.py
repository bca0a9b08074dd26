"""``rkctl compare``: RK-NARMA-L2, RK-GPC, PI and NMPC on every case."""

from __future__ import annotations

import argparse
from typing import Any

from rkctl.cli.common import Progress, model_arg, positive_int, nonneg_int

from rkctl.atomic import check_writable_dir

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``compare`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("compare", help="RK-NARMA-L2, RK-GPC, PI and NMPC on every case: Tables 2-3 with baseline rows, figures")
    model_arg(p)
    p.add_argument("--out", default="results/compare", help="output folder (default: results/compare)")
    p.add_argument("--steps", type=positive_int, default=None, help="number of samples per run")
    p.add_argument("--seed", type=nonneg_int, default=0)
    p.add_argument("--quiet", action="store_true")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.studies.compare import compare

    prog = Progress(args.quiet)
    check_writable_dir(args.out, "--out")
    res = compare(args.model, args.out, steps=args.steps, seed=args.seed, progress=prog)
    for (ctrl, case), r in res.items():
        print(f"{ctrl:9s} {case:8s} J = {r.summary['J']:.4f}  median step {r.summary['t_ctrl_median_us'] / 1e3:.3f} ms")
    print(f"tables and figures in {args.out}/ (tables.md)")
    return 0
