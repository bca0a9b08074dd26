"""The plant-server's address space: one AnalogItem per signal (unit, range, description), the rig's nodes and methods.

Node ids are :func:`rkctl.rig.protocol.node_name`'s, in the namespace
:func:`rkctl.rig.protocol.namespace_uri` of the model::

    Objects/<model>/
        inputs/         inputs.<u>            Double, writable   actuator commands
        measurements/   measurements.<m>      Double             sensor readings (noise, sensor faults)
        outputs/        outputs.<y>           Double             true controlled outputs
        truth/          truth.states.<x>, truth.measurements.<m>, truth.theta.<p>
        rig/            rig.model, rig.mode, rig.speed, rig.Ts [s], rig.sample (n), rig.time [s];
                        methods rig.Step() / rig.Step(count) -> n (lockstep), rig.Reset() -> 0
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

from rkctl.model.manifest import Manifest, SignalInfo
from rkctl.rig.protocol import eu_information, namespace_uri, node_name

__all__ = ["AddressSpace"]


class AddressSpace:
    """The nodes of one plant-server, built into an asyncua ``Server`` (:meth:`build`).

    Parameters
    ----------
    server : asyncua.Server
        The initialised server.
    manifest : Manifest
        The model served.

    Attributes
    ----------
    ids : dict
        String node id (``inputs.u1``, ``rig.sample``, ...) -> asyncua ``NodeId``.
    """

    def __init__(self, server: Any, manifest: Manifest):
        self.server, self.manifest = server, manifest
        self.ids: dict[str, Any] = {}
        self.idx = 0

    async def variable(self, parent: Any, node_id: str, s: SignalInfo | None, value: Any, *, writable: bool = False,
                       vtype: Any = None, description: str = "") -> Any:
        """Add a variable: an AnalogItem (Double, EngineeringUnits, EURange) for a signal ``s``, else a plain one of ``vtype``."""
        from asyncua import ua
        from asyncua.common.instantiate_util import instantiate

        idx = self.idx
        nid = ua.NodeId(node_id, idx)
        name = node_id.rsplit(".", 1)[-1]
        if s is None:
            var = await parent.add_variable(nid, ua.QualifiedName(name, idx), ua.Variant(value, vtype))
        else:
            analog = self.server.get_node(ua.NodeId(ua.ObjectIds.AnalogItemType))
            var = (await instantiate(parent, analog, nodeid=nid, bname=ua.QualifiedName(name, idx), dname=ua.LocalizedText(name),
                                     idx=idx, instantiate_optional=False))[0]
            await var.write_attribute(ua.AttributeIds.DataType, ua.DataValue(ua.Variant(ua.NodeId(ua.ObjectIds.Double), ua.VariantType.NodeId)))
            await var.write_value(ua.Variant(float(value), ua.VariantType.Double))
            eurange = await var.get_child(["0:EURange"])
            lo = s.lo if math.isfinite(s.lo) else -math.inf
            hi = s.hi if math.isfinite(s.hi) else math.inf
            await eurange.write_value(ua.Variant(ua.Range(Low=lo, High=hi), ua.VariantType.ExtensionObject))
            await var.add_property(ua.NodeId(f"{node_id}.EngineeringUnits", idx), "0:EngineeringUnits",
                                   ua.Variant(eu_information(s.unit), ua.VariantType.ExtensionObject),
                                   datatype=ua.NodeId(ua.ObjectIds.EUInformation))
            description = description or s.description
        if description:
            await var.write_attribute(ua.AttributeIds.Description, ua.DataValue(ua.Variant(ua.LocalizedText(description), ua.VariantType.LocalizedText)))
        if writable:
            await var.set_writable()
        self.ids[node_id] = nid
        return var

    async def build(self, *, mode: str, speed: float, u: Sequence[float], step: Callable[..., Any] | None, reset: Callable[..., Any]) -> None:
        """Every node of the layout.

        Parameters
        ----------
        mode : {"lockstep", "realtime"}
            Published as ``rig.mode``.
        speed : float
            Published as ``rig.speed`` [-].
        u : sequence (nu,)
            Initial values of the inputs [input units].
        step : callable or None
            The ``rig.Step`` method (lockstep only).
        reset : callable
            The ``rig.Reset`` method.
        """
        from asyncua import ua

        srv, man = self.server, self.manifest
        idx = self.idx = await srv.register_namespace(namespace_uri(man.model))
        root = await srv.nodes.objects.add_object(ua.NodeId(man.model, idx), ua.QualifiedName(man.model, idx))
        groups = {g: await root.add_object(ua.NodeId(g, idx), ua.QualifiedName(g, idx)) for g in ("inputs", "measurements", "outputs", "truth", "rig")}
        for s, v in zip(man.signals("inputs"), u):
            await self.variable(groups["inputs"], node_name("inputs", s.name), s, v, writable=True)
        for g in ("measurements", "outputs"):
            for s in man.signals(g):
                await self.variable(groups[g], node_name(g, s.name), s, 0.0)
        truth = groups["truth"]
        sub = {g: await truth.add_object(ua.NodeId(f"truth.{g}", idx), ua.QualifiedName(g, idx)) for g in ("states", "measurements", "theta")}
        for s in man.signals("states"):
            await self.variable(sub["states"], node_name("states", s.name), s, 0.0)
        for s in man.signals("measurements"):
            await self.variable(sub["measurements"], node_name("measurements_true", s.name), s, 0.0, description=f"noise-free {s.description}")
        for p in man.theta_info:
            await self.variable(sub["theta"], node_name("theta", p.name), p, p.value, description=f"true {p.description}")
        await self._rig(groups["rig"], mode, speed, step, reset)

    async def _rig(self, rig: Any, mode: str, speed: float, step: Callable[..., Any] | None, reset: Callable[..., Any]) -> None:
        from asyncua import ua

        idx, man, V = self.idx, self.manifest, ua.VariantType
        await self.variable(rig, "rig.model", None, man.model, vtype=V.String, description="model served")
        await self.variable(rig, "rig.mode", None, mode, vtype=V.String,
                            description="lockstep: one sample per rig.Step call; realtime: one sample every Ts/speed s")
        await self.variable(rig, "rig.speed", None, float(speed), vtype=V.Double, description="real time scaled by [-]")
        await self.variable(rig, "rig.Ts", None, float(man.Ts), vtype=V.Double, description="sample time of the plant [s]")
        await self.variable(rig, "rig.sample", None, 0, vtype=V.Int64, description="sample index n of the published values")
        await self.variable(rig, "rig.time", None, 0.0, vtype=V.Double, description="plant time n*Ts of the published values [s]")
        if step is not None:
            await rig.add_method(ua.NodeId("rig.Step", idx), ua.QualifiedName("Step", idx), step, [], [V.Int64])
        await rig.add_method(ua.NodeId("rig.Reset", idx), ua.QualifiedName("Reset", idx), reset, [], [V.Int64])
