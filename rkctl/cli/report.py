"""``rkctl report``: the whole study, written into docs/reproduction.md from its template."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rkctl.cli.common import model_arg, positive_int, say

from rkctl.atomic import check_writable_dir

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``report`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("report", help="run the whole study and write docs/reproduction.md from its template")
    model_arg(p)
    p.add_argument("--out", default="docs/reproduction.md", help="report file; figures go to <its folder>/figures/")
    p.add_argument("--steps", type=positive_int, default=None, help="number of samples per run (default: the scenario's)")
    p.add_argument("--quiet", action="store_true")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.model.store import load
    from rkctl.studies.report import ReportConfig, generate_report

    say_ = say(args.quiet)
    check_writable_dir(Path(args.out).parent / "figures", "--out")
    generate_report(load(args.model), args.out, cfg=ReportConfig(steps=args.steps), progress=say_)
    print(f"report written to {args.out} (figures in {Path(args.out).parent / 'figures'}/)")
    return 0
