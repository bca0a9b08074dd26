"""Command line: ``rkctl run``, ``rkctl reproduce``, ``rkctl codegen``, ``rkctl models``.

Also runnable as ``python -m rkctl``. Bad arguments get one line on stderr and
exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

__all__ = ["main"]


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, status 2
        raise CliError(message)


class _Progress:
    """Progress on stderr: a rewritten line on a terminal, a line per quarter otherwise."""

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.tty = sys.stderr.isatty()

    def __call__(self, label: str, n: int, N: int) -> None:
        if self.quiet:
            return
        if self.tty:
            end = "\n" if n >= N else ""
            sys.stderr.write(f"\r  {label}: {n}/{N} samples{end}")
            sys.stderr.flush()
        elif n >= N:
            sys.stderr.write(f"  {label}: {N} samples done\n")


def _int_at_least(minimum: int):
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {v}")
        return v

    return parse


_positive_int = _int_at_least(1)
_nonneg_int = _int_at_least(0)


def _nonneg_float(text: str) -> float:
    """An argparse type: a finite number >= 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0 <= v < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


def _parser() -> _Parser:
    ap = _Parser(prog="rkctl", description="Runge-Kutta model-based adaptive control: runs, reproduction, code generation.")
    sub = ap.add_subparsers(dest="command", parser_class=_Parser)

    def model_arg(p: argparse.ArgumentParser) -> None:
        p.add_argument("--model", "--plant", dest="model", default="tts", help="generated model name or folder (default: tts)")

    run = sub.add_parser("run", help="one closed-loop run: trajectory CSV, JSON summary, figures")
    model_arg(run)
    run.add_argument("--controller", required=True, choices=["narma-l2", "gpc", "pi", "nmpc"])
    run.add_argument("--case", required=True, help="a case of the plant's scenario (e.g. nominal, noise, param: the plant file declares them)")
    run.add_argument("--scenario", default=None, help="declared scenario name (default: the plant's first)")
    run.add_argument("--reference", default=None, help="CSV file with columns t, r1, r2, ... replacing the scenario's reference")
    run.add_argument("--steps", type=_positive_int, default=None, help="number of samples")
    run.add_argument("--seed", type=_nonneg_int, default=0, help="measurement noise seed (default 0)")
    run.add_argument("--horizon", type=_positive_int, default=None, help="prediction horizon K [samples]")
    run.add_argument("--iterations", type=_positive_int, default=None, help="Gauss-Newton iterations per sample")
    run.add_argument("--lam", type=float, default=None, help="move penalty lambda for every input")
    run.add_argument("--fault", default=None, help="inject a fault the plant declares (list them: rkctl faults --list)")
    run.add_argument("--fault-time", type=_nonneg_float, default=None, help="fault onset [s] (default: the declared one)")
    run.add_argument("--out", default=None, help="output folder (default: results/run-<controller>-<case>)")
    run.add_argument("--mode", choices=["object", "fused"], default="object",
                     help="object: RKEKF/RKEstimator/controller objects (default); fused: the generated C step, same results")
    run.add_argument("--no-plots", action="store_true", help="skip the figures")
    run.add_argument("--quiet", action="store_true", help="no progress output")

    rep = sub.add_parser("reproduce", help="all cases for both controllers: Tables 2-3, Figures 4-14")
    model_arg(rep)
    rep.add_argument("--out", default="results", help="output folder (default: results)")
    rep.add_argument("--steps", type=_positive_int, default=None, help="number of samples per run")
    rep.add_argument("--seed", type=_nonneg_int, default=0)
    rep.add_argument("--quiet", action="store_true")

    cmp_ = sub.add_parser("compare", help="RK-NARMA-L2, RK-GPC, PI and NMPC on every case: Tables 2-3 with baseline rows, figures")
    model_arg(cmp_)
    cmp_.add_argument("--out", default="results/compare", help="output folder (default: results/compare)")
    cmp_.add_argument("--steps", type=_positive_int, default=None, help="number of samples per run")
    cmp_.add_argument("--seed", type=_nonneg_int, default=0)
    cmp_.add_argument("--quiet", action="store_true")

    rpt = sub.add_parser("report", help="run the whole study and write docs/reproduction.md from its template")
    model_arg(rpt)
    rpt.add_argument("--out", default="docs/reproduction.md", help="report file; figures go to <its folder>/figures/")
    rpt.add_argument("--steps", type=_positive_int, default=None, help="number of samples per run (default: the scenario's)")
    rpt.add_argument("--quiet", action="store_true")

    cg = sub.add_parser("codegen", help="generate C kernels for a plant file (or a shipped plant)")
    cg.add_argument("plant", help="plant .py file or shipped plant name")
    cg.add_argument("--out", default=None, help="output root (default: the generated/ folder)")
    cg.add_argument("--kmax", type=_positive_int, default=None, help="largest prediction horizon [samples] (default 5)")
    cg.add_argument("--theta", nargs="+", default=None, help="uncertain parameter names (default: the plant's)")
    cg.add_argument("--eps", type=float, default=None, help="smoothing width of the controller model [state units]")

    flt = sub.add_parser("faults", help="list the plant's declared faults, or run the fault benchmark into a document")
    model_arg(flt)
    flt.add_argument("--list", action="store_true", help="list the declared faults and exit")
    flt.add_argument("--doc", default="docs/faults.md", help="document whose marked table block is rewritten; figures go to <its folder>/faults/")
    flt.add_argument("--case", action="append", default=None, help="case to run, repeatable (default: every case of the scenario)")
    flt.add_argument("--steps", type=_positive_int, default=None, help="number of samples per run")
    flt.add_argument("--no-extended", action="store_true", help="skip the reruns with the faulted parameter added to theta")
    flt.add_argument("--quiet", action="store_true")

    sub.add_parser("models", help="list the generated models")
    return ap


def _tuning(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if getattr(args, "horizon", None) is not None:
        out["horizon"] = args.horizon
    if getattr(args, "iterations", None) is not None:
        out["iterations"] = args.iterations
    if getattr(args, "lam", None) is not None:
        out["lam"] = args.lam
    return out


def _cmd_run(args: argparse.Namespace) -> int:
    from rkctl.studies.plots import plot_share, plot_tracking
    from rkctl.studies.results import write_summary_json, write_trajectory_csv
    from rkctl.runner import RunConfig, run_closed_loop

    if args.reference is not None and not Path(args.reference).is_file():
        raise CliError(f"--reference: file {args.reference!r} does not exist")
    cfg = RunConfig(
        model=args.model, controller=args.controller, case=args.case, scenario=args.scenario,
        reference_file=args.reference, steps=args.steps, seed=args.seed, tuning=_tuning(args),
        fault=args.fault, fault_time=args.fault_time, mode=args.mode,
    )
    prog = _Progress(args.quiet)
    res = run_closed_loop(cfg, progress=lambda n, N: prog(f"{args.controller} {args.case}", n, N))
    out = Path(args.out or f"results/run-{args.controller}-{args.case}" + (f"-{args.fault}" if args.fault else ""))
    write_trajectory_csv(res, out / "trajectory.csv")
    write_summary_json(res.summary, out / "summary.json")
    if not args.no_plots:
        plot_tracking(res, out / "tracking.png")
        plot_share(res, out / "share.png")
    s = res.summary
    print(
        f"{args.controller} {args.case}: J = {s['J']:.4f} (track {s['J_track']:.4f}, du {s['J_du']:.4f}, theta {s['J_theta']:.4f}); "
        f"step time median {s['t_ctrl_median_us']:.1f} us, max {s['t_ctrl_max_us']:.1f} us -> {out}"
    )
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from rkctl.studies.reproduce import reproduce

    prog = _Progress(args.quiet)
    res = reproduce(args.model, args.out, steps=args.steps, seed=args.seed, progress=prog)
    for (ctrl, case), r in res.items():
        print(f"{ctrl:9s} {case:8s} J = {r.summary['J']:.4f}  median step {r.summary['t_ctrl_median_us']:.1f} us")
    print(f"tables and figures in {args.out}/ (tables.md)")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from rkctl.studies.compare import compare

    prog = _Progress(args.quiet)
    res = compare(args.model, args.out, steps=args.steps, seed=args.seed, progress=prog)
    for (ctrl, case), r in res.items():
        print(f"{ctrl:9s} {case:8s} J = {r.summary['J']:.4f}  median step {r.summary['t_ctrl_median_us'] / 1e3:.3f} ms")
    print(f"tables and figures in {args.out}/ (tables.md)")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from rkctl.model.store import load
    from rkctl.studies.report import ReportConfig, generate_report

    say = (lambda s: None) if args.quiet else (lambda s: print(f"  {s}", file=sys.stderr))
    generate_report(load(args.model), args.out, cfg=ReportConfig(steps=args.steps), progress=say)
    print(f"report written to {args.out} (figures in {Path(args.out).parent / 'figures'}/)")
    return 0


def _cmd_codegen(args: argparse.Namespace) -> int:
    from rkctl.codegen import DEFAULT_KMAX, generate, load_plant

    from rkctl.model.store import generated_root

    plant = load_plant(args.plant)
    out = generate(plant, Path(args.out) if args.out else generated_root(), theta=args.theta, eps=args.eps, kmax=args.kmax or DEFAULT_KMAX)
    print(f"codegen: wrote {out}")
    return 0


def _cmd_models(args: argparse.Namespace) -> int:
    from rkctl.model.store import available_models, generated_root

    for name in available_models():
        print(name)
    if not available_models():
        print(f"no generated models under {generated_root()}", file=sys.stderr)
    return 0


def _cmd_faults(args: argparse.Namespace) -> int:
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
    say = (lambda msg: None) if args.quiet else (lambda msg: print(f"  {msg}", file=sys.stderr))
    runs = write_fault_report(args.doc, args.model, cases=args.case, steps=args.steps, extended=not args.no_extended, progress=say)
    print(f"faults: {len(runs)} runs; table in {args.doc}, figures and faults.json in {Path(args.doc).parent / 'faults'}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rkctl`` console script; returns the exit status."""
    from rkctl.plant import PlantError

    from rkctl.model.build import BuildError, CompilerNotFoundError

    try:
        args = _parser().parse_args(argv)
        if args.command is None:
            raise CliError("a command is required: run, reproduce, codegen or models (see rkctl --help)")
        if args.command in ("compare", "report"):  # issue 5: baselines and the reproduction report
            return {"compare": _cmd_compare, "report": _cmd_report}[args.command](args)
        return {"run": _cmd_run, "reproduce": _cmd_reproduce, "codegen": _cmd_codegen, "models": _cmd_models, "faults": _cmd_faults}[args.command](args)
    except (CliError, ValueError, PlantError, CompilerNotFoundError, BuildError, RuntimeError, FileNotFoundError) as exc:
        msg = " ".join(str(exc).split())
        print(f"rkctl: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rkctl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
