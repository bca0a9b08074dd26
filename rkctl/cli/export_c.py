"""``rkctl export-c``: the C controller of a model, a Makefile, an example and a README, in one folder."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rkctl.atomic import check_writable_dir

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``export-c`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("export-c", help="the C controller of a model, a Makefile, an example and a README, in one folder")
    p.add_argument("--plant", "--model", dest="model", required=True, help="generated model name or folder")
    p.add_argument("--out", default=None, help="output folder (default: <model>_ctrl)")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.deploy.export_c import export_c

    out_dir = check_writable_dir(args.out or f"{Path(args.model).name}_ctrl", "--out")
    out = export_c(args.model, out_dir)
    print(f"export-c: wrote {out} (make -C {out}; the API, units and memory in {out / 'README.md'})")
    return 0
