"""Argument checks shared by the public API: shapes, finiteness, units in messages."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from rkctl.model.manifest import SignalInfo

__all__ = ["as_vector", "describe", "check_positive", "check_finite_scalar", "check_horizon"]

def describe(signals: Sequence[SignalInfo] | None) -> str:
    """``"h1, h2, h3 [m]"`` for messages."""
    if not signals:
        return ""
    units = {s.unit for s in signals}
    names = ", ".join(s.name for s in signals)
    if len(units) == 1:
        return f"{names} [{signals[0].unit}]"
    return ", ".join(f"{s.name} [{s.unit}]" for s in signals)


def as_vector(value: object, n: int, name: str, signals: Sequence[SignalInfo] | None = None, *, allow_nonfinite: bool = False) -> list[float]:
    """Check ``value`` is n finite numbers (shape (n,), (n, 1) or a scalar if n == 1).

    Returns the values as a list of Python floats. Raises ``ValueError`` naming
    the argument, its expected size and units.
    """
    what = describe(signals)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {n} numbers ({what}), got {value!r}") from None
    if arr.ndim == 0 and n == 1:
        arr = arr.reshape(1)
    if arr.shape not in ((n,), (n, 1)):
        raise ValueError(f"{name}: expected shape ({n},) ({what}), got shape {arr.shape}")
    out = arr.reshape(n).tolist()
    if not allow_nonfinite:
        for i, v in enumerate(out):
            if not math.isfinite(v):
                label = f"{signals[i].name} [{signals[i].unit}]" if signals else f"entry {i}"
                raise ValueError(f"{name}: non-finite value {v} in {label}")
    return out


def check_finite_scalar(value: object, name: str, unit: str) -> float:
    """A finite float, or ``ValueError`` naming ``name`` and its unit."""
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number [{unit}], got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite [{unit}], got {v}")
    return v


def check_positive(value: object, name: str, unit: str, *, allow_zero: bool = False) -> float:
    """A finite float > 0 (or >= 0 with ``allow_zero``), else ``ValueError``."""
    v = check_finite_scalar(value, name, unit)
    if v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{name}: must be {'>= 0' if allow_zero else '> 0'} [{unit}], got {v}")
    return v


def check_horizon(K: object, kmax: int, model: str, name: str = "K") -> int:
    """K if it is an integer in 1..kmax [samples], else ``ValueError`` naming ``name`` (the argument or setting)."""
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or not 1 <= int(K) <= kmax:
        raise ValueError(
            f"{name}: prediction horizon must be an integer in 1..{kmax} [samples] "
            f"(the generated kernels of '{model}'; for more, declare kmax in the plant file or regenerate with rkctl codegen --kmax), got {K!r}"
        )
    return int(K)
