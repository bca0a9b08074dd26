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
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from rkctl.model.checks import as_vector
from rkctl.model.manifest import Manifest, ParameterInfo, SignalInfo

__all__ = ["TUNING_DEFAULTS", "RANGE_MARGIN", "MAX_ITERATIONS", "TUNING_KEYS", "ModelSignals", "Tuning"]

#: horizon K [samples], Gauss-Newton iterations, NARMA-L2 Taylor point, EKF innovation
#: gate [standard deviations] (None: off), estimator observability threshold, step size
#: mu [-] and regularisation delta (SPEC.md). Read-only.
TUNING_DEFAULTS: Mapping[str, Any] = MappingProxyType(
    {"horizon": 1, "iterations": 1, "expand_about": "zero", "gate_sigma": None, "hold_tol": 1e-9, "mu": 0.5, "delta": 1e-7}
)

#: Plausible range of a measurement or state: its declared bounds widened by this
#: fraction of their span on each side [-].
RANGE_MARGIN = 0.25

#: Upper limit on Gauss-Newton iterations per sample: each is unrolled into the traced step.
MAX_ITERATIONS = 100

#: Standard deviations allowed in Q, R and P0, as multiples of the declared range of the state
#: or channel (1 in its unit when unbounded). Below, products of P underflow into denormals and
#: the update divides by nothing; above, the Joseph update cancels every digit of R.
SIGMA_RANGE = (1e-12, 1e3)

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


def _unit(signals: Sequence[SignalInfo], what: str) -> str:
    units = {s.unit for s in signals}
    return signals[0].unit if len(units) == 1 else f"{what} units"


def _span(s: SignalInfo) -> float:
    d = s.hi - s.lo
    return d if math.isfinite(d) and d > 0 else 1.0


# --------------------------------------------------------------------------- field checks
def plausible_range(signals: Sequence[Any], margin: float) -> tuple[list[float], list[float]]:
    """Declared bounds widened by ``margin`` times their span on each side (unbounded: unchanged)."""
    lo, hi = [], []
    for s in signals:
        span = (s.hi - s.lo) if math.isfinite(s.hi - s.lo) else 0.0
        lo.append(s.lo - margin * span)
        hi.append(s.hi + margin * span)
    return lo, hi


def as_covariance(value: object, n: int, name: str, unit: str) -> list[float]:
    """Scalar (σ²·I), vector (diagonal) or matrix -> flat symmetric PD n x n; ``ValueError`` otherwise."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a scalar, ({n},) variances or an ({n}, {n}) matrix [{unit}], got {value!r}") from None
    if arr.ndim == 0:
        arr = np.eye(n) * float(arr)
    elif arr.shape == (n,):
        arr = np.diag(arr)
    elif arr.shape == (n * n,):
        arr = arr.reshape(n, n)
    elif arr.shape != (n, n):
        raise ValueError(f"{name}: expected a scalar, ({n},) variances or an ({n}, {n}) matrix [{unit}], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: entries must be finite [{unit}]")
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=0.0):
        raise ValueError(f"{name}: covariance must be symmetric [{unit}]")
    eig = np.linalg.eigvalsh(arr)
    if eig.min() <= 0:
        raise ValueError(f"{name}: covariance must be positive definite [{unit}], smallest eigenvalue {eig.min():.3g}")
    return [float(v) for v in (0.5 * arr + 0.5 * arr.T).ravel()]  # halves first: no overflow near the largest double


def as_diagonal(value: object, n: int, name: str, unit: str) -> list[float]:
    """Scalar, vector or diagonal matrix of variances > 0 -> list of n variances."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a scalar, ({n},) variances or a diagonal ({n}, {n}) matrix [{unit}], got {value!r}") from None
    if arr.ndim == 2:
        if arr.shape != (n, n):
            raise ValueError(f"{name}: expected ({n}, {n}) [{unit}], got shape {arr.shape}")
        if np.any(arr - np.diag(np.diag(arr))):
            raise ValueError(f"{name}: must be diagonal [{unit}] (channels are updated one at a time)")
        arr = np.diag(arr)
    elif arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected a scalar, ({n},) variances or a diagonal ({n}, {n}) matrix [{unit}], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name}: variances must be finite and > 0 [{unit}], got {arr.tolist()}")
    return [float(v) for v in arr]


def _check_scale(v: float, span_lo: float, span_hi: float, label: str, unit: str, what: str) -> None:
    lo, hi = (SIGMA_RANGE[0] * span_lo) ** 2, (SIGMA_RANGE[1] * span_hi) ** 2
    if not lo <= v <= hi:
        raise ValueError(
            f"{label}: variance {v:.3g} [{unit}] outside the numerically safe range [{lo:.3g}, {hi:.3g}] "
            f"(standard deviations {SIGMA_RANGE[0]:g} to {SIGMA_RANGE[1]:g} times the {what} range)"
        )


def check_covariance_scale(flat: Sequence[float], states: Sequence[SignalInfo], name: str, unit: str) -> None:
    """Eigenvalues of the flat n x n covariance within :data:`SIGMA_RANGE` of the states' ranges."""
    n, spans = len(states), [_span(s) for s in states]
    eig = np.linalg.eigvalsh(np.array(flat).reshape(n, n)).tolist() if all(map(math.isfinite, flat)) else [math.inf]
    for v in eig:
        _check_scale(v, min(spans), max(spans), name, unit, "state")


def check_variance_scale(variances: Sequence[float], channels: Sequence[SignalInfo]) -> None:
    """Each channel's variance within :data:`SIGMA_RANGE` of its declared range."""
    for v, s in zip(variances, channels):
        _check_scale(v, _span(s), _span(s), f"R[{s.name}]", f"{s.unit}^2", "channel")


def as_penalty(value: object, nu: int, inputs: Sequence[Any]) -> list[float]:
    """λ: scalar or one per input, finite and > 0 [(output unit / input unit)²]."""
    unit = f"(output unit/{inputs[0].unit})^2" if inputs else "(output unit/input unit)^2"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"lam: expected a number or {nu} numbers, one per input [{unit}], got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(nu, float(arr))
    if arr.shape != (nu,):
        raise ValueError(f"lam: expected a scalar or {nu} move penalties, one per input [{unit}], got shape {arr.shape}")
    lam = arr.tolist()
    for j, v in enumerate(lam):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"lam: move penalty for {inputs[j].name} must be > 0 and finite [(output unit/{inputs[j].unit})^2], got {v}")
    return lam


def check_horizon_any(value: object) -> int:
    """A prediction horizon K >= 1 [samples]. The RK controllers also need K <= kmax (their
    generated kernels) and check it; NMPC, which builds its own prediction, may go beyond."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"horizon: prediction horizon K must be an integer >= 1 [samples], got {value!r}")
    return int(value)


def check_iterations(value: object) -> int:
    """Gauss-Newton iterations per sample: an integer in 1..:data:`MAX_ITERATIONS`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= MAX_ITERATIONS:
        raise ValueError(
            f"iterations: Gauss-Newton iterations per sample must be an integer in 1..{MAX_ITERATIONS} [-] "
            f"(each one is unrolled into the traced step), got {value!r}"
        )
    return int(value)


def check_expand_about(value: object) -> str:
    """NARMA-L2's Taylor point: ``"zero"`` (eq. 5) or ``"previous"`` (u[n−1])."""
    if value not in ("zero", "previous"):
        raise ValueError(f"expand_about: expected 'zero' or 'previous', got {value!r}")
    return str(value)


def check_gate_sigma(value: object) -> float | None:
    """EKF innovation gate [standard deviations]: a finite number > 0, or None (off)."""
    if value is None:
        return None
    g = float(value) if isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) else math.nan
    if not math.isfinite(g) or g <= 0:
        raise ValueError(f"gate_sigma: must be a finite number > 0 [innovation standard deviations] or None, got {value!r}")
    return g


def check_range_margin(value: object) -> float:
    """Widening of the declared bounds into the plausible range [fraction of the span], finite and >= 0."""
    m = float(value) if isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) else math.nan
    if not math.isfinite(m) or m < 0:
        raise ValueError(f"range_margin: must be finite and >= 0 [fraction of the range], got {value!r}")
    return m


def check_step_size(value: object) -> float:
    """Estimator step size μ in (0, 1] [-]."""
    if isinstance(value, bool) or not (isinstance(value, (int, float, np.floating)) and 0 < value <= 1):
        raise ValueError(f"mu: step size must be in (0, 1] [-], got {value!r}")
    return float(value)


def check_nonnegative(value: object, name: str, unit: str, what: str) -> float:
    """A finite number >= 0."""
    if isinstance(value, bool) or not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{name}: {what + ' ' if what else ''}must be finite and >= 0 [{unit}], got {value!r}")
    return float(value)


def check_theta_bounds(bounds: tuple[object, object] | None, info: Sequence[ParameterInfo]) -> tuple[list[float], list[float]]:
    """(lo, hi) of the parameter estimates: the declared ranges when None [parameter units]."""
    nth = len(info)
    if bounds is None:
        lo, hi = [p.lo for p in info], [p.hi for p in info]
    else:
        if not isinstance(bounds, (tuple, list)) or len(bounds) != 2:
            raise ValueError("bounds: expected (lo, hi)")
        lo = as_vector(bounds[0], nth, "bounds[0] (theta lower bound)", info, allow_nonfinite=True)
        hi = as_vector(bounds[1], nth, "bounds[1] (theta upper bound)", info, allow_nonfinite=True)
    for j, p in enumerate(info):
        if math.isnan(lo[j]) or math.isnan(hi[j]) or lo[j] > hi[j]:
            raise ValueError(f"bounds: for {p.name} lo={lo[j]} must be <= hi={hi[j]} [{p.unit}]")
    return list(lo), list(hi)


def check_theta0(value: object, info: Sequence[ParameterInfo], lo: Sequence[float], hi: Sequence[float]) -> list[float]:
    """θ̂[0]: one finite value per parameter, within (lo, hi) [parameter units]."""
    th = as_vector(value, len(info), "theta0", info)
    for j, p in enumerate(info):
        if not lo[j] <= th[j] <= hi[j]:
            raise ValueError(f"theta0: {p.name} = {th[j]} [{p.unit}] lies outside its bounds [{lo[j]}, {hi[j]}]")
    return th


def check_initial_estimate(x0: object, states: Sequence[SignalInfo], margin: float) -> list[float]:
    """x̂[0]: nx finite values within the states' plausible range (bounds widened by ``margin``) [state units]."""
    x = as_vector(x0, len(states), "x0", states)
    xlo, xhi = plausible_range(states, margin)
    for i, s in enumerate(states):
        if not xlo[i] <= x[i] <= xhi[i]:
            raise ValueError(
                f"x0: {s.name} = {x[i]} [{s.unit}] lies outside its plausible range "
                f"[{xlo[i]:g}, {xhi[i]:g}] (declared bounds widened by range_margin)"
            )
    return x


def default_output_scales(outputs: Sequence[SignalInfo]) -> list[float]:
    """Output scales s_q of objective (37) when the plant declares none [output units].

    Outputs that share one unit need no weighting: s = 1 (the paper's objective,
    bit for bit). Outputs in different units are scaled by their declared
    ranges hi − lo, so that a 1 % move of each weighs the same; an output in a
    mixed-unit plant without a finite range needs ``y_scale`` declared (NaN here,
    refused when the objective is built).
    """
    if len({s.unit for s in outputs}) <= 1:
        return [1.0] * len(outputs)
    return [(s.hi - s.lo) if math.isfinite(s.hi - s.lo) and s.hi > s.lo else math.nan for s in outputs]


def check_output_scales(value: object, outputs: Sequence[SignalInfo]) -> list[float]:
    """y_scale: one finite value > 0 per controlled output (scalar: the same for all) [output units]."""
    n = len(outputs)
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).tolist()
    except (TypeError, ValueError):
        raise ValueError(f"y_scale: expected {n} output scales, one per output (" + ", ".join(f"{s.name} [{s.unit}]" for s in outputs) + f"), got {value!r}") from None
    for v, s in zip(arr, outputs):
        if not (math.isfinite(v) and v > 0):
            hint = " (outputs in different units are scaled by their declared ranges: declare finite bounds or y_scale)" if math.isnan(v) else ""
            raise ValueError(f"y_scale: scale of output {s.name} must be finite and > 0 [{s.unit}], got {v}{hint}")
    return [float(v) for v in arr]


def check_rate_limits(value: object, inputs: Sequence[SignalInfo]) -> list[float]:
    """du_max: one value > 0 per input, inf or None for none (scalar: the same for all) [input units per sample]."""
    n = len(inputs)
    if value is None:
        value = math.inf
    elif isinstance(value, (list, tuple)):
        value = [math.inf if v is None else v for v in value]
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).tolist()
    except (TypeError, ValueError):
        raise ValueError(f"du_max: expected {n} rate limits, one per input, got {value!r}") from None
    for v, s in zip(arr, inputs):
        if math.isnan(v) or not v > 0:
            raise ValueError(f"du_max: rate limit of input {s.name} must be > 0 (inf: none) [{s.unit} per sample], got {v}")
    return [float(v) for v in arr]


def _pi_tau_c(value: object) -> Any:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float) if not isinstance(value, bool) else np.array(math.nan)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"pi_tau_c: closed-loop time constant(s) must be finite and > 0 [s], got {value!r}")
    return value


def _nmpc_tol(value: object) -> Any:
    if value is None:
        return None
    if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"nmpc_tol: IPOPT tolerance must be finite and > 0 [-], got {value!r}")
    return float(value)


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
        ux, um = _unit(s.states, "state"), _unit(s.measurements, "measurement")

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
            "pi_tau_c": _pi_tau_c,
            "nmpc_tol": _nmpc_tol,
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
            "u_lo": [s.lo for s in self.signals.inputs], "u_hi": [s.hi for s in self.signals.inputs],
        }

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
