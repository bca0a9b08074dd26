"""The state of the client's connection: up or lost since when, reconnecting with back-off, or gone for good.

:class:`Link` owns the :class:`~rkctl.rig.session.Session` and the helper
thread it runs in. The first connection is retried with back-off until
``RigOptions.connect_timeout``; a connection lost later is re-opened in the
helper thread (back-off 0.05 s doubling to 1 s by default) while the loop goes
on. Wrong credentials or a wrong layout are fatal at once; a connection gone
for longer than ``RigOptions.give_up`` ends the run.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import time
from typing import Any, Callable, Coroutine

from rkctl.rig.io_thread import Deadline, LoopThread
from rkctl.rig.options import RigError, RigOptions
from rkctl.rig.session import Fatal, Session

__all__ = ["Link"]


class Link:
    """One connection to the server, kept up across losses.

    Parameters
    ----------
    endpoint : str
        ``opc.tcp://HOST:PORT`` (for messages).
    session : Session
        What to open and re-open.
    options : RigOptions
        Timeouts, back-off, patience.

    Attributes
    ----------
    connected : bool
        The session is open.
    generation : int
        Incremented by each (re)connection.
    reconnects : int
        Successful reconnections after a loss.
    fatal : str or None
        Why the connection cannot come back (credentials, layout), once known.
    last_ok : float
        Monotonic time of the last request that succeeded [s].
    """

    def __init__(self, endpoint: str, session: Session, options: RigOptions):
        self.endpoint, self.session, self.options = endpoint, session, options
        self.io = LoopThread()
        self.connected = False
        self.generation = 0
        self.reconnects = 0
        self.fatal: str | None = None
        self.lost_since: float | None = None
        self.last_ok = time.monotonic()
        self.closed = False
        self._reconnecting: concurrent.futures.Future[Any] | None = None

    def call(self, coro: Coroutine[Any, Any, Any], timeout: float) -> Any:
        """Run a request in the helper thread; :class:`~rkctl.rig.io_thread.Deadline` after ``timeout`` [s]."""
        return self.io.call(coro, timeout)

    def first_connect(self) -> None:
        """Open the session, retrying with back-off; :class:`RigError` when it cannot (one line)."""
        o = self.options
        t_end = time.monotonic() + o.connect_timeout
        delay = o.backoff[0]
        last = ""
        while True:
            try:
                self.io.call(self.session.open(), max(0.0, t_end - time.monotonic()) + o.io_timeout)
                self.connected = True
                self.generation += 1
                return
            except Fatal as exc:
                raise RigError(str(exc)) from None
            except Deadline:
                last = f"no answer within {o.connect_timeout:g} s"
            except Exception as exc:
                last = " ".join(str(exc).split()) or type(exc).__name__
            if time.monotonic() + delay > t_end:
                raise RigError(f"cannot connect to {self.endpoint} within {o.connect_timeout:g} s ({last})")
            time.sleep(delay)
            delay = min(2 * delay, o.backoff[1])

    async def _reconnect_loop(self) -> None:
        o = self.options
        delay = o.backoff[0]
        await self.session.close(polite=False)  # the connection is broken: no goodbye to wait for
        while not self.closed:
            try:
                await asyncio.wait_for(self.session.open(), o.io_timeout + 5.0)
            except Fatal as exc:
                self.fatal = str(exc)
                return
            except asyncio.CancelledError:
                raise
            except BaseException:
                await asyncio.sleep(delay)
                delay = min(2 * delay, o.backoff[1])
                continue
            self.generation += 1
            self.reconnects += 1
            self.last_ok = time.monotonic()
            self.connected = True
            return

    def lose(self) -> bool:
        """The connection broke: start reconnecting in the helper thread; True when it was up until now."""
        was = self.connected
        if was:
            self.connected = False
            self.lost_since = time.monotonic()
        if self._reconnecting is None or self._reconnecting.done():
            self._reconnecting = self.io.spawn(self._reconnect_loop())
        return was

    def gone_for(self) -> float:
        """How long the connection has been lost [s] (0 while it is up)."""
        if self.connected or self.lost_since is None:
            return 0.0
        return time.monotonic() - self.lost_since

    def wait_up(self, check: Callable[[], None]) -> None:
        """Block until the connection is back, calling ``check()`` (which may raise) every 10 ms."""
        while not self.connected:
            check()
            time.sleep(0.01)

    def close(self) -> None:
        """Stop reconnecting, close the session, stop the helper thread. Idempotent."""
        self.closed = True
        if self._reconnecting is not None:
            self._reconnecting.cancel()
        try:
            self.io.call(self.session.close(), 3.0)
        except BaseException:
            pass
        self.io.stop()
