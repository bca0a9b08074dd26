"""``rkctl run``: one closed-loop run: trajectory CSV, JSON summary, figures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rkctl.control.registry import CONTROLLERS
from rkctl.runner.config import RUN_MODES
from rkctl.atomic import check_writable_dir
from rkctl.cli.common import CliError, Progress, estimator_arg, estimator_settings, model_arg, positive_int, nonneg_int, nonneg_float, settings_arg

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``run`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("run", help="one closed-loop run: trajectory CSV, JSON summary, figures")
    model_arg(p)
    p.add_argument("--controller", required=True, choices=list(CONTROLLERS), help="controller (rkctl.control.registry)")
    p.add_argument("--case", required=True, help="a case of the plant's scenario (e.g. nominal, noise, param: the plant file declares them)")
    p.add_argument("--scenario", default=None, help="declared scenario name (default: the plant's first)")
    p.add_argument("--reference", default=None, help="CSV file with columns t, r1, r2, ... replacing the scenario's reference")
    p.add_argument("--steps", type=positive_int, default=None, help="number of samples")
    p.add_argument("--seed", type=nonneg_int, default=0, help="measurement noise seed (default 0)")
    p.add_argument("--horizon", type=positive_int, default=None, help="prediction horizon K [samples]")
    p.add_argument("--iterations", type=positive_int, default=None, help="Gauss-Newton iterations per sample")
    p.add_argument("--lam", type=float, default=None, help="move penalty lambda for every input")
    p.add_argument("--fault", default=None, help="inject a fault the plant declares (list them: rkctl faults --list)")
    p.add_argument("--fault-time", type=nonneg_float, default=None, help="fault onset [s] (default: the declared one)")
    p.add_argument("--input", default=None, help="open-loop: the input schedule to play (CSV with t, u.<input> and units, e.g. from rkctl excite)")
    p.add_argument("--true-param", action="append", default=[], metavar="NAME=VALUE",
                   help="built-in simulator: a true-plant parameter [its unit], over the case's (repeatable)")
    p.add_argument("--out", default=None, help="output folder (default: results/<plant>-<controller>-<case>[-<fault>]-<mode>-<run id>, "
                   "a new one for every run)")
    p.add_argument("--mode", choices=list(RUN_MODES), default="object",
                   help="object: the RKEKF/RKEstimator/controller objects (default); traced: the same on traced Python; fused: the "
                        "generated C step (the whole loop in C where it can); fused-python: the C step in the Python loop; same results")
    settings_arg(p)
    estimator_arg(p)
    p.add_argument("--plant-fmu", default=None, help="a co-simulation FMU (FMI 2.0 or 3.0) as the true plant instead of the built-in simulator")
    p.add_argument("--fmu-map", default=None, help="JSON mapping of model names to the FMU's variable names (docs/fmi.md)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def setting_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The settings given on the command line: ``--set KEY=VALUE``, and the shortcuts ``--horizon``, ``--iterations``, ``--lam``."""
    out: dict[str, Any] = {**estimator_settings(args), **dict(getattr(args, "settings", []) or [])}
    if getattr(args, "horizon", None) is not None:
        out["horizon"] = args.horizon
    if getattr(args, "iterations", None) is not None:
        out["iterations"] = args.iterations
    if getattr(args, "lam", None) is not None:
        out["lam"] = args.lam
    return out


def input_steps(args: argparse.Namespace, steps: int | None) -> int | None:
    """Check ``--input`` against ``--controller``; the run's length: ``steps``, else the schedule's."""
    if args.input is None:
        if args.controller == "open-loop":
            raise CliError("--controller open-loop: give the input schedule to play (--input FILE, e.g. from rkctl excite)")
        return steps
    if args.controller != "open-loop":
        raise CliError(f"--input: only --controller open-loop plays an input schedule (got {args.controller})")
    if not Path(args.input).is_file():
        raise CliError(f"--input: file {args.input!r} does not exist")
    if steps is not None:
        return steps
    from rkctl.identify.schedule import read_schedule
    from rkctl.model.store import load_manifest

    man = load_manifest(args.model)
    return len(read_schedule(args.input, man.signals("inputs"), man.Ts))


def default_out(args: argparse.Namespace) -> str:
    """A new folder for this run: ``results/<plant>-<controller>-<case>[-<fault>]-<mode>-<run id>``, the run id the
    UTC start time (``20261222-083012``, then ``-2``, ``-3`` ... if that folder already exists): two runs never share one."""
    import time

    from rkctl.model.store import load_manifest

    parts = [load_manifest(args.model).model, args.controller, args.case, *([args.fault] if args.fault else []),
             "fmu" if args.plant_fmu else args.mode, time.strftime("%Y%m%d-%H%M%S", time.gmtime())]
    base = Path("results") / "-".join(parts)
    folder, n = base, 1
    while folder.exists():
        n += 1
        folder = base.with_name(f"{base.name}-{n}")
    return str(folder)


def parse_true_params(items: list[str]) -> dict[str, float]:
    """``NAME=VALUE`` items of ``--true-param`` as a mapping [parameter units]."""
    out: dict[str, float] = {}
    for item in items:
        name, eq, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise CliError(f"--true-param: expected NAME=VALUE with a number, got {item!r}") from None
        if not eq or not name.strip():
            raise CliError(f"--true-param: expected NAME=VALUE, got {item!r}")
    return out


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.studies.results import write_summary_json, write_trajectory_csv
    from rkctl.runner import RunConfig, run_closed_loop

    if args.reference is not None and not Path(args.reference).is_file():
        raise CliError(f"--reference: file {args.reference!r} does not exist")
    steps = input_steps(args, args.steps)
    cfg = RunConfig(
        model=args.model, controller=args.controller, case=args.case, scenario=args.scenario,
        reference_file=args.reference, steps=steps, seed=args.seed, settings=setting_overrides(args),
        fault=args.fault, fault_time=args.fault_time, mode=args.mode, input_file=args.input,
    )
    true_params = parse_true_params(args.true_param)
    if true_params and args.plant_fmu is not None:
        raise CliError("--true-param: sets the built-in simulator's parameters, not an FMU's")
    out = check_writable_dir(args.out or default_out(args), "--out")
    if args.fmu_map is not None and args.plant_fmu is None:
        raise CliError("--fmu-map: a mapping file is for --plant-fmu")
    true_plant = None  # an FMU: a true plant, the case's sensors in front of it
    if args.plant_fmu is not None:
        from rkctl.fmi import FmuPlant
        from rkctl.model.store import load_manifest

        man = load_manifest(args.model)
        true_plant = FmuPlant(args.plant_fmu, man, Ts=man.Ts, mapping=args.fmu_map)
    prog = Progress(args.quiet)
    try:
        res = run_closed_loop(cfg, progress=lambda n, N: prog(f"{args.controller} {args.case}", n, N), keep_partial=True, plant=true_plant,
                              plant_params=true_params or None)
    finally:
        if true_plant is not None:
            true_plant.close()
    s = res.summary
    s["command"] = getattr(args, "command_line", "")
    if true_plant is not None:
        s["plant_notes"] = list(true_plant.notes)  # e.g. an FMU that runs from its own initial state
        for note in true_plant.notes:
            print(f"rkctl: note: {note}; the estimate starts from the first readings", file=sys.stderr)
    held = {name: n for name, n in (s.get("clipped") or {}).items() if n}
    if held:  # the simulator held a state at a declared bound: the run is not the ODE's
        print("rkctl: warning: the simulator clipped " + ", ".join(f"{name} in {n} samples" for name, n in held.items())
              + " to the declared state bounds (summary.json \"clipped\"; widen the bounds in the plant file if they are not physical)",
              file=sys.stderr)
    if res.data["t"].size:
        write_trajectory_csv(res, out / "trajectory.csv")
    write_summary_json(s, out / "summary.json")
    if not s["complete"]:
        if s.get("stopped"):
            print(f"rkctl: {s['stopped']}; {s['samples']} samples in {out}/, summary.json says \"complete\": false", file=sys.stderr)
            return 3
        print(f"rkctl: interrupted after {s['samples']} samples; {out}/summary.json says \"complete\": false", file=sys.stderr)
        return 130
    if not args.no_plots:
        from rkctl.studies.plots import plot_share, plot_tracking  # matplotlib: only for the figures

        plot_tracking(res, out / "tracking.png")
        plot_share(res, out / "share.png")
    index = (f"J = {s['J']:.4f} (track {s['J_track']:.4f}, du {s['J_du']:.4f}, theta {s['J_theta']:.4f})" if s["J"] is not None
             else f"J undefined ({s['J_undefined']})")
    print(f"{args.controller} {args.case}: {index}; step time median {s['t_ctrl_median_us']:.1f} us, max {s['t_ctrl_max_us']:.1f} us -> {out}")
    return 0
