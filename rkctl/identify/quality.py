"""How good the identified model is: NRMSE fit per channel, and whether the residuals are white.

- Fit [%] per measurement channel, as system-identification users know it
  (MATLAB's ``compare``): 100·(1 − ‖m − m̂‖ / ‖m − mean(m)‖), m̂ the model's
  free simulation (output error, from an initial state fitted to those data).
  100 % is a perfect fit, 0 % no better than the channel's mean.
- Residual whiteness per channel: the autocorrelation ρ_k of the residuals
  for lags 1..L and the Ljung-Box statistic Q = n(n+2) Σ ρ_k²/(n−k), χ² with
  L degrees of freedom for white residuals; its p-value (Wilson-Hilferty
  approximation of the χ² tail, within 1e-3 for L ≥ 10). p < 0.01 says the
  model leaves structure in the data (unmodelled dynamics, wrong noise model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["fit_percent", "Whiteness", "whiteness", "chi2_sf"]


def fit_percent(measured: np.ndarray, simulated: np.ndarray) -> float:
    """NRMSE fit of one channel [%] (NaN samples left out; NaN if the channel is constant or absent).

    Parameters
    ----------
    measured, simulated : ndarray (N,)
        Measured and simulated values [measurement unit].
    """
    ok = np.isfinite(measured) & np.isfinite(simulated)
    if ok.sum() < 2:
        return math.nan
    m, s = measured[ok], simulated[ok]
    den = np.linalg.norm(m - m.mean())
    return float(100.0 * (1.0 - np.linalg.norm(m - s) / den)) if den > 0 else math.nan


def chi2_sf(q: float, k: int) -> float:
    """P(χ²_k > q), Wilson-Hilferty approximation [-].

    Parameters
    ----------
    q : float
        The statistic [-].
    k : int
        Degrees of freedom.
    """
    if q <= 0:
        return 1.0
    z = ((q / k) ** (1.0 / 3.0) - (1.0 - 2.0 / (9.0 * k))) / math.sqrt(2.0 / (9.0 * k))
    return 0.5 * math.erfc(z / math.sqrt(2.0))


@dataclass(frozen=True)
class Whiteness:
    """The whiteness test of one channel's residuals.

    Attributes
    ----------
    lags : int
        L.
    acf : ndarray (L,)
        Autocorrelation at lags 1..L [-].
    band : float
        ±1.96/√n, the 95 % band of a white sequence's autocorrelation [-].
    q : float
        Ljung-Box statistic [-].
    p_value : float
        Its χ²_L tail probability [-].
    """

    lags: int
    acf: np.ndarray
    band: float
    q: float
    p_value: float

    @property
    def white(self) -> bool:
        """Not rejected at the 1 % level."""
        return self.p_value >= 0.01


def whiteness(residual: np.ndarray, lags: int = 20) -> Whiteness:
    """Ljung-Box test of the residuals of one channel (NaN samples dropped).

    Parameters
    ----------
    residual : ndarray (N,)
        Residuals [measurement unit].
    lags : int
        Number of lags L.
    """
    e = residual[np.isfinite(residual)]
    n = len(e)
    L = max(1, min(lags, n // 4))
    if n < 8 or not np.any(e != e.mean()):
        return Whiteness(L, np.full(L, np.nan), math.nan, math.nan, math.nan)
    e = e - e.mean()
    c0 = float(e @ e)
    acf = np.array([float(e[:-k] @ e[k:]) / c0 for k in range(1, L + 1)])
    q = float(n * (n + 2) * np.sum(acf**2 / (n - np.arange(1, L + 1))))
    return Whiteness(L, acf, 1.959963984540054 / math.sqrt(n), q, chi2_sf(q, L))
