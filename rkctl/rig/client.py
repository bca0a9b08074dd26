"""A plant behind an OPC UA server, as a :class:`rkctl.sim.PlantIO`: paced, watched, reconnecting.

:class:`OpcUaPlant` keeps the synchronous ``read()`` / ``write(u)`` face the
closed loop expects (:func:`rkctl.runner.run_closed_loop` runs it unchanged)
and does the asynchronous OPC UA work (asyncua) in one helper thread that
runs an asyncio event loop. Every ``read``/``write`` submits one coroutine to
that loop and waits for it with a timeout (the sample's deadline), so

- a request that misses its deadline is abandoned there and counted, while
  the connection and its background tasks (keep-alive, channel renewal) live
  on in the helper thread, untouched by the controller's computation;
- Ctrl-C (``KeyboardInterrupt``) lands in the main thread while it waits, never
  inside asyncua's state machine, so :meth:`OpcUaPlant.close` can still write
  the safe input and close the session cleanly.

asyncua's own synchronous wrapper (``asyncua.sync``) also runs a loop in a
thread, but per call, without a deadline to give up on and without batching
a sample's reads into one request; the helper here sends one Read for every
value of a sample, one Write for the command, and (lockstep) the Step call
in the same hop.

Pacing. *Lockstep* (the plant-server's ``rig.Step``): read, compute, write
the command and call Step; the server advances one sample per call. *Real
time*: sample n is released at t0 + n·P on the monotonic clock, P = Ts/speed;
t0 is aligned to the server's own steps when it publishes a sample counter
(released a quarter period after the server's step, by default). A sample
must have read, computed and written within ``budget``·P of its release.

Watchdog. A sample that misses its deadline (released too late, read, compute
or write late), or whose connection is lost, is counted and logged; its command
is the plant's declared fallback (:attr:`rkctl.model.Manifest.safety`): the
safe input or the last command that reached the plant in time (``fallback``
for a missed deadline, ``lost_connection`` for a lost connection). ``write``
returns it, so the run records it and the loop predicts with it.

Data quality. Each measurement is read with its status code and source
timestamp; a value whose status is not Good, that is not a finite number, or
(real time) whose timestamp is older than ``max_age`` is a dropout: NaN, which
the EKF skips.

Reconnect. A lost connection is re-opened in the helper thread with back-off
(0.05 s doubling to 1 s by default) while the loop goes on: in real time the
samples of the gap are recorded as lost; in lockstep the next read waits for
the server. Wrong credentials end the run at once with a one-line error; a
connection gone for longer than ``give_up`` ends it as incomplete
(:class:`rkctl.sim.PlantStopped`).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import datetime
import math
import statistics
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Coroutine, Sequence

import numpy as np

from rkctl.model.manifest import Manifest
from rkctl.rig.mapping import GROUPS, NodeMap, NodeRef, default_mapping
from rkctl.rig.server import parse_endpoint, quiet_asyncua
from rkctl.sim.plant_io import PlantStopped, Reading

__all__ = ["RigError", "Security", "RigOptions", "OpcUaPlant", "classify", "MISS_KINDS", "TIMING_COLUMNS"]

#: Why a sample missed its deadline: released too late (the previous one overran), read, computation,
#: write (or Step) late; ``link``: the connection was down or broke during the sample.
MISS_KINDS = ("late", "read", "compute", "write", "link")

#: Columns of ``timing.csv`` (one row per sample), in order.
TIMING_COLUMNS = ("n", "release_s", "start_late_ms", "read_ms", "compute_ms", "write_ms", "cycle_ms", "miss", "link",
                  "fallback", "dropouts", "age_ms", "server_sample")


class RigError(RuntimeError):
    """The rig cannot be used as configured (unreachable, wrong credentials, wrong plant, missing nodes): one line."""


class _Fatal(Exception):
    """A connection attempt that retrying will not fix (credentials, security, layout)."""


class _Deadline(Exception):
    """A request abandoned at the sample's deadline."""


@dataclass(frozen=True)
class Security:
    """How the client authenticates and protects the session.

    Attributes
    ----------
    mode : {"none", "encrypt"}
        ``encrypt``: Basic256Sha256, Sign & Encrypt, with the client certificate and key.
    certificate, private_key : str, optional
        The client's certificate (DER or PEM; its URI SAN becomes the client's application URI) and key (PEM).
    server_certificate : str, optional
        Expected server certificate (pinned); default: the one the server offers at the first connection,
        then pinned for reconnects.
    user, password : str, optional
        User name and password (UserNameIdentityToken); default: anonymous.
    """

    mode: str = "none"
    certificate: str | None = None
    private_key: str | None = None
    server_certificate: str | None = None
    user: str | None = None
    password: str | None = None

    def check(self) -> None:
        """One-line ``ValueError`` for an inconsistent configuration."""
        if self.mode not in ("none", "encrypt"):
            raise ValueError(f"--security: expected none or encrypt, got {self.mode!r}")
        if self.mode == "encrypt" and not (self.certificate and self.private_key):
            raise ValueError("--security encrypt: needs --certificate and --private-key (the client's)")
        if self.password is not None and not self.user:
            raise ValueError("a password was given without --user")


@dataclass(frozen=True)
class RigOptions:
    """Pacing, deadlines and patience of the client.

    Attributes
    ----------
    lockstep : bool, optional
        Step the server (``rig.Step``) instead of a clock; default: as the server says (``rig.mode``), else real time.
    speed : float, optional
        Real time scaled by this [-]: the period is P = Ts/speed; default: the server's ``rig.speed``, else 1.
    budget : float
        Fraction of P within which a sample reads, computes and writes (its deadline) [-].
    phase : float
        Where in the server's period a sample is released, after its step [fraction of P].
    io_timeout : float
        A request unanswered this long means the connection is lost [s].
    connect_timeout : float
        How long the first connection may take, retrying with back-off [s].
    give_up : float
        End the run when the connection stays lost this long [s].
    backoff : tuple of float
        First and largest delay between reconnect attempts [s] (doubling).
    reset : bool
        Restart a plant-server's simulation at sample 0 (``rig.Reset``) before the run.
    """

    lockstep: bool | None = None
    speed: float | None = None
    budget: float = 0.5
    phase: float = 0.25
    io_timeout: float = 2.0
    connect_timeout: float = 10.0
    give_up: float = 30.0
    backoff: tuple[float, float] = (0.05, 1.0)
    reset: bool = False

    def check(self) -> None:
        """One-line ``ValueError`` for a value out of range."""
        if self.speed is not None and not (math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"--speed: expected a finite number > 0, got {self.speed!r}")
        if not 0 < self.budget <= 1:
            raise ValueError(f"--budget: expected a fraction of the sample period in (0, 1], got {self.budget!r}")
        if not 0 <= self.phase < 1:
            raise ValueError(f"phase: expected a fraction of the sample period in [0, 1), got {self.phase!r}")
        for name, v in (("--io-timeout", self.io_timeout), ("--connect-timeout", self.connect_timeout), ("--give-up", self.give_up)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a number of seconds > 0, got {v!r}")
        lo, hi = self.backoff
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise ValueError(f"backoff: expected 0 < first <= largest delay [s], got {self.backoff!r}")


def _utc_seconds(ts: Any) -> float | None:
    if ts is None:
        return None
    if ts.tzinfo is None:
        ts = ts.replace(tzinfo=datetime.timezone.utc)
    return ts.timestamp()


def classify(dv: Any, ref: NodeRef | None, now_utc: float, max_age: float | None) -> tuple[float, str, float]:
    """One read value as (value [signal unit], reason, age [s]): reason ``ok``, or why it is a dropout (NaN).

    Reasons: ``absent`` (no node mapped), ``status`` (status not Good),
    ``value`` (not a finite number), ``stale`` (source timestamp older than
    ``max_age``). Age is NaN without a timestamp.

    Parameters
    ----------
    dv : asyncua.ua.DataValue or None
        What the server returned.
    ref : NodeRef or None
        The node and its scaling.
    now_utc : float
        The client's UTC clock [s since the epoch].
    max_age : float or None
        Oldest acceptable source timestamp [s]; None: no check.
    """
    if ref is None or dv is None:
        return math.nan, "absent", math.nan
    status = dv.StatusCode
    if status is not None and not status.is_good():
        return math.nan, "status", math.nan
    ts = _utc_seconds(dv.SourceTimestamp) or _utc_seconds(dv.ServerTimestamp)
    age = now_utc - ts if ts is not None else math.nan
    raw = dv.Value.Value if dv.Value is not None else None
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
        return math.nan, "value", age
    if max_age is not None and ts is not None and age > max_age:
        return math.nan, "stale", age
    return ref.to_plant(float(raw)), "ok", age


# --------------------------------------------------------------------------- the helper thread
class _LoopThread:
    """An asyncio event loop in a daemon thread; :meth:`call` runs a coroutine there and waits."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self._run, name="rkctl-opcua", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        self.loop.run_forever()

    def call(self, coro: Coroutine[Any, Any, Any], timeout: float) -> Any:
        """The coroutine's result; :class:`_Deadline` (the coroutine cancelled) after ``timeout`` [s]."""
        fut = asyncio.run_coroutine_threadsafe(coro, self.loop)
        try:
            return fut.result(timeout=max(timeout, 0.0))
        except concurrent.futures.TimeoutError:
            fut.cancel()
            raise _Deadline() from None
        except BaseException:
            fut.cancel()
            raise

    def spawn(self, coro: Coroutine[Any, Any, Any]) -> concurrent.futures.Future[Any]:
        """Run the coroutine in the loop without waiting."""
        return asyncio.run_coroutine_threadsafe(coro, self.loop)

    def stop(self) -> None:
        """Cancel what is left, stop the loop, join the thread."""
        async def _cancel_all() -> None:
            tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

        if self.loop.is_running():
            with contextlib.suppress(Exception):
                asyncio.run_coroutine_threadsafe(_cancel_all(), self.loop).result(timeout=2.0)
            self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(timeout=5.0)
        if not self.thread.is_alive():
            self.loop.close()


# --------------------------------------------------------------------------- one connection (helper thread)
def _status_name(exc: BaseException) -> str:
    code = getattr(exc, "code", None)
    if code is not None:
        from asyncua import ua

        with contextlib.suppress(Exception):
            return ua.StatusCode(code).name
    return type(exc).__name__


class _Session:
    """One asyncua client session and the resolved nodes (used only inside the helper thread's loop)."""

    def __init__(self, url: str, manifest: Manifest, mapping: NodeMap, security: Security, io_timeout: float):
        self.url, self.manifest, self.mapping, self.security, self.io_timeout = url, manifest, mapping, security, io_timeout
        self.client: Any = None
        self.pinned: bytes | None = None
        self.info: dict[str, Any] = {}
        self.read_ids: list[Any] = []
        self.read_refs: list[NodeRef | None] = []
        self.slices: dict[str, slice] = {}
        self.input_ids: list[Any] = []
        self.step_ids: tuple[Any, Any] | None = None
        self.reset_ids: tuple[Any, Any] | None = None
        self.sample_index: int | None = None

    async def open(self) -> None:
        from asyncua import Client, ua
        from asyncua.crypto import security_policies

        sec = self.security
        client = Client(self.url, timeout=self.io_timeout, watchdog_intervall=5.0)
        client.name = client.description = "rkctl connect"
        client.application_uri = "urn:rkctl:connect"
        if sec.user:
            client.set_user(sec.user)
            client.set_password(sec.password or "")
        try:
            if sec.mode == "encrypt":
                client.application_uri = _certificate_uri(sec.certificate) or client.application_uri
                server_cert: Any = self.pinned if self.pinned is not None else sec.server_certificate
                await client.set_security(security_policies.SecurityPolicyBasic256Sha256, sec.certificate, sec.private_key,
                                          server_certificate=server_cert, mode=ua.MessageSecurityMode.SignAndEncrypt)
            await client.connect()
        except BaseException as exc:
            with contextlib.suppress(Exception):
                client.disconnect_socket()
            raise _connect_error(exc, self.url, sec) from None
        self.client = client
        try:
            if sec.mode == "encrypt" and self.pinned is None:
                peer = client.security_policy.peer_certificate
                self.pinned = bytes(peer) if peer else None
            await self._resolve()
        except BaseException:
            await self.close()
            raise

    async def _resolve(self) -> None:
        from asyncua import ua

        c, m, man = self.client, self.mapping, self.manifest
        uris = list(await c.get_namespace_array())

        def nid(text: str, what: str) -> Any:
            head, sep, rest = text.partition(";")
            if head.startswith("nsu="):
                uri, ident = head[4:], rest
            elif head.startswith("ns="):
                return ua.NodeId.from_string(text)
            else:
                uri, ident = m.namespace, text
            if uri is None:
                return ua.NodeId.from_string(f"ns=0;{ident}")
            if uri not in uris:
                if m.source == "plant-server layout":
                    raise _Fatal(f"{self.url} has no namespace {uri}: it is not an rkctl plant-server serving '{man.model}' "
                                 "(for a real server's own node ids give --mapping FILE)")
                raise _Fatal(f"{m.source}: {what}: namespace {uri} is not on the server at {self.url}")
            return ua.NodeId.from_string(f"ns={uris.index(uri)};{ident}")

        rig = {k: nid(r.node, f"rig.{k}") for k, r in m.rig.items()}
        if rig:
            dvs = await c.uaclient.read_attributes(list(rig.values()), ua.AttributeIds.Value)
            self.info = {k: (dv.Value.Value if dv.StatusCode.is_good() and dv.Value is not None else None) for k, dv in zip(rig, dvs)}
            if self.info.get("model") not in (None, man.model):
                raise _Fatal(f"{self.url} serves plant '{self.info['model']}', not '{man.model}' (--plant)")
            ts = self.info.get("Ts")
            if isinstance(ts, float) and abs(ts - man.Ts) > 1e-12 * max(1.0, man.Ts):
                raise _Fatal(f"{self.url}: the server's sample time is {ts:g} s, the model's {man.Ts:g} s")
        ids, refs, slices = [], [], {}
        names: list[str] = []
        for group in ("measurements", "outputs", "states", "measurements_true", "theta"):
            nodes = m.nodes(group)
            start = len(ids)
            for i, ref in enumerate(nodes):
                if ref is not None:
                    ids.append(nid(ref.node, f"{group}[{i}]"))
                    refs.append(ref)
                    names.append(f"{group}[{i}]")
            slices[group] = slice(start, len(ids))
        self.sample_index = None
        if m.sample is not None:
            self.sample_index = len(ids)
            ids.append(nid(m.sample.node, "sample"))
            refs.append(m.sample)
            names.append("sample")
        self.read_ids, self.read_refs, self.slices = ids, refs, slices
        self.input_ids = [nid(r.node, f"inputs[{i}]") for i, r in enumerate(m.nodes("inputs")) if r is not None]
        check = ids + self.input_ids
        dvs = await c.uaclient.read_attributes(check, ua.AttributeIds.Value)
        inputs = [s.name for s in man.signals("inputs")]
        labels = names + [f"inputs.{n}" for n in inputs]
        for label, node, dv in zip(labels, check, dvs):
            code = dv.StatusCode
            if code is not None and code.value in (ua.StatusCodes.BadNodeIdUnknown, ua.StatusCodes.BadNodeIdInvalid):
                raise _Fatal(f"{self.url}: node {node.to_string()} for {self._label(label)} does not exist ({m.source})")
        lockstep_step = m.step
        if lockstep_step is not None:
            self.step_ids = (nid(lockstep_step.object, "step.object"), nid(lockstep_step.method, "step.method"))
        if m.reset is not None:
            self.reset_ids = (nid(m.reset.object, "reset.object"), nid(m.reset.method, "reset.method"))

    def _label(self, label: str) -> str:
        group, _, rest = label.partition("[")
        if not rest:
            return label
        i = int(rest.rstrip("]"))
        names = list(self.manifest.theta) if group == "theta" else [s.name for s in self.manifest.signals(GROUPS[group])]
        present = [n for n, r in zip(names, self.mapping.nodes(group)) if r is not None]
        return f"{group}.{present[i] if i < len(present) else i}"

    async def read(self) -> list[Any]:
        from asyncua import ua

        return await self.client.uaclient.read_attributes(self.read_ids, ua.AttributeIds.Value)

    async def read_inputs(self) -> list[Any]:
        from asyncua import ua

        return await self.client.uaclient.read_attributes(self.input_ids, ua.AttributeIds.Value)

    async def write(self, raw: Sequence[float], step: bool) -> int | None:
        from asyncua import ua

        dvs = [ua.DataValue(ua.Variant(float(v), ua.VariantType.Double)) for v in raw]
        results = await self.client.uaclient.write_attributes(self.input_ids, dvs, ua.AttributeIds.Value)
        for i, r in enumerate(results):
            if not r.is_good():
                raise _Fatal(f"{self.url}: the server refused the command for input "
                             f"{self.manifest.signals('inputs')[i].name} ({self.input_ids[i].to_string()}): {r.name}")
        if step:
            return int(await self._call(self.step_ids))
        return None

    async def _call(self, ids: tuple[Any, Any] | None) -> Any:
        from asyncua import ua

        assert ids is not None
        req = ua.CallMethodRequest()
        req.ObjectId, req.MethodId = ids
        res = (await self.client.uaclient.call([req]))[0]
        if not res.StatusCode.is_good():
            raise _Fatal(f"{self.url}: method {ids[1].to_string()} failed: {res.StatusCode.name}")
        return res.OutputArguments[0].Value if res.OutputArguments else None

    async def reset(self) -> None:
        if self.reset_ids is None:
            raise _Fatal(f"{self.url}: --reset needs an rkctl plant-server (rig.Reset)")
        await self._call(self.reset_ids)

    async def sample_stamp(self) -> float | None:
        """UTC time [s] of the server's last step (the sample counter's source timestamp), if it has one."""
        from asyncua import ua

        if self.sample_index is None:
            return None
        dv = (await self.client.uaclient.read_attributes([self.read_ids[self.sample_index]], ua.AttributeIds.Value))[0]
        return _utc_seconds(dv.SourceTimestamp)

    async def close(self) -> None:
        c, self.client = self.client, None
        if c is not None:
            with contextlib.suppress(BaseException):
                await asyncio.wait_for(c.disconnect(), 2.0)
            with contextlib.suppress(BaseException):
                c.disconnect_socket()


def _certificate_uri(path: str | None) -> str | None:
    """The URI in a certificate's subject alternative names (the application URI it was issued for)."""
    if not path:
        return None
    from cryptography import x509

    data = open(path, "rb").read()
    try:
        cert = x509.load_pem_x509_certificate(data) if b"-----BEGIN" in data else x509.load_der_x509_certificate(data)
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        uris = san.get_values_for_type(x509.UniformResourceIdentifier)
    except Exception:
        return None
    return uris[0] if uris else None


def _connect_error(exc: BaseException, url: str, sec: Security) -> BaseException:
    """A connection failure as :class:`_Fatal` (retrying will not help) or a plain error (retry)."""
    if isinstance(exc, (_Fatal, KeyboardInterrupt, SystemExit, asyncio.CancelledError)):
        return exc
    name = _status_name(exc)
    text = " ".join(str(exc).split())
    if name in ("BadUserAccessDenied", "BadIdentityTokenRejected", "BadIdentityTokenInvalid"):
        who = f"user {sec.user!r}" if sec.user else "an anonymous session"
        hint = ": wrong user name or password" if sec.user else ": give --user and a password"
        return _Fatal(f"{url} refused {who} ({name}){hint}")
    if name in ("BadSecurityPolicyRejected", "BadSecurityModeRejected", "BadCertificateInvalid", "BadCertificateUntrusted",
                "BadSecurityChecksFailed", "BadCertificateUriInvalid"):
        return _Fatal(f"{url} rejected the secure channel ({name}); check --security, --certificate and the server's trust list")
    if "No matching endpoints" in text or "no matching endpoints" in text.lower():
        mode = "Basic256Sha256 Sign & Encrypt" if sec.mode == "encrypt" else "unencrypted"
        return _Fatal(f"{url} offers no {mode} endpoint (--security {'none' if sec.mode == 'encrypt' else 'encrypt'}?)")
    if "Server certificate mismatch" in text:
        return _Fatal(f"{url} presented another certificate than the pinned one (--server-certificate)")
    if isinstance(exc, (ConnectionError, OSError, asyncio.TimeoutError, TimeoutError)):
        return ConnectionError(f"{url}: {text or type(exc).__name__}")
    if name.startswith("Bad"):
        return ConnectionError(f"{url}: {name}")
    return ConnectionError(f"{url}: {type(exc).__name__}: {text}")


# --------------------------------------------------------------------------- the plant
@dataclass
class _Gap:
    first: int
    last: int
    t_start: float
    t_end: float


@dataclass
class _Stats:
    dropouts: dict[str, int] = field(default_factory=lambda: {k: 0 for k in ("absent", "status", "value", "stale")})
    fallback_samples: int = 0
    repeated_samples: int = 0
    reconnects: int = 0
    fallback_writes: int = 0
    gaps: list[_Gap] = field(default_factory=list)
    events: list[str] = field(default_factory=list)


class OpcUaPlant:
    """A plant behind an OPC UA server, as a :class:`rkctl.sim.PlantIO` (see the module docstring).

    Parameters
    ----------
    endpoint : str
        ``opc.tcp://HOST:PORT``.
    manifest : Manifest
        The generated model the server's plant follows.
    u_init : sequence (nu,)
        The command held before the first sample [input units] (the "last good command" of ``hold`` until one is written).
    mapping : NodeMap, optional
        Node ids (default: the plant-server layout, :func:`rkctl.rig.mapping.default_mapping`).
    security : Security
        Credentials and encryption.
    options : RigOptions
        Pacing, deadlines and patience.
    log : callable, optional
        ``log(line)`` for events (misses, lost and regained connections), at most a few lines per second.

    Attributes
    ----------
    Ts : float
        Sample time of the plant [s].
    period : float
        Wall-clock period of a sample, Ts/speed [s] (real time); 0 in lockstep.
    lockstep : bool
        Paced by the server's Step method.
    """

    def __init__(self, endpoint: str, manifest: Manifest, u_init: Sequence[float], *, mapping: NodeMap | None = None,
                 security: Security = Security(), options: RigOptions = RigOptions(), log: Any = None):
        parse_endpoint(endpoint, "ENDPOINT")
        security.check()
        options.check()
        safety = manifest.safety
        if safety is None:
            raise ValueError(f"model '{manifest.model}' declares no safe behaviour: add Plant(safety={{'fallback': 'safe' or 'hold', "
                             "'u_safe': [...]}) to its plant file and regenerate (a real rig needs its safe input)")
        quiet_asyncua()
        self.endpoint, self.manifest, self.safety, self.options = endpoint, manifest, safety, options
        self.mapping = mapping if mapping is not None else default_mapping(manifest)
        self.Ts = manifest.Ts
        self.inputs = manifest.signals("inputs")
        self.nm, self.nu = len(manifest.signals("measurements")), len(self.inputs)
        self._log = log or (lambda line: None)
        self._last_good = [float(v) for v in u_init]
        self._last_sent: list[float] | None = None
        self._n = 0
        self._t0: float | None = None
        self.stats = _Stats()
        self.timing: dict[str, list[Any]] = {c: [] for c in TIMING_COLUMNS}
        self.stopped_reason: str | None = None
        self.safe_written = False
        self._closed = False
        self._connected = False
        self._generation = 0
        self._aligned_generation = -1
        self._lost_since: float | None = None
        self._last_ok = time.monotonic()
        self._fatal: str | None = None
        self._reconnecting: concurrent.futures.Future[Any] | None = None
        self._last_log = 0.0
        self._cur: dict[str, Any] = {}
        self._io = _LoopThread()
        self._session = _Session(endpoint, manifest, self.mapping, security, options.io_timeout)
        try:
            self._first_connect()
        except BaseException:
            self._shutdown()
            raise
        info = self._session.info
        if options.lockstep is not None:
            self.lockstep = options.lockstep
        else:
            self.lockstep = info.get("mode") == "lockstep"
        if self.lockstep and self._session.step_ids is None:
            self._shutdown()
            raise RigError(f"{endpoint}: lockstep needs the server's step method (rig.Step, or \"step\" in the mapping file)")
        if info.get("mode") == "realtime" and options.lockstep:
            self._shutdown()
            raise RigError(f"{endpoint}: the server runs in real time; it has no lockstep step (drop --lockstep)")
        speed = options.speed if options.speed is not None else (info.get("speed") if isinstance(info.get("speed"), float) else 1.0)
        if options.speed is not None and isinstance(info.get("speed"), float) and not self.lockstep and abs(info["speed"] - options.speed) > 1e-9:
            self._shutdown()
            raise RigError(f"--speed {options.speed:g}: the server runs at speed {info['speed']:g}")
        self.speed = float(speed)
        self.period = 0.0 if self.lockstep else self.Ts / self.speed
        default_age = 1.5 * self.period
        m = self.mapping.max_age
        self.max_age = None if self.lockstep or m is None else (default_age if math.isnan(m) else m)
        if options.reset:
            try:
                self._io.call(self._session.reset(), options.io_timeout)
            except _Fatal as exc:
                self._shutdown()
                raise RigError(str(exc)) from None
            except (_Deadline, Exception) as exc:
                self._shutdown()
                raise RigError(f"{endpoint}: rig.Reset failed ({type(exc).__name__})") from None

    # -- connecting ----------------------------------------------------------------------
    def _first_connect(self) -> None:
        o = self.options
        t_end = time.monotonic() + o.connect_timeout
        delay = o.backoff[0]
        last = ""
        while True:
            try:
                self._io.call(self._session.open(), max(0.0, t_end - time.monotonic()) + o.io_timeout)
                self._connected = True
                self._generation += 1
                return
            except _Fatal as exc:
                raise RigError(str(exc)) from None
            except _Deadline:
                last = f"no answer within {o.connect_timeout:g} s"
            except Exception as exc:
                last = " ".join(str(exc).split()) or type(exc).__name__
            if time.monotonic() + delay > t_end:
                raise RigError(f"cannot connect to {self.endpoint} within {o.connect_timeout:g} s ({last})")
            time.sleep(delay)
            delay = min(2 * delay, o.backoff[1])

    async def _reconnect_loop(self) -> None:
        o = self.options
        delay = o.backoff[0]
        await self._session.close()
        while not self._closed:
            try:
                await asyncio.wait_for(self._session.open(), o.io_timeout + 5.0)
            except _Fatal as exc:
                self._fatal = str(exc)
                return
            except asyncio.CancelledError:
                raise
            except BaseException:
                await asyncio.sleep(delay)
                delay = min(2 * delay, o.backoff[1])
                continue
            self._generation += 1
            self.stats.reconnects += 1
            self._last_ok = time.monotonic()
            self._connected = True
            return

    def _lose(self, why: str) -> None:
        """The connection broke: count it, start reconnecting in the helper thread."""
        if self._connected:
            self._connected = False
            self._lost_since = time.monotonic()
            self._event(f"sample {self._n}: connection lost ({why}); reconnecting")
        if self._reconnecting is None or self._reconnecting.done():
            self._reconnecting = self._io.spawn(self._reconnect_loop())

    def _event(self, line: str) -> None:
        self.stats.events.append(line)
        now = time.monotonic()
        if now - self._last_log > 0.2 or "connection" in line:
            self._last_log = now
            self._log(line)

    def _check_alive(self) -> None:
        """Raise :class:`PlantStopped` when the connection cannot come back."""
        if self._fatal is not None:
            self.stopped_reason = self._fatal
            raise PlantStopped(self._fatal)
        if not self._connected and self._lost_since is not None and time.monotonic() - self._lost_since > self.options.give_up:
            self.stopped_reason = (f"the connection to {self.endpoint} has been lost since sample {self._gap_first()}; "
                                   f"no reconnect within {self.options.give_up:g} s")
            raise PlantStopped(self.stopped_reason)

    def _gap_first(self) -> int:
        return self.stats.gaps[-1].first if self.stats.gaps else self._n

    def _align(self, now: float) -> None:
        """Release times t0 + n·P, placed ``phase``·P after the server's steps when it publishes a sample counter."""
        P, n = self.period, self._n
        stamp = None
        with contextlib.suppress(Exception):
            stamp = self._io.call(self._session.sample_stamp(), self.options.io_timeout)
        if stamp is None:
            if self._t0 is None:
                self._t0 = now
            return
        wall = time.time()
        target = stamp + self.options.phase * P
        j = math.ceil((wall - target) / P)
        release = now + (target + j * P - wall)
        self._t0 = release - n * P

    # -- PlantIO ---------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Time of the current sample, n·Ts [s] (plant time)."""
        return self._n * self.Ts

    def _nan_reading(self) -> Reading:
        nan = math.nan
        return Reading(self.t, [nan] * self.nm)

    def read(self) -> Reading:
        """The measurements of sample n: paced, checked (status, timestamp), NaN where missing."""
        if self._closed:
            raise PlantStopped("the connection was closed")
        self._check_alive()
        o = self.options
        if self.lockstep:
            while not self._connected:  # the server paces the run: wait for it to come back
                self._check_alive()
                time.sleep(0.01)
            start = release = time.monotonic()
            deadline = math.inf
            if self._t0 is None:
                self._t0 = start
        else:
            now = time.monotonic()
            if self._connected and self._aligned_generation != self._generation:
                self._align(now)
                self._aligned_generation = self._generation
            if self._t0 is None:
                self._t0 = now
            release = self._t0 + self._n * self.period
            delay = release - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            start = time.monotonic()
            deadline = release + o.budget * self.period
        cur = self._cur = {"n": self._n, "release_s": release - self._t0, "start_late_ms": 1e3 * (start - release), "read_ms": math.nan,
                           "compute_ms": math.nan, "write_ms": math.nan, "cycle_ms": math.nan, "miss": "", "link": int(self._connected),
                           "fallback": 0, "dropouts": self.nm, "age_ms": math.nan, "server_sample": -1, "_start": start, "_deadline": deadline}
        for c in TIMING_COLUMNS:
            self.timing[c].append(cur[c])
        if not self._connected:
            return self._miss("link")
        if start > deadline:
            return self._miss("late")
        try:
            dvs = self._io.call(self._session.read(), min(deadline - start, o.io_timeout))
        except _Deadline:
            if time.monotonic() - self._last_ok >= o.io_timeout:  # a server that no longer answers at all
                self._lose(f"no answer for {o.io_timeout:g} s")
                return self._miss("link")
            return self._miss("read")
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            self._lose(" ".join(str(exc).split()) or type(exc).__name__)
            return self._miss("link")
        done = self._last_ok = time.monotonic()
        cur["read_ms"] = 1e3 * (done - start)
        cur["_read_done"] = done
        return self._reading(dvs, cur)

    def _reading(self, dvs: list[Any], cur: dict[str, Any]) -> Reading:
        s, now_utc = self._session, time.time()
        groups: dict[str, list[float] | None] = {}
        ages = []
        for group in ("measurements", "outputs", "states", "measurements_true", "theta"):
            refs = self.mapping.nodes(group)
            if not refs:
                groups[group] = None
                continue
            got = iter(zip(dvs[s.slices[group]], s.read_refs[s.slices[group]]))
            values = []
            for ref in refs:
                dv, r = next(got) if ref is not None else (None, None)
                v, why, age = classify(dv, r, now_utc, self.max_age if group == "measurements" else None)
                values.append(v)
                if group == "measurements":
                    if why != "ok":
                        self.stats.dropouts[why] += 1
                    if math.isfinite(age):
                        ages.append(age)
            groups[group] = values
        m = groups["measurements"] or [math.nan] * self.nm
        cur["dropouts"] = sum(1 for v in m if not math.isfinite(v))
        cur["age_ms"] = 1e3 * max(ages) if ages else math.nan
        if s.sample_index is not None:
            dv = dvs[s.sample_index]
            k = dv.Value.Value if dv.StatusCode.is_good() and dv.Value is not None else None
            if isinstance(k, int) and not isinstance(k, bool):
                prev = self.timing["server_sample"][-2] if len(self.timing["server_sample"]) > 1 else None
                if prev is not None and prev == k and not self.lockstep:
                    self.stats.repeated_samples += 1
                cur["server_sample"] = k
        self._sync(cur)
        t = self.t
        return Reading(t, m, groups["outputs"], groups["measurements_true"], groups["states"], groups["theta"])

    def _sync(self, cur: dict[str, Any]) -> None:
        """Copy the current sample's fields into the timing columns (its row is the last one)."""
        for c in TIMING_COLUMNS:
            self.timing[c][-1] = cur[c]

    def _miss(self, kind: str) -> Reading:
        """Sample n could not be read (``kind`` of :data:`MISS_KINDS`): its measurements are missing."""
        cur = self._cur
        cur["miss"] = kind
        cur["link"] = int(self._connected)
        if kind == "link":
            self._mark_gap()
        else:
            self._event(f"sample {self._n}: deadline missed ({kind})")
        self._sync(cur)
        return self._nan_reading()

    def _mark_gap(self) -> None:
        """Sample n belongs to a gap of the connection (a new one, or the one that ended at n − 1)."""
        gaps = self.stats.gaps
        t = time.monotonic()
        if gaps and gaps[-1].last >= self._n - 1:
            gaps[-1].last, gaps[-1].t_end = self._n, t
        else:
            gaps.append(_Gap(self._n, self._n, t, t))

    def fallback_command(self, lost: bool = False) -> list[float]:
        """The command of a sample that cannot be controlled: the safe input, or the last good command [input units].

        Parameters
        ----------
        lost : bool
            The connection is lost (the plant's ``lost_connection`` policy), rather than a deadline missed (``fallback``).
        """
        policy = self.safety.lost_connection if lost else self.safety.fallback
        return list(self.safety.u_safe) if policy == "safe" else list(self._last_good)

    def _send(self, u: Sequence[float], timeout: float, step: bool) -> None:
        raw = [r.to_server(v) for r, v in zip(self.mapping.nodes("inputs"), u) if r is not None]
        self._io.call(self._session.write(raw, step), timeout)
        self._last_sent = list(u)

    def _apply_fallback(self) -> list[float]:
        """Record the fallback for this sample and try to put it on the plant (best effort, within the io timeout)."""
        cur = self._cur
        fb = self.fallback_command(lost=cur["miss"] == "link")
        cur["fallback"] = 1
        self.stats.fallback_samples += 1
        if self._connected and self._last_sent != fb:
            try:
                self._send(fb, min(self.options.io_timeout, max(self.period, 0.05)), step=self.lockstep)
                self.stats.fallback_writes += 1
            except _Fatal as exc:
                self._fatal = str(exc)
            except KeyboardInterrupt:
                raise
            except BaseException as exc:
                self._lose(" ".join(str(exc).split()) or type(exc).__name__)
        return fb

    def write(self, u: Sequence[float]) -> list[float] | None:
        """Send u[n] (lockstep: and step the server); returns the fallback command when it was applied instead.

        Parameters
        ----------
        u : sequence (nu,)
            The controller's command [input units].
        """
        cur = self._cur
        now = time.monotonic()
        if "_read_done" in cur:
            cur["compute_ms"] = 1e3 * (now - cur["_read_done"])
        applied: list[float] | None = None
        try:
            if cur["miss"]:
                applied = self._apply_fallback()
            elif now > cur["_deadline"]:
                cur["miss"] = "compute"
                self._event(f"sample {self._n}: deadline missed (compute, {cur['compute_ms']:.1f} ms)")
                applied = self._apply_fallback()
            else:
                t_w = time.monotonic()
                timeout = self.options.io_timeout if self.lockstep else min(cur["_deadline"] - t_w, self.options.io_timeout)
                try:
                    self._send(u, timeout, step=self.lockstep)
                    self._last_ok = time.monotonic()
                    cur["write_ms"] = 1e3 * (self._last_ok - t_w)
                    self._last_good = list(u)
                except _Deadline:
                    cur["write_ms"] = 1e3 * (time.monotonic() - t_w)
                    if time.monotonic() - self._last_ok >= self.options.io_timeout:
                        cur["miss"] = "link"
                        self._mark_gap()
                        self._lose(f"no answer for {self.options.io_timeout:g} s")
                    else:
                        cur["miss"] = "write"
                        self._event(f"sample {self._n}: deadline missed (write)")
                    applied = self._apply_fallback()
                except _Fatal as exc:
                    self._fatal = str(exc)
                    cur["miss"] = "link"
                    applied = self.fallback_command(lost=True)
                except KeyboardInterrupt:
                    raise
                except BaseException as exc:
                    cur["write_ms"] = 1e3 * (time.monotonic() - t_w)
                    cur["miss"] = "link"
                    self._mark_gap()
                    self._lose(" ".join(str(exc).split()) or type(exc).__name__)
                    applied = self._apply_fallback()
            cur["cycle_ms"] = 1e3 * (time.monotonic() - cur["_start"])
            cur["link"] = int(self._connected) if cur["miss"] != "link" else 0
            self._sync(cur)
        finally:
            self._n += 1
        if applied is not None and list(applied) == [float(v) for v in u]:
            return None
        return applied

    def command_on_server(self) -> list[float]:
        """The command the server's input nodes hold now [input units] (one read; ``RigError`` if it fails)."""
        try:
            dvs = self._io.call(self._session.read_inputs(), self.options.io_timeout)
        except (_Deadline, Exception) as exc:
            raise RigError(f"{self.endpoint}: cannot read the inputs ({type(exc).__name__})") from None
        refs = [r for r in self.mapping.nodes("inputs") if r is not None]
        return [r.to_plant(float(dv.Value.Value)) if dv.StatusCode.is_good() else math.nan for r, dv in zip(refs, dvs)]

    def close(self, write_safe: bool = True) -> None:
        """Write the safe input (if connected), close the session, stop the helper thread. Idempotent.

        Parameters
        ----------
        write_safe : bool
            Send the plant's safe input first (default; a run always ends with it).
        """
        if self._closed:
            return
        self._closed = True
        if self._reconnecting is not None:
            self._reconnecting.cancel()
        if self._connected and write_safe:
            try:
                raw = [r.to_server(v) for r, v in zip(self.mapping.nodes("inputs"), self.safety.u_safe) if r is not None]
                self._io.call(self._session.write(raw, False), min(self.options.io_timeout, 2.0))
                self.safe_written = True
            except BaseException:
                self.safe_written = False
        self._shutdown()

    def _shutdown(self) -> None:
        self._closed = True
        with contextlib.suppress(BaseException):
            self._io.call(self._session.close(), 3.0)
        self._io.stop()

    # -- what happened ------------------------------------------------------------------
    def timing_columns(self, samples: int) -> dict[str, np.ndarray]:
        """Per-sample timing of the first ``samples`` samples, as columns (:data:`TIMING_COLUMNS`)."""
        out = {}
        for c in TIMING_COLUMNS:
            vals = self.timing[c][:samples]
            out[c] = np.array(vals, dtype=object if c == "miss" else float)
        return out

    def summary(self, samples: int) -> dict[str, Any]:
        """The rig section of ``summary.json``: mode, deadline misses, gaps, reconnects, latencies [ms]."""
        cols = self.timing_columns(samples)
        st = self.stats

        def stats_ms(key: str) -> dict[str, float | None]:
            v = [float(x) for x in cols[key] if math.isfinite(float(x))]
            if not v:
                return {"median": None, "p99": None, "max": None}
            return {"median": statistics.median(v), "p99": float(np.percentile(v, 99)), "max": max(v)}

        gaps = [{"first_sample": g.first, "last_sample": g.last, "samples": g.last - g.first + 1, "seconds": round(g.t_end - g.t_start, 6)}
                for g in st.gaps if g.first < samples]
        misses = {k: int(sum(1 for m in cols["miss"] if m == k)) for k in MISS_KINDS}
        return {
            "endpoint": self.endpoint,
            "mode": "lockstep" if self.lockstep else "realtime",
            "speed": None if self.lockstep else self.speed,
            "period_s": self.period if not self.lockstep else None,
            "budget_s": None if self.lockstep else self.options.budget * self.period,
            "max_age_s": self.max_age,
            "mapping": self.mapping.source,
            "security": self._session.security.mode,
            "user": self._session.security.user,
            "fallback": self.safety.fallback,
            "lost_connection": self.safety.lost_connection,
            "u_safe": list(self.safety.u_safe),
            "deadline_misses": sum(misses[k] for k in MISS_KINDS if k != "link"),
            "misses": misses,
            "lost_samples": misses["link"],
            "fallback_samples": int(sum(cols["fallback"])),
            "gaps": gaps,
            "reconnects": st.reconnects,
            "dropouts": dict(st.dropouts),
            "repeated_samples": st.repeated_samples,
            "read_ms": stats_ms("read_ms"),
            "compute_ms": stats_ms("compute_ms"),
            "write_ms": stats_ms("write_ms"),
            "cycle_ms": stats_ms("cycle_ms"),
            "start_late_ms": stats_ms("start_late_ms"),
            "safe_input_written": self.safe_written,
            "stopped": self.stopped_reason,
            "events": st.events[:200],
        }
