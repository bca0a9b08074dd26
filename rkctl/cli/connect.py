"""``rkctl connect``: run a controller against a plant behind OPC UA (an rkctl plant-server or a real rig)."""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
from pathlib import Path
from typing import Any

from rkctl.atomic import check_writable_dir
from rkctl.cli.common import CliError, Progress, model_arg, positive_int
from rkctl.cli.plant_server import positive_float
from rkctl.cli.rig_flags import CONNECT_FLAGS, flag_message

__all__ = ["add_parser", "main"]

#: Environment variable read for the password when --password-file is not given.
PASSWORD_ENV = "RKCTL_OPCUA_PASSWORD"


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0 < v <= 1:
        raise argparse.ArgumentTypeError(f"expected a fraction in (0, 1], got {text!r}")
    return v


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``connect`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("connect", help="run a controller against a plant behind OPC UA (docs/rig.md)")
    p.add_argument("endpoint", metavar="ENDPOINT", help="opc.tcp://HOST:PORT of the server")
    model_arg(p)
    p.add_argument("--controller", required=True, choices=["narma-l2", "gpc", "open-loop"], help="controller")
    p.add_argument("--input", default=None, help="open-loop: the input schedule to play (t, u.<input> with units, e.g. from rkctl excite)")
    p.add_argument("--case", default="nominal", help="the case whose settings the controller uses (e.g. noise: its R); default nominal")
    p.add_argument("--scenario", default=None, help="declared scenario name (default: the plant's first)")
    p.add_argument("--reference", default=None, help="CSV file with columns t, r1, r2, ... replacing the scenario's reference")
    p.add_argument("--steps", type=positive_int, default=None, help="number of samples (default: the scenario's)")
    p.add_argument("--out", default=None, help="output folder (default: results/connect-<controller>-<case>)")
    p.add_argument("--mode", choices=["object", "fused"], default="object", help="object classes (default) or the fused C step")
    p.add_argument("--mapping", default=None, help="JSON file mapping signal names to the server's node ids (docs/rig.md)")
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--lockstep", action="store_true", default=None, help="step the server (rig.Step) instead of a clock (default: as the server says)")
    pace.add_argument("--speed", type=positive_float, default=None, help="real time scaled by X: a sample every Ts/X s (default: the server's, else 1)")
    p.add_argument("--budget", type=_fraction, default=0.5, help="fraction of the sample period for read + compute + write (default 0.5)")
    p.add_argument("--user", default=None, help="user name (password from --password-file or $" + PASSWORD_ENV + ")")
    p.add_argument("--password-file", default=None, help="file whose first line is the password")
    p.add_argument("--security", choices=["none", "encrypt"], default="none", help="encrypt: Basic256Sha256 Sign & Encrypt (default none)")
    p.add_argument("--certificate", default=None, help="client certificate (DER or PEM) for --security encrypt")
    p.add_argument("--private-key", default=None, help="client private key (PEM) for --security encrypt")
    p.add_argument("--token-file", default=None, help="the plant-server's owner token (default: its file for a loopback ENDPOINT)")
    p.add_argument("--server-certificate", default=None, help="expected server certificate (default: trusted on first use, then pinned)")
    p.add_argument("--io-timeout", type=positive_float, default=2.0, help="a request unanswered this long means the connection is lost [s] (default 2)")
    p.add_argument("--connect-timeout", type=positive_float, default=10.0, help="how long the first connection may take [s] (default 10)")
    p.add_argument("--give-up", type=positive_float, default=30.0, help="end the run when the connection stays lost this long [s] (default 30)")
    p.add_argument("--reset", action="store_true", help="plant-server only: restart its simulation at sample 0 before the run")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def _password(args: argparse.Namespace) -> str | None:
    if args.password_file is not None:
        try:
            lines = Path(args.password_file).read_text(encoding="utf-8").splitlines()
        except OSError as exc:
            raise CliError(f"--password-file: cannot read {args.password_file} ({exc.strerror or exc})") from None
        return lines[0] if lines else ""
    if args.user is not None:
        return os.environ.get(PASSWORD_ENV)
    return None


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    if importlib.util.find_spec("asyncua") is None:
        raise CliError("connect needs asyncua: pip install 'rkctl[rig]'")
    from rkctl.rig import RigError

    try:
        return _connect(args)
    except (ValueError, RigError) as exc:  # one line per problem (the connect-time checks may find several)
        lines = [flag_message(" ".join(line.split()), CONNECT_FLAGS) for line in str(exc).splitlines() if line.strip()] or [str(exc)]
        for line in lines[:-1]:
            print(f"rkctl: error: {line}", file=sys.stderr)
        raise CliError(lines[-1]) from None


def _connect(args: argparse.Namespace) -> int:
    from rkctl.rig import RigOptions, Security, run_connected, write_timing_csv
    from rkctl.rig.protocol import parse_endpoint
    from rkctl.runner import RunConfig
    from rkctl.studies.results import write_summary_json, write_trajectory_csv

    parse_endpoint(args.endpoint, "ENDPOINT")
    if args.reference is not None and not Path(args.reference).is_file():
        raise CliError(f"--reference: file {args.reference!r} does not exist")
    if args.mapping is not None and not Path(args.mapping).is_file():
        raise CliError(f"--mapping: file {args.mapping!r} does not exist")
    if args.password_file is not None and args.user is None:
        raise CliError("--password-file: give --user too")
    security = Security(args.security, args.certificate, args.private_key, args.server_certificate, args.user, _password(args), args.token_file)
    security.check()
    for what, path in (("--certificate", args.certificate), ("--private-key", args.private_key), ("--server-certificate", args.server_certificate)):
        if path is not None and not Path(path).is_file():
            raise CliError(f"{what}: file {path!r} does not exist")
    options = RigOptions(lockstep=args.lockstep, speed=args.speed, budget=args.budget, io_timeout=args.io_timeout,
                         connect_timeout=args.connect_timeout, give_up=args.give_up, reset=args.reset)
    options.check()
    from rkctl.cli.run import input_steps

    cfg = RunConfig(model=args.model, controller=args.controller, case=args.case, scenario=args.scenario,
                    reference_file=args.reference, steps=input_steps(args, args.steps), mode=args.mode, input_file=args.input)
    out = check_writable_dir(args.out or f"results/connect-{args.controller}-{args.case}", "--out")
    prog = Progress(args.quiet)

    def log(line: str) -> None:
        if not args.quiet:
            print(f"  rig: {line}", file=sys.stderr, flush=True)

    run = run_connected(cfg, args.endpoint, mapping_file=args.mapping, security=security, options=options,
                        progress=lambda n, N: prog(f"{args.controller} {args.case} @ {args.endpoint}", n, N), log=log)
    res, s = run.result, run.result.summary
    if res.data["t"].size:
        write_trajectory_csv(res, out / "trajectory.csv")
        write_timing_csv(run.timing, out / "timing.csv")
    write_summary_json(s, out / "summary.json")
    rig = s["rig"]
    if not s["complete"]:
        reason = run.stopped or s.get("stopped")  # the rig's, or the open loop's at a state bound
        if reason is not None:
            print(f"rkctl: error: {reason}; stopped after {s['samples']} samples (safe input "
                  f"{'written' if rig['safe_input_written'] else 'NOT written'}), {out}/summary.json says \"complete\": false", file=sys.stderr)
            return 3
        print(f"rkctl: interrupted after {s['samples']} samples; safe input {'written' if rig['safe_input_written'] else 'NOT written'}; "
              f"{out}/summary.json says \"complete\": false", file=sys.stderr)
        return 130
    if not args.no_plots:
        from rkctl.studies.plots import plot_share, plot_tracking

        plot_tracking(res, out / "tracking.png")
        plot_share(res, out / "share.png")
    cyc = rig["cycle_ms"]
    if s.get("J") is not None and s["J"] == s["J"]:
        J = f"J = {s['J']:.4f}"
    elif rig.get("J_known"):
        J = f"J = {rig['J_known']['J']:.4f} over the {rig['J_known']['samples']} samples with known outputs"
    else:
        J = "J = n/a (no true outputs were read)"
    note = start_note(rig["start"])
    if note:
        print(f"rkctl: note: {note}", file=sys.stderr)
    for change in rig["plant_changes"]:
        print(f"rkctl: warning: the plant changed under the run at sample {change['sample']}: {change['why']}", file=sys.stderr)
    print(
        f"{args.controller} {args.case} @ {args.endpoint} ({rig['mode']}): {J}; {s['samples']} samples, "
        f"{rig['deadline_misses']} deadline misses, {rig['lost_samples']} lost, {rig['reconnects']} reconnects, "
        f"{len(rig['restarts'])} estimate restarts; "
        f"cycle median {cyc['median'] or 0:.2f} ms, p99 {cyc['p99'] or 0:.2f} ms -> {out}"
    )
    return 0


def start_note(start: dict) -> str:
    """One line on where the run started when it was not a plant at its sample 0 (empty when it was).

    Parameters
    ----------
    start : dict
        ``summary["rig"]["start"]`` (:meth:`rkctl.rig.plant.OpcUaPlant.start`).
    """
    if start["from_start"] is False:
        return (f"the plant was not reset: it had run {start['server_sample']} samples before this run and started from "
                "wherever they left it (--reset starts a plant-server at sample 0)")
    if start["from_start"] is None:
        return "the server has no sample counter: nothing tells whether the plant started from its initial state"
    return ""
