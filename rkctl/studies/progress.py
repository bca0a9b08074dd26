"""Progress of long work on stderr, with rate and time left: tqdm on a terminal, two lines in a log.

On a terminal each piece of work (a run's samples, a sweep's chunks) is a tqdm
bar: count, rate and estimated time left. Written to a file or a pipe, a bar's
redrawn line would pile up, so there is one line when the work starts and one
when it ends, with its count, time and rate in tqdm's format.
"""

from __future__ import annotations

import re
import sys
import time
from typing import Any, TextIO

from tqdm import tqdm

__all__ = ["ProgressBar"]


class ProgressBar:
    """One piece of work of ``total`` units on ``stream`` (stderr by default).

    Parameters
    ----------
    total : int
        Units of work (samples, chunks).
    desc : str
        What is done, e.g. ``"narma-l2 nominal"``.
    unit : str
        Name of one unit, e.g. ``"sample"``.
    initial : int
        Units already done (e.g. cached chunks).
    enabled : bool
        False: print nothing.
    stream : file, optional
        Where to write (default: ``sys.stderr`` at the time of the call).
    """

    def __init__(self, total: int, desc: str, unit: str, *, initial: int = 0, enabled: bool = True, stream: TextIO | None = None):
        self.total, self.desc, self.unit, self.n = int(total), desc, unit, int(initial)
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.closed = False
        self.t0 = time.perf_counter()
        self.bar: Any = None
        if not enabled:
            return
        if self.stream.isatty():
            self.bar = tqdm(total=self.total, initial=self.n, desc=desc, unit=f" {unit}s", file=self.stream, leave=True)
        else:
            cached = f", {self.n} done before" if self.n else ""
            self.stream.write(f"  {desc}: running ({self.total} {unit}s{cached})\n")
            self.stream.flush()

    def update_to(self, n: int) -> None:
        """``n`` units are done; the work ends (and the bar closes) when ``n`` reaches the total."""
        if self.closed:
            return
        step, self.n = int(n) - self.n, int(n)
        if self.bar is not None and step:
            self.bar.update(step)
        if self.n >= self.total:
            self.close()

    def update(self, k: int = 1) -> None:
        """``k`` more units are done."""
        self.update_to(self.n + k)

    def close(self) -> None:
        """End the work: close the bar, or print the closing line (count, time, rate)."""
        if self.closed:
            return
        self.closed = True
        if self.bar is not None:
            self.bar.close()
        elif self.enabled:
            line = tqdm.format_meter(self.n, self.total, time.perf_counter() - self.t0, prefix=f"  {self.desc}", unit=f" {self.unit}s",
                                     bar_format="{desc}: {n_fmt}/{total_fmt}{unit} done in {elapsed} ({rate_fmt})")
            self.stream.write(re.sub(r"\( +", "(", line) + "\n")
            self.stream.flush()
