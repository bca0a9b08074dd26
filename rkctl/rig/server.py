"""The true-plant simulator served over OPC UA (``rkctl plant-server``).

One asyncua server around :func:`rkctl.runner.simulated_plant` (the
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
monotonic clock with whatever the inputs hold (zero-order hold). A written
input that is not a finite number is ignored (the previous command is held)
and counted; values beyond the bounds are clipped by the actuator.
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime
import hmac
import math
import signal
from typing import Any, Callable, Sequence

from rkctl.model.manifest import Manifest
from rkctl.rig.protocol import node_name, parse_endpoint, quiet_asyncua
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

    async def _step_method(self, parent: Any) -> list[Any]:
        from asyncua import ua

        return [ua.Variant(await self._advance(), ua.VariantType.Int64)]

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
        space = AddressSpace(self._server, self.manifest)
        await space.build(mode=self.mode, speed=self.config.speed, u=self._u, step=self._step_method if self.config.lockstep else None,
                          reset=self._reset_method)
        self._ids = space.ids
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
            raise ValueError(f"ServerConfig.endpoint: cannot listen on {host}:{port} ({exc.strerror or exc})") from None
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
