"""When each real-time sample is released: t0 + n·P on the monotonic clock, aligned to the server's steps.

P = Ts/speed. When the server publishes a sample counter, t0 is placed so that
each release falls ``RigOptions.phase``·P after the server's step (the
counter's source timestamp): the client reads a fresh sample and its command
is on the inputs before the server's next step.
"""

from __future__ import annotations

import math
import time

__all__ = ["Pacer"]


class Pacer:
    """Release times of a real-time run.

    Parameters
    ----------
    period : float
        P = Ts/speed [s].
    phase : float
        Release this fraction of P after the server's step [-].
    """

    def __init__(self, period: float, phase: float):
        self.period, self.phase = period, phase
        self.t0: float | None = None

    def start(self, now: float) -> None:
        """Count from ``now`` [s, monotonic] if no release time is set yet."""
        if self.t0 is None:
            self.t0 = now

    def align(self, n: int, now: float, stamp: float | None) -> None:
        """Place the releases after the server's steps.

        Parameters
        ----------
        n : int
            The sample about to be released.
        now : float
            Monotonic clock [s].
        stamp : float or None
            UTC time of the server's last step [s since the epoch]; None: free-running from ``now``.
        """
        if stamp is None:
            self.start(now)
            return
        P = self.period
        wall = time.time()
        target = stamp + self.phase * P
        j = math.ceil((wall - target) / P)
        release = now + (target + j * P - wall)
        self.t0 = release - n * P

    def release(self, n: int) -> float:
        """Release time of sample n [s, monotonic]."""
        assert self.t0 is not None
        return self.t0 + n * self.period
