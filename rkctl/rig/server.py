"""The true-plant simulator served over OPC UA (``rkctl plant-server``).

One asyncua server around :meth:`rkctl.runner.ResolvedRun.simulated_plant` (the
:class:`~rkctl.sim.PlantSimulator` and :class:`~rkctl.sim.Sensors` that
``rkctl run`` uses, with the case's parameters, noise seed and fault). Node
layout, in the namespace ``urn:rkctl:rig:<model>`` (string node ids)::

    Objects/<model>/
        inputs/         inputs.<u>            Double, writable   actuator commands
        measurements/   measurements.<m>      Double             sensor readings (noise, sensor faults)
        outputs/        outputs.<y>           Double             true controlled outputs
        truth/          truth.states.<x>, truth.measurements.<m>, truth.theta.<p>
                                                                 true state, noise-free readings, true θ
        rig/            rig.model, rig.mode ("lockstep" | "realtime"), rig.speed, rig.Ts [s],
                        rig.sample (n), rig.time [s]; methods rig.Step() -> n (lockstep), rig.Reset() -> 0

Every signal variable is an AnalogItemType with ``EngineeringUnits``
(EUInformation, UNECE code where rkctl knows the unit) and ``EURange`` (its
declared bounds). Each sample is published with one source timestamp (the
server's UTC clock at the step); a measurement that is NaN (a sensor dropout)
is published with status ``BadSensorFailure``.

Pacing: ``lockstep`` advances one sample per ``rig.Step`` call, applying the
inputs the client wrote; ``realtime`` advances every Ts/speed seconds of the
monotonic clock with whatever the inputs hold (zero-order hold). A written
input that is not a finite number is ignored (the previous command is held)
and counted; values beyond the bounds are clipped by the actuator.
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime
import hmac
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence
from urllib.parse import urlparse

from rkctl.model.manifest import Manifest, SignalInfo
from rkctl.rig.mapping import namespace_uri
from rkctl.sim.plant_io import Reading, SimulatedPlant

__all__ = ["ServerConfig", "ServerCounters", "PlantServer", "serve", "quiet_asyncua", "parse_endpoint", "read_users", "free_port", "ServerProcess", "SECURITY_MODES", "UNECE"]

#: ``none``: no security; ``encrypt``: Basic256Sha256 Sign & Encrypt only; ``both``: either.
SECURITY_MODES = ("none", "encrypt", "both")

#: UNECE Recommendation 20 codes of the units rkctl's plants use (EUInformation.UnitId).
UNECE: Mapping[str, str] = {
    "m": "MTR", "cm": "CMT", "mm": "MMT", "m^2": "MTK", "cm^2": "CMK", "m^3/s": "MQS", "cm^3/s": "2J", "m/s": "MTS",
    "m/s^2": "MSK", "cm/s^2": "M39", "s": "SEC", "V": "VLT", "A": "AMP", "K": "KEL", "Pa": "PAL", "-": "C62",
    "rad": "C81", "rad/s": "2A", "W": "WTT", "kg": "KGM",
}
_UNECE_NS = "http://www.opcfoundation.org/UA/units/un/cefact"

_log = logging.getLogger("rkctl.rig.server")


def parse_endpoint(endpoint: str, what: str = "--endpoint") -> tuple[str, int]:
    """(host, port) of an ``opc.tcp://host:port[/path]`` URL; one-line ``ValueError`` otherwise.

    Parameters
    ----------
    endpoint : str
        The URL.
    what : str
        How the argument is called in the message.
    """
    u = urlparse(endpoint)
    if u.scheme != "opc.tcp" or not u.hostname:
        raise ValueError(f"{what}: expected opc.tcp://HOST:PORT (e.g. opc.tcp://127.0.0.1:4840), got {endpoint!r}")
    try:
        port = u.port if u.port is not None else 4840
    except ValueError:
        raise ValueError(f"{what}: the port of {endpoint!r} is not a number in 0..65535") from None
    return u.hostname, port


def read_users(path: str | os.PathLike) -> dict[str, str]:
    """User names and passwords from a file of ``name:password`` lines (``#`` starts a comment).

    Parameters
    ----------
    path : path
        The file (keep it readable by the server's user only).
    """
    users: dict[str, str] = {}
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"--users: cannot read {os.fspath(path)} ({exc.strerror or exc})") from None
    for i, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        name, sep, password = line.partition(":")
        if not sep or not name.strip():
            raise ValueError(f"--users: {os.fspath(path)} line {i}: expected name:password")
        users[name.strip()] = password
    if not users:
        raise ValueError(f"--users: {os.fspath(path)} names no user")
    return users


@dataclass(frozen=True)
class ServerConfig:
    """How to serve the plant.

    Parameters
    ----------
    endpoint : str
        ``opc.tcp://HOST:PORT``.
    lockstep : bool
        One sample per ``rig.Step`` call (deterministic) instead of real time.
    speed : float
        Real time scaled by this factor: one sample every Ts/speed seconds [-].
    security : {"none", "encrypt", "both"}
        Endpoints offered (:data:`SECURITY_MODES`); ``encrypt`` needs a certificate and key.
    certificate, private_key : path, optional
        The server's certificate (DER or PEM) and private key (PEM).
    users : mapping, optional
        User name -> password; when given, anonymous sessions are refused.
    duration : float, optional
        Stop serving after this long [s] (a safety net for scripts; default: until stopped).
    """

    endpoint: str = "opc.tcp://127.0.0.1:4840"
    lockstep: bool = False
    speed: float = 1.0
    security: str = "none"
    certificate: str | None = None
    private_key: str | None = None
    users: Mapping[str, str] | None = None
    duration: float | None = None

    def check(self) -> None:
        """One-line ``ValueError`` for an inconsistent configuration."""
        parse_endpoint(self.endpoint)
        if not (isinstance(self.speed, (int, float)) and math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"--speed: expected a finite number > 0, got {self.speed!r}")
        if self.security not in SECURITY_MODES:
            raise ValueError(f"--security: expected one of {', '.join(SECURITY_MODES)}, got {self.security!r}")
        if self.security != "none" and not (self.certificate and self.private_key):
            raise ValueError(f"--security {self.security}: needs --certificate and --private-key")
        for what, p in (("--certificate", self.certificate), ("--private-key", self.private_key)):
            if p is not None and not Path(p).is_file():
                raise ValueError(f"{what}: file {p!r} does not exist")


def _eu(unit: str) -> Any:
    from asyncua import ua

    code = UNECE.get(unit)
    uid = -1
    if code is not None:
        uid = 0
        for ch in code:
            uid = (uid << 8) | ord(ch)
    return ua.EUInformation(NamespaceUri=_UNECE_NS, UnitId=uid, DisplayName=ua.LocalizedText(unit), Description=ua.LocalizedText(unit))


@dataclass
class ServerCounters:
    """What a server did: samples advanced, steps more than a sample late (real time), inputs ignored, resets."""

    samples: int = 0
    late_steps: int = 0
    rejected_commands: int = 0
    resets: int = 0
    started: float = field(default_factory=time.monotonic)


class PlantServer:
    """The simulated plant behind an asyncua server (run it in an asyncio loop: :meth:`run`).

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    make_plant : callable
        ``make_plant() -> SimulatedPlant``: a fresh true plant at sample 0 (also used by ``rig.Reset``).
    config : ServerConfig
        Endpoint, pacing, security.
    u_init : sequence (nu,)
        The command the plant holds before a client writes one [input units] (the scenario's u_init).
    """

    def __init__(self, manifest: Manifest, make_plant: Callable[[], SimulatedPlant], config: ServerConfig, u_init: Sequence[float]):
        config.check()
        self.manifest, self.make_plant, self.config = manifest, make_plant, config
        self.plant = make_plant()
        self.Ts = manifest.Ts
        self.inputs = manifest.signals("inputs")
        self.counters = ServerCounters()
        self.u_init = [float(v) for v in u_init]
        self._u = list(self.u_init)
        self._n = 0
        self._server: Any = None
        self._ids: dict[str, Any] = {}
        self._stop = asyncio.Event()

    @property
    def command(self) -> list[float]:
        """The command the plant holds now [input units]."""
        return list(self._u)

    @property
    def mode(self) -> str:
        """``lockstep`` or ``realtime``."""
        return "lockstep" if self.config.lockstep else "realtime"

    # -- address space -----------------------------------------------------------------
    async def _variable(self, parent: Any, idx: int, node_id: str, s: SignalInfo | None, value: Any, *, writable: bool = False,
                        vtype: Any = None, description: str = "") -> Any:
        from asyncua import ua
        from asyncua.common.instantiate_util import instantiate

        nid = ua.NodeId(node_id, idx)
        name = node_id.rsplit(".", 1)[-1]
        if s is None:
            var = await parent.add_variable(nid, ua.QualifiedName(name, idx), ua.Variant(value, vtype))
        else:
            analog = self._server.get_node(ua.NodeId(ua.ObjectIds.AnalogItemType))
            var = (await instantiate(parent, analog, nodeid=nid, bname=ua.QualifiedName(name, idx), dname=ua.LocalizedText(name),
                                     idx=idx, instantiate_optional=False))[0]
            await var.write_attribute(ua.AttributeIds.DataType, ua.DataValue(ua.Variant(ua.NodeId(ua.ObjectIds.Double), ua.VariantType.NodeId)))
            await var.write_value(ua.Variant(float(value), ua.VariantType.Double))
            eurange = await var.get_child(["0:EURange"])
            lo = s.lo if math.isfinite(s.lo) else -math.inf
            hi = s.hi if math.isfinite(s.hi) else math.inf
            await eurange.write_value(ua.Variant(ua.Range(Low=lo, High=hi), ua.VariantType.ExtensionObject))
            await var.add_property(ua.NodeId(f"{node_id}.EngineeringUnits", idx), "0:EngineeringUnits",
                                   ua.Variant(_eu(s.unit), ua.VariantType.ExtensionObject), datatype=ua.NodeId(ua.ObjectIds.EUInformation))
            description = description or s.description
        if description:
            await var.write_attribute(ua.AttributeIds.Description, ua.DataValue(ua.Variant(ua.LocalizedText(description), ua.VariantType.LocalizedText)))
        if writable:
            await var.set_writable()
        self._ids[node_id] = nid
        return var

    async def _build(self) -> None:
        from asyncua import ua

        srv, man = self._server, self.manifest
        idx = await srv.register_namespace(namespace_uri(man.model))
        self._idx = idx
        root = await srv.nodes.objects.add_object(ua.NodeId(man.model, idx), ua.QualifiedName(man.model, idx))
        groups = {}
        for g in ("inputs", "measurements", "outputs", "truth", "rig"):
            groups[g] = await root.add_object(ua.NodeId(g, idx), ua.QualifiedName(g, idx))
        for s, v in zip(self.inputs, self._u):
            await self._variable(groups["inputs"], idx, f"inputs.{s.name}", s, v, writable=True)
        for s in man.signals("measurements"):
            await self._variable(groups["measurements"], idx, f"measurements.{s.name}", s, 0.0)
        for s in man.signals("outputs"):
            await self._variable(groups["outputs"], idx, f"outputs.{s.name}", s, 0.0)
        truth = groups["truth"]
        sub = {g: await truth.add_object(ua.NodeId(f"truth.{g}", idx), ua.QualifiedName(g, idx)) for g in ("states", "measurements", "theta")}
        for s in man.signals("states"):
            await self._variable(sub["states"], idx, f"truth.states.{s.name}", s, 0.0)
        for s in man.signals("measurements"):
            await self._variable(sub["measurements"], idx, f"truth.measurements.{s.name}", s, 0.0, description=f"noise-free {s.description}")
        for p in man.theta_info:
            await self._variable(sub["theta"], idx, f"truth.theta.{p.name}", p, p.value, description=f"true {p.description}")
        rig = groups["rig"]
        await self._variable(rig, idx, "rig.model", None, man.model, vtype=ua.VariantType.String, description="model served")
        await self._variable(rig, idx, "rig.mode", None, self.mode, vtype=ua.VariantType.String,
                             description="lockstep: one sample per rig.Step call; realtime: one sample every Ts/speed s")
        await self._variable(rig, idx, "rig.speed", None, float(self.config.speed), vtype=ua.VariantType.Double, description="real time scaled by [-]")
        await self._variable(rig, idx, "rig.Ts", None, float(self.Ts), vtype=ua.VariantType.Double, description="sample time of the plant [s]")
        await self._variable(rig, idx, "rig.sample", None, 0, vtype=ua.VariantType.Int64, description="sample index n of the published values")
        await self._variable(rig, idx, "rig.time", None, 0.0, vtype=ua.VariantType.Double, description="plant time n*Ts of the published values [s]")
        if self.config.lockstep:
            await rig.add_method(ua.NodeId("rig.Step", idx), ua.QualifiedName("Step", idx), self._step_method, [], [ua.VariantType.Int64])
        await rig.add_method(ua.NodeId("rig.Reset", idx), ua.QualifiedName("Reset", idx), self._reset_method, [], [ua.VariantType.Int64])

    # -- the plant ---------------------------------------------------------------------
    def _command(self) -> list[float]:
        """The inputs as the client left them; a value that is not a finite number holds the previous command."""
        u = []
        for s, prev in zip(self.inputs, self._u):
            dv = self._server.read_attribute_value(self._ids[f"inputs.{s.name}"])
            v = dv.Value.Value if dv is not None and dv.Value is not None else None
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                self.counters.rejected_commands += 1
                v = prev
            u.append(float(v))
        return u

    async def _publish(self, rd: Reading) -> None:
        from asyncua import ua

        now = datetime.datetime.now(datetime.timezone.utc)
        good, bad = ua.StatusCode(ua.StatusCodes.Good), ua.StatusCode(ua.StatusCodes.BadSensorFailure)
        write = self._server.write_attribute_value
        ids = self._ids

        def dv(v: float) -> Any:
            ok = math.isfinite(v)
            return ua.DataValue(ua.Variant(float(v) if ok else None, ua.VariantType.Double if ok else ua.VariantType.Null),
                                StatusCode=good if ok else bad, SourceTimestamp=now, ServerTimestamp=now)

        man = self.manifest
        for s, v in zip(man.signals("measurements"), rd.m):
            await write(ids[f"measurements.{s.name}"], dv(v))
        for group, names, values in (("outputs", man.signals("outputs"), rd.y), ("truth.states", man.signals("states"), rd.x),
                                     ("truth.measurements", man.signals("measurements"), rd.m_true)):
            for s, v in zip(names, values or ()):
                await write(ids[f"{group}.{s.name}"], dv(v))
        for p, v in zip(man.theta_info, rd.theta or ()):
            await write(ids[f"truth.theta.{p.name}"], dv(v))
        await write(ids["rig.time"], ua.DataValue(ua.Variant(float(rd.t), ua.VariantType.Double), SourceTimestamp=now, ServerTimestamp=now))
        await write(ids["rig.sample"], ua.DataValue(ua.Variant(self._n, ua.VariantType.Int64), SourceTimestamp=now, ServerTimestamp=now))

    async def _advance(self) -> int:
        """One sample with the inputs held: the plant steps, the new sample is published."""
        u = self._command()
        self.plant.write(u)
        self._u = u
        self._n += 1
        self.counters.samples += 1
        await self._publish(self.plant.read())
        return self._n

    async def _step_method(self, parent: Any) -> list[Any]:
        from asyncua import ua

        return [ua.Variant(await self._advance(), ua.VariantType.Int64)]

    async def _reset_method(self, parent: Any) -> list[Any]:
        from asyncua import ua

        self.plant = self.make_plant()
        self._n = 0
        self._u = list(self.u_init)
        for s, v in zip(self.inputs, self._u):
            await self._server.write_attribute_value(self._ids[f"inputs.{s.name}"], ua.DataValue(ua.Variant(v, ua.VariantType.Double)))
        self.counters.resets += 1
        await self._publish(self.plant.read())
        return [ua.Variant(0, ua.VariantType.Int64)]

    async def _realtime(self) -> None:
        loop = asyncio.get_running_loop()
        period = self.Ts / self.config.speed
        t_next = loop.time() + period
        while not self._stop.is_set():
            delay = t_next - loop.time()
            if delay > 0:
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(self._stop.wait(), delay)
                if self._stop.is_set():
                    return
            elif -delay > period:  # more than a whole sample behind: count it, restart the schedule from now
                self.counters.late_steps += 1
                t_next = loop.time()
            await self._advance()
            t_next += period

    # -- serving -------------------------------------------------------------------------
    async def _make_server(self) -> Any:
        from asyncua import Server, ua
        from asyncua.crypto.permission_rules import User, UserRole

        cfg = self.config
        manager = None
        if cfg.users:
            users = dict(cfg.users)

            class _Users:
                def get_user(self, iserver: Any, username: str | None = None, password: str | None = None, certificate: Any = None) -> Any:
                    known = users.get(username or "")
                    if known is not None and hmac.compare_digest(known.encode(), (password or "").encode()):
                        return User(role=UserRole.User, name=username)
                    return None

            manager = _Users()
        srv = Server(user_manager=manager)
        await srv.init()
        srv.set_endpoint(cfg.endpoint)
        srv.set_server_name(f"rkctl plant-server ({self.manifest.model})")
        await srv.set_application_uri("urn:rkctl:plant-server")
        policies = {
            "none": [ua.SecurityPolicyType.NoSecurity],
            "encrypt": [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt],
            "both": [ua.SecurityPolicyType.NoSecurity, ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt],
        }[cfg.security]
        srv.set_security_policy(policies)
        if cfg.certificate and cfg.private_key:
            await srv.load_certificate(cfg.certificate)
            await srv.load_private_key(cfg.private_key)
        srv.set_identity_tokens([ua.UserNameIdentityToken] if cfg.users else [ua.AnonymousIdentityToken])
        return srv

    async def run(self, ready: Callable[[str], None] | None = None) -> ServerCounters:
        """Serve until :meth:`stop`, SIGINT/SIGTERM, or the configured duration; returns the counters.

        Parameters
        ----------
        ready : callable, optional
            Called with a one-line description once the endpoint listens.
        """
        self._server = await self._make_server()
        await self._build()
        await self._publish(self.plant.read())
        loop = asyncio.get_running_loop()
        handled = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.add_signal_handler(sig, self._stop.set)
                handled.append(sig)
        try:
            await self._server.start()
        except OSError as exc:
            host, port = parse_endpoint(self.config.endpoint)
            raise ValueError(f"--endpoint: cannot listen on {host}:{port} ({exc.strerror or exc})") from None
        try:
            if ready is not None:
                pace = "lockstep" if self.config.lockstep else f"real time x{self.config.speed:g} (Ts/speed = {self.Ts / self.config.speed:g} s)"
                ready(f"plant-server: {self.manifest.model} on {self.config.endpoint}, {pace}, security {self.config.security}"
                      + (", user/password" if self.config.users else ""))
            tasks = [asyncio.ensure_future(self._stop.wait())]
            if not self.config.lockstep:
                tasks.append(asyncio.ensure_future(self._realtime()))
            timeout = self.config.duration
            await asyncio.wait(tasks, timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
            self._stop.set()
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
        finally:
            for sig in handled:
                loop.remove_signal_handler(sig)
            with contextlib.suppress(Exception):
                await self._server.stop()
        return self.counters

    def stop(self) -> None:
        """Ask :meth:`run` to stop (from the server's own loop)."""
        self._stop.set()


def serve(manifest: Manifest, make_plant: Callable[[], SimulatedPlant], config: ServerConfig, u_init: Sequence[float],
          ready: Callable[[str], None] | None = None) -> ServerCounters:
    """Run a :class:`PlantServer` in a new asyncio loop until it stops (blocking).

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    make_plant : callable
        ``make_plant() -> SimulatedPlant`` at sample 0.
    config : ServerConfig
        Endpoint, pacing, security.
    u_init : sequence (nu,)
        The command held before a client writes one [input units].
    ready : callable, optional
        Called with a one-line description once the endpoint listens.
    """
    quiet_asyncua()
    return asyncio.run(PlantServer(manifest, make_plant, config, u_init).run(ready))


def quiet_asyncua(level: int = logging.ERROR) -> None:
    """asyncua logs at WARNING for things rkctl reports itself (cancelled requests, plaintext endpoints): only errors."""
    logging.getLogger("asyncua").setLevel(level)


# --------------------------------------------------------------------------- processes (tests, bench)
def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago (bind to port 0, read it, close).

    Parameters
    ----------
    host : str
        The address to bind (loopback by default).
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class ServerProcess:
    """``rkctl plant-server`` as a child process, for tests and benchmarks; a context manager that always ends it.

    Its stderr goes to a log file (never a pipe that could fill up and stall it).

    Parameters
    ----------
    args : sequence of str
        Arguments after ``plant-server`` (``--plant``, ``--endpoint``, ``--lockstep``, ...).
    log : path
        File that receives the server's stderr.
    env : mapping, optional
        Extra environment variables (e.g. ``RKCTL_CACHE_DIR``).
    ready_timeout : float
        How long to wait for the server to listen [s].
    """

    def __init__(self, args: Sequence[str], log: str | os.PathLike, env: Mapping[str, str] | None = None, ready_timeout: float = 60.0):
        self.args, self.log, self.ready_timeout = list(args), Path(log), ready_timeout
        self.env = {**os.environ, **(env or {})}
        self.proc: subprocess.Popen[bytes] | None = None
        self.banner = ""

    def start(self) -> "ServerProcess":
        """Start the server and wait until it listens (``RuntimeError`` with its last log lines if it does not)."""
        self.log.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log, "ab") as fh:
            offset = fh.tell()
            self.proc = subprocess.Popen([sys.executable, "-m", "rkctl", "plant-server", *self.args], stdin=subprocess.DEVNULL,
                                         stdout=subprocess.DEVNULL, stderr=fh, env=self.env)
        deadline = time.monotonic() + self.ready_timeout
        while time.monotonic() < deadline:
            text = self.log.read_bytes()[offset:].decode(errors="replace")
            for line in text.splitlines():
                if line.startswith("plant-server: ") and " on opc.tcp://" in line:
                    self.banner = line.strip()
                    return self
            if self.proc.poll() is not None:
                break
            time.sleep(0.02)
        self.kill()
        tail = self.log.read_bytes()[offset:].decode(errors="replace").strip().splitlines()[-5:]
        raise RuntimeError("plant-server did not start: " + " | ".join(tail))

    def kill(self) -> None:
        """End it now (SIGKILL) and reap it."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
        if self.proc is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=10)

    def stop(self) -> None:
        """End it politely (SIGTERM), then by force after 5 s."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.kill()

    def __enter__(self) -> "ServerProcess":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
