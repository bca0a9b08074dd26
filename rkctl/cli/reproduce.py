"""``rkctl reproduce``: the paper's three cases for both controllers: Tables 2-3, Figures 4-14."""

from __future__ import annotations

import argparse
from typing import Any

from rkctl.cli.common import run_study, study_parser

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``reproduce`` command on the sub-parsers ``sub``."""
    return study_parser(sub, "reproduce", "all cases for both controllers: Tables 2-3, Figures 4-14", "results")


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.studies.reproduce import reproduce

    return run_study(args, reproduce)
