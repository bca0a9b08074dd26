"""The plant-server's guard on its inputs: written values checked, and a watchdog that drives the safe input.

- **Validation** (asyncua's PreWrite server callback): a value written to an
  input that is not a finite number within the input's declared bounds fails
  the whole Write with ``BadOutOfRange`` and nothing is stored (a value of
  another type already fails with asyncua's ``BadTypeMismatch``).
- **Watchdog**: armed by the first accepted command; when no command has
  arrived for ``ServerConfig.watchdog`` seconds the inputs are set to the
  plant's declared safe input (``Manifest.safety.u_safe``), as a PLC's
  watchdog would, until the next command.
"""

from __future__ import annotations

import asyncio
import datetime
import math
import time
from typing import Any, Callable, Sequence

from rkctl.model.manifest import SignalInfo

__all__ = ["InputGuard"]


class InputGuard:
    """Checks commands written to the input nodes and applies the safe input when they stop.

    Parameters
    ----------
    inputs : sequence of SignalInfo
        The model's inputs (names, bounds, units).
    node_ids : sequence
        Their asyncua ``NodeId`` s, in the same order.
    u_safe : sequence of float
        The safe input [input units].
    watchdog : float
        Seconds without a command after which the safe input is applied [s].
    log : callable
        ``log(line)`` when the watchdog acts.

    Attributes
    ----------
    refused, trips : int
        Writes refused; times the watchdog applied the safe input.
    """

    def __init__(self, inputs: Sequence[SignalInfo], node_ids: Sequence[Any], u_safe: Sequence[float], watchdog: float,
                 log: Callable[[str], None]):
        self.inputs, self.node_ids, self.u_safe, self.watchdog, self.log = list(inputs), list(node_ids), list(u_safe), watchdog, log
        self._index = {nid: i for i, nid in enumerate(self.node_ids)}
        self.refused = 0
        self.trips = 0
        self.last_command: float | None = None
        self.safe_applied = False

    async def pre_write(self, event: Any, dispatcher: Any) -> None:
        """asyncua PreWrite callback: refuse the Write (``BadOutOfRange``) if a value for an input is not acceptable."""
        from asyncua import ua

        for wv in event.request_params.NodesToWrite:
            i = self._index.get(wv.NodeId)
            if i is None or wv.AttributeId != ua.AttributeIds.Value:
                continue
            v = wv.Value.Value.Value if wv.Value is not None and wv.Value.Value is not None else None
            s = self.inputs[i]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not s.lo <= v <= s.hi:
                self.refused += 1
                raise ua.uaerrors.BadOutOfRange()

    async def post_write(self, event: Any, dispatcher: Any) -> None:
        """asyncua PostWrite callback: an accepted command (re)arms the watchdog."""
        written = [w.NodeId for w, r in zip(event.request_params.NodesToWrite, event.response_params) if r.is_good()]
        if any(n in self._index for n in written):
            self.last_command = time.monotonic()
            self.safe_applied = False

    async def run(self, server: Any) -> None:
        """The watchdog loop (until cancelled): the safe input on the nodes when commands stop for ``watchdog`` s."""
        from asyncua import ua

        tick = min(0.05, self.watchdog / 4)
        while True:
            await asyncio.sleep(tick)
            if self.last_command is None or self.safe_applied or time.monotonic() - self.last_command <= self.watchdog:
                continue
            now = datetime.datetime.now(datetime.timezone.utc)
            for nid, v in zip(self.node_ids, self.u_safe):
                await server.write_attribute_value(nid, ua.DataValue(ua.Variant(float(v), ua.VariantType.Double), SourceTimestamp=now,
                                                                     ServerTimestamp=now))
            self.safe_applied = True
            self.trips += 1
            self.log(f"plant-server: no command for {self.watchdog:g} s: safe input {self.u_safe} applied")
