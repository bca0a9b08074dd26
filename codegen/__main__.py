"""``python -m rkctl.codegen [PLANT ...]``: generate C kernels (what ``make codegen`` runs)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .emit import DEFAULT_KMAX, DEFAULT_NSUB, generate
from .loader import load_plant, shipped_plants
from rkctl.plant import PlantError


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rkctl.codegen", description=__doc__)
    ap.add_argument("plants", nargs="*", help="shipped plant names or plant .py files (default: all shipped)")
    ap.add_argument("--out", default="generated", help="output root folder (default: generated)")
    ap.add_argument("--kmax", type=int, default=None, help=f"largest prediction horizon K [samples] (default: the plant's kmax, else {DEFAULT_KMAX})")
    ap.add_argument("--theta", nargs="+", default=None, help="uncertain parameter names (default: the plant's)")
    ap.add_argument("--eps", type=float, default=None, help="smoothing width of the controller model [state units]")
    ap.add_argument("--n-sub", type=int, default=DEFAULT_NSUB, help="RK4 sub-steps per sample of the plant simulator")
    args = ap.parse_args(argv)
    try:
        for spec in args.plants or shipped_plants():
            out = generate(load_plant(spec), Path(args.out), theta=args.theta, eps=args.eps, kmax=args.kmax, n_sub=args.n_sub)
            print(f"codegen: wrote {out}")
    except (PlantError, ValueError) as exc:
        print(f"codegen: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
