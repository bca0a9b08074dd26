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
    m_used, mask = monitor.step(m, pred.m_pred, pred.H, pred.P_pred)   # prior P⁻
    x̂ = ekf.update(m_used, mask)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from rkctl.algebra.decode import sensor_health
from rkctl.algebra.fdi import GLOBAL, MEMORY, STATES, initial_memory
from rkctl.model.kernels import Kernels
from rkctl.model.steps import BoundStep, model_dims
from rkctl.settings import Settings
from rkctl.settings.consumers import settings_of, uses_settings
from rkctl.settings.targets import p_blocks

__all__ = ["SensorMonitor", "ChannelHealth", "sensor_events", "REASONS"]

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

    @classmethod
    def of_memory(cls, memory: Sequence[float], bias_samples: float, nm: int) -> tuple["ChannelHealth", ...]:
        """Per channel, from a monitor memory (:func:`rkctl.algebra.decode.sensor_health`, one sample).

        Parameters
        ----------
        memory : sequence
            The monitor memory (:data:`rkctl.algebra.fdi.MEMORY` per channel, then the shared entries).
        bias_samples : float
            ``fdi_bias_samples`` [samples].
        nm : int
            Number of measurement channels.
        """
        codes, offset, used = sensor_health(np.asarray(memory, dtype=float), bias_samples, nm)
        return tuple(cls(STATES[int(c)], bool(u), float(b)) for c, u, b in zip(codes, used, offset))


@uses_settings("monitor")
class SensorMonitor:
    """Per-channel FDI between the EKF prediction and update (filterpy-style public state).

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the controller model.
    settings : Settings, optional
        Resolved settings (default: the plant's declared ones); keyword settings below override them.
    compiled : bool or None
        The generated C step where there is one (None), only that (True), or the traced Python (False; same bits).

    Attributes
    ----------
    memory : list of float
        Per channel the entries of :data:`rkctl.algebra.fdi.MEMORY`, then :data:`rkctl.algebra.fdi.GLOBAL` (a copy).
    states : tuple of str
        Each channel's state.
    settings : Settings
        The settings it runs with.
    compiled : bool
        :meth:`step` runs the generated C step (False: the traced Python).
    """

    def __init__(self, kernels: Kernels, *, settings: Settings | None = None, compiled: bool | None = None, **overrides: Any):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        self.kernels = kernels
        self.settings = s = settings_of(kernels.manifest, settings, overrides, self.SETTINGS)  # type: ignore[attr-defined]
        self._mem = initial_memory(kernels.nm)
        dims = model_dims(kernels)
        self._step = BoundStep(kernels, "sensor_monitor", dims, p_blocks(s), compiled=compiled)
        self.compiled = self._step.compiled
        self._h_const = dims.h_const
        sl = self._step.slices
        self._cuts = (sl["m_used"], sl["mask"], sl["memory_next"])

    def step(self, m: Sequence[float], m_pred: Sequence[float], H: Sequence[float], P: Sequence[float]) -> tuple[list[float], list[float]]:
        """Judge the measurements of one sample; returns (m_used, mask) for :meth:`RKEKF.update`.

        Parameters
        ----------
        m : sequence (nm,)
            Measurements m[n] [measurement units]; NaN marks a missing value.
        m_pred : sequence (nm,)
            Predicted measurements h(x⁻) [measurement units].
        H : sequence (nm·nx,)
            ∂h/∂x at x⁻, column-major [measurement unit / state unit].
        P : sequence (nx·nx,)
            Prior covariance P⁻ [state unit²].
        """
        nm = self.kernels.nm
        if len(m) != nm:
            raise ValueError(f"m: expected {nm} measurements [measurement units], got {len(m)}")
        mf = [float(v) for v in m]  # NumPy scalars would make the 0/1 flags NumPy booleans (no 1 - flag)
        cm, ck, cmem = self._cuts
        out = self._step.fn(*self._mem, *mf, *m_pred, *(() if self._h_const else H), *P)
        self._mem = out[cmem]
        return out[cm], out[ck]

    def reset(self) -> None:
        """Every channel healthy, no history (the memory at the start)."""
        self._mem = initial_memory(self.kernels.nm)

    @property
    def memory(self) -> list[float]:
        """The channels' memory (entries of :data:`rkctl.algebra.fdi.MEMORY` per channel, then the shared ones), a copy."""
        return list(self._mem)

    @property
    def states(self) -> tuple[str, ...]:
        """Each channel's state after the last sample (``healthy``, ``bias``, ``stuck``, ``dropout``)."""
        return tuple(h.state for h in self.health)

    @property
    def mismatch(self) -> bool:
        """True while the monitor blames the model, not a sensor, for its alarms (no offsets isolated)."""
        return self._mem[_M * self.kernels.nm + GLOBAL.index("mismatch")] > 0.5

    @property
    def health(self) -> tuple[ChannelHealth, ...]:
        """Per channel: state, whether the update used it, and the offset corrected [measurement unit]."""
        return ChannelHealth.of_memory(self._mem, self.settings.fdi_bias_samples, self.kernels.nm)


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
