"""What to run: :class:`RunConfig`, checked when it is made."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

from rkctl.control.registry import FUSED, spec

__all__ = ["RunConfig", "RUN_MODES"]

#: How a run computes its samples: ``object`` (the objects' compiled C steps where there are),
#: ``traced`` (the objects' traced Python), ``fused`` (one generated C call per sample; the whole
#: closed loop in C where the plant is the built-in simulator and a compiler or a cached engine is
#: at hand), ``fused-python`` (the fused step called from the Python loop). The same samples to the
#: last bit; ``summary.json`` says which loop ran them (``engine``).
RUN_MODES = ("object", "traced", "fused", "fused-python")


@dataclass(frozen=True)
class RunConfig:
    """What to run; ``None`` means: take it from the plant's manifest.

    Every field is checked when the config is made (``ValueError`` naming it).

    Parameters
    ----------
    model : str
        Generated model name or folder.
    controller : str
        A controller of :data:`rkctl.control.registry.CONTROLLERS` (``narma-l2``, ``gpc``, ...).
    case : str
        A case of the scenario: ``nominal``, ``noise``, ``param`` for TTS-A.
    scenario : str, optional
        Declared scenario name (default: the plant's first).
    reference_file : path, optional
        CSV with columns t, r1, ..., replacing the scenario's reference.
    steps : int, optional
        Number of samples (default: the scenario's).
    seed : int
        Measurement noise seed.
    settings : mapping
        Setting overrides by name (:data:`rkctl.settings.SETTINGS`), applied after the plant's and the case's.
    fault : str, optional
        A fault the plant declares (``manifest.faults``, :mod:`rkctl.sim.faults`).
    fault_time : float, optional
        Onset of ``fault`` [s] (default: the declared one).
    mode : str
        One of :data:`RUN_MODES` (default ``object``).
    input_file : path, optional
        The input schedule the ``open-loop`` controller plays (``t``, ``u.<input>`` columns
        with units, e.g. from ``rkctl excite``); for no other controller.
    """

    model: str = "tts"
    controller: str = "narma-l2"
    case: str = "nominal"
    scenario: str | None = None
    reference_file: str | None = None
    steps: int | None = None
    seed: int = 0
    settings: Mapping[str, Any] = field(default_factory=dict)
    fault: str | None = None
    fault_time: float | None = None
    mode: str = "object"
    input_file: str | None = None

    def __post_init__(self) -> None:
        spec(self.controller)  # a known controller
        for name in ("model", "case"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(f"{name}: expected a non-empty string, got {getattr(self, name)!r}")
        if self.mode not in RUN_MODES:
            raise ValueError(f"mode: expected one of {', '.join(RUN_MODES)}, got {self.mode!r}")
        if self.mode != "object" and self.controller not in FUSED:
            raise ValueError(f"mode: {self.mode!r} exists for {', '.join(FUSED)}, not for controller {self.controller!r}")
        if self.steps is not None and (isinstance(self.steps, bool) or not isinstance(self.steps, int) or self.steps < 3):
            raise ValueError(f"steps: number of samples must be an integer >= 3, got {self.steps!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: expected an integer >= 0 (the measurement noise seed), got {self.seed!r}")
        if not isinstance(self.settings, Mapping):
            raise ValueError(f"settings: expected a mapping of setting names to values, got {type(self.settings).__name__}")
        if (self.input_file is not None) != (self.controller == "open-loop"):
            raise ValueError("input_file: the open-loop controller plays an input schedule (--input FILE), and only it does")
        if self.fault_time is not None and self.fault is None:
            raise ValueError("fault_time: an onset [s] was given without a fault")
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))

    def __reduce__(self) -> Any:  # picklable (Dask): the read-only settings as a plain dict
        return (_make, (self.as_dict(),))

    def as_dict(self) -> dict[str, Any]:
        """The fields by name (settings as a plain dict)."""
        return {f: (dict(getattr(self, f)) if f == "settings" else getattr(self, f)) for f in self.__dataclass_fields__}


def _make(fields: dict[str, Any]) -> RunConfig:
    return RunConfig(**fields)
