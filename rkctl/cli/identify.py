"""``rkctl identify``: fit plant parameters to logged experiments; write identified.json, a report and figures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rkctl.cli.common import CliError

__all__ = ["add_parser", "main", "parse_assignments", "noise_sigma"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``identify`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("identify", help="fit plant parameters (and initial states) to logged experiments (docs/identify.md)")
    p.add_argument("--plant", "--model", dest="plant", required=True, help="plant file, shipped plant or generated model")
    p.add_argument("--data", action="append", required=True, metavar="LOG.csv", help="an experiment (repeatable): a trajectory CSV with units")
    p.add_argument("--estimate", required=True, metavar="NAME[,NAME...]", help="parameters to estimate")
    p.add_argument("--validate", action="append", default=[], metavar="VAL.csv", help="validation data (repeatable)")
    p.add_argument("--columns", default=None, metavar="MAP.json", help="column map and units for CSVs that are not rkctl's")
    p.add_argument("--noise", default=None, metavar="SIGMA|NAME=SIGMA,...",
                   help="measurement noise std per channel [its unit] (default: the plant's declared R)")
    p.add_argument("--case", default=None, help="take the declared R of this case (e.g. noise)")
    p.add_argument("--start", default=None, metavar="NAME=VALUE,...", help="start values [parameter units] (default: the model's)")
    p.add_argument("--eps", type=float, default=None, help="smoothing width of the fit's model [state units] (default: the plant's)")
    p.add_argument("--intervals", choices=["profile", "gauss-newton"], default="profile",
                   help="95 %% intervals: profile likelihood (default) or Gauss-Newton only")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no table on stdout")
    return p


def parse_assignments(text: str | None, what: str) -> dict[str, float]:
    """``NAME=VALUE,NAME=VALUE`` as a mapping of numbers."""
    out: dict[str, float] = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        name, eq, value = item.partition("=")
        try:
            if not eq or not name.strip():
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise CliError(f"{what}: expected NAME=VALUE[,NAME=VALUE...], got {item!r}") from None
    return out


def noise_sigma(text: str | None, plant: Any) -> list[float] | None:
    """``--noise``: one σ for every channel, or ``NAME=SIGMA`` per channel [measurement units]; None when not given."""
    if text is None:
        return None
    names = [s.name for s in plant.measurements]
    if "=" not in text:
        try:
            v = float(text)
        except ValueError:
            raise CliError(f"--noise: expected a number or NAME=SIGMA,..., got {text!r}") from None
        vals = {n: v for n in names}
    else:
        vals = parse_assignments(text, "--noise")
    bad = [n for n in vals if n not in names]
    if bad or set(vals) != set(names):
        raise CliError(f"--noise: give a sigma for each of {', '.join(names)} (or one number for all); got {', '.join(vals)}")
    if any(not v > 0 for v in vals.values()):
        raise CliError("--noise: every sigma must be > 0 [measurement units]")
    return [vals[n] for n in names]


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.atomic import check_writable_dir
    from rkctl.identify.data import read_column_map
    from rkctl.identify.identify import identify
    from rkctl.identify.results import identified_document, report_markdown, write_identified
    from rkctl.identify.source import resolve_plant
    from rkctl.atomic import write_text

    out = check_writable_dir(args.out, "--out")
    for what, files in (("--data", args.data), ("--validate", args.validate)):
        for f in files:
            if not Path(f).is_file():
                raise CliError(f"{what}: file {f!r} does not exist")
    estimate = [n.strip() for n in args.estimate.split(",") if n.strip()]
    source = resolve_plant(args.plant)
    for n in estimate:
        source.plant.parameter(n)
    cmap = read_column_map(args.columns) if args.columns else None
    r = identify(source, args.data, estimate, validate_on=args.validate, column_map=cmap, sigma=noise_sigma(args.noise, source.plant),
                 case=args.case, start=parse_assignments(args.start, "--start"), eps=args.eps, intervals=args.intervals)
    doc = identified_document(r, list(args.data), list(args.validate))
    figures: list[str] = []
    if not args.no_plots:
        from rkctl.identify.plots import write_figures

        figures = write_figures(r, out)
    write_identified(doc, out / "identified.json")
    write_text(out / "report.md", report_markdown(r, doc, figures))
    if not args.quiet:
        _print(r, out)
    return 0


def _print(r: Any, out: Path) -> None:
    print(f"{'parameter':10s} {'estimate':>12s} {'se':>10s}  95 % interval ({r.interval_method})")
    for row in r.table():
        iv = f"[{row['interval'][0]:.5g}, {row['interval'][1]:.5g}]" if row["identifiable"] else "NOT IDENTIFIABLE"
        print(f"{row['name']:10s} {row['value']:12.5g} {row['se']:10.3g}  {iv} {row['unit']}")
    for d in r.identifiability.directions:
        if d["structural"]:
            comb = " ".join(f"{w:+.2f}*{n}" for n, w in d["combination"])
            print(f"not identifiable: {comb} (singular value {d['singular_value']:.2e}, rank {r.identifiability.rank} of "
                  f"{r.identifiability.n})", file=sys.stderr)
    for a, b, c in r.correlated(0.9):
        print(f"note: {a} and {b} correlate at {c:+.3f}", file=sys.stderr)
    fits = "; ".join(f"{v.experiment.name}: " + ", ".join(f"{x:.1f}" for x in v.fit_percent) for v in (r.validation or r.estimation))
    print(f"fit % ({'validation' if r.validation else 'estimation'} data) {fits}; s^2 = {r.gn.s2:.3g}; "
          f"{r.fit.iterations} iterations, {r.fit.seconds * 1e3:.0f} ms -> {out}/identified.json")
