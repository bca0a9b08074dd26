"""``rkctl faults``: list the plant's declared faults, or run the fault benchmark into a document."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rkctl.cli.common import CliError, model_arg, positive_int, say

from rkctl.atomic import check_writable_dir

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``faults`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("faults", help="list the plant's declared faults, or run the fault benchmark into a document")
    model_arg(p)
    p.add_argument("--list", action="store_true", help="list the declared faults and exit")
    p.add_argument("--doc", default="docs/faults.md", help="document whose marked table block is rewritten; figures go to <its folder>/faults/")
    p.add_argument("--case", action="append", default=None, help="case to run, repeatable (default: every case of the scenario)")
    p.add_argument("--steps", type=positive_int, default=None, help="number of samples per run")
    p.add_argument("--no-extended", action="store_true", help="skip the reruns with the faulted parameter added to theta")
    p.add_argument("--workers", type=int, default=0, help="run on a Dask LocalCluster of N processes (0: in this process; same numbers)")
    p.add_argument("--quiet", action="store_true")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.studies.fault_report import write_fault_report
    from rkctl.sim.faults import declared_faults
    from rkctl.model.store import load_manifest

    if args.list:
        faults = declared_faults(load_manifest(args.model))
        for f in faults.values():
            print(f"{f.name:12s} {f.kind:15s} {f.target:8s} t = {f.time:g} s  {f.description}")
        if not faults:
            print(f"model {args.model!r} declares no faults", file=sys.stderr)
        return 0
    if args.workers < 0:
        raise CliError(f"--workers: expected a number of processes >= 0, got {args.workers}")
    say_ = say(args.quiet)
    check_writable_dir(Path(args.doc).parent / "faults", "--doc")
    runs = write_fault_report(args.doc, args.model, cases=args.case, steps=args.steps, extended=not args.no_extended, progress=say_,
                              workers=args.workers)
    print(f"faults: {len(runs)} runs; table in {args.doc}, figures and faults.json in {Path(args.doc).parent / 'faults'}")
    return 0
