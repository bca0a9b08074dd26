"""``rkctl sweep``: a grid / Monte-Carlo study on Dask distributed: results table and figures.

Axes are comma lists (``0.5,1,2``), integer ranges ``A:B`` (A..B-1, for seeds)
or ``A:B:N`` (N values from A to B, for fractions); see docs/sweep.md.
"""

from __future__ import annotations

import argparse
import json
from typing import Any, Callable

from rkctl.atomic import check_writable_dir, write_text
from rkctl.cli.common import CliError, estimator_arg, estimator_settings, model_arg, nonneg_int, positive_int

__all__ = ["add_parser", "main", "add_cluster_args", "check_cluster", "int_list", "float_list", "param_axis", "name_list", "optional_ints"]


def _items(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",")]
    if not text.strip() or any(not t for t in items):
        raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {text!r}")
    return items


def int_list(minimum: int) -> Callable[[str], tuple[int, ...]]:
    """An argparse type: integers ``1,2,5`` or a range ``A:B`` (A..B-1), each >= ``minimum``."""

    def parse(text: str) -> tuple[int, ...]:
        try:
            if ":" in text:
                a, b = (int(v) for v in text.split(":"))
                vals = tuple(range(a, b))
            else:
                vals = tuple(int(v) for v in _items(text))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected integers 'A,B,...' or a range 'A:B', got {text!r}") from None
        if not vals or min(vals) < minimum:
            raise argparse.ArgumentTypeError(f"expected a non-empty list of integers >= {minimum}, got {text!r}")
        return vals

    return parse


def float_list(text: str) -> tuple[float, ...]:
    """An argparse type: positive numbers ``0.5,1,2`` or ``A:B:N`` (N evenly spaced values from A to B)."""
    try:
        if ":" in text:
            a, b, n = text.split(":")
            if int(n) < 1:
                raise ValueError
            import numpy as np

            vals = tuple(float(v) for v in np.linspace(float(a), float(b), int(n)))
        else:
            vals = tuple(float(v) for v in _items(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers 'A,B,...' or 'A:B:N', got {text!r}") from None
    if not all(0 < v < float("inf") for v in vals):
        raise argparse.ArgumentTypeError(f"expected finite numbers > 0, got {text!r}")
    return vals


def param_axis(text: str) -> tuple[str, tuple[float, ...]]:
    """An argparse type: ``NAME=FRACTIONS`` (fractions of the parameter's nominal value, as :func:`float_list`)."""
    name, eq, spec = text.partition("=")
    if not eq or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=FRACTIONS (e.g. az13=0.8:1.2:5), got {text!r}")
    return name.strip(), float_list(spec)


def name_list(text: str) -> tuple[str, ...]:
    """An argparse type: names ``a,b,c``."""
    return tuple(_items(text))


def optional_ints(values: tuple[int, ...] | None) -> tuple[int | None, ...]:
    """An axis of the command line or (None,): the plant's value."""
    return tuple(values) if values else (None,)


def add_cluster_args(p: argparse.ArgumentParser) -> None:
    """``--workers``, ``--scheduler``, ``--chunk-size``, ``--dashboard``, ``--quiet``."""
    p.add_argument("--workers", type=nonneg_int, default=None,
                   help="Dask LocalCluster of N single-threaded worker processes on 127.0.0.1; 0: in this process, no Dask (default: "
                        "the first chunk here, then one worker per core only if the rest is estimated to finish sooner, docs/sweep.md)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler, tcp://HOST:PORT (instead of --workers)")
    p.add_argument("--chunk-size", type=positive_int, default=4, help="runs per task and per cached chunk (default 4)")
    p.add_argument("--dashboard", default=None, metavar="ADDRESS",
                   help="serve the local cluster's Dask dashboard there, e.g. :8787 (default: none)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def check_cluster(args: argparse.Namespace) -> int | None:
    """The number of local workers to start (0: in-process, None: chosen after the first chunk); one line if Dask is needed and missing."""
    from rkctl.studies.sweep import INSTALL_HINT

    if args.scheduler is not None and args.workers:
        raise CliError("--scheduler: connects to an existing cluster; leave out --workers")
    workers = None if args.workers is None and args.scheduler is None else (args.workers or 0)
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")):
        raise CliError(f"--scheduler: expected an address like tcp://HOST:PORT, got {args.scheduler!r}")
    if workers or args.scheduler is not None:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise CliError(INSTALL_HINT) from None
    return workers


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``sweep`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("sweep", help="grid / Monte-Carlo study on Dask distributed: results table and figures")
    model_arg(p)
    p.add_argument("--out", default="results/sweep", help="output folder; finished chunks are cached in OUT/chunks (default: results/sweep)")
    p.add_argument("--controller", type=name_list, default=("narma-l2",), help="controllers, comma-separated (default narma-l2)")
    p.add_argument("--case", type=name_list, default=None, help="cases of the scenario, comma-separated (default: its first)")
    p.add_argument("--scenario", default=None, help="declared scenario (default: the plant's first)")
    p.add_argument("--fault", type=name_list, default=("none",), help="declared faults, comma-separated; none: no fault (default none)")
    p.add_argument("--seeds", type=int_list(0), default=(0,), help="measurement noise seeds, e.g. 0:20 or 0,3,7 (default 0)")
    p.add_argument("--lam-scale", type=float_list, default=(1.0,), help="multiples of the plant's lambda, e.g. 0.5,1,2 or 0.1:10:5")
    p.add_argument("--horizon", type=int_list(1), default=None, help="prediction horizons K [samples] (default: the plant's)")
    p.add_argument("--iterations", type=int_list(1), default=None, help="Gauss-Newton iterations (default: the plant's)")
    p.add_argument("--param", type=param_axis, action="append", default=[],
                   help="true-plant parameter as fractions of nominal, e.g. az13=0.8:1.2:5 (repeatable: a grid over all)")
    p.add_argument("--theta0", type=float_list, default=(1.0,), help="multiples of the initial parameter estimate theta0 (default 1)")
    p.add_argument("--steps", type=positive_int, default=None, help="samples per run (default: the scenario's)")
    p.add_argument("--mode", choices=["fused", "object"], default="fused",
                   help="fused (default): the generated C step where it was generated for the run's K and iterations, else object")
    estimator_arg(p)
    p.add_argument("--fresh", action="store_true", help="ignore cached chunks (they are overwritten)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    add_cluster_args(p)
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    import numpy as np

    from rkctl.studies.sweep import SweepSpec, grid_points

    out = check_writable_dir(args.out, "--out")
    workers = check_cluster(args)
    params = dict(args.param)
    if len(params) != len(args.param):
        raise CliError("--param: a parameter was given twice")
    spec = SweepSpec(
        model=args.model, controllers=args.controller, cases=args.case or (_first_case(args.model, args.scenario),),
        faults=tuple(None if f == "none" else f for f in args.fault), seeds=args.seeds, lam_scales=args.lam_scale,
        horizons=optional_ints(args.horizon), iterations=optional_ints(args.iterations), params=params, theta0_scales=args.theta0,
        steps=args.steps, mode=args.mode, scenario=args.scenario, settings=estimator_settings(args),
    )
    points = grid_points(spec)
    res = execute(points, out, args, workers)
    print(f"sweep: {len(points)} runs in {res.chunks} chunks ({res.executed} run, {res.chunks - res.executed} cached), "
          f"{res.wall_s:.1f} s, {res.engine} -> {out}/results.csv")
    from rkctl.studies.sweep_summary import failure_lines

    for line in failure_lines(res.rows):  # what failed comes first: a median hides the bad runs
        print(f"  {line}")
    for ctrl in spec.controllers:
        js = [r["J"] for r in res.rows if r["controller"] == ctrl and r["J"] is not None]
        if js:
            print(f"  {ctrl:9s} median J = {np.median(js):.4f} (min {min(js):.4f}, max {max(js):.4f}); "
                  f"stable {sum(r['stable'] for r in res.rows if r['controller'] == ctrl)}/{sum(r['controller'] == ctrl for r in res.rows)}")
    return 0


def execute(points: list, out: Any, args: argparse.Namespace, workers: int | None) -> Any:
    """Run ``points`` with the cluster options of ``args``, cached in ``out/chunks``; write the table, figures, ``sweep.json``."""
    from rkctl.studies.sweep import run_sweep
    from rkctl.studies.sweep_table import write_table

    cache = out / "chunks"
    if getattr(args, "fresh", False) and cache.is_dir():
        for f in cache.glob("*.json"):
            f.unlink()
    res = run_sweep(points, cache=cache, workers=workers, scheduler=args.scheduler, chunk_size=args.chunk_size, progress=not args.quiet,
                    dashboard=getattr(args, "dashboard", None))
    written = write_table(res.rows, out)
    if not getattr(args, "no_plots", False):
        from rkctl.studies.sweep_plots import write_plots

        written += write_plots(res.rows, out)
    from rkctl.studies.sweep_summary import failure_lines

    info = {"runs": len(points), "failures": failure_lines(res.rows), "chunks": res.chunks,
            "executed_chunks": res.executed, "wall_s": res.wall_s, "workers": workers, "engine": res.engine, "scheduler": args.scheduler,
            "files": [p.name for p in written]}
    write_text(out / "sweep.json", json.dumps(info, indent=1) + "\n")
    return res


def _first_case(model: str, scenario: str | None) -> str:
    from rkctl.model.store import load_manifest
    from rkctl.sim.scenario import scenario_from_manifest

    return next(iter(scenario_from_manifest(load_manifest(model), scenario).cases))
