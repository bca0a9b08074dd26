"""How ``rkctl plant-server`` serves: :class:`ServerConfig` (endpoint, pacing, security), its users file, its counters.

``check()`` raises a one-line ``ValueError`` naming the setting
(``ServerConfig.speed: ...``); the command line puts its flag names in their place.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from rkctl.rig.protocol import is_loopback, parse_endpoint

__all__ = ["ServerConfig", "ServerCounters", "read_users", "SECURITY_MODES"]

#: ``none``: no security; ``encrypt``: Basic256Sha256 Sign & Encrypt only; ``both``: either.
SECURITY_MODES = ("none", "encrypt", "both")


def read_users(path: str | os.PathLike) -> dict[str, str]:
    """User names and passwords from a file of ``name:password`` lines (``#`` starts a comment).

    Parameters
    ----------
    path : path
        The file (keep it readable by the server's user only).
    """
    users: dict[str, str] = {}
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"ServerConfig.users: cannot read {os.fspath(path)} ({exc.strerror or exc})") from None
    for i, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        name, sep, password = line.partition(":")
        if not sep or not name.strip():
            raise ValueError(f"ServerConfig.users: {os.fspath(path)} line {i}: expected name:password")
        users[name.strip()] = password
    if not users:
        raise ValueError(f"ServerConfig.users: {os.fspath(path)} names no user")
    return users


@dataclass(frozen=True)
class ServerConfig:
    """How to serve the plant.

    Parameters
    ----------
    endpoint : str
        ``opc.tcp://HOST:PORT``.
    lockstep : bool
        One sample per ``rig.Step`` call (deterministic) instead of real time.
    speed : float
        Real time scaled by this factor: one sample every Ts/speed seconds [-].
    security : {"none", "encrypt", "both"}
        Endpoints offered (:data:`SECURITY_MODES`); ``encrypt`` needs a certificate and key.
    certificate, private_key : path, optional
        The server's certificate (DER or PEM) and private key (PEM).
    users : mapping, optional
        User name -> password; when given, anonymous sessions are refused.
    duration : float, optional
        Stop serving after this long [s] (a safety net for scripts; default: until stopped).
    watchdog : float, optional
        Apply the plant's safe input when no command has arrived for this long [s]; default
        :meth:`watchdog_s` (the larger of 2 s and 3 periods Ts/speed).
    insecure : bool
        Allow a non-loopback endpoint without ``security="encrypt"`` and users (refused otherwise).
    token_file : path, optional
        Where to write the owner's token (default :func:`rkctl.rig.protocol.token_path`).
    """

    endpoint: str = "opc.tcp://127.0.0.1:4840"
    lockstep: bool = False
    speed: float = 1.0
    security: str = "none"
    certificate: str | None = None
    private_key: str | None = None
    users: Mapping[str, str] | None = None
    duration: float | None = None
    watchdog: float | None = None
    insecure: bool = False
    token_file: str | None = None

    def watchdog_s(self, Ts: float) -> float:
        """The watchdog time [s] for a plant of sample time ``Ts`` [s]."""
        if self.watchdog is not None:
            return float(self.watchdog)
        return max(2.0, 3.0 * Ts / self.speed) if not self.lockstep else 2.0

    def check(self) -> None:
        """One-line ``ValueError`` for an inconsistent configuration."""
        host, _ = parse_endpoint(self.endpoint, "ServerConfig.endpoint")
        if not is_loopback(host) and not (self.security == "encrypt" and self.users) and not self.insecure:
            raise ValueError(f"ServerConfig.endpoint: {host} is not a loopback address: serving the plant beyond this machine needs "
                             "ServerConfig.security encrypt and ServerConfig.users (or ServerConfig.insecure to serve it unprotected)")
        if self.watchdog is not None and not (isinstance(self.watchdog, (int, float)) and 0 < self.watchdog < math.inf):
            raise ValueError(f"ServerConfig.watchdog: expected a number of seconds > 0, got {self.watchdog!r}")
        if not (isinstance(self.speed, (int, float)) and math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"ServerConfig.speed: expected a finite number > 0, got {self.speed!r}")
        if self.security not in SECURITY_MODES:
            raise ValueError(f"ServerConfig.security: expected one of {', '.join(SECURITY_MODES)}, got {self.security!r}")
        if self.security != "none" and not (self.certificate and self.private_key):
            raise ValueError(f"ServerConfig.security {self.security}: needs ServerConfig.certificate and ServerConfig.private_key")
        for what in ("certificate", "private_key"):
            p = getattr(self, what)
            if p is not None and not Path(p).is_file():
                raise ValueError(f"ServerConfig.{what}: file {p!r} does not exist")


@dataclass
class ServerCounters:
    """What a server did: samples advanced, steps more than a sample late (real time), inputs ignored, resets."""

    samples: int = 0
    late_steps: int = 0
    rejected_commands: int = 0
    resets: int = 0
    watchdog_trips: int = 0
    started: float = field(default_factory=time.monotonic)
