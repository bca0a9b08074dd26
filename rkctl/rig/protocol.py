"""What the client and the server share: endpoints, the plant-server's names, units, timestamps, asyncua's logging.

The plant-server's layout, in the namespace :func:`namespace_uri` of its model,
names every node after a signal's group and name (:func:`node_name`): inputs
``inputs.<u>``, ``measurements.<m>``, ``outputs.<y>``, and the simulator's
truth under ``truth.states.<x>``, ``truth.measurements.<m>``,
``truth.theta.<p>``; the rig's own nodes are ``rig.<name>`` (:data:`RIG_NODES`).
Both the server (which builds them) and :func:`rkctl.rig.mapping.default_mapping`
(which expects them) take the names from here.
"""

from __future__ import annotations

import contextlib
import datetime
import logging
import os
from pathlib import Path
from typing import Any, Mapping
from urllib.parse import urlparse

__all__ = ["parse_endpoint", "is_loopback", "quiet_asyncua", "namespace_uri", "node_name", "RIG_NODES", "UNECE", "UNECE_NAMESPACE",
           "eu_information", "eu_unit", "utc_seconds", "status_name", "OWNER", "token_path"]

#: The plant-server's own nodes (``rig.<name>``): what a client reads of it at connect time.
RIG_NODES = ("model", "mode", "speed", "Ts", "sample", "time")

#: UNECE Recommendation 20 codes of the units rkctl's plants use (EUInformation.UnitId).
UNECE: Mapping[str, str] = {
    "m": "MTR", "cm": "CMT", "mm": "MMT", "m^2": "MTK", "cm^2": "CMK", "m^3/s": "MQS", "cm^3/s": "2J", "m/s": "MTS",
    "m/s^2": "MSK", "cm/s^2": "M39", "s": "SEC", "V": "VLT", "A": "AMP", "K": "KEL", "Pa": "PAL", "-": "C62",
    "rad": "C81", "rad/s": "2A", "W": "WTT", "kg": "KGM", "ml/s": "40", "l/s": "G51", "%": "P1",
}

#: Namespace of the UNECE unit codes in EUInformation.
UNECE_NAMESPACE = "http://www.opcfoundation.org/UA/units/un/cefact"


def parse_endpoint(endpoint: str, what: str = "endpoint") -> tuple[str, int]:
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


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and the loopback addresses (127.0.0.0/8, ::1)."""
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def quiet_asyncua(level: int = logging.ERROR) -> None:
    """asyncua logs at WARNING for things rkctl reports itself (cancelled requests, plaintext endpoints): only errors."""
    logging.getLogger("asyncua").setLevel(level)


def namespace_uri(model: str) -> str:
    """The namespace of ``rkctl plant-server --plant model``'s nodes."""
    return f"urn:rkctl:rig:{model}"


def node_name(group: str, name: str) -> str:
    """The plant-server's string node id of signal ``name`` of ``group`` (``inputs``, ..., ``measurements_true``, ``rig``).

    Parameters
    ----------
    group : str
        ``inputs``, ``measurements``, ``outputs``, ``states``, ``measurements_true``, ``theta`` or ``rig``.
    name : str
        The signal's (or rig node's) name.
    """
    if group == "measurements_true":
        return f"truth.measurements.{name}"
    if group in ("states", "theta"):
        return f"truth.{group}.{name}"
    return f"{group}.{name}"


def _unece_id(code: str) -> int:
    uid = 0
    for ch in code:
        uid = (uid << 8) | ord(ch)
    return uid


def eu_information(unit: str) -> Any:
    """The OPC UA ``EUInformation`` of ``unit`` (its UNECE code where rkctl knows one, else UnitId −1)."""
    from asyncua import ua

    code = UNECE.get(unit)
    uid = _unece_id(code) if code is not None else -1
    return ua.EUInformation(NamespaceUri=UNECE_NAMESPACE, UnitId=uid, DisplayName=ua.LocalizedText(unit), Description=ua.LocalizedText(unit))


def eu_unit(eu: Any) -> str | None:
    """The unit an ``EUInformation`` names, as rkctl writes it (by UNECE code, else its display name); None if it names none."""
    if eu is None:
        return None
    uid = getattr(eu, "UnitId", -1)
    for unit, code in UNECE.items():
        if uid == _unece_id(code):
            return unit
    text = getattr(getattr(eu, "DisplayName", None), "Text", None)
    return text.strip() if isinstance(text, str) and text.strip() else None


def utc_seconds(ts: Any) -> float | None:
    """A timestamp (``datetime``, naive means UTC) as seconds since the epoch; None stays None."""
    if ts is None:
        return None
    if ts.tzinfo is None:
        ts = ts.replace(tzinfo=datetime.timezone.utc)
    return float(ts.timestamp())


def status_name(exc: BaseException) -> str:
    """The OPC UA status name an asyncua exception carries (``BadUserAccessDenied``), else the exception's class name."""
    code = getattr(exc, "code", None)
    if code is not None:
        from asyncua import ua

        with contextlib.suppress(Exception):
            return str(ua.StatusCode(code).name)
    return type(exc).__name__


#: The user name under which the client that owns a plant-server's run logs in (its password: the token file).
OWNER = "rkctl-owner"


def token_path(endpoint: str) -> Path:
    """Where ``rkctl plant-server`` on ``endpoint`` keeps the owner's token (a file only this OS user can read).

    ``$XDG_RUNTIME_DIR/rkctl/plant-server-<port>.token``, else the same under
    the temporary folder in ``rkctl-<uid>``; ``rkctl connect`` to a loopback
    endpoint reads it to log in as :data:`OWNER`.

    Parameters
    ----------
    endpoint : str
        ``opc.tcp://HOST:PORT``.
    """
    import tempfile

    _, port = parse_endpoint(endpoint)
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    base = Path(runtime) / "rkctl" if runtime else Path(tempfile.gettempdir()) / f"rkctl-{os.getuid()}"
    return base / f"plant-server-{port}.token"
