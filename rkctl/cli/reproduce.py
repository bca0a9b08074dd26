"""``rkctl reproduce``: the paper's three cases for both controllers: Tables 2-3, Figures 4-14."""

from __future__ import annotations

import argparse
from typing import Any

from rkctl.cli.common import nonneg_int, run_study, study_parser

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``reproduce`` command on the sub-parsers ``sub``."""
    p = study_parser(sub, "reproduce", "all cases for both controllers: Tables 2-3, Figures 4-14", "results")
    p.add_argument("--family-seeds", type=nonneg_int, default=50,
                   help="also run every case and controller over noise seeds 0..N-1 (Table 2 as a distribution; 0: not; default 50)")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from functools import partial

    from rkctl.studies.reproduce import reproduce

    return run_study(args, partial(reproduce, family_seeds=args.family_seeds))
