"""Timing helpers: medians over repeated rounds, all sections measured in one run."""

from __future__ import annotations

import statistics
import time
from typing import Callable


def ns_per_call(fn: Callable[[], object], *, number: int = 20000, repeat: int = 15) -> float:
    """Median over ``repeat`` rounds of the mean time of ``number`` calls [ns]."""
    for _ in range(max(1, number // 10)):
        fn()
    rounds = []
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        for _ in range(number):
            fn()
        rounds.append((time.perf_counter_ns() - t0) / number)
    return statistics.median(rounds)


def fmt_ns(ns: float) -> str:
    return f"{ns:,.0f}" if ns >= 100 else f"{ns:.1f}"
