"""Estimator presets: the values a named preset gives the estimator's settings (row ``estimator``).

A preset is one layer of :meth:`rkctl.settings.Settings.from_layers`, above the
plant's declared settings and the case's, below the caller's (``--set``,
``settings=``), so an explicit value always wins:

- ``"paper"``: the paper's eq. (29) on raw units (``x_scale`` = ``theta_scale``
  = 1) with the plant's and the case's declared R, P0, μ, δ: the reproduction,
  bit for bit.
- ``"derived"`` (the users' default): scale-free. The estimator's error and step
  are taken in units of the declared state and parameter ranges (``x_scale``,
  ``theta_scale``), so μ, δ and ``hold_tol`` are dimensionless; the EKF's noise
  model follows the case's declared sensor noise: R_i = σ_i² where the case
  declares noise on channel i, else the plant's R_i but at most (FLOOR·span_i)²
  (an exact channel is trusted at least to the stated floor, not to a tuned value), P0 = diag(R)
  where every state is measured directly (the first measurement's covariance),
  and δ = δ₀ + max_i (σ_i/span_i)² / SIGMA_THETA² (the MAP step of a random-walk
  θ, a per-sample step of SIGMA_THETA of its range, under correction noise of
  the largest scaled sensor variance); without noise δ = δ₀, the row's default.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from rkctl.settings.checks import spans
from rkctl.settings.signals import ModelSignals
from rkctl.settings.table import ESTIMATORS, row

__all__ = ["estimator_preset", "ESTIMATORS", "FLOOR", "SIGMA_THETA", "PRESET_KEYS", "PAPER"]

#: The override that selects the paper's estimator: what the reproduction runs with (make demo, make report).
PAPER: Mapping[str, Any] = MappingProxyType({"estimator": "paper"})

#: Noise floor of a channel without declared noise, a fraction of its declared span [-].
FLOOR = 2e-4
#: Per-sample standard deviation of the θ step assumed by δ, a fraction of θ's declared range [-].
SIGMA_THETA = 0.2
#: The settings a preset may set.
PRESET_KEYS = ("x_scale", "theta_scale", "R", "P0", "delta")


def estimator_preset(name: str, signals: ModelSignals, noise_std: Mapping[str, float] | None = None, declared_R: Any = None) -> dict[str, Any]:
    """The settings preset ``name`` gives a model whose case declares ``noise_std`` (channel -> σ [channel unit]).

    Parameters
    ----------
    name : {"derived", "paper"}
        The preset.
    signals : ModelSignals
        The model.
    noise_std : mapping, optional
        The case's sensor noise (None or missing channels: none).
    declared_R : float or sequence, optional
        The plant's (and the case's) R [channel unit²] (None: none declared).
    """
    nx, nth = len(signals.states), len(signals.theta_info)
    if name == "paper":
        return {"x_scale": [1.0] * nx, "theta_scale": [1.0] * nth}
    if name != "derived":
        raise ValueError(f"estimator: expected one of {', '.join(ESTIMATORS)}, got {name!r}")
    meas = signals.measurements
    span_m = spans(meas)
    std = [abs(float((noise_std or {}).get(m.name, 0.0))) for m in meas]
    floor2 = [(FLOOR * sp) ** 2 for sp in span_m]
    given = floor2 if declared_R is None else np.broadcast_to(np.asarray(declared_R, dtype=float), (len(meas),)).tolist()
    R = [s * s if s > 0 else min(float(g), f) for s, g, f in zip(std, given, floor2)]
    worst = max([(s / sp) ** 2 for s, sp in zip(std, span_m)] or [0.0])
    out: dict[str, Any] = {"x_scale": spans(signals.states), "theta_scale": spans(signals.theta_info), "R": R,
                           "delta": float(row("delta").default) + worst / SIGMA_THETA**2}
    if len(meas) == nx and all(m.unit == s.unit for m, s in zip(meas, signals.states)):
        out["P0"] = [R[i] if i == j else 0.0 for i in range(nx) for j in range(nx)]
    return out
