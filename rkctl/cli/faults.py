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
    p.add_argument("--benchmark", default=None, metavar="JSON",
                   help="instead: the sensor-FDI rates over a seeded family of faults and seeds (C loop), into JSON (and .md beside it)")
    p.add_argument("--runs", type=positive_int, default=600, help="--benchmark: faulty runs, each with the FDI on and off (default 600)")
    p.add_argument("--seeds", type=positive_int, default=50, help="--benchmark: noise seeds, each run fault-free per case and controller (default 50)")
    p.add_argument("--family-seed", type=int, default=0, help="--benchmark: seed of the family drawn (default 0)")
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
    if args.benchmark is not None:
        return _benchmark(args)
    if args.workers < 0:
        raise CliError(f"--workers: expected a number of processes >= 0, got {args.workers}")
    say_ = say(args.quiet)
    check_writable_dir(Path(args.doc).parent / "faults", "--doc")
    runs = write_fault_report(args.doc, args.model, cases=args.case, steps=args.steps, extended=not args.no_extended, progress=say_,
                              workers=args.workers)
    print(f"faults: {len(runs)} runs; table in {args.doc}, figures and faults.json in {Path(args.doc).parent / 'faults'}")
    return 0


def _benchmark(args: argparse.Namespace) -> int:
    """``--benchmark JSON``: run the family, write the JSON and the table."""
    from rkctl.studies.fdi_rates import run_benchmark, write_rates

    if args.family_seed < 0:
        raise CliError(f"--family-seed: expected an integer >= 0, got {args.family_seed}")
    raw = run_benchmark(args.model, runs=args.runs, seeds=args.seeds, family_seed=args.family_seed, cases=args.case,
                        progress=say(args.quiet))
    write_rates(args.benchmark, raw)
    print(f"faults: {len(raw['faulty'])} faulty runs (FDI on and off), {len(raw['clean'])} fault-free; rates in {args.benchmark}")
    return 0
