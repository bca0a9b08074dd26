"""``rkctl plot RUN_DIR``: the figures of a run, study or sweep folder, drawn again from its files; ``--show`` opens them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rkctl.atomic import check_writable_dir
from rkctl.cli.common import CliError

__all__ = ["add_parser", "main", "show"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``plot`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("plot", help="draw the figures of a run, study or sweep folder again from its files, with index.md")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a folder written by rkctl run, reproduce, compare or sweep")
    p.add_argument("--out", default=None, help="where the figures and index.md go (default: RUN_DIR)")
    p.add_argument("--show", action="store_true", help="also show the figures in a window (needs a display)")
    return p


def show(paths: list[Path]) -> bool:
    """Show ``paths`` (PNG files) in windows; False when matplotlib has no interactive back end (no display).

    Parameters
    ----------
    paths : list of Path
        The figures.
    """
    import matplotlib
    import matplotlib.pyplot as plt

    if matplotlib.get_backend().lower() in ("agg", "pdf", "ps", "svg", "cairo", "template"):
        return False
    for path in paths:
        img = plt.imread(path)
        fig = plt.figure(figsize=(img.shape[1] / 100, img.shape[0] / 100))
        fig.figimage(img)
        fig.canvas.manager.set_window_title(path.name)
    plt.show()
    return True


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.studies.replot import replot

    folder = Path(args.run_dir)
    if not folder.is_dir():
        raise CliError(f"RUN_DIR: {args.run_dir!r} is not a folder")
    out = check_writable_dir(args.out, "--out") if args.out is not None else check_writable_dir(folder, "RUN_DIR")
    written = replot(folder, out)
    print(f"plot: {len(written)} figures -> {out}/ (index.md lists them with captions)")
    if args.show and not show(written):
        print("rkctl: --show: no display (matplotlib back end is non-interactive); the figures are in the folder", file=sys.stderr)
    return 0
