"""Which OPC UA node carries which signal: the plant-server's layout, or a mapping file for a real server.

By default a client expects the layout ``rkctl plant-server`` serves: one
variable per signal in the namespace ``urn:rkctl:rig:<model>``, its string
node id the signal's group and name (``inputs.u1``, ``measurements.m1``,
``outputs.y1``, ``truth.states.h1``, ``truth.measurements.m1``,
``truth.theta.az13``), and the rig's own nodes under ``rig.`` (``rig.sample``,
``rig.Step``, ...). A real server has its own node ids; a mapping file (JSON)
names them::

    {
      "namespace": "urn:example:plc",
      "inputs": {"u1": "s=Pump1.Flow", "u2": {"node": "ns=3;s=Pump2.Flow", "scale": 1e-6}},
      "measurements": {"m1": "s=Tank1.Level", "m2": "s=Tank2.Level", "m3": null},
      "outputs": {"y1": "s=Tank1.Level", "y2": "s=Tank2.Level"},
      "sample": "s=Cycle.Counter",
      "max_age": 2.0
    }

Keys:

``namespace`` (optional)
    Namespace URI of node ids written without ``ns=``/``nsu=`` (e.g. ``s=Tank1.Level``);
    resolved to its index on the server at connect time.
``inputs`` (required: every input)
    Writable variables of the actuator commands.
``measurements`` (required: every measurement)
    Readable variables; ``null`` for a channel the server does not have (read as missing).
``outputs``, ``states``, ``measurements_true``, ``theta`` (optional)
    True outputs, states, noise-free measurements and uncertain parameters,
    where the server knows them (a simulator); recorded as NaN otherwise.
``sample`` (optional)
    An integer variable the server advances once per sample: its source
    timestamp aligns the client's clock to the server's, and a value that did
    not advance marks a repeated sample.
``step`` (optional)
    ``{"object": ID, "method": ID}``: a method that advances the plant one
    sample (lockstep).
``max_age`` (optional)
    A value whose source timestamp is older than this [s] is stale (a
    dropout); ``null`` disables the check. Default: 1.5 sample periods.

Each node is a node id text (``ns=2;s=Tank1.Level``, ``nsu=urn:x;i=17``,
``i=2258``) or an object ``{"node": ID, ...}`` with

- ``"scale": a, "offset": b``: the rkctl value is a·raw + b (raw: the
  server's number), and a command u is written as (u − b)/a; or
- ``"unit": "cm"``: the server's unit, converted to the signal's (a from the
  two units, b = 0); the node's own EngineeringUnits, where it declares them,
  must name it;
- ``"quantum": q``: the server's resolution [server units] (an integer tag
  has q = 1 without saying so): recorded, and handed to the sensor FDI so that
  a reading that repeats because it is quantised is not taken for a stuck sensor.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Mapping

from rkctl.fmi.units import conversion
from rkctl.model.manifest import Manifest
from rkctl.rig.protocol import RIG_NODES, namespace_uri, node_name

__all__ = ["NodeRef", "MethodRef", "NodeMap", "GROUPS", "default_mapping", "load_mapping", "parse_mapping", "signal_units"]

#: Signal groups a mapping may name, and the manifest group whose names they use.
GROUPS: Mapping[str, str] = {
    "inputs": "inputs",
    "measurements": "measurements",
    "outputs": "outputs",
    "states": "states",
    "measurements_true": "measurements",
    "theta": "theta",
}

_ID = re.compile(r"^(?:(?:ns=\d+|nsu=[^;]+);)?(?:s=.+|i=\d+|g=[0-9a-fA-F-]{36}|b=.+)$")
_KEYS = {"namespace", "max_age", "sample", "step", *GROUPS}


@dataclass(frozen=True)
class NodeRef:
    """One variable on the server and its conversion to rkctl's units.

    Attributes
    ----------
    node : str
        Node id text: ``ns=2;s=Tank1.Level``, ``nsu=URI;i=17``, or ``s=...`` in the mapping's namespace.
    scale, offset : float
        rkctl value = scale·raw + offset (raw: the server's number) [signal unit per server unit, signal unit].
    unit : str or None
        The server's unit, where the mapping names it (``scale`` then converts from it).
    quantum : float or None
        The server's resolution [server units], where the mapping declares it.
    """

    node: str
    scale: float = 1.0
    offset: float = 0.0
    unit: str | None = None
    quantum: float | None = None

    def to_plant(self, raw: float) -> float:
        """The server's number as a value in the signal's unit."""
        return self.scale * raw + self.offset

    def to_server(self, value: float) -> float:
        """A value in the signal's unit as the server's number."""
        return (value - self.offset) / self.scale


@dataclass(frozen=True)
class MethodRef:
    """A method on the server: its object and the method node.

    Attributes
    ----------
    object, method : str
        Node id texts.
    """

    object: str
    method: str


@dataclass(frozen=True)
class NodeMap:
    """Where each signal lives on the server.

    Attributes
    ----------
    namespace : str or None
        Namespace URI of node ids given without one.
    groups : dict
        Group name (:data:`GROUPS`) -> one :class:`NodeRef` or None per signal, in manifest order.
    sample : NodeRef or None
        The server's sample counter.
    step, reset : MethodRef or None
        Lockstep trigger; restart of a simulated plant.
    rig : dict
        The plant-server's description nodes (:data:`RIG_NODES`); empty for a real server.
    max_age : float or None
        Stale after this many seconds [s]; None: no check; NaN: the default (1.5 sample periods).
    source : str
        Where the mapping came from (``plant-server layout`` or the file).
    """

    namespace: str | None
    groups: Mapping[str, tuple[NodeRef | None, ...]]
    sample: NodeRef | None = None
    step: MethodRef | None = None
    reset: MethodRef | None = None
    rig: Mapping[str, NodeRef] = field(default_factory=dict)
    max_age: float | None = math.nan
    source: str = "plant-server layout"

    def nodes(self, group: str) -> tuple[NodeRef | None, ...]:
        """The nodes of ``group`` (all None when the mapping does not name it)."""
        return self.groups.get(group, ())


def _names(manifest: Manifest, group: str) -> list[str]:
    return [n for n, _ in signal_units(manifest, group)]


def signal_units(manifest: Manifest, group: str) -> list[tuple[str, str]]:
    """(name, unit) of each signal of a mapping group (:data:`GROUPS`), in manifest order."""
    if group == "theta":
        return [(p.name, p.unit) for p in manifest.theta_info]
    return [(s.name, s.unit) for s in manifest.signals(GROUPS[group])]


def default_mapping(manifest: Manifest) -> NodeMap:
    """The layout ``rkctl plant-server`` serves for this model (node ids from the signal names).

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    """
    groups = {g: tuple(NodeRef("s=" + node_name(g, n)) for n in _names(manifest, g)) for g in GROUPS}
    return NodeMap(
        namespace=namespace_uri(manifest.model), groups=groups, sample=NodeRef("s=rig.sample"),
        step=MethodRef("s=rig", "s=rig.Step"), reset=MethodRef("s=rig", "s=rig.Reset"),
        rig={k: NodeRef(f"s=rig.{k}") for k in RIG_NODES},
    )


_NODE_KEYS = ("node", "scale", "offset", "unit", "quantum")


def _number(value: Any, where: str, default: float) -> float:
    v = value if value is not None else default
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def _node(value: Any, where: str, signal_unit: str | None = None) -> NodeRef:
    if isinstance(value, str):
        value = {"node": value}
    if not isinstance(value, Mapping):
        raise ValueError(f"{where}: expected a node id text (e.g. 'ns=2;s=Tank1.Level') or {{\"node\": ..., \"scale\": ..., \"offset\": ...}}, got {value!r}")
    unknown = sorted(set(value) - set(_NODE_KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(map(str, unknown))} (allowed: {', '.join(_NODE_KEYS)})")
    node = value.get("node")
    if not isinstance(node, str) or not _ID.match(node.strip()):
        raise ValueError(f"{where}.node: expected a node id text such as 'ns=2;s=Tank1.Level', 'nsu=urn:x;i=17' or 's=Name', got {node!r}")
    scale, offset = _number(value.get("scale"), f"{where}.scale", 1.0), _number(value.get("offset"), f"{where}.offset", 0.0)
    if scale == 0.0:
        raise ValueError(f"{where}.scale: must not be 0")
    unit = value.get("unit")
    if unit is not None:
        if not isinstance(unit, str) or not unit.strip():
            raise ValueError(f"{where}.unit: expected a unit text such as 'cm' or 'ml/s', got {unit!r}")
        if "scale" in value or "offset" in value:
            raise ValueError(f"{where}: give unit (converted) or scale/offset, not both")
        factor = conversion(unit, signal_unit) if signal_unit else None
        if factor is None:
            raise ValueError(f"{where}.unit: {unit!r} cannot be converted to the signal's unit {signal_unit!r}")
        scale = factor
    quantum = value.get("quantum")
    if quantum is not None and (isinstance(quantum, bool) or not isinstance(quantum, (int, float)) or not 0 < quantum < math.inf):
        raise ValueError(f"{where}.quantum: expected the server's resolution, a number > 0 [server units], got {quantum!r}")
    return NodeRef(node.strip(), scale, offset, unit.strip() if unit else None, float(quantum) if quantum is not None else None)


def parse_mapping(data: Any, manifest: Manifest, source: str = "mapping") -> NodeMap:
    """A mapping (parsed JSON) checked against the model; ``ValueError`` naming the key otherwise.

    Parameters
    ----------
    data : mapping
        The parsed file (see the module docstring).
    manifest : Manifest
        The generated model whose signals it maps.
    source : str
        Name used in messages (the file name).
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}: expected a JSON object with 'inputs' and 'measurements', got {type(data).__name__}")
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {', '.join(map(str, unknown))} (allowed: {', '.join(sorted(_KEYS))})")
    ns = data.get("namespace")
    if ns is not None and (not isinstance(ns, str) or not ns):
        raise ValueError(f"{source}: namespace: expected a namespace URI text, got {ns!r}")
    groups: dict[str, tuple[NodeRef | None, ...]] = {}
    for group in GROUPS:
        sigs = signal_units(manifest, group)
        names = [n for n, _ in sigs]
        if group not in data:
            if group in ("inputs", "measurements"):
                raise ValueError(f"{source}: {group}: required ({', '.join(names)} of model '{manifest.model}')")
            continue
        entries = data[group]
        if not isinstance(entries, Mapping):
            raise ValueError(f"{source}: {group}: expected an object of signal name -> node id, got {type(entries).__name__}")
        extra = sorted(set(entries) - set(names))
        if extra:
            raise ValueError(f"{source}: {group}.{extra[0]}: not one of the {group} of model '{manifest.model}' ({', '.join(names)})")
        if group in ("inputs", "measurements"):
            missing = [n for n in names if n not in entries]
            if missing:
                hint = "" if group == "inputs" else " (null for a channel the server does not have)"
                raise ValueError(f"{source}: {group}.{missing[0]}: missing; every one of {', '.join(names)} needs a node{hint}")
        refs: list[NodeRef | None] = []
        for n, unit in sigs:
            v = entries.get(n)
            if v is None:
                if group == "inputs":
                    raise ValueError(f"{source}: inputs.{n}: an input needs a writable node, got null")
                refs.append(None)
            else:
                refs.append(_node(v, f"{source}: {group}.{n}", unit))
        groups[group] = tuple(refs)
    sample = _node(data["sample"], f"{source}: sample") if data.get("sample") is not None else None
    step = None
    if data.get("step") is not None:
        st = data["step"]
        if not isinstance(st, Mapping) or set(st) != {"object", "method"}:
            raise ValueError(f"{source}: step: expected {{\"object\": node id, \"method\": node id}}, got {st!r}")
        step = MethodRef(_node(st["object"], f"{source}: step.object").node, _node(st["method"], f"{source}: step.method").node)
    max_age: float | None = math.nan
    if "max_age" in data:
        v = data["max_age"]
        if v is None:
            max_age = None
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"{source}: max_age: expected a number of seconds > 0 or null (no check), got {v!r}")
        else:
            max_age = float(v)
    return NodeMap(namespace=ns, groups=groups, sample=sample, step=step, reset=None, rig={}, max_age=max_age, source=source)


def load_mapping(path: str | os.PathLike, manifest: Manifest) -> NodeMap:
    """Read a mapping file (JSON, see the module docstring); one-line ``ValueError`` when it is malformed.

    Parameters
    ----------
    path : path
        The file.
    manifest : Manifest
        The generated model whose signals it maps.
    """
    name = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except OSError as exc:
        raise ValueError(f"run_connected.mapping_file: cannot read {name} ({exc.strerror or exc})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{name}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    return parse_mapping(data, manifest, name)
