"""The settings of a closed loop: one :class:`Tuning` object, checked field by field.

One place for every setting a loop has (acados' options object): its default,
its check and its unit. A :class:`Tuning` is resolved once, from the runtime
defaults below, the plant's declared tuning (manifest), the case's overrides
(e.g. R in the noise case) and the caller's overrides, in that order; each
field is checked where it is set, against the model's signals. Everything
downstream reads its public fields: the object classes
(:class:`~rkctl.estimation.RKEKF`, :class:`~rkctl.estimation.RKEstimator`,
:class:`~rkctl.control.NarmaL2Controller`, ...), the fused C step
(:meth:`Tuning.fused_parameters` packs its settings vector by name from the
manifest) and the generator (``codegen/fused_header.py`` writes the C
defaults from a :class:`Tuning` of the plant).

The field checks are also what the object classes call on their own keyword
arguments, so a class built by hand accepts and rejects the same values.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable, Mapping, Sequence

from rkctl.model.setting_checks import (
    common_unit, plausible_range, as_covariance, as_diagonal, check_covariance_scale, check_variance_scale, as_penalty, check_horizon_any, check_iterations, check_expand_about, check_gate_sigma, check_range_margin, check_step_size, check_nonnegative, check_theta_bounds, check_theta0, default_output_scales, check_output_scales, check_rate_limits, check_pi_tau_c, check_nmpc_tol, check_fdi_sigma, check_fdi_samples, MAX_ITERATIONS,
)
from rkctl.model.manifest import Manifest, ParameterInfo, SignalInfo

__all__ = ["TUNING_DEFAULTS", "FDI_OFF", "RANGE_MARGIN", "MAX_ITERATIONS", "TUNING_KEYS", "ModelSignals", "Tuning"]

#: horizon K [samples], Gauss-Newton iterations, NARMA-L2 Taylor point, EKF innovation
#: gate [standard deviations] (None: off), estimator observability threshold, step size
#: mu [-] and regularisation delta (SPEC.md). Read-only.
TUNING_DEFAULTS: Mapping[str, Any] = MappingProxyType(
    {"horizon": 1, "iterations": 1, "expand_about": "zero", "gate_sigma": None, "hold_tol": 1e-9, "mu": 0.5, "delta": 1e-7,
     # sensor FDI (rkctl.algebra.fdi): CUSUM reference and threshold [innovation standard deviations],
     # stuck / dropout runs, offset estimate and recovery lengths [samples]
     "fdi_k": 1.0, "fdi_h": 40.0, "fdi_flat": 10, "fdi_dropout": 3, "fdi_bias_samples": 30, "fdi_recover": 30}
)

#: Tuning overrides that turn the sensor FDI off (no CUSUM, no stuck or dropout isolation):
#: the loop then behaves as before issue 14 (the "before" rows of docs/faults.md).
FDI_OFF: Mapping[str, Any] = MappingProxyType({"fdi_h": math.inf, "fdi_flat": 0, "fdi_dropout": 10**9})

#: Plausible range of a measurement or state: its declared bounds widened by this
#: fraction of their span on each side [-].
RANGE_MARGIN = 0.25

#: Every setting a run understands, with its meaning (units are the plant's).
TUNING_KEYS: Mapping[str, str] = MappingProxyType({
    "lam": "move penalty per input [(output unit / input unit)^2]",
    "Q": "EKF process noise covariance [state unit^2]",
    "R": "EKF measurement noise variances [measurement unit^2]",
    "P0": "EKF initial covariance [state unit^2]",
    "theta0": "initial parameter estimate [parameter units]",
    "mu": "estimator step size (0, 1] [-]",
    "delta": "estimator regularisation [(state unit / parameter unit)^2]",
    "horizon": "prediction horizon K [samples]",
    "iterations": "Gauss-Newton iterations per sample [-]",
    "expand_about": "NARMA-L2 Taylor point: 'zero' or 'previous'",
    "gate_sigma": "EKF innovation gate [standard deviations] or None",
    "hold_tol": "estimator observability threshold [(state unit / parameter unit)^2]",
    "y_scale": "output scales s_q of objective (37), weights 1/s_q^2 [output units] (default: 1 when the outputs share a unit, else their declared ranges)",
    "du_max": "input rate limits |u[n] - u[n-1]| <= du_max [input units per sample] (default: inf, no limit)",
    "pi_tau_c": "PI closed-loop time constant tau_c [s] (scalar or one per loop; default tau/10 of the fitted model)",
    "nmpc_tol": "NMPC IPOPT convergence tolerance on the scaled problem [-]",
    "fdi_k": "sensor FDI: CUSUM reference value k, half the smallest shift to detect [innovation standard deviations]",
    "fdi_h": "sensor FDI: CUSUM alarm threshold h [innovation standard deviations]; inf: no CUSUM",
    "fdi_flat": "sensor FDI: consecutive unchanged readings that mark a channel stuck [samples]; 0: off",
    "fdi_dropout": "sensor FDI: consecutive missing values that mark a dropout [samples]",
    "fdi_bias_samples": "sensor FDI: samples over which an offset is estimated before it is corrected [samples]",
    "fdi_recover": "sensor FDI: consecutive good samples that clear a stuck or dropped-out channel [samples]",
})


# --------------------------------------------------------------------------- model signals
@dataclass(frozen=True)
class ModelSignals:
    """What the settings are checked against: a model's signals and limits.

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
    """

    model: str
    states: tuple[SignalInfo, ...]
    inputs: tuple[SignalInfo, ...]
    outputs: tuple[SignalInfo, ...]
    measurements: tuple[SignalInfo, ...]
    theta_info: tuple[ParameterInfo, ...]
    kmax: int

    @classmethod
    def from_manifest(cls, manifest: Manifest) -> "ModelSignals":
        """The signals of a generated model."""
        return cls(manifest.model, manifest.signals("states"), manifest.signals("inputs"), manifest.signals("outputs"),
                   manifest.signals("measurements"), manifest.theta_info, manifest.kmax)


# --------------------------------------------------------------------------- the object
class Tuning:
    """Every setting of one closed loop, each checked when it is set.

    Build it with :meth:`resolve` (defaults, then the plant's declared tuning,
    then overrides) or :meth:`for_model`. Assigning a field re-checks it, so a
    :class:`Tuning` is never invalid; unknown names raise ``ValueError``.

    Parameters
    ----------
    signals : ModelSignals
        The model the settings are for.
    **values
        Initial settings, by the names of :data:`TUNING_KEYS`.

    Attributes
    ----------
    lam : list of float, (nu,)
        Move penalties λ of eq. (37) [(output unit / input unit)²].
    Q : list of float, (nx·nx,)
        EKF process noise covariance, row-major, symmetric PD [state unit²].
    R : list of float, (nm,)
        EKF measurement noise variances [measurement unit²].
    P0 : list of float, (nx·nx,)
        EKF initial covariance [state unit²].
    theta0 : list of float, (nθ,)
        Initial parameter estimate [parameter units].
    theta_lo, theta_hi : list of float, (nθ,)
        Bounds of the parameter estimates (default: the declared ranges) [parameter units].
    mu : float
        Estimator step size (0, 1] [-].
    delta : float
        Estimator regularisation of J0ᵀJ0 [(state unit / parameter unit)²].
    hold_tol : float
        Hold a parameter while (J0ᵀJ0)_jj is below this [(state unit / parameter unit)²].
    horizon : int
        Prediction horizon K [samples], >= 1 (the RK controllers need <= kmax).
    iterations : int
        Gauss-Newton iterations per sample.
    expand_about : {"zero", "previous"}
        NARMA-L2 Taylor point.
    gate_sigma : float or None
        EKF innovation gate [standard deviations] (None: off).
    range_margin : float
        Plausible measurement range: declared bounds widened by this fraction [-].
    y_scale : list of float, (ny,)
        Output scales of objective (37): weights 1/s² [output units]
        (default: 1 when the outputs share a unit, else their declared ranges).
    du_max : list of float, (nu,)
        Input rate limits |u[n] − u[n−1]| [input units per sample] (default inf: none).
    pi_tau_c, nmpc_tol
        Settings of the PI and NMPC baselines (None: their defaults).
    """

    #: settings without a runtime default: the plant file or the caller must give them
    _REQUIRED = ("lam", "Q", "R", "P0", "theta0")

    def __init__(self, signals: ModelSignals, **values: Any):
        object.__setattr__(self, "signals", signals)
        object.__setattr__(self, "_values", {})
        th = signals.theta_info
        base = {**TUNING_DEFAULTS, "range_margin": RANGE_MARGIN, "theta_lo": [p.lo for p in th], "theta_hi": [p.hi for p in th],
                "y_scale": default_output_scales(signals.outputs), "du_max": [math.inf] * len(signals.inputs),
                "pi_tau_c": None, "nmpc_tol": None}
        for key, value in base.items():
            self._values[key] = value
        for key in ("theta_lo", "theta_hi"):  # both bounds first: theta0 is checked against them
            if key in values:
                self._values[key] = values.pop(key)
        check_theta_bounds((self._values["theta_lo"], self._values["theta_hi"]), th)
        for key, value in values.items():
            setattr(self, key, value)

    # -- construction -----------------------------------------------------------
    @classmethod
    def resolve(cls, manifest: Manifest, *layers: Mapping[str, Any], names: Sequence[str] = ()) -> "Tuning":
        """Defaults, the manifest's declared tuning, then each of ``layers`` in order.

        Parameters
        ----------
        manifest : Manifest
            The generated model.
        *layers : mapping
            Overrides by setting name; a ``None`` value means "not set" (except
            ``gate_sigma``, where None turns the gate off).
        names : sequence of str, optional
            What each layer is called in error messages (default "tuning").

        Raises
        ------
        ValueError
            Unknown setting, a value its check refuses, or a required setting
            (``lam, Q, R, P0, theta0``) that neither the plant nor a layer gives.
        """
        return cls.from_layers(ModelSignals.from_manifest(manifest), manifest.tuning, *layers, names=names)

    @classmethod
    def from_layers(cls, signals: ModelSignals, declared: Mapping[str, Any], *layers: Mapping[str, Any], names: Sequence[str] = ()) -> "Tuning":
        """As :meth:`resolve`, from a model's signals and its declared tuning."""
        merged: dict[str, Any] = {}
        for i, src in enumerate((declared, *layers)):
            what = "plant tuning" if i == 0 else (names[i - 1] if i - 1 < len(names) else "tuning")
            if not isinstance(src, Mapping):
                raise ValueError(f"{what}: expected a mapping of setting names to values, got {type(src).__name__}")
            for key, value in src.items():
                if key not in TUNING_KEYS and key not in ("theta_lo", "theta_hi", "range_margin"):
                    raise ValueError(f"{what}: unknown setting {key!r} (known: {', '.join(TUNING_KEYS)})")
                if value is not None or key == "gate_sigma":
                    merged[key] = value
        missing = [k for k in cls._REQUIRED if k not in merged]
        if missing:
            raise ValueError(f"tuning: model '{signals.model}' declares no default for {', '.join(missing)}; pass them")
        return cls(signals, **merged)

    # -- checked fields -----------------------------------------------------------
    def __setattr__(self, key: str, value: Any) -> None:
        check = self._checks().get(key)
        if check is None:
            raise ValueError(f"tuning: unknown setting {key!r} (known: {', '.join(self._checks())})")
        self._values[key] = check(value)

    def __getattr__(self, key: str) -> Any:
        values = self.__dict__.get("_values")
        if values is not None and key in values:
            v = values[key]
            return list(v) if isinstance(v, list) else v
        raise AttributeError(key)

    def _checks(self) -> dict[str, Callable[[Any], Any]]:
        s, v = self.signals, self._values
        nx, nm, nu = len(s.states), len(s.measurements), len(s.inputs)
        ux, um = common_unit(s.states, "state"), common_unit(s.measurements, "measurement")

        def cov(name: str) -> Callable[[Any], list[float]]:
            def check(value: Any) -> list[float]:
                flat = as_covariance(value, nx, name, f"{ux}^2")
                check_covariance_scale(flat, s.states, name, f"{ux}^2")
                return flat
            return check

        def meas_var(value: Any) -> list[float]:
            R = as_diagonal(value, nm, "R", f"{um}^2")
            check_variance_scale(R, s.measurements)
            return R

        def bound(j: int) -> Callable[[Any], list[float]]:
            def check(value: Any) -> list[float]:
                pair = [v["theta_lo"], v["theta_hi"]]
                pair[j] = value
                lo, hi = check_theta_bounds((pair[0], pair[1]), s.theta_info)
                if "theta0" in v:
                    check_theta0(v["theta0"], s.theta_info, lo, hi)
                return [lo, hi][j]
            return check

        return {
            "lam": lambda x: as_penalty(x, nu, s.inputs),
            "Q": cov("Q"), "P0": cov("P0"), "R": meas_var,
            "theta0": lambda x: check_theta0(x, s.theta_info, v["theta_lo"], v["theta_hi"]),
            "theta_lo": bound(0), "theta_hi": bound(1),
            "mu": check_step_size,
            "delta": lambda x: check_nonnegative(x, "delta", "(state unit/theta unit)^2", "regularisation"),
            "hold_tol": lambda x: check_nonnegative(x, "hold_tol", "(state unit/theta unit)^2", ""),
            "horizon": check_horizon_any,
            "iterations": check_iterations,
            "expand_about": check_expand_about,
            "gate_sigma": check_gate_sigma,
            "range_margin": check_range_margin,
            "y_scale": lambda x: check_output_scales(x, s.outputs),
            "du_max": lambda x: check_rate_limits(x, s.inputs),
            "pi_tau_c": check_pi_tau_c,
            "nmpc_tol": check_nmpc_tol,
            "fdi_k": lambda x: check_fdi_sigma(x, "fdi_k", allow_inf=False),
            "fdi_h": lambda x: check_fdi_sigma(x, "fdi_h", allow_inf=True),
            "fdi_flat": lambda x: check_fdi_samples(x, "fdi_flat", minimum=0),
            "fdi_dropout": lambda x: check_fdi_samples(x, "fdi_dropout", minimum=1),
            "fdi_bias_samples": lambda x: check_fdi_samples(x, "fdi_bias_samples", minimum=1),
            "fdi_recover": lambda x: check_fdi_samples(x, "fdi_recover", minimum=1),
        }

    # -- read-only mapping view (``tuning["lam"]``, ``{**tuning}``) ---------------------
    def __getitem__(self, key: str) -> Any:
        if key not in self._values:
            raise KeyError(key)
        v = self._values[key]
        return list(v) if isinstance(v, list) else v

    def keys(self) -> list[str]:
        """The setting names."""
        return list(self._values)

    def __contains__(self, key: object) -> bool:
        return key in self._values

    def get(self, key: str, default: Any = None) -> Any:
        """A setting's value, or ``default`` when there is no such setting."""
        return self[key] if key in self._values else default

    # -- views ------------------------------------------------------------------
    def as_dict(self) -> dict[str, Any]:
        """Every setting by name (lists copied), e.g. for ``summary.json``."""
        return {k: (list(v) if isinstance(v, list) else v) for k, v in self._values.items()}

    def replace(self, **changes: Any) -> "Tuning":
        """A copy with ``changes`` applied (each checked)."""
        out = Tuning(self.signals, **{k: v for k, v in self._values.items() if k not in ("theta_lo", "theta_hi")},
                     theta_lo=self._values["theta_lo"], theta_hi=self._values["theta_hi"])
        for key, value in changes.items():
            setattr(out, key, value)
        return out

    def __repr__(self) -> str:
        return f"Tuning({self.signals.model!r}, " + ", ".join(f"{k}={v!r}" for k, v in self._values.items()) + ")"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Tuning) and other.signals == self.signals and other.as_dict() == self.as_dict()

    @property
    def gate2(self) -> float:
        """Squared innovation gate [standard deviations²]; inf when the gate is off."""
        g = self._values["gate_sigma"]
        return math.inf if g is None else g * g

    @property
    def fdi_settings(self) -> list[float]:
        """The sensor-FDI settings block (:data:`rkctl.algebra.fdi.SETTINGS` order) as floats."""
        v = self._values
        return [float(v[f"fdi_{n}"]) for n in ("k", "h", "flat", "dropout", "bias_samples", "recover")]

    @property
    def output_weights(self) -> list[float]:
        """Weights w_q = 1/s_q² of objective (37) [1/output unit²] (exactly 1 when s = 1)."""
        return [1.0 / (s * s) for s in self._values["y_scale"]]

    @property
    def meas_range(self) -> tuple[list[float], list[float]]:
        """Plausible measurement range (lo, hi) [measurement units]."""
        return plausible_range(self.signals.measurements, self._values["range_margin"])

    def fused_values(self) -> dict[str, list[float]]:
        """The fused step's settings blocks by name (``<model>_ctrl_params`` fields, issue 6).

        A required setting that was never set (a :class:`Tuning` built directly,
        not by :meth:`resolve`) is NaN here.
        """
        lo, hi = self.meas_range
        v, s = self._values, self.signals
        nx, nm, nu = len(s.states), len(s.measurements), len(s.inputs)
        nan = math.nan  # a required setting left unset (a plant that declares none): the C init rejects NaN
        return {
            "Q": list(v.get("Q", [nan] * (nx * nx))), "R": list(v.get("R", [nan] * nm)), "meas_lo": lo, "meas_hi": hi,
            "gate2": [self.gate2], "mu": [v["mu"]], "delta": [v["delta"]], "hold_tol": [v["hold_tol"]],
            "theta_lo": list(v["theta_lo"]), "theta_hi": list(v["theta_hi"]), "lam": list(v.get("lam", [nan] * nu)),
            "w_y": self.output_weights, "du_max": list(v["du_max"]),
            "fdi": [*self.fdi_settings, sys.float_info.epsilon],  # + the precision's resolution (double here)
            "u_lo": [s.lo for s in self.signals.inputs], "u_hi": [s.hi for s in self.signals.inputs],
        }

    def c_params(self, x0: Sequence[float], P0: Sequence[float], theta0: Sequence[float], u_init: Sequence[float]) -> dict[str, list[float]]:
        """The fields of the C ``<model>_ctrl_params`` struct (embedded/rkctl_ctrl.h), each as a list.

        Parameters
        ----------
        x0 : sequence (nx,)
            Initial estimate [state units].
        P0 : sequence (nx·nx,)
            Initial covariance [state unit²].
        theta0 : sequence (nθ,)
            Initial parameter estimate [parameter units].
        u_init : sequence (nu,)
            u[−1] [input units].
        """
        v = self.fused_values()
        out = {"Q": v["Q"], "R": v["R"], "P0": list(P0), "x0": list(x0), "theta0": list(theta0), "u_init": list(u_init),
               "meas_lo": v["meas_lo"], "meas_hi": v["meas_hi"],
               "gate_sigma": [0.0 if self.gate_sigma is None else float(self.gate_sigma)]}  # the struct's 0 = no gate
        for name in ("mu", "delta", "hold_tol", "theta_lo", "theta_hi", "lam", "u_lo", "u_hi"):
            out[name] = v[name]
        out["y_scale"] = self.y_scale  # the C library turns these into the weights w_y = 1/y_scale^2 of p
        out["du_max"] = v["du_max"]
        out["fdi"] = self.fdi_settings  # the C library adds its own precision's epsilon
        return out

    def fused_parameters(self, layout: Sequence[Mapping[str, Any]]) -> list[float]:
        """The settings vector ``p`` of a fused step, packed by name.

        Parameters
        ----------
        layout : sequence of mapping
            The blocks of ``p`` in order, each with ``name``, ``offset`` and
            ``size`` (``manifest.controller.params``).

        Raises
        ------
        ValueError
            A block this Tuning does not know, or one whose size differs
            (the model was generated by another rkctl: regenerate it).
        """
        values = self.fused_values()
        n = sum(int(b["size"]) for b in layout)
        p = [math.nan] * n
        for block in layout:
            name, off, size = block["name"], int(block["offset"]), int(block["size"])
            if name not in values:
                raise ValueError(f"fused step: settings block {name!r} is unknown to this rkctl; regenerate the model ('make codegen')")
            vals = values[name]
            if len(vals) != size:
                raise ValueError(f"fused step: settings block {name!r} has {size} entries, the tuning gives {len(vals)}; regenerate the model")
            p[off: off + size] = vals
        if any(math.isnan(x) for x in p):
            raise ValueError("fused step: the settings layout leaves entries unset; regenerate the model")
        return p
