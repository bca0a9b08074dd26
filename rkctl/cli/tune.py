"""``rkctl tune``: explore K, λ scale, iterations and output scales on the plant's scenario (a sweep); suggest a tuning."""

from __future__ import annotations

import argparse
from typing import Any

from rkctl.atomic import check_writable_dir
from rkctl.cli.common import model_arg, positive_int
from rkctl.cli.sweep import add_cluster_args, check_cluster, execute, float_list, int_list

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``tune`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("tune", help="explore K, lambda, iterations and output scales; write the stable, settling region and a suggested tuning")
    model_arg(p)
    p.add_argument("--out", default=None, help="output folder (default: results/tune-<model>)")
    p.add_argument("--controller", default="narma-l2", help="controller to tune (default narma-l2)")
    p.add_argument("--case", default=None, help="case of the scenario (default: its first)")
    p.add_argument("--horizon", type=int_list(1), default=None, help="horizons K [samples] (default 1,2,3,5 up to the kernels' kmax)")
    p.add_argument("--lam-scale", type=float_list, default=(0.25, 0.5, 1.0, 2.0, 4.0), help="multiples of the plant's lambda (default 0.25,0.5,1,2,4)")
    p.add_argument("--iterations", type=int_list(1), default=(1, 2), help="Gauss-Newton iterations (default 1,2)")
    p.add_argument("--no-output-scales", action="store_true", help="keep the plant's output scales y_scale (default: also try each doubled)")
    p.add_argument("--seeds", type=int_list(0), default=(0,), help="measurement noise seeds; a candidate must be good for all (default 0)")
    p.add_argument("--steps", type=positive_int, default=None, help="samples per run (default: the scenario's)")
    p.add_argument("--mode", choices=["fused", "object"], default="fused", help="preferred mode (fused where generated for K, iterations)")
    add_cluster_args(p)
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.control.registry import spec
    from rkctl.model.store import load_manifest
    from rkctl.studies.sweep import grid_points
    from rkctl.studies.tune import edge_notes, region, suggestion, tune_spec, write_tune_outputs

    spec(args.controller)
    man = load_manifest(args.model)
    out = check_writable_dir(args.out or f"results/tune-{man.model}", "--out")
    workers = check_cluster(args)
    ts = tune_spec(man, model=args.model, controller=args.controller, case=args.case, horizons=args.horizon, lam_scales=args.lam_scale,
                   iterations=args.iterations, output_scales=not args.no_output_scales, seeds=args.seeds, steps=args.steps, mode=args.mode)
    points = grid_points(ts)
    args.no_plots = False
    res = execute(points, out, args, workers)
    cands = region(res.rows)
    command = f"rkctl tune --plant {args.model} --controller {args.controller} --case {ts.cases[0]}"
    write_tune_outputs(out, man, cands, command)
    best = suggestion(cands)
    good = [c for c in cands if c.good]
    print(f"tune: {len(cands)} candidates ({len(points)} runs, {res.wall_s:.1f} s, {res.engine}); {len(good)} stable and settled within the bands")
    if good:
        print(f"  region: K in {sorted({c.K for c in good})}, iterations in {sorted({c.iterations for c in good})}, "
              f"lambda scale {min(c.lam_scale for c in good):g} .. {max(c.lam_scale for c in good):g}")
    if best is None:
        print(f"  no candidate is stable and settles within the bands: no suggestion; see {out}/region.md")
        return 1
    print(f"  suggested: K = {best.K}, iterations = {best.iterations}, lambda x {best.lam_scale:g}"
          + (f", y_scale = {best.y_scale}" if best.y_scale is not None else "") + f" (median J {best.median_J:.4f}) -> {out}/suggested_tuning.py")
    for note in edge_notes(best, cands, man.kmax):
        print(f"  note: {note}")
    return 0
