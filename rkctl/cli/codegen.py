"""``rkctl codegen``: generate the C kernels of a plant file (or a shipped plant)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rkctl.cli.common import positive_int

from rkctl.atomic import check_writable_dir

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``codegen`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("codegen", help="generate C kernels for a plant file (or a shipped plant)")
    p.add_argument("plant", help="plant .py file or shipped plant name")
    p.add_argument("--out", default=None, help="output root (default: the generated/ folder)")
    p.add_argument("--kmax", type=positive_int, default=None, help="largest prediction horizon [samples] (default: the plant file's kmax, else 5)")
    p.add_argument("--theta", nargs="+", default=None, help="uncertain parameter names (default: the plant's)")
    p.add_argument("--eps", type=float, default=None, help="smoothing width of the controller model [state units]")
    p.add_argument("--parameters", default=None, metavar="FILE.json",
                   help="parameter values in place of the plant file's (rkctl identify's identified.json, or {name: value})")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.codegen import generate, load_plant

    from rkctl.model.store import default_codegen_root

    root = check_writable_dir(Path(args.out) if args.out else default_codegen_root(), "--out")
    values, where = None, None
    if args.parameters is not None:
        import hashlib

        from rkctl.identify.results import read_parameters

        values = read_parameters(args.parameters)
        where = {"file": Path(args.parameters).name, "sha256": hashlib.sha256(Path(args.parameters).read_bytes()).hexdigest()}
    plant = load_plant(args.plant)
    out = generate(plant, root, theta=args.theta, eps=args.eps, kmax=args.kmax, parameters=values, parameters_source=where)
    print(f"codegen: wrote {out}")
    stem = Path(args.plant).stem
    if Path(args.plant).suffix == ".py" and stem != plant.name:  # the folder is named after Plant(name=...), not after the file
        print(f"codegen: note: the folder is named after the plant's name {plant.name!r} (Plant(name=...)), not the file {Path(args.plant).name!r}: "
              f"run it with --plant {out}")
    else:
        print(f"codegen: run it with --plant {out}")
    return 0
