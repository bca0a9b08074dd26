"""The client's asyncio event loop in a helper thread: a coroutine per request, waited on with the sample's deadline.

Why a thread and not asyncua's ``sync`` wrapper or a loop in the main thread:
a request that misses its deadline is abandoned there (:class:`Deadline`)
while the connection and its background tasks (keep-alive, channel renewal)
live on in the helper thread, untouched by the controller's computation; and
Ctrl-C (``KeyboardInterrupt``) lands in the main thread while it waits, never
inside asyncua's state machine, so the safe input can still be written and the
session closed. The price is one thread hop per request (tens of µs).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import threading
from typing import Any, Coroutine

__all__ = ["LoopThread", "Deadline"]


class Deadline(Exception):
    """A request abandoned at the sample's deadline."""


class LoopThread:
    """An asyncio event loop in a daemon thread; :meth:`call` runs a coroutine there and waits."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self._run, name="rkctl-opcua", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        self.loop.run_forever()

    def call(self, coro: Coroutine[Any, Any, Any], timeout: float) -> Any:
        """The coroutine's result; :class:`Deadline` (the coroutine cancelled) after ``timeout`` [s].

        Parameters
        ----------
        coro : coroutine
            What to run in the helper thread's loop.
        timeout : float
            How long to wait for it [s].
        """
        fut = asyncio.run_coroutine_threadsafe(coro, self.loop)
        try:
            return fut.result(timeout=max(timeout, 0.0))
        except concurrent.futures.TimeoutError:
            fut.cancel()
            raise Deadline() from None
        except BaseException:
            fut.cancel()
            raise

    def spawn(self, coro: Coroutine[Any, Any, Any]) -> concurrent.futures.Future[Any]:
        """Run the coroutine in the loop without waiting."""
        return asyncio.run_coroutine_threadsafe(coro, self.loop)

    def stop(self) -> None:
        """Cancel what is left, stop the loop, join the thread."""
        async def _cancel_all() -> None:
            tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

        if self.loop.is_running():
            with contextlib.suppress(Exception):
                asyncio.run_coroutine_threadsafe(_cancel_all(), self.loop).result(timeout=2.0)
            self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(timeout=5.0)
        if not self.thread.is_alive():
            self.loop.close()
