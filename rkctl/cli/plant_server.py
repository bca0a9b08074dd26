"""``rkctl plant-server``: the true-plant simulator as an OPC UA server (lockstep or scaled real time)."""

from __future__ import annotations

import argparse
import importlib.util
import sys
from typing import Any

from rkctl.cli.common import CliError, model_arg, nonneg_float, nonneg_int
from rkctl.cli.rig_flags import SERVER_FLAGS, flag_message

__all__ = ["add_parser", "main", "positive_float"]


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0 < v < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``plant-server`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("plant-server", help="serve the true-plant simulator over OPC UA (for rkctl connect; docs/rig.md)")
    model_arg(p)
    p.add_argument("--endpoint", default="opc.tcp://127.0.0.1:4840", help="opc.tcp://HOST:PORT to listen on (default opc.tcp://127.0.0.1:4840)")
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--lockstep", action="store_true", help="advance one sample per rig.Step call of the client (deterministic)")
    pace.add_argument("--speed", type=positive_float, default=None, help="real time scaled by X: one sample every Ts/X seconds (default 1)")
    p.add_argument("--case", default="nominal", help="a case of the plant's scenario: its true parameters and sensor noise (default nominal)")
    p.add_argument("--scenario", default=None, help="declared scenario name (default: the plant's first): x0 and u_init")
    p.add_argument("--seed", type=nonneg_int, default=0, help="measurement noise seed (default 0)")
    p.add_argument("--fault", default=None, help="inject a fault the plant declares (rkctl faults --list)")
    p.add_argument("--fault-time", type=nonneg_float, default=None, help="fault onset [s] of plant time (default: the declared one)")
    p.add_argument("--security", choices=["none", "encrypt", "both"], default="none",
                   help="endpoints: none, encrypt (Basic256Sha256 Sign & Encrypt only), both (default none)")
    p.add_argument("--certificate", default=None, help="server certificate (DER or PEM), for --security encrypt|both")
    p.add_argument("--private-key", default=None, help="server private key (PEM)")
    p.add_argument("--users", default=None, help="file of name:password lines; anonymous sessions are then refused")
    p.add_argument("--watchdog", type=positive_float, default=None,
                   help="apply the plant's safe input when no command came for this long [s] (default: the larger of 2 s and 3 periods)")
    p.add_argument("--token-file", default=None, help="where to write the run owner's token (default: a file only you can read, docs/rig.md)")
    p.add_argument("--insecure", action="store_true", help="allow a non-loopback --endpoint without --security encrypt and --users")
    p.add_argument("--duration", type=positive_float, default=None, help="stop after this many seconds (default: until Ctrl-C / SIGTERM)")
    p.add_argument("--quiet", action="store_true", help="no start/stop lines")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    if importlib.util.find_spec("asyncua") is None:
        raise CliError("plant-server needs asyncua: pip install 'rkctl[rig]'")
    try:
        return _serve(args)
    except ValueError as exc:
        raise CliError(flag_message(" ".join(str(exc).split()), SERVER_FLAGS)) from None


def _serve(args: argparse.Namespace) -> int:
    from rkctl.model.store import load
    from rkctl.rig import ServerConfig, serve
    from rkctl.rig.server_config import read_users
    from rkctl.runner import ResolvedRun, RunConfig

    cfg = RunConfig(model=args.model, case=args.case, scenario=args.scenario, seed=args.seed, fault=args.fault, fault_time=args.fault_time)
    run = ResolvedRun.resolve(cfg, load(args.model))  # a known case and fault, before serving
    man, sc, fault = run.kernels.manifest, run.scenario, run.fault
    users = read_users(args.users) if args.users else None
    config = ServerConfig(endpoint=args.endpoint, lockstep=args.lockstep, speed=args.speed or 1.0, security=args.security,
                          certificate=args.certificate, private_key=args.private_key, users=users, duration=args.duration,
                          watchdog=args.watchdog, insecure=args.insecure, token_file=args.token_file)
    config.check()

    def make_plant():
        return run.simulated_plant()

    def ready(line: str) -> None:
        extra = f", case {args.case}, seed {args.seed}" + (f", fault {fault.name} at {fault.time:g} s" if fault else "")
        print(line + extra, file=sys.stderr, flush=True)

    counters = serve(man, make_plant, config, sc.u_init, ready=ready)
    if not args.quiet:
        print(f"plant-server: stopped after {counters.samples} samples ({counters.late_steps} steps late, "
              f"{counters.rejected_commands} commands refused, {counters.watchdog_trips} watchdog trips, {counters.resets} resets)", file=sys.stderr)
    return 0
