"""Command line: ``rkctl COMMAND ...``, one module per command (``rkctl/cli/<command>.py``).

Also runnable as ``python -m rkctl``. Bad arguments get one line on stderr and
exit status 2, never a traceback.
"""

from __future__ import annotations

import shlex
import signal
import sys
import threading
from typing import Sequence

from rkctl.cli import (cache, codegen, compare, connect, excite, export_c, faults, fmu, identify, linearize, models, plant_server, plot,
                       report, reproduce, run, sweep, tune)
from rkctl.cli.common import CliError, Parser

__all__ = ["main", "COMMANDS"]

#: command name -> module with ``add_parser(sub)`` and ``main(args)``, in help order.
COMMANDS = {"run": run, "reproduce": reproduce, "compare": compare, "report": report, "codegen": codegen, "faults": faults,
            "sweep": sweep, "tune": tune, "plot": plot, "linearize": linearize, "excite": excite, "identify": identify,
            "models": models, "export-c": export_c, "fmu": fmu, "plant-server": plant_server, "connect": connect, "cache": cache}


def parser() -> Parser:
    """The ``rkctl`` argument parser with every command."""
    import rkctl

    ap = Parser(prog="rkctl", description="Runge-Kutta model-based adaptive control: runs, reproduction, code generation.")
    ap.add_argument("--version", action="version", version=f"%(prog)s {rkctl.__version__}")
    sub = ap.add_subparsers(dest="command", parser_class=Parser)
    for mod in COMMANDS.values():
        mod.add_parser(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rkctl`` console script; returns the exit status."""
    previous = signal.signal(signal.SIGTERM, _terminate) if threading.current_thread() is threading.main_thread() else None
    try:
        args = parser().parse_args(argv)
        args.command_line = " ".join(["rkctl", *(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))])  # for provenance
        if args.command is None:
            raise CliError(f"a command is required: {', '.join(COMMANDS)} (see rkctl --help)")
        return COMMANDS[args.command].main(args)
    except (CliError, ValueError, RuntimeError) as exc:  # rkctl.plant.PlantError, rkctl.model's BuildError and CompilerNotFoundError among them
        msg = " ".join(str(exc).split())
        print(f"rkctl: error: {msg}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file or the cache that cannot be written: one line, not a traceback
        print(f"rkctl: error: {_os_error(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rkctl: interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _os_error(exc: OSError) -> str:
    """One line for an OS error, with a hint when it is the library cache."""
    if exc.strerror is None:
        return " ".join(str(exc).split())
    from rkctl.model.build import cache_root

    name = str(exc.filename or "")
    hint = " (the library cache: set RKCTL_CACHE_DIR to a writable folder)" if name and name.startswith(str(cache_root())) else ""
    return f"cannot access {name or 'a file'}: {exc.strerror}{hint}"


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM is handled like Ctrl-C: files being written are discarded whole, a run writes what it has."""
    raise KeyboardInterrupt


if __name__ == "__main__":
    sys.exit(main())
