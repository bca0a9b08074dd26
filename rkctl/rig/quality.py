"""Data quality of one value read from the server: its status, its number, its age.

A value whose status is not Good, that is not a finite number, or whose
source timestamp is older than ``max_age`` is a dropout (NaN), which the EKF
skips; :func:`classify` says which.
"""

from __future__ import annotations

import math
from typing import Any

from rkctl.rig.mapping import NodeRef
from rkctl.rig.protocol import utc_seconds

__all__ = ["classify", "DROPOUT_REASONS"]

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
