"""What every command shares: the one-line error, the parser class, progress output, argument types."""

from __future__ import annotations

import argparse
import sys
from typing import Any

__all__ = ["CliError", "Parser", "Progress", "int_at_least", "positive_int", "nonneg_int", "nonneg_float", "model_arg", "say",
           "study_parser", "run_study", "settings_arg", "setting_assignment"]


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are :class:`CliError` (one line, exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise CliError(message)


class Progress:
    """Progress of runs on stderr: a tqdm bar per run (count, rate, time left) on a terminal; else a line at its start and end.

    Parameters
    ----------
    quiet : bool
        Print nothing.
    """

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.bars: dict[str, Any] = {}

    def __call__(self, label: str, n: int, N: int) -> None:
        """Report ``n`` of ``N`` samples of the run ``label``."""
        if self.quiet:
            return
        from rkctl.studies.progress import ProgressBar

        bar = self.bars.get(label)
        if bar is None or bar.closed:
            bar = self.bars[label] = ProgressBar(N, label, "sample")
        bar.update_to(n)


def say(quiet: bool):
    """A one-argument progress printer on stderr (silent when ``quiet``)."""
    return (lambda msg: None) if quiet else (lambda msg: print(f"  {msg}", file=sys.stderr))


def int_at_least(minimum: int):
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


positive_int = int_at_least(1)
nonneg_int = int_at_least(0)


def nonneg_float(text: str) -> float:
    """An argparse type: a finite number >= 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0 <= v < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


def setting_assignment(text: str) -> tuple[str, Any]:
    """An argparse type: ``KEY=VALUE``, KEY a setting (:data:`rkctl.settings.SETTINGS`), VALUE a Python literal
    (a number, a list ``[1e-8,2e-8]``, ``inf``, ``none``); the setting's own check runs when the run is resolved."""
    import ast
    import math

    from rkctl.settings import SETTINGS

    key, eq, raw = text.partition("=")
    key = key.strip()
    if not eq or key not in SETTINGS:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE with KEY one of {', '.join(SETTINGS)}, got {text!r}")
    word = raw.strip().lower()
    if word in ("none", "null", "off"):
        return key, None
    try:
        value = ast.literal_eval(raw.strip().replace("inf", "1e999"))
    except (ValueError, SyntaxError):
        value = raw.strip()  # a word such as expand_about=previous
    if isinstance(value, float) and math.isinf(value) and raw.strip().startswith("-"):
        value = -math.inf
    return key, value


def settings_arg(p: argparse.ArgumentParser) -> None:
    """``--set KEY=VALUE`` (repeatable): any setting (``rkctl settings`` lists them; docs/settings.md)."""
    p.add_argument("--set", dest="settings", action="append", type=setting_assignment, default=[], metavar="KEY=VALUE",
                   help="a setting for this run, e.g. --set mu=0.2 --set R=[1e-6,1e-6,1e-6] (repeatable; docs/settings.md)")


def estimator_name(text: str) -> str:
    """An estimator preset's name (:data:`rkctl.settings.table.ESTIMATORS`; read when parsing, so the parser stays light)."""
    from rkctl.settings.table import ESTIMATORS

    if text not in ESTIMATORS:
        raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {', '.join(repr(e) for e in ESTIMATORS)})")
    return text


def estimator_arg(p: argparse.ArgumentParser) -> None:
    """``--estimator {derived,paper}``: the estimator preset (rkctl.settings.presets; default: derived, the paper's for the reproduction)."""
    p.add_argument("--estimator", type=estimator_name, default=None, metavar="{derived,paper}",
                   help="estimator preset: derived (scale-free, R, P0 and delta from the declared noise and ranges; the default) or "
                        "paper (the paper's eq. 29 on raw units with the plant's values, as make demo and make report run)")


def estimator_settings(args: argparse.Namespace) -> dict[str, Any]:
    """``{"estimator": ...}`` when ``--estimator`` was given, else nothing (the settings' default)."""
    name = getattr(args, "estimator", None)
    return {} if name is None else {"estimator": name}


def model_arg(p: argparse.ArgumentParser) -> None:
    """``--model`` / ``--plant``: a generated model name or folder."""
    p.add_argument("--model", "--plant", dest="model", default="tts", help="generated model name or folder (default: tts)")


def study_parser(sub: Any, name: str, help: str, out: str) -> argparse.ArgumentParser:
    """A command that runs every case of the scenario into a folder (``reproduce``, ``compare``)."""
    p = sub.add_parser(name, help=help)
    model_arg(p)
    p.add_argument("--out", default=out, help=f"output folder (default: {out})")
    p.add_argument("--steps", type=positive_int, default=None, help="number of samples per run")
    p.add_argument("--seed", type=nonneg_int, default=0, help="measurement noise seed (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def run_study(args: argparse.Namespace, study: Any) -> int:
    """Check ``--out``, run ``study(model, out, steps=, seed=, progress=)`` and print J and the median step per run."""
    from rkctl.atomic import check_writable_dir

    check_writable_dir(args.out, "--out")
    extra = {"settings": estimator_settings(args)} if estimator_settings(args) else {}
    res = study(args.model, args.out, steps=args.steps, seed=args.seed, progress=Progress(args.quiet), **extra)
    for (ctrl, case), r in res.items():
        t = r.summary["t_ctrl_median_us"]
        print(f"{ctrl:9s} {case:8s} J = {r.summary['J']:.4f}  median step " + (f"{t / 1e3:.3f} ms" if t >= 1e3 else f"{t:.1f} us"))
    print(f"tables and figures in {args.out}/ (tables.md)")
    return 0
