"""Connect-time checks of every mapped node: it exists, holds a number, may be read (inputs: written), and speaks the unit expected.

All in four requests (Value, DataType, AccessLevel and UserAccessLevel reads;
one TranslateBrowsePaths for the ``EngineeringUnits`` properties, one read of
them), before the first sample, so that a PLC tag of the wrong type, a
read-only input or a level in cm where m was mapped is one line each, not a
``BadTypeMismatch`` at the first write. The data type also says how a command
is written (an Int32 tag gets a rounded integer) and which readings are
integers (quantised to whole server units).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from rkctl.fmi.units import conversion
from rkctl.rig.mapping import NodeRef
from rkctl.rig.protocol import eu_unit

__all__ = ["NodeCheck", "NodeType", "check_nodes", "NUMERIC"]

#: OPC UA numeric data types (ns=0 ids): name, integer?, range of the integers.
NUMERIC: dict[int, tuple[str, bool, tuple[float, float]]] = {
    2: ("SByte", True, (-2**7, 2**7 - 1)), 3: ("Byte", True, (0, 2**8 - 1)), 4: ("Int16", True, (-2**15, 2**15 - 1)),
    5: ("UInt16", True, (0, 2**16 - 1)), 6: ("Int32", True, (-2**31, 2**31 - 1)), 7: ("UInt32", True, (0, 2**32 - 1)),
    8: ("Int64", True, (-2**63, 2**63 - 1)), 9: ("UInt64", True, (0, 2**64 - 1)), 10: ("Float", False, (-math.inf, math.inf)),
    11: ("Double", False, (-math.inf, math.inf)),
}
_ABSTRACT = {26: "Number", 27: "Integer", 28: "UInteger"}  # a value of any numeric subtype: taken as Double


@dataclass(frozen=True)
class NodeCheck:
    """One node to check.

    Attributes
    ----------
    label : str
        How messages name it (``inputs.u1``).
    node : asyncua NodeId
    ref : NodeRef
        The mapping's entry (scale, unit).
    unit : str or None
        The signal's unit in the model.
    write : bool
        An input: it must be writable.
    integer : bool
        It must hold an integer (the sample counter).
    """

    label: str
    node: Any
    ref: NodeRef
    unit: str | None
    write: bool = False
    integer: bool = False


@dataclass(frozen=True)
class NodeType:
    """What the server's node is: its data type's name, whether it holds integers and their range."""

    name: str
    integer: bool
    lo: float
    hi: float

    def variant(self, value: float) -> Any:
        """``value`` (server units) as the Variant a Write to this node needs (an integer type: rounded, within its range)."""
        from asyncua import ua

        vt = getattr(ua.VariantType, self.name)
        if self.integer:
            return ua.Variant(int(min(max(round(value), self.lo), self.hi)), vt)
        return ua.Variant(float(value), vt)


def _expected_unit(c: NodeCheck) -> str | None:
    if c.ref.unit is not None:
        return c.ref.unit
    if c.ref.scale == 1.0 and c.ref.offset == 0.0:
        return c.unit  # unconverted: the server must speak the model's unit
    return None  # a scale without a unit: the mapping says how, not in what


def _same_unit(a: str, b: str) -> bool:
    return a == b or conversion(a, b) == 1.0


async def check_nodes(client: Any, checks: Sequence[NodeCheck], where: str) -> tuple[list[str], list[NodeType | None]]:
    """The problems found (one line each) and each node's type (None where it is not a number).

    Parameters
    ----------
    client : asyncua.Client
        The connected client.
    checks : sequence of NodeCheck
    where : str
        The mapping's source, for messages.
    """
    from asyncua import ua

    ids = [c.node for c in checks]
    read = client.uaclient.read_attributes
    values, dtypes, access, user_access = [await read(ids, a) for a in (ua.AttributeIds.Value, ua.AttributeIds.DataType,
                                                                          ua.AttributeIds.AccessLevel, ua.AttributeIds.UserAccessLevel)]
    units = await _units(client, ids)
    problems: list[str] = []
    types: list[NodeType | None] = []
    for c, v, dt, al, ual, eu in zip(checks, values, dtypes, access, user_access, units):
        name = f"{c.label} ({c.node.to_string()})"
        if v.StatusCode is not None and v.StatusCode.value in (ua.StatusCodes.BadNodeIdUnknown, ua.StatusCodes.BadNodeIdInvalid):
            problems.append(f"{name}: no such node on the server ({where})")
            types.append(None)
            continue
        t = _node_type(dt)
        types.append(t)
        if t is None:
            shown = dt.Value.Value.to_string() if dt.Value is not None and dt.Value.Value is not None else "unknown"
            problems.append(f"{name}: holds {_type_name(dt) or shown}, not a number")
        elif c.integer and not t.integer:
            problems.append(f"{name}: holds {t.name}; a sample counter must be an integer")
        need = ua.AccessLevel.CurrentWrite if c.write else ua.AccessLevel.CurrentRead
        for level, who in ((al, "the node"), (ual, "this session")):
            bits = level.Value.Value if level.StatusCode.is_good() and level.Value is not None else None
            if isinstance(bits, int) and not bits & (1 << need):
                problems.append(f"{name}: {who} may not {'write' if c.write else 'read'} it (AccessLevel {bits})")
        expected, declared = _expected_unit(c), eu_unit(eu)
        if expected and declared and not _same_unit(declared, expected):
            problems.append(f"{name}: the server's EngineeringUnits say {declared!r}, the mapping expects {expected!r} "
                            f"(give \"unit\": \"{declared}\" for it in the mapping, converted to {c.unit!r})")
    return problems, types


def _node_type(dv: Any) -> NodeType | None:
    nid = dv.Value.Value if dv.StatusCode.is_good() and dv.Value is not None else None
    if nid is None or getattr(nid, "NamespaceIndex", 0) != 0:
        return None
    ident = nid.Identifier
    if ident in NUMERIC:
        name, integer, (lo, hi) = NUMERIC[ident]
        return NodeType(name, integer, lo, hi)
    if ident in _ABSTRACT:
        return NodeType("Double", False, -math.inf, math.inf)
    return None


def _type_name(dv: Any) -> str | None:
    from asyncua import ua

    nid = dv.Value.Value if dv.StatusCode.is_good() and dv.Value is not None else None
    if nid is None or getattr(nid, "NamespaceIndex", 1) != 0:
        return None
    for name in ("Boolean", "String", "DateTime", "ByteString", "LocalizedText", "Guid"):
        if nid.Identifier == getattr(ua.ObjectIds, name):
            return name
    return None


async def _units(client: Any, ids: Sequence[Any]) -> list[Any]:
    """Each node's EngineeringUnits (EUInformation), None where it has none."""
    from asyncua import ua

    paths = []
    for nid in ids:
        bp = ua.BrowsePath()
        bp.StartingNode = nid
        el = ua.RelativePathElement()
        el.ReferenceTypeId = ua.NodeId(ua.ObjectIds.HasProperty)
        el.IsInverse = False
        el.TargetName = ua.QualifiedName("EngineeringUnits", 0)
        bp.RelativePath = ua.RelativePath(Elements=[el])
        paths.append(bp)
    results = await client.uaclient.translate_browsepaths_to_nodeids(paths)
    found = [r.Targets[0].TargetId for r in results if r.StatusCode.is_good() and r.Targets]
    values = iter(await client.uaclient.read_attributes(found, ua.AttributeIds.Value) if found else [])
    out = []
    for r in results:
        if r.StatusCode.is_good() and r.Targets:
            dv = next(values)
            out.append(dv.Value.Value if dv.StatusCode.is_good() and dv.Value is not None else None)
        else:
            out.append(None)
    return out
