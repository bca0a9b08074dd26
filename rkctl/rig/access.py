"""Who may drive a plant-server: the run's owner and known users write; anonymous sessions only read.

Built from asyncua's own facilities: a user manager (``get_user``) that
authenticates the users file and the owner's token, and a permission ruleset
(``check_validity``) that lets anonymous sessions read, browse and subscribe
but not Write or Call (so neither the inputs nor ``rig.Step`` / ``rig.Reset``).

The **owner** is the client that can read the token file the server writes
at start (:func:`rkctl.rig.protocol.token_path`, mode 0600, removed at stop):
it logs in as :data:`rkctl.rig.protocol.OWNER` with the token as its password.
On a loopback endpoint without encryption the token crosses the loopback
interface in the clear, which only this machine sees.
"""

from __future__ import annotations

import contextlib
import hmac
import os
import secrets
from pathlib import Path
from typing import Any, Mapping

from rkctl.rig.protocol import OWNER

__all__ = ["PlantUsers", "ReadOnlyAnonymous", "write_token", "remove_token"]


class PlantUsers:
    """asyncua user manager: the owner's token and the users file are users; no credentials is anonymous.

    Parameters
    ----------
    users : mapping
        User name -> password (the users file; may be empty).
    token : str
        The owner's token.
    """

    def __init__(self, users: Mapping[str, str], token: str):
        self.users, self.token = dict(users), token

    def get_user(self, iserver: Any, username: str | None = None, password: str | None = None, certificate: Any = None) -> Any:
        """The session's user (asyncua calls it at ActivateSession); None refuses it."""
        from asyncua.crypto.permission_rules import User, UserRole

        if not username:
            return User(role=UserRole.Anonymous)
        known = self.token if username == OWNER else self.users.get(username)
        if known is not None and hmac.compare_digest(known.encode(), (password or "").encode()):
            return User(role=UserRole.User, name=username)
        return None


class ReadOnlyAnonymous:
    """asyncua permission ruleset: users may do what asyncua's users may; anonymous sessions only read."""

    def __init__(self) -> None:
        from asyncua import ua
        from asyncua.crypto.permission_rules import USER_TYPES

        user = {ua.NodeId(t) for t in USER_TYPES}
        writes = {ua.NodeId(t) for t in (ua.ObjectIds.WriteRequest_Encoding_DefaultBinary, ua.ObjectIds.CallRequest_Encoding_DefaultBinary,
                                         ua.ObjectIds.HistoryUpdateRequest_Encoding_DefaultBinary)}
        self.allowed = {"user": user, "anonymous": user - writes}

    def check_validity(self, user: Any, action_type_id: Any, body: Any) -> bool:
        """May ``user`` send a request of this type?"""
        from asyncua.crypto.permission_rules import UserRole

        role = "anonymous" if user is None or user.role == UserRole.Anonymous else "user"
        return action_type_id in self.allowed[role]


def write_token(path: str | os.PathLike) -> str:
    """A new random token written to ``path`` (its folder made 0700, the file 0600, atomically); returns it.

    Parameters
    ----------
    path : path
        :func:`rkctl.rig.protocol.token_path` of the endpoint.
    """
    p = Path(path)
    p.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    token = secrets.token_urlsafe(24)
    tmp = p.with_name(p.name + f".{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(token + "\n")
    os.replace(tmp, p)
    return token


def remove_token(path: str | os.PathLike, token: str) -> None:
    """Remove the token file if it still holds ``token`` (a newer server on the same port keeps its own)."""
    p = Path(path)
    with contextlib.suppress(OSError):
        if p.read_text().strip() == token:
            p.unlink()
