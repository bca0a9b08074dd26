"""The checks of each setting of a loop: shape, range and units in one-line messages.

:class:`rkctl.settings.Settings` runs them when a field is set (each row of
:mod:`rkctl.settings.table` names its check), and the object
classes (:class:`~rkctl.estimation.RKEKF`, :class:`~rkctl.estimation.RKEstimator`,
the controllers) run the same ones on their own keyword arguments, so every path
accepts and rejects the same values.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from rkctl.model.checks import as_vector
from rkctl.model.manifest import ParameterInfo, SignalInfo

__all__ = ["MAX_ITERATIONS", "SIGMA_RANGE", "common_unit", "check_pi_tau_c", "check_nmpc_tol", "plausible_range", "as_covariance", "as_diagonal", "check_covariance_scale", "check_variance_scale", "as_penalty", "check_horizon_any", "check_iterations", "check_expand_about", "check_gate_sigma", "check_range_margin", "check_step_size", "check_nonnegative", "check_theta_bounds", "check_theta0", "check_initial_estimate", "default_output_scales", "check_output_scales", "check_rate_limits", "check_fdi_sigma", "check_fdi_samples"]

#: Upper limit on Gauss-Newton iterations per sample: each is unrolled into the traced step.
MAX_ITERATIONS = 100

#: Standard deviations allowed in Q, R and P0, as multiples of the declared range of the state
#: or channel (1 in its unit when unbounded). Below, products of P underflow into denormals and
#: the update divides by nothing; above, the Joseph update cancels every digit of R.
SIGMA_RANGE = (1e-12, 1e3)


def common_unit(signals: Sequence[SignalInfo], what: str) -> str:
    """The signals' unit when they share one, else ``"<what> units"`` (for messages)."""
    units = {s.unit for s in signals}
    return signals[0].unit if len(units) == 1 else f"{what} units"


def _span(s: SignalInfo) -> float:
    d = s.hi - s.lo
    return d if math.isfinite(d) and d > 0 else 1.0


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


def check_fdi_sigma(value: object, name: str, *, allow_inf: bool) -> float:
    """A sensor-FDI level [innovation standard deviations]: a number >= 0 (``fdi_k``) or > 0, inf allowed (``fdi_h``)."""
    g = float(value) if isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) else math.nan
    ok = (g >= 0 and math.isfinite(g)) if not allow_inf else (g > 0 and not math.isnan(g))
    if not ok:
        what = "a number > 0 (inf: no CUSUM)" if allow_inf else "a finite number >= 0"
        raise ValueError(f"{name}: must be {what} [innovation standard deviations], got {value!r}")
    return g


def check_fdi_samples(value: object, name: str, *, minimum: int) -> int:
    """A sensor-FDI run length [samples]: an integer >= ``minimum``."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool) or (isinstance(value, float) and value.is_integer())
    if not ok or int(value) < minimum or int(value) > 10**9:  # type: ignore[arg-type]
        raise ValueError(f"{name}: must be a whole number of samples >= {minimum}, got {value!r}")
    return int(value)  # type: ignore[arg-type]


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


def check_theta_bounds(lo_value: object, hi_value: object, info: Sequence[ParameterInfo], name: str) -> tuple[list[float], list[float]]:
    """(theta_lo, theta_hi) of the parameter estimates, each one value per parameter, lo <= hi [parameter units].

    ``name`` is the setting being set (``theta_lo`` or ``theta_hi``), for a message on its shape; a pair out
    of order names both.
    """
    nth = len(info)
    lo = as_vector(lo_value, nth, "theta_lo", info, allow_nonfinite=True)
    hi = as_vector(hi_value, nth, "theta_hi", info, allow_nonfinite=True)
    for j, p in enumerate(info):
        if math.isnan(lo[j]) or math.isnan(hi[j]) or lo[j] > hi[j]:
            raise ValueError(f"theta_lo, theta_hi: for {p.name} theta_lo = {lo[j]} must be <= theta_hi = {hi[j]} [{p.unit}]")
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


def spans(signals: Sequence[Any]) -> list[float]:
    """Declared ranges hi − lo per signal or parameter, 1 where a range is not finite and > 0 [their units]."""
    return [_span(s) for s in signals]


def check_scales(value: object, signals: Sequence[Any], name: str) -> list[float]:
    """One finite value > 0 per signal or parameter (scalar: the same for all) [their units]."""
    n = len(signals)
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).tolist()
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {n} scales, one each for " + ", ".join(f"{s.name} [{s.unit}]" for s in signals) + f", got {value!r}") from None
    for v, s in zip(arr, signals):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name}: scale of {s.name} must be finite and > 0 [{s.unit}], got {v}")
    return [float(v) for v in arr]


def check_choice(value: object, name: str, choices: Sequence[str]) -> str:
    """One of ``choices``."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name}: expected one of {', '.join(choices)}, got {value!r}")
    return value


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


def check_pi_tau_c(value: object) -> Any:
    """PI closed-loop time constant(s) [s]: finite and > 0, or None (the default)."""
    if value is None:
        return None
    arr = np.asarray(value, dtype=float) if not isinstance(value, bool) else np.array(math.nan)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"pi_tau_c: closed-loop time constant(s) must be finite and > 0 [s], got {value!r}")
    return value


def check_nmpc_tol(value: object) -> Any:
    """NMPC IPOPT tolerance [-]: finite and > 0, or None (the default)."""
    if value is None:
        return None
    if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"nmpc_tol: IPOPT tolerance must be finite and > 0 [-], got {value!r}")
    return float(value)
