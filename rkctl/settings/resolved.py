"""The settings of one closed loop: a :class:`Settings` object, checked row by row.

One place for every setting a loop has (acados' options object): each is a
row of :mod:`rkctl.settings.table` with its default, its check and its unit.
A :class:`Settings` is resolved once, from the runtime defaults, the plant's
declared settings (manifest), the case's overrides (e.g. R in the noise case)
and the caller's overrides, in that order; each field is checked where it is
set, against the model's signals. Everything downstream reads its public
fields: the object classes (:class:`~rkctl.estimation.RKEKF`,
:class:`~rkctl.estimation.RKEstimator`, the controllers, ...), the fused C
step (:func:`rkctl.settings.targets.pack_p` packs its settings vector from
them), the C library's parameter struct and the controller FMU.
"""

from __future__ import annotations

import math
from types import MappingProxyType
from typing import Any, Mapping, Sequence

from rkctl.model.manifest import Manifest
from rkctl.settings.checks import plausible_range
from rkctl.settings.signals import ModelSignals
from rkctl.settings.presets import estimator_preset
from rkctl.settings.table import ESTIMATORS, REQUIRED, SETTINGS, CheckContext

__all__ = ["Settings", "FDI_OFF"]

#: Overrides that turn the sensor FDI off (no CUSUM, no outlier gate, no stuck or dropout isolation):
#: the "FDI off" rows of docs/faults.md.
FDI_OFF: Mapping[str, Any] = MappingProxyType({"fdi_h": math.inf, "fdi_h_large": math.inf, "fdi_gate": math.inf, "fdi_flat": 0,
                                               "fdi_dropout": 10**9})


#: Checked values by (model signals, the merged overrides' repr): a run of a configuration resolved before checks nothing again.
_RESOLVED: dict[tuple[ModelSignals, str], dict[str, Any]] = {}
_RESOLVED_MAX = 64  #: configurations kept (a tuning sweep resolves thousands)
_PLAIN = (int, float, str, bool, type(None))


def _plain(value: Any) -> bool:
    """Numbers, strings, None and lists or tuples of them: values whose repr says all a check reads."""
    if type(value) in (list, tuple):
        return all(_plain(v) for v in value)
    return type(value) in _PLAIN


def _memo_key(signals: ModelSignals, merged: Mapping[str, Any]) -> tuple[ModelSignals, str] | None:
    """The key of :data:`_RESOLVED` for these overrides, or None (a value of another type, signals that do not hash)."""
    if not all(_plain(v) for v in merged.values()):
        return None
    try:
        hash(signals)
    except TypeError:
        return None
    return signals, repr(merged)


def _preset_layer(signals: ModelSignals, base: Sequence[Any], callers: Sequence[Any], case: Any) -> dict[str, Any]:
    """The estimator preset's values: the last ``estimator`` any layer gives (else the row's default), on the case's noise
    and the R of ``base`` (the plant's and the case's settings)."""
    name, R = SETTINGS["estimator"].default, None
    for src in (*base, *callers):
        if isinstance(src, Mapping) and src.get("estimator") is not None:
            name = src["estimator"]
    for src in base:
        if isinstance(src, Mapping) and src.get("R") is not None:
            R = src["R"]
    if name not in ESTIMATORS:
        return {}  # the row's check names the bad value
    try:
        return estimator_preset(name, signals, None if case is None else case.noise_std, R)
    except (TypeError, ValueError):  # a declared R of the wrong shape: the row's check names it
        return estimator_preset(name, signals, None if case is None else case.noise_std)


class Settings:
    """Every setting of one closed loop, each checked when it is set (rows of :data:`rkctl.settings.SETTINGS`).

    Build it with :meth:`resolve` (defaults, then the plant's declared
    settings, then overrides). Assigning a field re-checks it, so a
    :class:`Settings` is never invalid; unknown names raise ``ValueError``. A
    setting without a default that nobody set (``lam``, ``Q``, ``R``, ``P0``,
    ``theta0`` for a plant that declares none) raises ``ValueError`` when read.

    Parameters
    ----------
    signals : ModelSignals
        The model the settings are for.
    **values
        Initial values, by setting name.

    Attributes
    ----------
    signals : ModelSignals
        The model.
    """

    def __init__(self, signals: ModelSignals, **values: Any):
        object.__setattr__(self, "signals", signals)
        object.__setattr__(self, "_values", {})
        unknown = [k for k in values if k not in SETTINGS]
        if unknown:
            raise ValueError(f"settings: unknown setting {unknown[0]!r} (known: {', '.join(SETTINGS)})")
        for name, row in SETTINGS.items():  # in table order: a check sees the rows before it, checked, the later ones as given
            value = values[name] if name in values else row.default_for(signals)
            if value is REQUIRED:
                continue
            seen = {**{k: v for k, v in values.items() if k not in self._values}, **self._values}
            self._values[name] = row.check(value, CheckContext(signals, seen)) if row.check else value

    # -- construction -----------------------------------------------------------
    @classmethod
    def resolve(cls, manifest: Manifest, *layers: Mapping[str, Any], names: Sequence[str] = (), case: Any = None) -> "Settings":
        """Defaults, the manifest's declared settings, the case's, the estimator preset, then each of ``layers`` in order.

        Parameters
        ----------
        manifest : Manifest
            The generated model.
        *layers : mapping
            Overrides by setting name; a ``None`` value means "not set"
            (except where None is a value, ``gate_sigma``: no gate).
        names : sequence of str, optional
            What each layer is called in error messages (default "settings").
        case : Case, optional
            The scenario's case (:class:`rkctl.sim.scenario.Case`): its settings, and its
            declared sensor noise for the estimator preset (:mod:`rkctl.settings.presets`).

        Raises
        ------
        ValueError
            Unknown setting or a value its check refuses.
        """
        return cls.from_layers(ModelSignals.from_manifest(manifest), manifest.settings, *layers, names=names, case=case)

    @classmethod
    def from_layers(cls, signals: ModelSignals, declared: Mapping[str, Any], *layers: Mapping[str, Any], names: Sequence[str] = (),
                    case: Any = None) -> "Settings":
        """As :meth:`resolve`, from a model's signals and its declared settings."""
        base = [declared] if case is None else [declared, case.settings]
        srcs = (*base, _preset_layer(signals, base, layers, case), *layers)
        labels = ("plant settings", *(["case settings"] if case is not None else []), "estimator preset", *names)
        merged: dict[str, Any] = {}
        for i, src in enumerate(srcs):
            what = labels[i] if i < len(labels) else "settings"
            if not isinstance(src, Mapping):
                raise ValueError(f"{what}: expected a mapping of setting names to values, got {type(src).__name__}")
            for key, value in src.items():
                if key not in SETTINGS:
                    raise ValueError(f"{what}: unknown setting {key!r} (known: {', '.join(SETTINGS)})")
                if value is not None or SETTINGS[key].none_is_value:
                    merged[key] = value
        key = _memo_key(signals, merged)
        values = _RESOLVED.get(key) if key is not None else None
        if values is None:
            out = cls(signals, **merged)
            if key is not None:
                if len(_RESOLVED) >= _RESOLVED_MAX:
                    _RESOLVED.clear()
                _RESOLVED[key] = out.as_dict()
            return out
        out = cls.__new__(cls)  # the same values as checked before (as replace() shares them)
        object.__setattr__(out, "signals", signals)
        object.__setattr__(out, "_values", dict(values))
        return out

    # -- checked fields -----------------------------------------------------------
    def __setattr__(self, key: str, value: Any) -> None:
        self._values.update(self._checked(key, value, self._values))

    def _checked(self, key: str, value: Any, current: Mapping[str, Any]) -> dict[str, Any]:
        """``{key: value}`` checked against ``current``, with the rows that depend on it re-checked (theta0 on new bounds)."""
        row = SETTINGS.get(key)
        if row is None:
            raise ValueError(f"settings: unknown setting {key!r} (known: {', '.join(SETTINGS)})")
        values = dict(current)
        values[key] = row.check(value, CheckContext(self.signals, values)) if row.check else value
        if key in ("theta_lo", "theta_hi"):
            other = "theta_hi" if key == "theta_lo" else "theta_lo"
            if other in values:  # the pair stays ordered
                SETTINGS[other].check(values[other], CheckContext(self.signals, values))
            if "theta0" in values:
                SETTINGS["theta0"].check(values["theta0"], CheckContext(self.signals, values))
        return {key: values[key]}

    def __getattr__(self, key: str) -> Any:
        values = self.__dict__.get("_values")
        if values is None or key not in SETTINGS:
            raise AttributeError(key)
        if key not in values:
            raise ValueError(f"settings: model '{self.signals.model}' declares no {key} and none was given; pass {key}=...")
        v = values[key]
        return list(v) if isinstance(v, list) else v

    # -- read-only mapping view (``settings["lam"]``, ``{**settings}``) ---------------------
    def __getitem__(self, key: str) -> Any:
        if key not in self._values:
            raise KeyError(key)
        v = self._values[key]
        return list(v) if isinstance(v, list) else v

    def keys(self) -> list[str]:
        """The names of the settings that have a value."""
        return list(self._values)

    def __contains__(self, key: object) -> bool:
        return key in self._values

    def get(self, key: str, default: Any = None) -> Any:
        """A setting's value, or ``default`` when it has none."""
        return self[key] if key in self._values else default

    def missing(self) -> list[str]:
        """Settings without a value (no default, none declared or given)."""
        return [k for k in SETTINGS if k not in self._values]

    # -- views ------------------------------------------------------------------
    def as_dict(self) -> dict[str, Any]:
        """Every setting with a value, by name (lists copied), e.g. for ``summary.json``."""
        return {k: (list(v) if isinstance(v, list) else v) for k, v in self._values.items()}

    def replace(self, **changes: Any) -> "Settings":
        """A copy with ``changes`` applied (each checked; None leaves a setting as it is, except where None is a value)."""
        values = dict(self._values)
        for key, value in changes.items():
            if value is None and key in SETTINGS and not SETTINGS[key].none_is_value:
                continue
            values.update(self._checked(key, value, values))
        out = Settings.__new__(Settings)
        object.__setattr__(out, "signals", self.signals)
        object.__setattr__(out, "_values", values)
        return out

    def __repr__(self) -> str:
        return f"Settings({self.signals.model!r}, " + ", ".join(f"{k}={v!r}" for k, v in self._values.items()) + ")"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Settings) and other.signals == self.signals and other.as_dict() == self.as_dict()

    __hash__ = None  # type: ignore[assignment]

    # -- derived values -------------------------------------------------------------
    @property
    def gate2(self) -> float:
        """Squared innovation gate [standard deviations²]; inf when the gate is off."""
        g = self._values["gate_sigma"]
        return math.inf if g is None else g * g

    @property
    def output_weights(self) -> list[float]:
        """Weights w_q = 1/s_q² of objective (37) [1/output unit²] (exactly 1 when s = 1)."""
        return [1.0 / (s * s) for s in self._values["y_scale"]]

    @property
    def meas_range(self) -> tuple[list[float], list[float]]:
        """Plausible measurement range (lo, hi) [measurement units]: the declared bounds widened by ``range_margin``."""
        return plausible_range(self.signals.measurements, self._values["range_margin"])

    def values_of(self, names: Sequence[str]) -> dict[str, Any]:
        """The values of ``names`` (each checked; a missing required one raises ``ValueError``)."""
        return {n: getattr(self, n) for n in names}
