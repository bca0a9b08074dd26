"""When the loop's estimate must start again, and whether the plant changed under the run.

The rule (docs/rig.md, "Gaps and restarts"): after a **gap** — a lost
connection, a server that restarted (its ``ServerStatus.StartTime`` changed),
a plant that was reset (its sample counter went back), or a **long dropout**
(every mapped measurement missing for ``RigOptions.restart_after`` samples in a
row) — the first **consistent** reading (every mapped measurement a finite
number within its declared range; after ``RigOptions.restart_wait`` samples of
waiting, the next reading whatever it holds) is flagged ``Reading.restart``.
The loop then starts its estimate again from it (:meth:`rkctl.loop.ClosedLoop.restart`):
x̂ re-initialised from the measurements as at the first sample, P back to P0,
the sensor FDI's memories cleared; θ̂ and the last command are kept. A server
restart or a reset also marks the run: its plant changed under it.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

__all__ = ["RestartWatch", "REASONS"]

#: Why a restart was pending: lost connection, server restarted, plant reset (counter went back), long dropout.
REASONS = ("reconnect", "server_restart", "reset", "dropout")


class RestartWatch:
    """Pending restarts and their record, fed by the plant sample by sample.

    Parameters
    ----------
    restart_after : int
        Samples with every measurement missing that make a long dropout [samples].
    restart_wait : int
        Samples to wait for a consistent reading before restarting anyway [samples].
    lo, hi : sequence of float
        Declared range of each measurement [measurement units].
    mapped : sequence of bool
        Which measurements the server has (an unmapped one is always missing and never waited for).
    """

    def __init__(self, restart_after: int, restart_wait: int, lo: Sequence[float], hi: Sequence[float], mapped: Sequence[bool]):
        self.restart_after, self.restart_wait = restart_after, restart_wait
        self.lo, self.hi, self.mapped = list(lo), list(hi), list(mapped)
        self.pending: str | None = None
        self.pending_since = 0
        self.missing_run = 0
        self.last_counter: int | None = None
        self.server_start: float | None = None
        self.restarts: list[dict[str, Any]] = []
        self.changes: list[dict[str, Any]] = []

    def _pend(self, n: int, why: str) -> None:
        if self.pending is None or REASONS.index(why) in (1, 2):  # a changed plant outranks a mere reconnect
            if self.pending is None:
                self.pending_since = n
            self.pending = why

    def gap(self, n: int) -> None:
        """The connection was lost at sample n."""
        self._pend(n, "reconnect")

    def connected(self, n: int, server_start: float | None) -> None:
        """A (re)connection before sample n, to a server that started at ``server_start`` [UTC s] (None: unknown)."""
        if self.server_start is not None and server_start is not None and server_start != self.server_start:
            self.changes.append({"sample": n, "why": "the server restarted (its ServerStatus.StartTime changed)"})
            self._pend(n, "server_restart")
            self.last_counter = None
        if server_start is not None:
            self.server_start = server_start

    def counter(self, n: int, k: int) -> None:
        """The server's sample counter read at sample n."""
        if self.last_counter is not None and k < self.last_counter:
            self.changes.append({"sample": n, "why": f"the plant was reset (its sample counter went from {self.last_counter} back to {k})"})
            self._pend(n, "reset")
        self.last_counter = k

    def reading(self, n: int, m: Sequence[float]) -> str | None:
        """Sample n read ``m`` [measurement units]: the reason when the loop restarts from it, else None."""
        fin = [math.isfinite(v) for v, used in zip(m, self.mapped) if used]
        if fin and not any(fin):
            self.missing_run += 1
            if self.missing_run >= self.restart_after:
                self._pend(n, "dropout")
            return None
        self.missing_run = 0
        if self.pending is None:
            return None
        consistent = all(math.isfinite(v) and lo <= v <= hi for v, lo, hi, used in zip(m, self.lo, self.hi, self.mapped) if used)
        if not consistent and n - self.pending_since < self.restart_wait:
            return None
        why, self.pending = self.pending, None
        self.restarts.append({"sample": n, "reason": why, "pending_since": self.pending_since, "consistent": consistent})
        return why

    def summary(self, samples: int) -> dict[str, Any]:
        """The restarts and plant changes among the first ``samples`` samples (summary.json's ``rig``)."""
        changes = [c for c in self.changes if c["sample"] < samples]
        return {"restarts": [r for r in self.restarts if r["sample"] < samples], "plant_changed": bool(changes), "plant_changes": changes}
