"""What each sample of a rig run took and what went wrong: ``timing.csv`` and the figures of ``summary.json``'s ``rig`` section.

One row per sample (:data:`TIMING_COLUMNS`), filled while the sample runs
(:meth:`TimingLog.start` when it is released, :meth:`TimingLog.sync` as its
phases finish); :class:`RigStats` counts what the rows do not show (dropouts
by reason, connection gaps, reconnects, events).
"""

from __future__ import annotations

import csv
import math
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rkctl.atomic import atomic_path
from rkctl.rig.quality import DROPOUT_REASONS

__all__ = ["MISS_KINDS", "TIMING_COLUMNS", "Gap", "RigStats", "TimingLog", "write_timing_csv"]

#: Why a sample missed its deadline: released too late (the previous one overran), read, computation,
#: write (or Step) late; ``stale``: its command was sent in time but reached the plant after the deadline
#: counted from the server's step of the values it was computed from (a step the server took late);
#: ``link``: the connection was down or broke during the sample.
MISS_KINDS = ("late", "read", "compute", "write", "stale", "link")

#: Columns of ``timing.csv`` (one row per sample), in order.
TIMING_COLUMNS = ("n", "release_s", "start_late_ms", "read_ms", "compute_ms", "write_ms", "cycle_ms", "latency_ms", "miss", "link",
                  "fallback", "dropouts", "age_ms", "server_sample", "restart")

_INTS = {"n", "link", "fallback", "dropouts", "server_sample"}
_TEXT = {"miss", "restart"}


@dataclass
class Gap:
    """Samples ``first`` to ``last`` of a lost connection, and when it started and ended (monotonic clock [s])."""

    first: int
    last: int
    t_start: float
    t_end: float


@dataclass
class RigStats:
    """Counts of a run that the per-sample rows do not hold."""

    dropouts: dict[str, int] = field(default_factory=lambda: {k: 0 for k in DROPOUT_REASONS})
    fallback_samples: int = 0
    repeated_samples: int = 0
    reconnects: int = 0
    fallback_writes: int = 0
    gaps: list[Gap] = field(default_factory=list)
    events: list[str] = field(default_factory=list)

    def mark_gap(self, n: int, t: float) -> None:
        """Sample ``n`` belongs to a gap of the connection (a new one, or the one that ended at n − 1) at time t [s]."""
        if self.gaps and self.gaps[-1].last >= n - 1:
            self.gaps[-1].last, self.gaps[-1].t_end = n, t
        else:
            self.gaps.append(Gap(n, n, t, t))


class TimingLog:
    """The per-sample rows of ``timing.csv`` (:data:`TIMING_COLUMNS`), the current one last."""

    def __init__(self) -> None:
        self.rows: dict[str, list[Any]] = {c: [] for c in TIMING_COLUMNS}

    def start(self, cur: dict[str, Any]) -> None:
        """Append the row of a sample just released (``cur`` holds every column)."""
        for c in TIMING_COLUMNS:
            self.rows[c].append(cur[c])

    def sync(self, cur: dict[str, Any]) -> None:
        """Copy the current sample's fields into its row (the last one)."""
        for c in TIMING_COLUMNS:
            self.rows[c][-1] = cur[c]

    def previous(self, column: str) -> Any:
        """The value of ``column`` in the row before the current one (None at the first sample)."""
        col = self.rows[column]
        return col[-2] if len(col) > 1 else None

    def columns(self, samples: int) -> dict[str, np.ndarray]:
        """The first ``samples`` rows, as columns (``miss`` as text, the rest as numbers; NaN where a phase did not happen)."""
        return {c: np.array(self.rows[c][:samples], dtype=object if c in _TEXT else float) for c in TIMING_COLUMNS}

    def figures(self, samples: int, stats: RigStats) -> dict[str, Any]:
        """The timing part of the ``rig`` summary: misses by kind, lost samples, gaps, latencies [ms]."""
        cols = self.columns(samples)

        def stats_ms(key: str) -> dict[str, float | None]:
            v = [float(x) for x in cols[key] if math.isfinite(float(x))]
            if not v:
                return {"median": None, "p99": None, "max": None}
            return {"median": statistics.median(v), "p99": float(np.percentile(v, 99)), "max": max(v)}

        gaps = [{"first_sample": g.first, "last_sample": g.last, "samples": g.last - g.first + 1, "seconds": round(g.t_end - g.t_start, 6)}
                for g in stats.gaps if g.first < samples]
        misses = {k: int(sum(1 for m in cols["miss"] if m == k)) for k in MISS_KINDS}
        return {
            "deadline_misses": sum(misses[k] for k in MISS_KINDS if k != "link"),
            "misses": misses,
            "lost_samples": misses["link"],
            "fallback_samples": int(sum(cols["fallback"])),
            "gaps": gaps,
            "reconnects": stats.reconnects,
            "dropouts": dict(stats.dropouts),
            "repeated_samples": stats.repeated_samples,
            **{k: stats_ms(k) for k in ("read_ms", "compute_ms", "write_ms", "cycle_ms", "latency_ms", "start_late_ms")},
        }


def write_timing_csv(timing: dict[str, np.ndarray], path: str | Path) -> Path:
    """Write the per-sample timing (one row per sample; NaN where a phase did not happen).

    Parameters
    ----------
    timing : dict of ndarray
        :attr:`rkctl.rig.ConnectedRun.timing`.
    path : path
        The CSV file (written atomically).
    """
    path = Path(path)
    names = [c for c in TIMING_COLUMNS if c in timing]
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*(timing[c] for c in names)):
            out: list[Any] = []
            for c, v in zip(names, row):
                if c in _TEXT:
                    out.append(v)
                elif c in _INTS:
                    out.append(int(v) if math.isfinite(float(v)) else "")
                else:
                    out.append(f"{float(v):.4f}" if math.isfinite(float(v)) else "nan")
            w.writerow(out)
    return path
