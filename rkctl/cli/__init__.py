"""Command line: ``rkctl COMMAND ...``, one module per command (``rkctl/cli/<command>.py``).

Also runnable as ``python -m rkctl``. Bad arguments get one line on stderr and
exit status 2, never a traceback.
"""

from __future__ import annotations

import sys
from typing import Sequence

from rkctl.cli import codegen, compare, faults, models, report, reproduce, run
from rkctl.cli.common import CliError, Parser

__all__ = ["main", "COMMANDS"]

#: command name -> module with ``add_parser(sub)`` and ``main(args)``, in help order.
COMMANDS = {"run": run, "reproduce": reproduce, "compare": compare, "report": report, "codegen": codegen, "faults": faults, "models": models}


def parser() -> Parser:
    """The ``rkctl`` argument parser with every command."""
    ap = Parser(prog="rkctl", description="Runge-Kutta model-based adaptive control: runs, reproduction, code generation.")
    sub = ap.add_subparsers(dest="command", parser_class=Parser)
    for mod in COMMANDS.values():
        mod.add_parser(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rkctl`` console script; returns the exit status."""
    from rkctl.model.build import BuildError, CompilerNotFoundError
    from rkctl.plant import PlantError

    try:
        args = parser().parse_args(argv)
        if args.command is None:
            raise CliError(f"a command is required: {', '.join(COMMANDS)} (see rkctl --help)")
        return COMMANDS[args.command].main(args)
    except (CliError, ValueError, PlantError, CompilerNotFoundError, BuildError, RuntimeError, FileNotFoundError) as exc:
        msg = " ".join(str(exc).split())
        print(f"rkctl: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rkctl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
