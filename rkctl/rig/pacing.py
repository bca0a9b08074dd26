"""When each real-time sample is released: on the server's clock, re-aligned at every sample.

P = Ts/speed. When the server publishes a sample counter, every read tells
which step the server is at (the counter k) and when it took it (the counter's
source timestamp, UTC, carried to the monotonic clock with both clocks read at
one instant). The latest read anchors the grid: sample n expects step
k_a + (n − n_a) at s_a + (n − n_a)·P and is released ``phase``·P after it,
with its deadline ``budget``·P later. The expected step re-anchors the grid at
once when it came earlier than expected, halfway when later (one late step is
a jitter of the server's loop, not a new phase); a read that returns an earlier
step than expected (the server stepped late enough for the sample to read
before it) anchors the grid at the step it did take, so the next samples follow
the server's new timing; a frozen server leaves the grid where it was (samples
every P, their values stale). A slow reply or a slow server cycle therefore shifts at most the
samples it touches. Without a counter the grid is free-running from the first
release (t0 + n·P).

The client's and the server's UTC clocks are assumed to agree (the same
machine, or NTP): an offset between them shifts the releases by as much.
"""

from __future__ import annotations

import time

__all__ = ["Pacer"]


class Pacer:
    """Release times and deadlines of a real-time run.

    Parameters
    ----------
    period : float
        P = Ts/speed [s].
    phase : float
        Release this fraction of P after the server's step [-].
    budget : float
        Deadline this fraction of P after the release [-].

    Attributes
    ----------
    t0 : float or None
        The first release [s, monotonic].
    anchor : tuple or None
        (n_a, step time [s, monotonic]) of the latest fresh read.
    """

    def __init__(self, period: float, phase: float, budget: float):
        self.period, self.phase, self.budget = period, phase, budget
        self.t0: float | None = None
        self.anchor: tuple[int, int, float] | None = None

    def release(self, n: int, now: float) -> tuple[float, float]:
        """(release, deadline) of sample n [s, monotonic]; ``now`` [s, monotonic] starts a free-running grid."""
        P = self.period
        if self.anchor is not None:
            n_a, _, step = self.anchor
            r = step + (n - n_a) * P + self.phase * P
        else:
            if self.t0 is None:
                self.t0 = now
            r = self.t0 + n * P
        if self.t0 is None:
            self.t0 = r
        return r, r + self.budget * P

    def observe(self, n: int, k: int | None, stamp: float | None) -> float | None:
        """Sample n read step ``k`` of the server, stamped ``stamp`` [UTC s]: re-anchor; the step's time [s, monotonic].

        None (and no change) without a counter or a stamp.
        """
        if stamp is None or k is None:
            return None
        step = stamp - (time.time() - time.monotonic())  # UTC -> monotonic, both clocks read now
        if self.anchor is None:
            self.anchor = (n, k, step)
            return step
        n_a, k_a, step_a = self.anchor
        behind = (k_a + n - n_a) - k  # > 0: the server has not reached the step this sample expected
        if k < k_a or behind < 0:  # the counter went back (a restarted or reset server), or ran ahead: its clock from here
            self.anchor = (n, k, step)
        elif behind > 0 and k > k_a:  # a stale read: the server stepped late; the step it did take anchors the grid
            self.anchor = (n - behind, k, step)
        elif behind == 0:  # the expected step: follow it at once when earlier, halfway when later (a jitter is not a new phase)
            expected = step_a + (n - n_a) * self.period
            self.anchor = (n, k, step if step <= expected else expected + 0.5 * (step - expected))
        return step
