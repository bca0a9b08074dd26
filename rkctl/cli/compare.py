"""``rkctl compare``: RK-NARMA-L2, RK-GPC, PI and NMPC on every case."""

from __future__ import annotations

import argparse
from typing import Any

from rkctl.cli.common import estimator_arg, run_study, study_parser

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``compare`` command on the sub-parsers ``sub``."""
    p = study_parser(sub, "compare", "RK-NARMA-L2, RK-GPC, PI and NMPC on every case: Tables 2-3 with baseline rows, figures", "results/compare")
    estimator_arg(p)
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.studies.compare import compare

    return run_study(args, compare)
