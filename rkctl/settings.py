"""Runtime defaults of the settings a plant's declared tuning may leave out.

One place for them: the runner resolves a run's settings from these, the
object classes use them as their keyword defaults, and the fused C step is
generated with them (``codegen/fused.py``), so all three agree.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any, Mapping

__all__ = ["TUNING_DEFAULTS", "RANGE_MARGIN"]

#: horizon K [samples], Gauss-Newton iterations, NARMA-L2 Taylor point, EKF innovation
#: gate [standard deviations] (None: off), estimator observability threshold, step size
#: mu [-] and regularisation delta (SPEC.md). Read-only.
TUNING_DEFAULTS: Mapping[str, Any] = MappingProxyType(
    {"horizon": 1, "iterations": 1, "expand_about": "zero", "gate_sigma": None, "hold_tol": 1e-9, "mu": 0.5, "delta": 1e-7}
)

#: Plausible range of a measurement or state: its declared bounds widened by this
#: fraction of their span on each side [-].
RANGE_MARGIN = 0.25
