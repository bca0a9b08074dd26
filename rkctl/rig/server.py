"""The true-plant simulator served over OPC UA (``rkctl plant-server``).

One asyncua server around :meth:`rkctl.runner.ResolvedRun.simulated_plant` (the
:class:`~rkctl.sim.PlantSimulator` and :class:`~rkctl.sim.Sensors` that
``rkctl run`` uses, with the case's parameters, noise seed and fault), its
nodes laid out by :mod:`rkctl.rig.server_nodes`.

Every signal variable is an AnalogItemType with ``EngineeringUnits``
(EUInformation, UNECE code where rkctl knows the unit) and ``EURange`` (its
declared bounds). Each sample is published with one source timestamp (the
server's UTC clock at the step); a measurement that is NaN (a sensor dropout)
is published with status ``BadSensorFailure``.

Pacing: ``lockstep`` advances one sample per ``rig.Step`` call, applying the
inputs the client wrote; ``realtime`` advances every Ts/speed seconds of the
monotonic clock with whatever the inputs hold (zero-order hold).

Secure by default (:mod:`rkctl.rig.access`, :mod:`rkctl.rig.guard`): only the
run's owner (the token file) and known users may write the inputs or call
``rig.Step`` / ``rig.Reset``, anonymous sessions only read; a non-loopback
endpoint needs encryption and users; written inputs outside their bounds or
not finite are refused (``BadOutOfRange``); a watchdog applies the safe input
when commands stop.
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime
import logging
import math
import signal
import socket
import sys
from typing import Any, Callable, Sequence

from rkctl.model.manifest import Manifest
from rkctl.rig.access import PlantUsers, ReadOnlyAnonymous, remove_token, write_token
from rkctl.rig.guard import InputGuard
from rkctl.rig.protocol import node_name, parse_endpoint, quiet_asyncua, token_path
from rkctl.rig.server_config import ServerConfig, ServerCounters
from rkctl.rig.server_nodes import AddressSpace
from rkctl.sim.plant_io import Reading, SimulatedPlant

__all__ = ["PlantServer", "serve"]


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
        self.token_file = config.token_file or str(token_path(config.endpoint))
        self._token = ""
        self.guard: InputGuard | None = None

    @property
    def command(self) -> list[float]:
        """The command the plant holds now [input units]."""
        return list(self._u)

    @property
    def mode(self) -> str:
        """``lockstep`` or ``realtime``."""
        return "lockstep" if self.config.lockstep else "realtime"

    # -- the plant ---------------------------------------------------------------------
    def _command(self) -> list[float]:
        """The inputs as the client left them; a value that is not a finite number holds the previous command."""
        u = []
        for s, prev in zip(self.inputs, self._u):
            dv = self._server.read_attribute_value(self._ids[node_name("inputs", s.name)])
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
        for group, signals, values in (("measurements", man.signals("measurements"), rd.m), ("outputs", man.signals("outputs"), rd.y),
                                       ("states", man.signals("states"), rd.x), ("measurements_true", man.signals("measurements"), rd.m_true),
                                       ("theta", man.theta_info, rd.theta)):
            for s, v in zip(signals, values or ()):
                await write(ids[node_name(group, s.name)], dv(v))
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

    async def _step_method(self, parent: Any, *args: Any) -> Any:
        """``rig.Step()``: one sample; ``rig.Step(count)``: ``count`` samples (1 to 100000); else a Bad status."""
        from asyncua import ua

        if len(args) > 1:
            return ua.StatusCode(ua.StatusCodes.BadTooManyArguments)
        count = args[0].Value if args else 1
        if isinstance(count, bool) or not isinstance(count, int):
            return ua.StatusCode(ua.StatusCodes.BadInvalidArgument)
        if not 1 <= count <= 100_000:
            return ua.StatusCode(ua.StatusCodes.BadOutOfRange)
        n = self._n
        for _ in range(count):
            n = await self._advance()
        return [ua.Variant(n, ua.VariantType.Int64)]

    async def _reset_method(self, parent: Any) -> list[Any]:
        from asyncua import ua

        self.plant = self.make_plant()
        self._n = 0
        self._u = list(self.u_init)
        for s, v in zip(self.inputs, self._u):
            await self._server.write_attribute_value(self._ids[node_name("inputs", s.name)], ua.DataValue(ua.Variant(v, ua.VariantType.Double)))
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

        cfg = self.config
        srv = Server(user_manager=PlantUsers(cfg.users or {}, self._token))
        await srv.init()
        srv.set_endpoint(cfg.endpoint)
        srv.set_server_name(f"rkctl plant-server ({self.manifest.model})")
        await srv.set_application_uri("urn:rkctl:plant-server")
        policies = {
            "none": [ua.SecurityPolicyType.NoSecurity],
            "encrypt": [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt],
            "both": [ua.SecurityPolicyType.NoSecurity, ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt],
        }[cfg.security]
        srv.set_security_policy(policies, permission_ruleset=ReadOnlyAnonymous())
        if cfg.certificate and cfg.private_key:
            await srv.load_certificate(cfg.certificate)
            await srv.load_private_key(cfg.private_key)
        srv.set_identity_tokens([ua.UserNameIdentityToken] if cfg.users else [ua.AnonymousIdentityToken, ua.UserNameIdentityToken])
        return srv

    def _check_port(self) -> None:
        """One line, before anything is built, when the port is taken."""
        host, port = parse_endpoint(self.config.endpoint)
        try:
            with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind((host, port))
        except OSError as exc:
            raise ValueError(f"ServerConfig.endpoint: cannot listen on {host}:{port} ({exc.strerror or exc})") from None

    async def _serve(self, ready: Callable[[str], None] | None) -> None:
        """Listen until stopped: the real-time steps and the watchdog as tasks."""
        try:
            await self._server.start()
        except OSError as exc:
            host, port = parse_endpoint(self.config.endpoint)
            raise ValueError(f"ServerConfig.endpoint: cannot listen on {host}:{port} ({exc.strerror or exc})") from None
        if ready is not None:
            pace = "lockstep" if self.config.lockstep else f"real time x{self.config.speed:g} (Ts/speed = {self.Ts / self.config.speed:g} s)"
            ready(f"plant-server: {self.manifest.model} on {self.config.endpoint}, {pace}, security {self.config.security}"
                  + (", user/password" if self.config.users else "") + f", watchdog {self.guard.watchdog:g} s, owner token {self.token_file}")
        tasks = [asyncio.ensure_future(self._stop.wait()), asyncio.ensure_future(self.guard.run(self._server))]
        if not self.config.lockstep:
            tasks.append(asyncio.ensure_future(self._realtime()))
        await asyncio.wait(tasks, timeout=self.config.duration, return_when=asyncio.FIRST_COMPLETED)
        self._stop.set()
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    async def _run_until_stopped(self, ready: Callable[[str], None] | None) -> None:
        loop = asyncio.get_running_loop()
        handled = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.add_signal_handler(sig, self._stop.set)
                handled.append(sig)
        try:
            await self._serve(ready)
        finally:
            for sig in handled:
                loop.remove_signal_handler(sig)
            with contextlib.suppress(Exception):
                await self._server.stop()

    async def run(self, ready: Callable[[str], None] | None = None) -> ServerCounters:
        """Serve until :meth:`stop`, SIGINT/SIGTERM, or the configured duration; returns the counters.

        Parameters
        ----------
        ready : callable, optional
            Called with a one-line description once the endpoint listens.
        """
        from asyncua.common.callback import CallbackType

        self._check_port()
        self._token = write_token(self.token_file)
        try:
            self._server = await self._make_server()
            space = AddressSpace(self._server, self.manifest)
            await space.build(mode=self.mode, speed=self.config.speed, u=self._u, step=self._step_method if self.config.lockstep else None,
                              reset=self._reset_method)
            self._ids = space.ids
            safety = self.manifest.safety
            self.guard = InputGuard(self.inputs, [self._ids[node_name("inputs", s.name)] for s in self.inputs],
                                    safety.u_safe if safety is not None else self.u_init, self.config.watchdog_s(self.Ts),
                                    lambda line: print(line, file=sys.stderr, flush=True))
            self._server.subscribe_server_callback(CallbackType.PreWrite, self.guard.pre_write)
            self._server.subscribe_server_callback(CallbackType.PostWrite, self.guard.post_write)
            await self._publish(self.plant.read())
            await self._run_until_stopped(ready)
        finally:
            remove_token(self.token_file, self._token)
        self.counters.watchdog_trips = self.guard.trips if self.guard is not None else 0
        self.counters.rejected_commands += self.guard.refused if self.guard is not None else 0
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
    logging.getLogger("asyncua.server.uaprocessor").setLevel(logging.CRITICAL)  # refused requests are the client's to report
    return asyncio.run(PlantServer(manifest, make_plant, config, u_init).run(ready))
