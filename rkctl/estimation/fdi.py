"""SensorMonitor: sensor fault detection, isolation and accommodation in front of the RK-EKF update.

Per measurement channel, a CUSUM on the EKF's normalised prior innovation
detects; a flat reading (stuck), a run of missing values (dropout) or neither
(bias) isolates; excluding the channel, or correcting it by an estimated
offset, accommodates (:mod:`rkctl.algebra.fdi`, the one source of the generated
C step ``<model>_obj_sensor_monitor`` this monitor calls, of the fused C step,
and of the straight-line Python it traces where the model has no compiled
object steps or ``backend="traced"``). Generic: it needs no model of any
particular plant.

::

    pred = ekf.predict(u, θ̂)
    z, mask = monitor.step(m, pred.m_pred, pred.H, ekf.covariance)   # prior P⁻
    x̂ = ekf.update(z, mask)
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from rkctl.algebra.fdi import MEMORY, SETTINGS, STATES, initial_memory, memory_size, monitor_step
from rkctl.algebra.trace import Tracer, compile_traced
from rkctl.model.kernels import Kernels
from rkctl.settings import Tuning

__all__ = ["SensorMonitor", "ChannelHealth", "channel_health", "health_arrays", "sensor_events", "REASONS"]

_M = len(MEMORY)


@dataclass(frozen=True)
class ChannelHealth:
    """What the monitor concluded about one channel after the last sample.

    Attributes
    ----------
    state : str
        One of :data:`rkctl.algebra.fdi.STATES`: ``healthy``, ``bias``, ``stuck``, ``dropout``.
    used : bool
        The EKF update used the channel.
    bias : float
        Estimated offset being corrected (0 unless ``state == "bias"``) [measurement unit].
    """

    state: str
    used: bool
    bias: float


class SensorMonitor:
    """Per-channel FDI between the EKF prediction and update (filterpy-style public state).

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the controller model.
    tuning : Tuning
        Settings: ``R`` [measurement unit²] and the ``fdi_*`` thresholds
        (``fdi_k``, ``fdi_h`` [innovation standard deviations], ``fdi_flat``,
        ``fdi_dropout``, ``fdi_bias_samples``, ``fdi_recover`` [samples]).
    backend : {"auto", "compiled", "traced"}
        The generated C step where there is one (``auto``), only that, or the traced Python (same bits).

    Attributes
    ----------
    memory : list of float
        Per channel the entries of :data:`rkctl.algebra.fdi.MEMORY` (read-only copy).
    states : tuple of str
        Each channel's state.
    compiled : bool
        :meth:`step` runs the generated C step (False: the traced Python).
    """

    def __init__(self, kernels: Kernels, tuning: Tuning, *, backend: str = "auto"):
        if not isinstance(tuning, Tuning):
            raise ValueError(f"tuning: expected an rkctl.settings.Tuning, got {type(tuning).__name__}")
        self.kernels = kernels
        self.settings = [*tuning.fdi_settings, sys.float_info.epsilon]  # Python floats are double
        self._R = list(tuning.R)
        self._mem = initial_memory(kernels.nm)
        k = kernels
        nx, nm = k.nx, k.nm
        const = k.constants("ekf_predict")
        o3 = nx + nx * nx + nx * k.ntheta + nm
        h_idx = range(o3, o3 + nm * nx)
        self._H_const = [const[i] for i in h_idx] if all(i in const for i in h_idx) else None
        n_values = len(self._mem) + 2 * nm + (0 if self._H_const else nm * nx) + nx * nx
        fn = k.bound_object_step("sensor_monitor", [*self._R, *self.settings], n_values, backend)
        self.compiled = fn is not None
        self._fn = fn if fn is not None else self._compile()

    def _compile(self) -> Callable[..., list[float]]:
        """Trace :func:`~rkctl.algebra.fdi.monitor_step` into straight-line Python (:mod:`rkctl.algebra.trace`)."""
        k = self.kernels
        nx, nm = k.nx, k.nm
        R, settings, H_const = self._R, self.settings, self._H_const
        lo, hi = [c.lo for c in k.measurements], [c.hi for c in k.measurements]

        def build(tr: Tracer, mem: list, z: list, m_pred: list, H: list, P: list) -> list:
            zu, mask, mem1 = monitor_step(tr.ops, mem, z, m_pred, H_const or H, P, R, lo, hi, settings, nx, nm)
            return [*zu, *mask, *mem1]

        sizes = [memory_size(nm), nm, nm, 0 if H_const else nm * nx, nx * nx]
        return compile_traced(build, sizes, name=f"{k.model}_sensor_monitor")

    @classmethod
    def from_tuning(cls, kernels: Kernels, tuning: Tuning, *, backend: str = "auto") -> "SensorMonitor":
        """The monitor with the settings of ``tuning``.

        Parameters
        ----------
        kernels : Kernels
            Loaded kernels of the controller model.
        tuning : Tuning
            Resolved settings.
        backend : {"auto", "compiled", "traced"}
            As in :class:`SensorMonitor`.
        """
        return cls(kernels, tuning, backend=backend)

    def step(self, z: Sequence[float], m_pred: Sequence[float], H: Sequence[float], P: Sequence[float]) -> tuple[list[float], list[float]]:
        """Judge the measurements of one sample; returns (z_used, mask) for :meth:`RKEKF.update`.

        Parameters
        ----------
        z : sequence (nm,)
            Measurements y[n] [measurement units]; NaN marks a missing value.
        m_pred : sequence (nm,)
            Predicted measurements h(x⁻) [measurement units].
        H : sequence (nm·nx,)
            ∂h/∂x at x⁻, column-major [measurement unit / state unit].
        P : sequence (nx·nx,)
            Prior covariance P⁻ [state unit²].
        """
        nm = self.kernels.nm
        if len(z) != nm:
            raise ValueError(f"z: expected {nm} measurements [measurement units], got {len(z)}")
        zf = [float(v) for v in z]  # NumPy scalars would make the 0/1 flags NumPy booleans (no 1 - flag)
        out = self._fn(*self._mem, *zf, *m_pred, *(() if self._H_const else H), *P)
        self._mem = out[2 * nm:]
        return out[:nm], out[nm: 2 * nm]

    @property
    def memory(self) -> list[float]:
        """The channels' memory (entries of :data:`rkctl.algebra.fdi.MEMORY` per channel), a copy."""
        return list(self._mem)

    @property
    def states(self) -> tuple[str, ...]:
        """Each channel's state after the last sample (``healthy``, ``bias``, ``stuck``, ``dropout``)."""
        return tuple(STATES[int(round(self._mem[_M * i]))] for i in range(self.kernels.nm))

    @property
    def mismatch(self) -> bool:
        """True while the monitor blames the model, not a sensor, for its alarms (no offsets isolated)."""
        return self._mem[_M * self.kernels.nm] > 0.5

    @property
    def health(self) -> tuple[ChannelHealth, ...]:
        """Per channel: state, whether the update used it, and the offset corrected [measurement unit]."""
        return channel_health(self._mem, int(self.settings[SETTINGS.index("bias_samples")]), self.kernels.nm)


def channel_health(memory: Sequence[float], bias_samples: int, nm: int) -> tuple[ChannelHealth, ...]:
    """:class:`ChannelHealth` per channel from a monitor memory (object mode or the fused step's ``fdi_mem``).

    Parameters
    ----------
    memory : sequence
        The monitor memory (:data:`rkctl.algebra.fdi.MEMORY` per channel).
    bias_samples : int
        ``fdi_bias_samples`` [samples]: a bias channel is used (corrected) once its offset has that many samples.
    nm : int
        Number of measurement channels.
    """
    # the rule of health_arrays, for one sample without NumPy's per-call cost (~20 us): the fused step's
    # diagnostics read it every sample
    out = []
    ib, ic = MEMORY.index("bias"), MEMORY.index("count")
    for i in range(nm):
        st = STATES[int(round(memory[_M * i]))]
        corrected = st == "bias" and memory[_M * i + ic] >= bias_samples
        b = memory[_M * i + ib]
        out.append(ChannelHealth(st, st == "healthy" or corrected, float(b) if corrected and math.isfinite(b) else 0.0))
    return tuple(out)


def health_arrays(memory_rows: Any, bias_samples: int, nm: int) -> tuple[Any, Any, Any]:
    """:func:`channel_health` for many samples at once: state codes, corrected offsets and use, shape (N, nm) each.

    Parameters
    ----------
    memory_rows : ndarray, shape (N, memory_size(nm))
        The monitor memory after each sample.
    bias_samples : int
        ``fdi_bias_samples`` [samples].
    nm : int
        Number of measurement channels.
    """
    rows = np.asarray(memory_rows, dtype=float)
    ch = rows[:, : _M * nm].reshape(len(rows), nm, _M)
    codes = np.rint(ch[:, :, 0])
    corrected = (codes == STATES.index("bias")) & (ch[:, :, MEMORY.index("count")] >= bias_samples)
    bias = ch[:, :, MEMORY.index("bias")]
    offset = np.where(corrected & np.isfinite(bias), bias, 0.0)
    return codes, offset, (codes == 0) | corrected


#: Why a state is entered, for the run's summary.
REASONS = {
    "bias": "CUSUM alarm on the normalised innovation (fdi_k, fdi_h): an offset, estimated and corrected",
    "stuck": "reading unchanged for fdi_flat samples: excluded",
    "dropout": "fdi_dropout consecutive missing values: excluded",
}


def sensor_events(t: Sequence[float], codes: Any, names: Sequence[str]) -> list[dict[str, Any]]:
    """The sensor-fault episodes of a run, from its per-sample FDI state codes.

    Parameters
    ----------
    t : sequence (N,)
        Sample times [s].
    codes : array_like (N, nm)
        State code per sample and channel (:data:`rkctl.algebra.fdi.STATES`).
    names : sequence of str
        Measurement channel names.

    Returns
    -------
    list of dict
        One per episode (a channel leaving ``healthy`` until it is healthy
        again): ``channel``, ``state`` (the first isolated kind), ``states``
        (every kind in it, in order), ``detected_s`` and ``cleared_s`` [s]
        (None: not cleared by the end), ``reason``.
    """
    out: list[dict[str, Any]] = []
    c = np.rint(np.asarray(codes, dtype=float)).astype(int).reshape(len(t), len(names))
    for i, name in enumerate(names):
        col = c[:, i]
        bad = np.flatnonzero(col != 0)
        if not bad.size:  # the usual case: healthy throughout
            continue
        breaks = np.flatnonzero(np.diff(bad) > 1)
        starts = [int(bad[0]), *(int(bad[b + 1]) for b in breaks)]
        ends = [*(int(bad[b]) + 1 for b in breaks), int(bad[-1]) + 1]  # one past each episode's last sample
        for a, e in zip(starts, ends):
            seg = col[a:e]
            change = np.flatnonzero(np.diff(seg)) + 1
            kinds = [STATES[int(seg[0])], *(STATES[int(seg[j])] for j in change)]
            kinds = [k for j, k in enumerate(kinds) if j == 0 or k != kinds[j - 1]]
            out.append({"channel": name, "state": kinds[0], "states": kinds, "detected_s": float(t[a]),
                        "cleared_s": float(t[e]) if e < len(t) else None, "reason": REASONS[kinds[0]]})
    return sorted(out, key=lambda e: (e["detected_s"], e["channel"]))
