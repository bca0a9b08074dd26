"""How the client connects and paces: :class:`Security` (credentials, encryption) and :class:`RigOptions` (pacing, patience).

Each ``check()`` raises a one-line ``ValueError`` that names the setting
(``RigOptions.budget: ...``, ``Security.mode: ...``); the command line puts its
own flag names in their place (:mod:`rkctl.cli.rig_flags`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["RigError", "Security", "RigOptions"]


class RigError(RuntimeError):
    """The rig cannot be used as configured (unreachable, wrong credentials, wrong plant, missing nodes): one line."""


@dataclass(frozen=True)
class Security:
    """How the client authenticates and protects the session.

    Attributes
    ----------
    mode : {"none", "encrypt"}
        ``encrypt``: Basic256Sha256, Sign & Encrypt, with the client certificate and key.
    certificate, private_key : str, optional
        The client's certificate (DER or PEM; its URI SAN becomes the client's application URI) and key (PEM).
    server_certificate : str, optional
        Expected server certificate (pinned); default: the one the server offers at the first connection,
        then pinned for reconnects.
    user, password : str, optional
        User name and password (UserNameIdentityToken); default: the plant-server's owner token
        where it can be read (``token_file``), else anonymous.
    token_file : str, optional
        The plant-server's owner token; default on a loopback endpoint: :func:`rkctl.rig.protocol.token_path`.
    """

    mode: str = "none"
    certificate: str | None = None
    private_key: str | None = None
    server_certificate: str | None = None
    user: str | None = None
    password: str | None = None
    token_file: str | None = None

    def check(self) -> None:
        """One-line ``ValueError`` for an inconsistent configuration."""
        if self.mode not in ("none", "encrypt"):
            raise ValueError(f"Security.mode: expected none or encrypt, got {self.mode!r}")
        if self.mode == "encrypt" and not (self.certificate and self.private_key):
            raise ValueError("Security.mode encrypt: needs Security.certificate and Security.private_key (the client's)")
        if self.password is not None and not self.user:
            raise ValueError("Security.password: given without Security.user")


@dataclass(frozen=True)
class RigOptions:
    """Pacing, deadlines and patience of the client.

    Attributes
    ----------
    lockstep : bool, optional
        Step the server (``rig.Step``) instead of a clock; default: as the server says (``rig.mode``), else real time.
    speed : float, optional
        Real time scaled by this [-]: the period is P = Ts/speed; default: the server's ``rig.speed``, else 1.
    budget : float
        Fraction of P within which a sample reads, computes and writes (its deadline) [-].
    phase : float
        Where in the server's period a sample is released, after its step [fraction of P].
    io_timeout : float
        A request unanswered this long means the connection is lost [s].
    connect_timeout : float
        How long the first connection may take, retrying with back-off [s].
    give_up : float
        End the run when the connection stays lost this long [s].
    backoff : tuple of float
        First and largest delay between reconnect attempts [s] (doubling).
    reset : bool
        Restart a plant-server's simulation at sample 0 (``rig.Reset``) before the run.
    restart_after : int
        Samples in a row with every measurement missing that count as a gap: the estimate restarts after it [samples].
    restart_wait : int
        After a gap, samples to wait for a consistent reading before restarting from whatever is read [samples].
    """

    lockstep: bool | None = None
    speed: float | None = None
    budget: float = 0.5
    phase: float = 0.25
    io_timeout: float = 2.0
    connect_timeout: float = 10.0
    give_up: float = 30.0
    backoff: tuple[float, float] = (0.05, 1.0)
    reset: bool = False
    restart_after: int = 3
    restart_wait: int = 10

    def check(self) -> None:
        """One-line ``ValueError`` for a value out of range."""
        if self.speed is not None and not (math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"RigOptions.speed: expected a finite number > 0, got {self.speed!r}")
        if not 0 < self.budget <= 1:
            raise ValueError(f"RigOptions.budget: expected a fraction of the sample period in (0, 1], got {self.budget!r}")
        if not 0 <= self.phase < 1:
            raise ValueError(f"RigOptions.phase: expected a fraction of the sample period in [0, 1), got {self.phase!r}")
        for name in ("io_timeout", "connect_timeout", "give_up"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"RigOptions.{name}: expected a number of seconds > 0, got {v!r}")
        for name in ("restart_after", "restart_wait"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"RigOptions.{name}: expected a whole number of samples >= 1, got {v!r}")
        lo, hi = self.backoff
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise ValueError(f"RigOptions.backoff: expected 0 < first <= largest delay [s], got {self.backoff!r}")
