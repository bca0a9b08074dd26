"""``rkctl excite``: an input schedule for an identification experiment (PRBS, multisine, steps, D-optimal)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rkctl.cli.common import CliError, nonneg_int

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``excite`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("excite", help="an input schedule for an identification experiment (docs/identify.md)")
    p.add_argument("--plant", "--model", dest="plant", required=True, help="generated model, plant file or shipped plant")
    p.add_argument("--kind", required=True, choices=["prbs", "multisine", "steps", "optimal"], help="prbs, multisine, steps, or optimal (D-optimal for --estimate)")
    p.add_argument("--duration", type=float, required=True, help="length of the experiment [s]")
    p.add_argument("--u0", default=None, metavar="V1,V2,...", help="operating point, one value per input [input units] (default: the scenario's u_init)")
    p.add_argument("--amplitude", default=None, metavar="A1,A2,...",
                   help="largest excursion from u0 per input [input units] (default: half the room to the nearer bound)")
    p.add_argument("--band", default=None, metavar="F_LO:F_HI", help="frequencies to excite [Hz] (default: from the plant's time constants)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of the random parts (default 0)")
    p.add_argument("--estimate", default=None, metavar="NAME[,NAME...]", help="optimal: the parameters to learn about")
    p.add_argument("--noise", default=None, metavar="SIGMA|NAME=SIGMA,...", help="optimal: measurement noise std (default: the declared R)")
    p.add_argument("--case", default=None, help="optimal: take the declared R of this case")
    p.add_argument("--out", required=True, metavar="u.csv", help="the schedule (CSV with t, u.<input>, and its .units.json)")
    return p


def _values(text: str | None, n: int, what: str, names: list[str]) -> list[float] | None:
    if text is None:
        return None
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise CliError(f"{what}: expected {n} numbers separated by commas ({', '.join(names)}), got {text!r}") from None
    if len(vals) == 1 and n > 1:
        vals = vals * n
    if len(vals) != n:
        raise CliError(f"{what}: expected {n} values ({', '.join(names)}), got {len(vals)}")
    return vals


def _band(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    lo, sep, hi = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return float(lo), float(hi)
    except ValueError:
        raise CliError(f"--band: expected F_LO:F_HI in Hz, got {text!r}") from None


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.atomic import check_writable_dir
    from rkctl.cli.identify import noise_sigma
    from rkctl.identify import excite
    from rkctl.identify.schedule import make_design, operating_point, write_schedule
    from rkctl.identify.source import resolve_plant

    out = Path(args.out)
    if out.suffix != ".csv":
        raise CliError(f"--out: the schedule is a .csv file, got {args.out!r}")
    check_writable_dir(out.parent if str(out.parent) else Path("."), "--out")
    if (args.kind == "optimal") != (args.estimate is not None):
        raise CliError("--estimate: names the parameters of --kind optimal, and only of it")
    src = resolve_plant(args.plant)
    plant = src.plant
    names = [s.name for s in plant.inputs]
    d = make_design(plant, src.manifest, duration=args.duration, u0=_values(args.u0, plant.nu, "--u0", names),
                    amplitude=_values(args.amplitude, plant.nu, "--amplitude", names), band=_band(args.band), seed=args.seed)
    if args.kind == "optimal":
        from rkctl.identify.identify import declared_sigma
        from rkctl.identify.optimal import optimal

        estimate = [n.strip() for n in args.estimate.split(",") if n.strip()]
        for n in estimate:
            plant.parameter(n)
        sigma = noise_sigma(args.noise, plant)
        sigma = declared_sigma(plant, src.manifest, args.case) if sigma is None else sigma
        x0, _ = operating_point(plant, src.manifest)
        schedule = optimal(plant, estimate, d, x0, sigma)
    else:
        schedule = {"prbs": excite.prbs, "multisine": excite.multisine, "steps": excite.steps}[args.kind](d)
    write_schedule(schedule, out, plant.name)
    amp = ", ".join(f"{n} {c:.4g} ± {a:.4g} {u}" for n, c, a, u in zip(names, d.u0, d.amplitude, d.units))
    print(f"excite: {args.kind}, {d.N} samples ({d.duration:g} s), {amp}, band {d.band[0]:.3g}..{d.band[1]:.3g} Hz -> {out}")
    if args.kind == "optimal":
        info = schedule.info
        for n in info["estimate"]:
            print(f"  {n}: expected 95 % interval width {info['predicted_width'][n]:.4g} (PRBS of the same bounds: {info['prbs_width'][n]:.4g})")
        print(f"  largest correlation {info['predicted_corr_max']:.3f} (PRBS {info['prbs_corr_max']:.3f}); IPOPT: {info['solver']}")
    return 0
