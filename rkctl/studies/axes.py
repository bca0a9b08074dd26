"""Display units of plot axes: values a reader can take in (25 ml/s, not 0.000025 m^3/s).

A signal whose plant declares a display unit (``Signal(..., display=("ml/s", 1e6))``)
is drawn in it. Else in its own unit when its values lie between 0.1 and 1000.
Otherwise in the first display unit of :data:`DISPLAY_UNITS` that brings them
between 1 and 1000 (m^3/s -> l/s or ml/s, m -> mm, W -> kW, ...), and failing
that in engineering notation: the unit multiplied by 10^(3k) (``u [1e-06 m^3/s]``).
The values themselves (CSV, summary) stay in the plant's units.
"""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np

__all__ = ["DISPLAY_UNITS", "display_scale"]

#: unit -> (display unit, factor: value in display unit = factor × value in unit), in order of preference.
DISPLAY_UNITS: dict[str, tuple[tuple[str, float], ...]] = {
    "m^3/s": (("l/s", 1e3), ("ml/s", 1e6), ("l/h", 3.6e6)),
    "m^2": (("cm^2", 1e4), ("mm^2", 1e6)),
    "m": (("mm", 1e3), ("µm", 1e6), ("km", 1e-3)),
    "m/s": (("mm/s", 1e3),),
    "s": (("ms", 1e3), ("µs", 1e6), ("h", 1 / 3600)),
    "kg/s": (("g/s", 1e3), ("mg/s", 1e6)),
    "W": (("kW", 1e-3), ("MW", 1e-6), ("mW", 1e3)),
    "Pa": (("kPa", 1e-3), ("bar", 1e-5), ("MPa", 1e-6)),
    "L/s": (("mL/s", 1e3),),
    "mol/L": (("mmol/L", 1e3),),
    "V": (("mV", 1e3), ("kV", 1e-3)),
    "A": (("mA", 1e3),),
}


def _largest(values: Iterable[float]) -> float:
    arr = np.abs(np.asarray(list(values), float))
    arr = arr[np.isfinite(arr)]
    return float(arr.max()) if arr.size else 0.0


def display_scale(unit: str, values: Iterable[float], declared: tuple[str, float] | None = None) -> tuple[float, str]:
    """(factor, unit label) to draw ``values`` [``unit``] with: drawn value = factor × value.

    Parameters
    ----------
    unit : str
        The signal's unit, e.g. ``"m^3/s"``.
    values : iterable of float
        What will be drawn (the data and any bound lines) [``unit``]; non-finite values are ignored.
    declared : (str, float), optional
        The display unit the plant declares for the signal and its factor (``Signal.display``): used as it is.
    """
    if declared is not None:
        return float(declared[1]), declared[0]
    big = _largest(values)
    if big == 0.0 or 0.1 <= big < 1000.0:
        return 1.0, unit
    for name, factor in DISPLAY_UNITS.get(unit, ()):
        if 1.0 <= big * factor < 1000.0:
            return factor, name
    k = math.floor(math.log10(big) / 3)  # engineering notation: 10^(3k)
    return 10.0 ** (-3 * k), f"1e{3 * k:+03d} {unit}".replace("+", "")
