"""``rkctl linearize``: the model linearised at an operating point (python-control), printed or written as JSON."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from rkctl.cli.common import CliError, model_arg

__all__ = ["add_parser", "main", "number_list"]


def number_list(text: str) -> tuple[float, ...]:
    """An argparse type: finite numbers ``0.29,0.14``."""
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers 'A,B,...', got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return vals


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``linearize`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("linearize", help="linear models at an operating point (continuous and dt = Ts), poles, DC gain; JSON with --out")
    model_arg(p)
    p.add_argument("--x", type=number_list, default=None, help="states of the operating point, comma-separated [state units] (needs --u)")
    p.add_argument("--u", type=number_list, default=None, help="inputs [input units]; alone: their steady state (default: the nominal inputs)")
    p.add_argument("--y", type=number_list, default=None, help="outputs to trim for [output units] (instead of --x/--u)")
    p.add_argument("--theta", type=number_list, default=None, help="uncertain parameters [parameter units] (default: nominal)")
    p.add_argument("--out", default=None, help="write the matrices, names, units and poles as JSON to this file")
    return p


def as_dict(lin: Any) -> dict[str, Any]:
    """The JSON form of a :class:`rkctl.analysis.Linearization`: operating point, matrices, names, units, poles."""
    import control as ct

    def system(sys: Any) -> dict[str, Any]:
        poles = ct.poles(sys)
        return {"A": sys.A.tolist(), "B": sys.B.tolist(), "C": sys.C.tolist(), "D": sys.D.tolist(), "dt": sys.dt or 0.0,
                "poles": [[float(p.real), float(p.imag)] for p in poles]}

    c = lin.continuous
    pt = lin.point
    return {"states": c.state_labels, "inputs": c.input_labels, "outputs": c.output_labels, "units": lin.units,
            "operating_point": {"x": pt.x.tolist(), "u": pt.u.tolist(), "y": pt.y.tolist(), "theta": pt.theta.tolist(),
                                "residual": pt.residual},
            "continuous": system(c), "discrete": system(lin.discrete)}


def _matrix(name: str, m: Any, rows: list[str], cols: list[str]) -> list[str]:
    import numpy as np

    out = [f"{name} =" + "".join(f"{c:>13s}" for c in cols)]
    out += [f"  {r:>4s}" + "".join(f"{v:13.5g}" for v in row) for r, row in zip(rows, np.atleast_2d(m))]
    return out


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.analysis.linearize import linearize
    from rkctl.atomic import write_text

    if args.out is not None and Path(args.out).is_dir():
        raise CliError(f"--out: {args.out!r} is a folder; give a file name")
    try:
        lin = linearize(args.model, args.x, args.u, args.theta, y=args.y)
    except ValueError as exc:  # name the command-line option, not the Python argument
        msg = str(exc)
        for arg in ("x", "u", "y", "theta"):
            if msg.startswith(f"{arg}:"):
                msg = f"--{msg}"
        raise CliError(msg) from None
    doc = as_dict(lin)
    c, units = lin.continuous, lin.units
    pt = lin.point
    point = ", ".join(f"{n} = {v:.6g} {units[n]}" for n, v in [*zip(c.state_labels, pt.x), *zip(c.input_labels, pt.u)])
    print(f"operating point: {point} (max |dx/dt| = {pt.residual:.3g})")
    lines = []
    for label, sys in (("continuous", c), (f"discrete, dt = {lin.discrete.dt:g} s", lin.discrete)):
        lines.append(f"{label}:")
        lines += _matrix("A", sys.A, c.state_labels, c.state_labels) + _matrix("B", sys.B, c.state_labels, c.input_labels)
        poles = doc["continuous" if sys is c else "discrete"]["poles"]
        lines.append("  poles: " + ", ".join(f"{re:.5g}" + (f"{im:+.5g}j" if im else "") for re, im in poles))
    lines += _matrix("C", c.C, c.output_labels, c.state_labels) + _matrix("D", c.D, c.output_labels, c.input_labels)
    print("\n".join(lines))
    if args.out is not None:
        write_text(args.out, json.dumps(doc, indent=1) + "\n")
        print(f"-> {args.out}")
    return 0
