"""An OPC UA server laid out like a PLC, with a three-tank plant inside: the rig tests' independent counterpart.

Nothing here comes from rkctl: the server is plain asyncua, the plant is
:mod:`reference_tts` (the exact eq. 43-44, written apart from the generator)
in RK4 steps of 0.1 s, and the layout is a PLC's own::

    ns=2 (urn:example:plc)
      s=Tank1.Level, s=Tank2.Level, s=Tank3.Level   levels [cm] (Double), or [mm] (Int32) with level_type="Int32"
      s=Pump1.Flow, s=Pump2.Flow                    pump commands [ml/s] (Double), or (Int32) with pump_type="Int32"
      s=Cycle.Counter                               Int32, +1 per plant step
      s=Sim / s=Sim.Step()                          lockstep: one step per call

It runs in a thread of the test process (its own asyncio loop), on 127.0.0.1.
It records when it stepped and every command written, so a test can check the
client's account of its own timing against the server's.
"""

from __future__ import annotations

import asyncio
import datetime
import math
import threading
import time
from typing import Any, Sequence

import numpy as np
from reference_tts import tts_rk4

NS = "urn:example:plc"
_UNECE = {"cm": "CMT", "mm": "MMT", "ml/s": "40"}  # UN/CEFACT Rec. 20 common codes


def _eu(unit: str) -> Any:
    from asyncua import ua

    uid = 0
    for ch in _UNECE[unit]:
        uid = (uid << 8) | ord(ch)
    return ua.EUInformation(NamespaceUri="http://www.opcfoundation.org/UA/units/un/cefact", UnitId=uid,
                            DisplayName=ua.LocalizedText(unit), Description=ua.LocalizedText(unit))


class PlcServer:
    """A PLC-like OPC UA server around the exact three-tank plant (Ts = 1 s of plant time per step).

    Parameters
    ----------
    port : int
        TCP port on 127.0.0.1.
    x0 : sequence (3,)
        Initial levels [m].
    u0 : sequence (2,)
        Initial pump flows [m^3/s].
    period : float or None
        Real time: a step every ``period`` s; None: lockstep (``Sim.Step``).
    level_type, pump_type : {"Double", "Int32"}
        Tag types: Double levels in cm or Int32 levels in mm; pumps in ml/s.
    units : bool
        Declare EngineeringUnits on the tags.
    pumps_writable : bool
        Whether the pump tags accept writes (a read-only tag is a PLC misconfiguration).
    """

    def __init__(self, port: int, x0: Sequence[float], u0: Sequence[float], *, period: float | None = None, level_type: str = "Double",
                 pump_type: str = "Double", units: bool = True, pumps_writable: bool = True, extra_tags: bool = False):
        self.port, self.period = port, period
        self.level_type, self.pump_type, self.units, self.pumps_writable, self.extra_tags = level_type, pump_type, units, pumps_writable, extra_tags
        self.x = np.array(x0, float)
        self.u0 = [float(v) for v in u0]
        self.k = 0
        self.step_times: dict[int, float] = {}  # counter -> time.monotonic() of the step that published it
        self.writes: list[tuple[float, int, list[float]]] = []  # (time.monotonic(), counter at arrival, pump values [m^3/s])
        self.slow_reads: dict[int, float] = {}  # commands received -> delay [s] of the next level read (a slow reply)
        self.stalls: dict[int, float] = {}  # commands received -> delay [s] of the next plant step (a slow PLC cycle)
        self.restart_after: tuple[int, Sequence[float]] | None = None  # (commands, new x0): restart after that many commands
        self.dropout: tuple[int, int] | None = None  # counters [a, b): the level tags read Bad
        self.restarts = 0
        self.errors: list[str] = []
        self._tasks: set[Any] = set()
        self._spare: Any = None
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True, name="plc-server")
        self._server: Any = None
        self._tick: Any = None
        self._nodes: dict[str, Any] = {}

    @property
    def endpoint(self) -> str:
        return f"opc.tcp://127.0.0.1:{self.port}"

    # -- life cycle ---------------------------------------------------------------------
    def start(self) -> "PlcServer":
        self._thread.start()
        asyncio.run_coroutine_threadsafe(self._start(), self.loop).result(timeout=20)
        return self

    def stop(self) -> None:
        if self._thread.is_alive():
            asyncio.run_coroutine_threadsafe(self._stop(), self.loop).result(timeout=20)
            self.loop.call_soon_threadsafe(self.loop.stop)
            self._thread.join(timeout=10)

    def __enter__(self) -> "PlcServer":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    async def _build(self, x: Sequence[float], k: int) -> Any:
        """An initialised server with this PLC's tags at levels x [m] and counter k (not yet listening)."""
        from asyncua import Server, ua
        from asyncua.common.callback import CallbackType

        logging_quiet()
        srv = Server()
        await srv.init()
        srv.set_endpoint(self.endpoint)
        srv.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        idx = await srv.register_namespace(NS)
        obj = await srv.nodes.objects.add_object(ua.NodeId("Sim", idx), ua.QualifiedName("Sim", idx))
        lt = ua.VariantType.Int32 if self.level_type == "Int32" else ua.VariantType.Double
        pt = ua.VariantType.Int32 if self.pump_type == "Int32" else ua.VariantType.Double
        for i in range(3):
            await self._tag(obj, idx, f"Tank{i + 1}.Level", self._level(x[i]), lt, "mm" if lt == ua.VariantType.Int32 else "cm")
        for i in range(2):
            await self._tag(obj, idx, f"Pump{i + 1}.Flow", self._pump(self.u0[i]), pt, "ml/s", writable=self.pumps_writable)
        await self._tag(obj, idx, "Cycle.Counter", k, ua.VariantType.Int32, None)
        if self.extra_tags:
            await self._tag(obj, idx, "Plant.Name", "three tanks", ua.VariantType.String, None)
        if self.period is None:
            await obj.add_method(ua.NodeId("Sim.Step", idx), ua.QualifiedName("Step", idx), self._step_method, [], [ua.VariantType.Int32])
        srv.subscribe_server_callback(CallbackType.PreRead, self._pre_read)
        srv.subscribe_server_callback(CallbackType.PostWrite, self._post_write)
        return srv

    async def _start(self) -> None:
        srv, self._spare = (self._spare if self._spare is not None else await self._build(self.x, self.k)), None
        if self.restart_after is not None:  # built now: an asyncua server takes a second or two to initialise
            self._spare = await self._build(self.restart_after[1], 0)
        await srv.start()
        self._server = srv
        self.step_times[self.k] = time.monotonic()
        if self.period is not None:
            self._tick = asyncio.ensure_future(self._realtime())

    async def _stop(self) -> None:
        if self._tick is not None:
            self._tick.cancel()
            await asyncio.gather(self._tick, return_exceptions=True)
            self._tick = None
        if self._server is not None:
            await self._server.stop()
            self._server = None

    async def _restart(self, x0: Sequence[float]) -> None:
        """Close every connection and the port, lose the plant, listen again with the plant at ``x0`` and the counter at 0."""
        if self._tick is not None:
            self._tick.cancel()
            self._tick = None
        old, self._server = self._server, None
        await old.bserver.stop()  # every connection and the listening socket closed: the client sees the server gone
        self._tasks.add(asyncio.ensure_future(old.stop()))  # the rest of it (a second) meanwhile
        self.x, self.k, self.restarts = np.array(x0, float), 0, self.restarts + 1
        self.step_times.clear()
        try:
            await self._start()
        except Exception as exc:  # for the test's message
            self.errors.append(f"restart: {type(exc).__name__}: {exc}")
            raise

    # -- tags ---------------------------------------------------------------------------
    def _level(self, h: float) -> Any:
        return int(round(1000.0 * h)) if self.level_type == "Int32" else 100.0 * float(h)

    def _pump(self, q: float) -> Any:
        return int(round(1e6 * q)) if self.pump_type == "Int32" else 1e6 * float(q)

    async def _tag(self, parent: Any, idx: int, name: str, value: Any, vtype: Any, unit: str | None, writable: bool = False) -> None:
        from asyncua import ua

        var = await parent.add_variable(ua.NodeId(name, idx), ua.QualifiedName(name, idx), ua.Variant(value, vtype))
        if unit is not None and self.units:
            await var.add_property(ua.NodeId(f"{name}.EngineeringUnits", idx), "0:EngineeringUnits",
                                   ua.Variant(_eu(unit), ua.VariantType.ExtensionObject), datatype=ua.NodeId(ua.ObjectIds.EUInformation))
        if writable:
            await var.set_writable()
        self._nodes[name] = ua.NodeId(name, idx)

    def _pumps_now(self) -> list[float]:
        """The pump commands the tags hold [m^3/s]."""
        from asyncua import ua

        out = []
        for i in range(2):
            dv = self._server.iserver.aspace.read_attribute_value(self._nodes[f"Pump{i + 1}.Flow"], ua.AttributeIds.Value)
            out.append(1e-6 * float(dv.Value.Value))
        return out

    # -- the plant ----------------------------------------------------------------------
    async def _advance(self) -> int:
        from asyncua import ua

        u = np.clip(self._pumps_now(), 0.0, 1e-4)
        x = self.x
        for _ in range(10):  # 1 s of plant time in RK4 steps of 0.1 s on the exact model
            x = np.clip(tts_rk4(x, u, eps=0.0, h=0.1), 0.0, 0.6)
        self.x = x
        self.k += 1
        now = datetime.datetime.now(datetime.timezone.utc)
        bad = self.dropout is not None and self.dropout[0] <= self.k < self.dropout[1]
        lt = ua.VariantType.Int32 if self.level_type == "Int32" else ua.VariantType.Double
        write = self._server.write_attribute_value
        for i in range(3):
            dv = (ua.DataValue(StatusCode=ua.StatusCode(ua.StatusCodes.BadCommunicationError), SourceTimestamp=now, ServerTimestamp=now) if bad
                  else ua.DataValue(ua.Variant(self._level(self.x[i]), lt), SourceTimestamp=now, ServerTimestamp=now))
            await write(self._nodes[f"Tank{i + 1}.Level"], dv)
        await write(self._nodes["Cycle.Counter"], ua.DataValue(ua.Variant(self.k, ua.VariantType.Int32), SourceTimestamp=now, ServerTimestamp=now))
        self.step_times[self.k] = time.monotonic()
        return self.k

    async def _step_method(self, parent: Any) -> list[Any]:
        from asyncua import ua

        return [ua.Variant(await self._advance(), ua.VariantType.Int32)]

    async def _realtime(self) -> None:
        t_next = self.loop.time() + self.period
        while True:
            await asyncio.sleep(max(0.0, t_next - self.loop.time()))
            stall = self.stalls.pop(len(self.writes), 0.0)
            if stall:  # this cycle runs late, and every later one with it
                await asyncio.sleep(stall)
                t_next += stall
            await self._advance()
            t_next += self.period

    async def _pre_read(self, event: Any, dispatcher: Any) -> None:
        if len(self.writes) in self.slow_reads and any(r.NodeId == self._nodes["Tank1.Level"] for r in event.request_params.NodesToRead):
            await asyncio.sleep(self.slow_reads.pop(len(self.writes)))

    async def _post_write(self, event: Any, dispatcher: Any) -> None:
        ids = [self._nodes["Pump1.Flow"], self._nodes["Pump2.Flow"]]
        nodes = [w.NodeId for w in event.request_params.NodesToWrite]
        if any(n in ids for n in nodes) and all(r.is_good() for r in event.response_params):
            self.writes.append((time.monotonic(), self.k, self._pumps_now()))
            if self.restart_after is not None and len(self.writes) == self.restart_after[0]:
                x0, self.restart_after = self.restart_after[1], None
                self._tasks.add(asyncio.ensure_future(self._restart(x0)))  # a reference: a task nobody holds may be collected


def logging_quiet() -> None:
    import logging

    logging.getLogger("asyncua").setLevel(logging.ERROR)


def mapping(level_type: str = "Double", units: bool = True, lockstep: bool = False) -> dict[str, Any]:
    """The rkctl mapping file of this PLC's layout (levels and pumps converted by their units)."""
    lu = "mm" if level_type == "Int32" else "cm"
    lvl = [{"node": f"s=Tank{i}.Level", "unit": lu} for i in (1, 2, 3)]
    m = {"namespace": NS,
         "inputs": {"u1": {"node": "s=Pump1.Flow", "unit": "ml/s"}, "u2": {"node": "s=Pump2.Flow", "unit": "ml/s"}},
         "measurements": {"m1": lvl[0], "m2": lvl[1], "m3": lvl[2]},
         "outputs": {"y1": lvl[0], "y2": lvl[1]},
         "sample": "s=Cycle.Counter"}
    if lockstep:
        m["step"] = {"object": "s=Sim", "method": "s=Sim.Step"}
    return m


def finite(values: Sequence[float]) -> bool:
    return all(math.isfinite(v) for v in values)
