"""What settings are checked against: a model's signals, parameters and limits."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Sequence

from rkctl.model.manifest import Manifest, ParameterInfo, SignalInfo

__all__ = ["ModelSignals", "SHAPES"]

#: The shapes a setting can have, by the signal group it runs over (``states2``: an nx x nx matrix).
SHAPES = ("scalar", "states", "states2", "inputs", "outputs", "meas", "theta")


_PLACEHOLDER = re.compile(r"\{(\w+)(?:/(\w+))?\}")


def _unit(signals: Sequence[SignalInfo]) -> str:
    """The signals' unit, or their units joined by ", " (as the generator writes them)."""
    units = [s.unit for s in signals]
    return units[0] if len(set(units)) == 1 else ", ".join(units)


def _ratio(num: str, den: str) -> str:
    """``num/den``, parenthesised where a part is a list or a ratio itself."""
    return f"({num})/({den})" if ("," in num or "," in den) else f"{num}/({den})" if "/" in den else f"{num}/{den}"


@dataclass(frozen=True)
class ModelSignals:
    """A model's signals and limits: what every setting is sized and checked by.

    Built from a manifest (:meth:`from_manifest`) at run time, or from a plant
    declaration by the generator before any manifest exists.

    Attributes
    ----------
    model : str
        Model name.
    states, inputs, outputs, measurements : tuple of SignalInfo
        Declared signals with units and bounds.
    theta_info : tuple of ParameterInfo
        The uncertain parameters θ, in kernel order.
    kmax : int
        Largest prediction horizon with a generated kernel [samples].
    slowest : float
        The plant's slowest stable time constant at the default scenario's start [samples] (inf: none).
    """

    model: str
    states: tuple[SignalInfo, ...]
    inputs: tuple[SignalInfo, ...]
    outputs: tuple[SignalInfo, ...]
    measurements: tuple[SignalInfo, ...]
    theta_info: tuple[ParameterInfo, ...]
    kmax: int
    slowest: float = math.inf

    @classmethod
    def from_manifest(cls, manifest: Manifest) -> "ModelSignals":
        """The signals of a generated model."""
        return cls(manifest.model, manifest.signals("states"), manifest.signals("inputs"), manifest.signals("outputs"),
                   manifest.signals("measurements"), manifest.theta_info, manifest.kmax, manifest.slowest_samples)

    def group(self, shape: str) -> tuple[SignalInfo, ...]:
        """The signals a setting of ``shape`` has one entry per (``states2``: per state, squared); none for a scalar."""
        return {"scalar": (), "states": self.states, "states2": self.states, "inputs": self.inputs, "outputs": self.outputs,
                "meas": self.measurements, "theta": self.theta_info}[shape]

    def size(self, shape: str) -> int:
        """Number of values of a setting of ``shape``."""
        n = len(self.group(shape))
        return 1 if shape == "scalar" else n * n if shape == "states2" else n

    def units(self) -> dict[str, str]:
        """Placeholders of the unit templates: ``x``, ``u``, ``y``, ``m``, ``th`` -> the group's unit(s)."""
        return {"x": _unit(self.states), "u": _unit(self.inputs), "y": _unit(self.outputs), "m": _unit(self.measurements),
                "th": _unit(self.theta_info) if self.theta_info else "-"}

    def format_unit(self, template: str) -> str:
        """A unit template in this model's units: ``{x}`` the state unit, ``{x/th}`` state per parameter unit, ..."""
        u = self.units()
        return _PLACEHOLDER.sub(lambda m: _ratio(u[m[1]], u[m[2]]) if m[2] else u[m[1]], template)
