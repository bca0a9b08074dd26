"""An independent numpy model of the three-tank system (eq. 43-44) for tests.

Written separately from codegen/plants/tts.py on purpose: it shares no code
with the generator, so agreement between the two is evidence, not tautology.
"""

from __future__ import annotations

import numpy as np

AZ13, AZ32, AZ10, AZ20, AZ30 = 0.52, 0.55, 0.26, 0.28, 0.45
AREA, SN, GRAV = 0.0154, 5e-5, 9.81
UMAX = 1e-4


def _root(d, eps):
    """sgn(d)√|d| (eps = 0) or the smoothing of docs/assumptions.md d/(d²+ε²)^(1/4)."""
    if eps == 0.0:
        return np.sign(d) * np.sqrt(np.abs(d))
    return d / (d * d + eps * eps) ** 0.25


def tts_rhs(x, u, az13=AZ13, eps=1e-3):
    h1, h2, h3 = x
    c = SN * np.sqrt(2 * GRAV)
    q13 = az13 * c * _root(h1 - h3, eps)
    q32 = AZ32 * c * _root(h3 - h2, eps)
    if eps == 0.0:
        q10, q20, q30 = (a * c * np.sqrt(abs(h)) for a, h in ((AZ10, h1), (AZ20, h2), (AZ30, h3)))
    else:
        q10, q20, q30 = (a * c * _root(h, eps) for a, h in ((AZ10, h1), (AZ20, h2), (AZ30, h3)))
    return np.array([u[0] - q13 - q10, u[1] + q32 - q20, q13 - q32 - q30]) / AREA


def tts_rk4(x, u, az13=AZ13, eps=1e-3, h=1.0):
    x = np.asarray(x, float)
    k1 = h * tts_rhs(x, u, az13, eps)
    k2 = h * tts_rhs(x + k1 / 2, u, az13, eps)
    k3 = h * tts_rhs(x + k2 / 2, u, az13, eps)
    k4 = h * tts_rhs(x + k3, u, az13, eps)
    return x + (k1 + 2 * k2 + 2 * k3 + k4) / 6


def steady_input(h1, h2, h3, az13=AZ13):
    """Pump flows [m³/s] that hold the exact plant at (h1, h2, h3)."""
    c = SN * np.sqrt(2 * GRAV)
    q13 = az13 * c * np.sqrt(h1 - h3)
    q32 = AZ32 * c * np.sqrt(h3 - h2)
    return np.array([q13 + AZ10 * c * np.sqrt(h1), AZ20 * c * np.sqrt(h2) - q32])
