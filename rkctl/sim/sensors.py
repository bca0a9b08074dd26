"""Measurement model: true noise-free measurements plus seeded noise and sensor faults."""

from __future__ import annotations

import math
from typing import Callable, Mapping, Sequence

import numpy as np

from rkctl.model.manifest import SignalInfo

__all__ = ["Sensors", "SensorFault"]

#: A sensor fault: ``fault(t, values) -> values`` (t in s), applied after the noise.
SensorFault = Callable[[float, list[float]], list[float]]


class Sensors:
    """m[n] = h(x[n]) + v[n], v ~ N(0, diag(σ²)) from a seeded generator.

    Each sample draws one standard normal per noisy channel, in channel order,
    from ``numpy.random.default_rng(seed)``.

    Parameters
    ----------
    channels : sequence of SignalInfo
        The measurement channels (names and units).
    noise_std : mapping
        σ per channel name [channel unit]; absent channels are exact.
    seed : int
        Seed of the noise generator (``numpy.random.default_rng``).
    faults : sequence of callables
        Sensor faults applied in order after the noise (see :data:`SensorFault`).

    Attributes
    ----------
    sigma : list of float
        σ per channel [channel unit] (0: exact).
    seed : int
        Seed of the noise generator.
    faults : list of callables
        The sensor faults, in the order they apply.
    """

    def __init__(self, channels: Sequence[SignalInfo], noise_std: Mapping[str, float] | None = None, *, seed: int = 0, faults: Sequence[SensorFault] = ()):
        if isinstance(channels, (str, bytes)) or not all(hasattr(c, "name") and hasattr(c, "unit") for c in channels) or not channels:
            raise ValueError("channels: expected a non-empty sequence of measurement channels with name and unit (Kernels.measurements)")
        names = [c.name for c in channels]
        self.sigma = [0.0] * len(names)
        if noise_std is not None and not isinstance(noise_std, Mapping):
            raise ValueError(f"noise_std: expected a mapping of channel name to sigma [channel unit], got {type(noise_std).__name__}")
        for name, s in (noise_std or {}).items():
            if name not in names:
                raise ValueError(f"noise_std: unknown measurement channel {name!r} (channels: {', '.join(names)})")
            raw = s
            try:
                s = float(s) if not isinstance(s, bool) else math.nan
            except (TypeError, ValueError):
                s = math.nan
            if not math.isfinite(s) or s < 0:
                raise ValueError(f"noise_std: {name} must be finite and >= 0 [{channels[names.index(name)].unit}], got {raw!r}")
            self.sigma[names.index(name)] = s
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed: expected an integer >= 0, got {seed!r}")
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)
        self._noisy = [(i, s) for i, s in enumerate(self.sigma) if s > 0]
        self.faults = list(faults)
        for i, f in enumerate(self.faults):
            if not callable(f):
                raise ValueError(f"faults: entry {i} is not callable (expected f(t [s], values) -> values), got {type(f).__name__}")

    def noise(self, steps: int) -> np.ndarray:
        """The noise :meth:`measure` adds over the first ``steps`` samples, drawn ahead from a fresh generator.

        One ``standard_normal((steps, k))`` from ``numpy.random.default_rng(seed)``
        (k: the noisy channels) gives the same numbers, in the same order, as
        ``steps`` calls drawing k each; row n, channel i holds σ_i·v (0 on exact
        channels, which :meth:`measure` leaves untouched: see :attr:`sigma`).
        This generator's own state is not used.

        Parameters
        ----------
        steps : int
            Number of samples.

        Returns
        -------
        ndarray, shape (steps, nm)
            σ·v per sample and channel [channel unit].
        """
        out = np.zeros((steps, len(self.sigma)))
        if self._noisy:
            idx = [i for i, _ in self._noisy]
            v = np.random.default_rng(self.seed).standard_normal((steps, len(idx)))
            out[:, idx] = np.array([s for _, s in self._noisy]) * v
        return out

    def measure(self, t: float, m_true: Sequence[float]) -> list[float]:
        """Measured values at time t [s] from the true noise-free measurements."""
        m = list(m_true)
        if self._noisy:
            v = self._rng.standard_normal(len(self._noisy)).tolist()
            for (i, s), vi in zip(self._noisy, v):
                m[i] = m[i] + s * vi
        for fault in self.faults:
            m = fault(t, m)
        return m
