"""``rkctl fmu``: the true plant and a controller of a model as FMI 2.0 co-simulation FMUs."""

from __future__ import annotations

import argparse
from typing import Any

from rkctl.atomic import check_writable_dir
from rkctl.cli.common import CliError
from rkctl.control.registry import FUSED

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``fmu`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("fmu", help="export the true plant and a controller as FMI 2.0 co-simulation FMUs (docs/fmi.md)")
    p.add_argument("--plant", "--model", dest="model", required=True, help="generated model name or folder")
    p.add_argument("--out", required=True, help="output folder for <model>_plant.fmu and <model>_<controller>.fmu")
    p.add_argument("--controller", choices=list(FUSED), default="narma-l2", help="the controller FMU (default narma-l2)")
    p.add_argument("--fmi", type=int, choices=[2, 3], default=2, help="FMI version (2; 3 is not built yet)")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.fmi import export_fmus

    if args.fmi != 2:
        raise CliError("--fmi: only FMI 2.0 FMUs are built (FMI 3.0 is not implemented)")
    out = check_writable_dir(args.out, "--out")
    paths = export_fmus(args.model, out, controller=args.controller)
    for path in paths:
        print(f"fmu: wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")
    return 0
