"""RK-EKF: extended Kalman filter on the Runge-Kutta model (paper eq. 19-28).

The prediction uses one call of the generated ``ekf_predict`` kernel, which
returns F(x̂, u, θ̂), A = ∂F/∂x (eq. 22-28), ∂F/∂θ for the estimator (eq. 30)
and the predicted measurement with H = ∂h/∂x (eq. 21-22).

The update processes measurement channels one at a time (R is diagonal), in
Joseph form, which is symmetric by construction and stays positive definite
for any gain. A channel is skipped, and the filter keeps predicting, when its
value is NaN/inf (sensor dropout), outside the plausible range, or outside
an optional Mahalanobis gate; :attr:`RKEKF.last` says which and why.

The algebra is written once on scalars (:mod:`rkctl.algebra.ops`): the same functions
run here on Python floats and are traced by CasADi into the fused C step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from rkctl.settings import RANGE_MARGIN
from rkctl.model.kernels import Kernels
from rkctl.algebra.ops import Ops
from rkctl.algebra.trace import Tracer, compile_traced
from rkctl.model.checks import as_vector

__all__ = ["RKEKF", "EkfUpdate", "Prediction", "predict_covariance", "update_sequential", "as_covariance", "as_diagonal", "plausible_range"]

Scalar = Any


# --------------------------------------------------------------------------- algebra
def predict_covariance(A_cm: Sequence[Scalar], P: Sequence[Scalar], Q: Sequence[Scalar], n: int) -> list[Scalar]:
    """P⁻ = A P Aᵀ + Q (eq. 20); A column-major, P and Q symmetric flat (n x n)."""
    # AP[i][j] = sum_k A[i][k] P[k][j]; A[i][k] = A_cm[k*n + i]
    AP = [0.0] * (n * n)
    for i in range(n):
        for j in range(n):
            s = A_cm[i] * P[j]
            for k in range(1, n):
                s = s + A_cm[k * n + i] * P[k * n + j]
            AP[i * n + j] = s
    out = [0.0] * (n * n)
    for i in range(n):
        for j in range(i, n):
            s = AP[i * n] * A_cm[j]
            for k in range(1, n):
                s = s + AP[i * n + k] * A_cm[k * n + j]
            s = s + Q[i * n + j]
            out[i * n + j] = s
            out[j * n + i] = s
    return out


def update_sequential(
    ops: Ops,
    x: Sequence[Scalar],
    P: Sequence[Scalar],
    m_pred: Sequence[Scalar],
    H_cm: Sequence[Scalar],
    z: Sequence[Scalar],
    mask: Sequence[Scalar],
    R: Sequence[float],
    lo: Sequence[float],
    hi: Sequence[float],
    gate2: float,
    n: int,
    nm: int,
) -> tuple[list[Scalar], list[Scalar], list[tuple[Scalar, Scalar, Scalar]]]:
    """EKF measurement update (eq. 21), one channel at a time, Joseph form.

    Parameters
    ----------
    x, P : predicted state (n) and covariance (n x n, flat).
    m_pred, H_cm : predicted measurement h(x⁻) (nm) and H = ∂h/∂x (nm x n, column-major).
    z : measurements (nm); non-finite entries are skipped.
    mask : 1/0 per channel: 0 skips the channel (e.g. a known dropout).
    R : measurement noise variances (nm), > 0.
    lo, hi : plausible range per channel; outside it the value is rejected.
    gate2 : squared Mahalanobis gate; a channel with ν² > gate2·s is rejected.

    Returns
    -------
    x, P : updated state and covariance.
    flags : per channel (finite, in_range, in_gate), each 1/0 (or True/False).

    Notes
    -----
    For channel i with row h of H, b = P h, s = hᵀb + R_i, K = w·b/s, where
    w ∈ {0, 1} accepts or rejects it. The Joseph form
    (I − K hᵀ) P (I − K hᵀ)ᵀ + R_i K Kᵀ expands, using b = P h, to
    P − K bᵀ − b Kᵀ + s K Kᵀ, computed on the upper triangle and mirrored:
    exactly symmetric, and P unchanged when w = 0. The innovation accounts
    for earlier channels: ν = z_i − m_i − h·(x − x⁻) (exact for linear h).
    """
    x = list(x)
    P = list(P)
    x_prior = list(x)
    flags = []
    for i in range(nm):
        h = [H_cm[j * nm + i] for j in range(n)]
        b = []
        for r in range(n):
            s_ = P[r * n] * h[0]
            for c in range(1, n):
                s_ = s_ + P[r * n + c] * h[c]
            b.append(s_)
        s = R[i]
        for r in range(n):
            s = s + h[r] * b[r]
        finite = ops.is_finite(z[i])
        zi = ops.if_else(finite, z[i], m_pred[i])
        pred = m_pred[i]
        for r in range(n):
            pred = pred + h[r] * (x[r] - x_prior[r])
        nu = zi - pred
        in_range = (zi >= lo[i]) * (zi <= hi[i])
        in_gate = True if gate2 == math.inf else nu * nu <= gate2 * s
        w = mask[i] * finite * in_range * in_gate
        ws = w / s
        K = [ws * b[r] for r in range(n)]
        for r in range(n):
            x[r] = x[r] + K[r] * nu
        for r in range(n):
            for c in range(r, n):
                v = P[r * n + c] - K[r] * b[c] - b[r] * K[c] + s * K[r] * K[c]
                P[r * n + c] = v
                P[c * n + r] = v
        flags.append((finite, in_range, in_gate))
    return x, P, flags


# --------------------------------------------------------------------------- settings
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
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.eye(n) * float(arr)
    elif arr.shape == (n,):
        arr = np.diag(arr)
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
    arr = np.asarray(value, dtype=float)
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


#: Standard deviations allowed in Q, R and P0, as multiples of the declared range of the state
#: or channel (1 in its unit when unbounded). Below, products of P underflow into denormals and
#: the update divides by nothing; above, the Joseph update cancels every digit of R.
SIGMA_RANGE = (1e-12, 1e3)


def _span(s: Any) -> float:
    d = s.hi - s.lo
    return d if math.isfinite(d) and d > 0 else 1.0


def _check_variance_scale(eig: Sequence[float], span_lo: float, span_hi: float, name: str, unit: str, what: str) -> None:
    lo, hi = (SIGMA_RANGE[0] * span_lo) ** 2, (SIGMA_RANGE[1] * span_hi) ** 2
    for v in eig:
        if not lo <= v <= hi:
            raise ValueError(
                f"{name}: variance {v:.3g} [{unit}] outside the numerically safe range [{lo:.3g}, {hi:.3g}] "
                f"(standard deviations {SIGMA_RANGE[0]:g} to {SIGMA_RANGE[1]:g} times the {what} range)"
            )


# --------------------------------------------------------------------------- filter
@dataclass(frozen=True)
class Prediction:
    """Output of :meth:`RKEKF.predict` (the point the estimator also linearises at).

    ``x_pred`` = F(x̂[n−1], u[n−1], θ̂) [state units]; ``dtheta`` = ∂F/∂θ
    (nx x nθ, column-major flat); ``m_pred`` = h(x_pred); ``H`` = ∂h/∂x there
    (column-major flat).
    """

    x_pred: list[float]
    dtheta: list[float]
    m_pred: list[float]
    H: list[float]


@dataclass(frozen=True)
class EkfUpdate:
    """Diagnostics of the last :meth:`RKEKF.update`, one entry per measurement channel."""

    accepted: tuple[bool, ...]
    reason: tuple[str, ...]  #: "ok", "missing" (NaN/inf or masked), "range", "gate"

    @property
    def any_skipped(self) -> bool:
        return not all(self.accepted)


class RKEKF:
    """Extended Kalman filter on the RK model (eq. 19-28), filterpy style.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the controller model.
    Q : float, array_like (nx,) or (nx, nx)
        Process noise covariance [state unit²] (scalar means Q·I).
    R : float, array_like (nm,) or diagonal (nm, nm)
        Measurement noise variances [measurement unit²], > 0.
    P0 : float, array_like (nx,) or (nx, nx)
        Initial covariance [state unit²].
    x0 : array_like (nx,)
        Initial estimate x̂[0] [state units] (SPEC: x̂[0] = y[0]); must lie in
        the plausible range (declared state bounds widened by ``range_margin``).
    gate_sigma : float or None
        Reject a channel whose innovation exceeds ``gate_sigma`` standard
        deviations of its predicted innovation (None: no gate). Off by default:
        with model mismatch a tight gate starves the filter.
    range_margin : float
        Plausible measurement range: the declared bounds widened by this
        fraction of their span on each side (dimensionless, default 0.25).

    Attributes
    ----------
    x : ndarray (nx,)
        Current estimate [state units].
    P : ndarray (nx, nx)
        Current covariance [state unit²].
    last : EkfUpdate or None
        Diagnostics of the last update.
    """

    def __init__(
        self,
        kernels: Kernels,
        *,
        Q: object,
        R: object,
        P0: object,
        x0: object,
        gate_sigma: float | None = None,
        range_margin: float = RANGE_MARGIN,
    ):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        self.kernels = kernels
        nx, nm = kernels.nx, kernels.nm
        xu = kernels.states[0].unit if len({s.unit for s in kernels.states}) == 1 else "state units"
        mu = kernels.measurements[0].unit if len({s.unit for s in kernels.measurements}) == 1 else "measurement units"
        self._Q = as_covariance(Q, nx, "Q", f"{xu}^2")
        self._R = as_diagonal(R, nm, "R", f"{mu}^2")
        self._P = as_covariance(P0, nx, "P0", f"{xu}^2")
        spans = [_span(s) for s in kernels.states]
        for flat, name in ((self._Q, "Q"), (self._P, "P0")):
            eig = np.linalg.eigvalsh(np.array(flat).reshape(nx, nx)) if all(map(math.isfinite, flat)) else [math.inf]
            _check_variance_scale(eig, min(spans), max(spans), name, f"{xu}^2", "state")
        for i, s in enumerate(kernels.measurements):
            _check_variance_scale([self._R[i]], _span(s), _span(s), f"R[{s.name}]", f"{s.unit}^2", "channel")
        self._x = as_vector(x0, nx, "x0", kernels.states)
        if gate_sigma is None:
            self._gate2 = math.inf
        else:
            g = float(gate_sigma) if isinstance(gate_sigma, (int, float)) and not isinstance(gate_sigma, bool) else math.nan
            if not math.isfinite(g) or g <= 0:
                raise ValueError(f"gate_sigma: must be a finite number > 0 [innovation standard deviations] or None, got {gate_sigma!r}")
            self._gate2 = g * g
        m = float(range_margin) if isinstance(range_margin, (int, float)) and not isinstance(range_margin, bool) else math.nan
        if not math.isfinite(m) or m < 0:
            raise ValueError(f"range_margin: must be finite and >= 0 [fraction of the range], got {range_margin!r}")
        self._lo, self._hi = plausible_range(kernels.measurements, m)
        xlo, xhi = plausible_range(kernels.states, m)  # the same plausible range for the initial estimate
        for i, s in enumerate(kernels.states):
            if not xlo[i] <= self._x[i] <= xhi[i]:
                raise ValueError(
                    f"x0: {s.name} = {self._x[i]} [{s.unit}] lies outside its plausible range "
                    f"[{xlo[i]:g}, {xhi[i]:g}] (declared bounds widened by range_margin)"
                )
        self._ones = [1.0] * nm
        self._predict_fn, self._update_fn, self._H_const = self._compile()
        self.prediction: Prediction | None = None
        self._raw_flags: tuple[list[float], list[float]] | None = None

    def _compile(self) -> tuple[Callable[..., list[float]], Callable[..., list[float]], list[float] | None]:
        """Trace predict and update into straight-line Python (:mod:`rkctl.algebra.trace`)."""
        k = self.kernels
        nx, nu, nm, nth = k.nx, k.nu, k.nm, k.ntheta
        o1, o2 = nx + nx * nx, nx + nx * nx + nx * nth
        o3 = o2 + nm
        const = k.constants("ekf_predict")
        h_idx = range(o3, o3 + nm * nx)
        H_const = [const[i] for i in h_idx] if all(i in const for i in h_idx) else None
        Q = self._Q

        def build_predict(tr: Tracer, x: list, u: list, th: list, P: list) -> list:
            out = k.traced(tr, "ekf_predict")(*x, *u, *th)
            Pn = predict_covariance(out[nx:o1], P, Q, nx)
            return [*out[:nx], *out[o1:o2], *out[o2:o3], *([] if H_const else out[o3:]), *Pn]

        R, lo, hi, gate2 = self._R, self._lo, self._hi, self._gate2

        def build_update(tr: Tracer, x: list, P: list, m: list, H: list, z: list, mask: list) -> list:
            xn, Pn, flags = update_sequential(tr.ops, x, P, m, H_const or H, z, mask, R, lo, hi, gate2, nx, nm)
            return [*xn, *Pn, *(f for fl in flags for f in fl)]

        predict = compile_traced(build_predict, [nx, nu, nth, nx * nx], name=f"{k.model}_ekf_predict")
        update = compile_traced(build_update, [nx, nx * nx, nm, 0 if H_const else nm * nx, nm, nm], name=f"{k.model}_ekf_update")
        return predict, update, H_const

    @property
    def x(self) -> np.ndarray:
        return np.array(self._x)

    @property
    def P(self) -> np.ndarray:
        n = self.kernels.nx
        return np.array(self._P).reshape(n, n)

    def predict(self, u: Sequence[float], theta: Sequence[float]) -> Prediction:
        """EKF prediction (eq. 20) from x̂[n−1] with u[n−1] and θ̂; one kernel call.

        Parameters
        ----------
        u : sequence (nu,)
            Input applied over the last sample [input units].
        theta : sequence (nθ,)
            Current parameter estimate.
        """
        k = self.kernels
        nx, nm, nth = k.nx, k.nm, k.ntheta
        out = self._predict_fn(*self._x, *u, *theta, *self._P)
        o1 = nx + nx * nth
        o2 = o1 + nm
        o3 = o2 + (0 if self._H_const else nm * nx)
        self._x = out[:nx]
        self._P = out[o3:]
        self.prediction = Prediction(out[:nx], out[nx:o1], out[o1:o2], self._H_const or out[o2:o3])
        return self.prediction

    def update(self, z: Sequence[float], mask: Sequence[float] | None = None) -> list[float]:
        """Measurement update (eq. 21) with y[n]; returns x̂[n] as a list.

        Parameters
        ----------
        z : sequence (nm,)
            Measurements [measurement units]; NaN or inf marks a missing value.
        mask : sequence (nm,), optional
            1 to use a channel, 0 to skip it.
        """
        k = self.kernels
        p = self.prediction
        if p is None:
            raise RuntimeError("RKEKF.update: call predict() first")
        if len(z) != k.nm:
            raise ValueError(f"z: expected {k.nm} measurements, got {len(z)}")
        mk = self._ones if mask is None else [float(v) for v in mask]
        H = () if self._H_const else p.H
        out = self._update_fn(*self._x, *self._P, *p.m_pred, *H, *z, *mk)
        nx = k.nx
        self._x = out[:nx]
        self._P = out[nx:nx + nx * nx]
        self._raw_flags = (out[nx + nx * nx:], mk)
        return self._x

    @property
    def last(self) -> EkfUpdate | None:
        """Diagnostics of the last update (built on access, off the hot path)."""
        if self._raw_flags is None:
            return None
        f, mk = self._raw_flags
        acc, why = [], []
        for i in range(self.kernels.nm):
            fin, rng, gate = f[3 * i], f[3 * i + 1], f[3 * i + 2]
            ok = bool(mk[i] and fin and rng and gate)
            acc.append(ok)
            why.append("ok" if ok else "missing" if not (fin and mk[i]) else "range" if not rng else "gate")
        return EkfUpdate(tuple(acc), tuple(why))

    def make_step(self, z: Sequence[float], u_prev: Sequence[float], theta: Sequence[float]) -> list[float]:
        """``predict(u_prev, theta)`` then ``update(z)``: x̂[n] from y[n]."""
        self.predict(u_prev, theta)
        return self.update(z)
