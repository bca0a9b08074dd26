"""Input schedules for identification experiments: PRBS, multisine, random steps (``rkctl excite``).

Every schedule moves each input around an operating point u0 by at most its
amplitude a (both in the input's unit), stays within the input's bounds and,
where the plant's settings declares rate limits (``du_max``, input units per
sample), moves by no more than that per sample (a jump becomes a ramp). The
band [f_lo, f_hi] [Hz] says which frequencies to excite:

- ``prbs``: a maximum-length pseudo-random binary sequence (a linear feedback
  shift register) between u0 − a and u0 + a; its clock period is
  Tc = 0.44/f_hi (the half-power frequency of a PRBS), its period
  (2ⁿ − 1)·Tc the shortest at least 1/f_lo. Inputs get the same sequence shifted by
  a fraction of its period (seeded), so they are nearly uncorrelated.
- ``multisine``: a sum of sines on the grid k/duration within the band,
  interleaved between the inputs (input j takes every nu-th line, so the
  inputs are orthogonal), Schroeder phases, scaled to peak at a.
- ``steps``: levels drawn uniformly in u0 ± a, each held for a random time
  between 1/(2·f_hi) and 1/(2·f_lo) (at most a quarter of the duration).

Without a band, it comes from the plant: the time constants τ of its
linearisation at (x0, u0) with the nominal parameters give
f_lo = 1/(2π·5·τ_max) and f_hi = min(3/(2π·τ_min), 1/(4·Ts)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

__all__ = ["KINDS", "Design", "Schedule", "prbs", "multisine", "steps", "rate_limited", "lfsr", "default_band"]

#: The kinds of schedule ``rkctl excite --kind`` makes.
KINDS = ("prbs", "multisine", "steps", "optimal")

#: Feedback taps of maximum-length Fibonacci LFSRs, by register length.
_TAPS = {2: (2, 1), 3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5), 10: (10, 7),
         11: (11, 9), 12: (12, 6, 4, 1), 13: (13, 4, 3, 1), 14: (14, 5, 3, 1), 15: (15, 14), 16: (16, 15, 13, 4),
         17: (17, 14), 18: (18, 11)}


@dataclass(frozen=True)
class Design:
    """What a schedule is asked to do, in the plant's units.

    Attributes
    ----------
    names, units : tuple of str
        Inputs and their units.
    lo, hi : ndarray (nu,)
        Input bounds [input units].
    u0 : ndarray (nu,)
        Operating point [input units].
    amplitude : ndarray (nu,)
        Largest excursion from u0 per input [input units].
    band : tuple of float
        (f_lo, f_hi) [Hz].
    duration : float
        Length [s].
    Ts : float
        Sample time [s].
    du_max : ndarray (nu,)
        Rate limits [input units per sample] (inf: none).
    seed : int
        Seed of the random parts.
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray
    u0: np.ndarray
    amplitude: np.ndarray
    band: tuple[float, float]
    duration: float
    Ts: float
    du_max: np.ndarray
    seed: int = 0

    def __post_init__(self) -> None:
        nu = len(self.names)
        for what, v in (("u0", self.u0), ("amplitude", self.amplitude), ("du_max", self.du_max)):
            if np.shape(v) != (nu,):
                raise ValueError(f"--{what}: expected {nu} values (one per input: {', '.join(self.names)}), got {np.size(v)}")
        if not (math.isfinite(self.duration) and self.duration >= 3 * self.Ts):
            raise ValueError(f"--duration: must be at least 3 samples ({3 * self.Ts:g} s), got {self.duration:g} s")
        for j, name in enumerate(self.names):
            a, c, u = float(self.amplitude[j]), float(self.u0[j]), self.units[j]
            if not (self.lo[j] <= c <= self.hi[j]):
                raise ValueError(f"--u0: {name} = {c:g} [{u}] lies outside its bounds [{self.lo[j]:g}, {self.hi[j]:g}]")
            room = min(c - self.lo[j], self.hi[j] - c)
            if not (a > 0 and math.isfinite(a)):
                raise ValueError(f"--amplitude: {name} must be > 0 [{u}], got {a:g}")
            if a > room * (1 + 1e-12):
                raise ValueError(f"--amplitude: {name} {c:g} ± {a:g} [{u}] leaves its bounds [{self.lo[j]:g}, {self.hi[j]:g}]; "
                                 f"at most {room:g} around this u0")
        f_lo, f_hi = self.band
        nyq = 0.5 / self.Ts
        if not (0 < f_lo < f_hi <= nyq * (1 + 1e-12)):
            raise ValueError(f"--band: expected 0 < f_lo < f_hi <= {nyq:g} Hz (half the sample rate), got {f_lo:g}:{f_hi:g} Hz")

    @property
    def N(self) -> int:
        """Number of samples."""
        return int(round(self.duration / self.Ts))


@dataclass(frozen=True)
class Schedule:
    """An input schedule: one row per sample.

    Attributes
    ----------
    t : ndarray (N,)
        Times [s], from 0.
    u : ndarray (N, nu)
        Inputs [input units].
    kind : str
        How it was made (:data:`KINDS`).
    design : Design
        What it was asked to do.
    info : dict
        What the design predicts or chose (e.g. the optimal design's expected intervals).
    """

    t: np.ndarray
    u: np.ndarray
    kind: str
    design: Design
    info: dict = field(default_factory=dict)


def lfsr(n: int, length: int, state: int = 1) -> np.ndarray:
    """``length`` bits (0/1) of the maximum-length LFSR of ``n`` bits from a non-zero ``state`` (period 2ⁿ − 1)."""
    if n not in _TAPS:
        raise ValueError(f"n: LFSR length must be in {min(_TAPS)}..{max(_TAPS)}, got {n}")
    taps = _TAPS[n]
    reg = state % (2**n - 1) + 1
    out = np.empty(length, dtype=np.int8)
    for i in range(length):
        out[i] = reg & 1
        bit = 0
        for tp in taps:
            bit ^= (reg >> (n - tp)) & 1
        reg = (reg >> 1) | (bit << (n - 1))
    return out


def rate_limited(u: np.ndarray, u_start: np.ndarray, du_max: np.ndarray) -> np.ndarray:
    """``u`` (N, nu) followed as closely as the rate limits allow, from u[−1] = ``u_start`` [input units]."""
    if not np.any(np.isfinite(du_max)):
        return u
    out = np.empty_like(u)
    prev = np.asarray(u_start, float)
    for n in range(len(u)):
        prev = prev + np.clip(u[n] - prev, -du_max, du_max)
        out[n] = prev
    return out


def _finish(d: Design, kind: str, levels: np.ndarray, info: dict | None = None) -> Schedule:
    u = np.clip(rate_limited(levels, d.u0, d.du_max), d.lo, d.hi)
    return Schedule(np.arange(d.N) * d.Ts, u, kind, d, dict(info or {}))


def prbs(d: Design) -> Schedule:
    """A maximum-length PRBS per input (see the module docstring)."""
    N, nu = d.N, len(d.names)
    Tc = max(1, int(round(0.44 / (d.band[1] * d.Ts))))
    n = next((k for k in sorted(_TAPS) if (2**k - 1) * Tc * d.Ts >= 1.0 / d.band[0]), max(_TAPS))
    period = 2**n - 1
    rng = np.random.default_rng(d.seed)
    base = lfsr(n, period)
    start = int(rng.integers(period))
    levels = np.empty((N, nu))
    for j in range(nu):
        shift = (start + j * period // max(nu, 1)) % period
        bits = np.roll(base, -shift)
        seq = np.repeat(np.resize(bits, -(-N // Tc)), Tc)[:N]
        levels[:, j] = d.u0[j] + d.amplitude[j] * (2.0 * seq - 1.0)
    return _finish(d, "prbs", levels, {"clock_period_s": Tc * d.Ts, "register_bits": n, "period_s": period * Tc * d.Ts})


def multisine(d: Design) -> Schedule:
    """Interleaved Schroeder-phased multisines (see the module docstring)."""
    N, nu = d.N, len(d.names)
    T = N * d.Ts
    k_lo, k_hi = max(1, int(math.ceil(d.band[0] * T))), int(math.floor(d.band[1] * T))
    lines = np.arange(k_lo, k_hi + 1)
    if len(lines) < nu:
        raise ValueError(f"--band: {d.band[0]:g}:{d.band[1]:g} Hz holds {len(lines)} lines of a {T:g} s multisine; "
                         f"{nu} inputs need at least {nu} (widen the band or lengthen --duration)")
    t = np.arange(N) * d.Ts
    levels = np.empty((N, nu))
    for j in range(nu):
        ks = lines[j::nu]
        K = len(ks)
        phase = -np.pi * np.arange(1, K + 1) * np.arange(K) / K
        s = np.cos(2 * np.pi * np.outer(t, ks / T) + phase).sum(axis=1)
        levels[:, j] = d.u0[j] + d.amplitude[j] * s / np.max(np.abs(s))
    return _finish(d, "multisine", levels, {"lines_per_input": [len(lines[j::nu]) for j in range(nu)]})


def steps(d: Design) -> Schedule:
    """Random levels in u0 ± a held for random times (see the module docstring)."""
    N, nu = d.N, len(d.names)
    rng = np.random.default_rng(d.seed)
    t_min = max(1, int(round(0.5 / (d.band[1] * d.Ts))))
    t_max = max(t_min, min(int(round(0.5 / (d.band[0] * d.Ts))), N // 4))
    levels = np.empty((N, nu))
    for j in range(nu):
        n = 0
        while n < N:
            h = int(rng.integers(t_min, t_max + 1))
            levels[n:n + h, j] = d.u0[j] + d.amplitude[j] * rng.uniform(-1.0, 1.0)
            n += h
    return _finish(d, "steps", levels, {"hold_s": [t_min * d.Ts, t_max * d.Ts]})


def default_band(time_constants: Sequence[float], Ts: float) -> tuple[float, float]:
    """(f_lo, f_hi) [Hz] from the plant's time constants τ [s] (see the module docstring).

    Parameters
    ----------
    time_constants : sequence of float
        Time constants of the linearised plant [s] (finite, > 0).
    Ts : float
        Sample time [s].
    """
    tau = [v for v in time_constants if math.isfinite(v) and v > 0]
    if not tau:
        return 1.0 / (2 * math.pi * 50 * Ts), 1.0 / (4 * Ts)
    f_hi = min(3.0 / (2 * math.pi * min(tau)), 0.25 / Ts)
    f_lo = min(1.0 / (2 * math.pi * 5 * max(tau)), 0.5 * f_hi)
    return f_lo, f_hi
