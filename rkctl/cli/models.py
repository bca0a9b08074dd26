"""``rkctl models``: list the generated models."""

from __future__ import annotations

import argparse
import sys
from typing import Any


__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``models`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("models", help="list the generated models")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.model.store import available_models, model_search_path

    for name in available_models():
        print(name)
    if not available_models():
        print("no generated models in " + ", ".join(str(p) for p in model_search_path()), file=sys.stderr)
    return 0
