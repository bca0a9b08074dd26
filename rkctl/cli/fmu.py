"""``rkctl fmu``: the true plant and a controller of a model as co-simulation FMUs (FMI 2.0 or 3.0)."""

from __future__ import annotations

import argparse
from typing import Any

from rkctl.atomic import check_writable_dir
from rkctl.control.registry import FUSED

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``fmu`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("fmu", help="export the true plant and a controller as co-simulation FMUs, FMI 2.0 or 3.0 (docs/fmi.md)")
    p.add_argument("--plant", "--model", dest="model", required=True, help="generated model name or folder")
    p.add_argument("--out", required=True, help="output folder for <model>_plant.fmu and <model>_<controller>.fmu")
    p.add_argument("--controller", choices=list(FUSED), default="narma-l2", help="the controller FMU (default narma-l2)")
    p.add_argument("--fmi", type=int, choices=[2, 3], default=2, help="FMI version: 2 (default) or 3")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.fmi import export_fmus

    out = check_writable_dir(args.out, "--out")
    paths = export_fmus(args.model, out, controller=args.controller, fmi_version=args.fmi)
    for path in paths:
        print(f"fmu: wrote {path} (FMI {args.fmi}.0, {path.stat().st_size / 1e3:.0f} kB)")
    return 0
