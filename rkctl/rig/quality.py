"""Data quality of one value read from the server: its status, its number, its age.

A value whose status is not Good, that is not a finite number, or whose
source timestamp is older than ``max_age`` is a dropout (NaN), which the EKF
skips; :func:`classify` says which.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from rkctl.rig.mapping import NodeMap, NodeRef
from rkctl.rig.protocol import utc_seconds

__all__ = ["classify", "decode", "DROPOUT_REASONS", "READ_GROUPS"]

#: The groups one Read returns, in order.
READ_GROUPS = ("measurements", "outputs", "states", "measurements_true", "theta")

#: Why a measurement was a dropout: no node mapped, status not Good, not a finite number, too old.
DROPOUT_REASONS = ("absent", "status", "value", "stale")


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
    ts = utc_seconds(dv.SourceTimestamp) or utc_seconds(dv.ServerTimestamp)
    age = now_utc - ts if ts is not None else math.nan
    raw = dv.Value.Value if dv.Value is not None else None
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
        return math.nan, "value", age
    if max_age is not None and ts is not None and age > max_age:
        return math.nan, "stale", age
    return ref.to_plant(float(raw)), "ok", age


def decode(dvs: Sequence[Any], slices: Mapping[str, slice], refs: Sequence[NodeRef | None], mapping: NodeMap, now_utc: float,
           max_age: float | None, dropouts: dict[str, int]) -> tuple[dict[str, list[float] | None], list[float]]:
    """One sample's Read as values per group [signal units] (None: a group the mapping does not name) and the measurements' ages [s].

    Parameters
    ----------
    dvs : sequence of DataValue
        What the Read returned, the groups' nodes in :data:`READ_GROUPS` order.
    slices : mapping
        Group -> its slice of ``dvs``.
    refs : sequence of NodeRef
        The node of each DataValue.
    mapping : NodeMap
        Which signals have a node.
    now_utc : float
        The client's UTC clock [s since the epoch].
    max_age : float or None
        Oldest acceptable measurement [s] (None: no check).
    dropouts : dict
        Counts per reason, incremented for each measurement that is a dropout.
    """
    groups: dict[str, list[float] | None] = {}
    ages: list[float] = []
    for group in READ_GROUPS:
        nodes = mapping.nodes(group)
        if not nodes:
            groups[group] = None
            continue
        got = iter(zip(dvs[slices[group]], refs[slices[group]]))
        values = []
        for ref in nodes:
            dv, r = next(got) if ref is not None else (None, None)
            v, why, age = classify(dv, r, now_utc, max_age if group == "measurements" else None)
            values.append(v)
            if group == "measurements":
                if why != "ok":
                    dropouts[why] += 1
                if math.isfinite(age):
                    ages.append(age)
        groups[group] = values
    return groups, ages
