"""The open-loop "controller": plays an input schedule, sample by sample (``--controller open-loop``).

It runs in the same loop as every controller (:class:`rkctl.loop.ClosedLoop`:
the EKF still estimates the state, so the log has x̂), on the simulator with
any case and fault, or through ``rkctl connect`` on a rig. u[n] is row n of the
schedule (the last row is held if the run is longer). It honours the plant's
declared limits the way a closed loop would not need to: when the state
estimate x̂ comes within :data:`STOP_MARGIN` of the range of a finite state
bound, the run stops (:class:`rkctl.sim.plant_io.PlantStopped`); a rig client
then writes the plant's declared safe input, as it does at the end of every run.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rkctl.control.base import ControlStep, as_initial_command
from rkctl.model.kernels import Kernels
from rkctl.settings import Settings
from rkctl.sim.plant_io import PlantStopped

__all__ = ["STOP_MARGIN", "OpenLoop", "build"]

#: A run stops when x̂ is within this fraction of a state's range of its bound [-].
STOP_MARGIN = 0.01


class OpenLoop:
    """Apply a given input schedule; stop when the state estimate reaches a declared bound.

    Parameters
    ----------
    kernels : Kernels
        The model (its inputs, states and their bounds).
    schedule : ndarray (N, nu)
        u[0..N−1] [input units], within the input bounds.
    u_init : sequence (nu,)
        u[−1] [input units].

    Attributes
    ----------
    K : int
        Reference preview it asks for [samples] (1; it reads none).
    u_prev : list of float
        The last command [input units].
    last : ControlStep or None
        The last command, as every controller reports it.
    """

    name = "open-loop"

    def __init__(self, kernels: Kernels, schedule: np.ndarray, u_init: Sequence[float]):
        u = np.asarray(schedule, float)
        if u.ndim != 2 or u.shape[1] != kernels.nu or len(u) == 0:
            raise ValueError(f"schedule: expected one row of {kernels.nu} inputs per sample [input units], got shape {u.shape}")
        lo, hi = np.array(kernels.u_lo), np.array(kernels.u_hi)
        if not np.all(np.isfinite(u)) or np.any(u < lo) or np.any(u > hi):
            raise ValueError("schedule: every input must be finite and within its bounds [input units]")
        self.kernels = kernels
        self.schedule = u
        self.K = 1
        self.u_prev = as_initial_command(u_init, kernels)
        self.last: ControlStep | None = None
        self.samples = 0
        self._bounds = [(s.name, s.unit, s.lo, s.hi, STOP_MARGIN * (s.hi - s.lo)) for s in kernels.states]

    def make_step(self, x_hat: Sequence[float], theta: Sequence[float], r_preview: Sequence[float]) -> list[float]:
        """u[n]: the schedule's row n (the last one after its end).

        Parameters
        ----------
        x_hat : sequence (nx,)
            State estimate x̂[n] [state units]; checked against the state bounds.
        theta : sequence
            Parameter estimate [parameter units] (not used).
        r_preview : sequence
            Reference preview [output units] (not used).

        Raises
        ------
        PlantStopped
            x̂ reached a state bound: the experiment must end here.
        """
        for v, (name, unit, lo, hi, m) in zip(x_hat, self._bounds):
            if math.isfinite(lo) and math.isfinite(hi) and not (lo + m < v < hi - m):
                raise PlantStopped(f"open loop stopped at sample {self.samples}: the estimate of {name} = {v:.6g} [{unit}] "
                                   f"reached its bound ({lo:g}..{hi:g}, margin {m:g})")
        u = [float(v) for v in self.schedule[min(self.samples, len(self.schedule) - 1)]]
        self.samples += 1
        sat = tuple(v <= a or v >= b for v, a, b in zip(u, self.kernels.u_lo, self.kernels.u_hi))
        self.last = ControlStep(tuple(u), tuple(u), (0.0,) * len(u), sat, False, False)
        self.u_prev = u
        return u


def build(kernels: Kernels, settings: Settings, x0: Sequence[float], u_init: Sequence[float], *, schedule: Any = None) -> OpenLoop:
    """Registry factory (:mod:`rkctl.control.registry`): the open-loop player of ``schedule``.

    Parameters
    ----------
    kernels : Kernels
        The model.
    settings : Settings
        Resolved settings (not used: nothing to tune).
    x0 : sequence (nx,)
        Initial state [state units] (not used).
    u_init : sequence (nu,)
        u[−1] [input units].
    schedule : path or ndarray (N, nu)
        A schedule file (``t``, ``u.<input>`` columns with units: :func:`rkctl.identify.schedule.read_schedule`)
        or the inputs themselves [input units].
    """
    if schedule is None:
        raise ValueError("controller open-loop: needs an input schedule (--input FILE, e.g. from rkctl excite)")
    if isinstance(schedule, (str, Path)):
        from rkctl.identify.schedule import read_schedule

        schedule = read_schedule(schedule, kernels.inputs, kernels.Ts)
    return OpenLoop(kernels, schedule, u_init)
