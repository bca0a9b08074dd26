"""Run closed loops in C: one ctypes call (the GIL released) for many loops of one model."""

from __future__ import annotations

from typing import Callable, Sequence

from rkctl.engine.binding import CompiledModel
from rkctl.engine.native import RkRun
from rkctl.engine.plan import LoopRun

__all__ = ["run_loops"]


def run_loops(model: CompiledModel, runs: Sequence[LoopRun], *, samples: int | None = None,
              progress: Callable[[int, int], None] | None = None, check: bool = True) -> None:
    """Run every loop of ``runs`` to its end, one after another in one C call (per segment).

    Parameters
    ----------
    model : CompiledModel
        The model and controller all ``runs`` were laid out for.
    runs : sequence of LoopRun
        The loops; their records fill in place.
    samples : int, optional
        Samples per C call (default: all in one call). Between calls Python
        runs again: ``progress`` is called and Ctrl-C is seen.
    progress : callable, optional
        ``progress(n, N)`` after each segment (single loop: its samples).
    check : bool
        Raise for the first loop that stopped (else leave it to :meth:`LoopRun.check`).

    Raises
    ------
    ValueError
        A loop stopped as the Python loop would have raised (e.g. a non-finite command).
    """
    if not runs:
        return
    if any(r.model is not model for r in runs):
        raise ValueError("runs: every loop must be laid out for this model (LoopRun(model, ...))")
    if samples is not None and (isinstance(samples, bool) or not isinstance(samples, int) or samples < 1):
        raise ValueError(f"samples: expected a positive integer (samples per C call), got {samples!r}")
    N = max(r.steps for r in runs)
    arr = (RkRun * len(runs))(*[r.struct for r in runs])
    step = samples or N
    begin = 0
    while begin < N:
        end = min(begin + step, N)
        for i, r in enumerate(runs):
            arr[i].begin = min(arr[i].done, r.steps)
            arr[i].end = arr[i].begin if arr[i].error else max(arr[i].begin, min(end, r.steps))  # a stopped loop stays stopped
        model.engine.rk_run_loops(model.struct, arr, len(runs))
        for i, r in enumerate(runs):
            r.struct = arr[i]
        if check:
            for r in runs:
                r.check()
        begin = end
        if progress is not None:
            progress(end, N)
