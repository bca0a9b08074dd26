"""RK-EKF: extended Kalman filter on the Runge-Kutta model (paper eq. 19-28).

The prediction uses one call of the generated ``ekf_predict`` kernel, which
returns F(x̂, u, θ̂), A = ∂F/∂x (eq. 22-28), ∂F/∂θ for the estimator (eq. 30)
and the predicted measurement with H = ∂h/∂x (eq. 21-22).

The update processes measurement channels one at a time (R is diagonal), in
Joseph form, which is symmetric by construction and stays positive definite
for any gain. A channel is skipped, and the filter keeps predicting, when its
value is NaN/inf (sensor dropout), outside the plausible range, or outside
an optional Mahalanobis gate; :attr:`RKEKF.last` says which and why.

The algebra is written once on scalars (:mod:`rkctl.algebra.ops`). Predict and
update each call their own generated C step (``<model>_objects.c``,
:mod:`rkctl.codegen.object_trace`: the same functions traced by CasADi), bound
once to preallocated buffers with the settings written in at construction.
Where a model was generated without that source group (or no compiler can
build it), or with ``backend="traced"``, the same functions are traced at
construction into straight-line Python on floats instead (same bits, about
three times slower); that trace is also what a user's own variant of the
algebra runs on without regenerating C.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np

from rkctl.model.setting_checks import (
    as_covariance, as_diagonal, check_covariance_scale, check_gate_sigma, check_initial_estimate, check_range_margin,
    check_variance_scale, plausible_range,
)

from rkctl.settings import RANGE_MARGIN, Tuning
from rkctl.model.kernels import Kernels
from rkctl.algebra.kalman import predict_covariance, update_sequential
from rkctl.algebra.trace import Tracer, compile_traced

__all__ = ["RKEKF", "EkfUpdate", "Prediction"]

Scalar = Any


# --------------------------------------------------------------------------- filter
class Prediction(NamedTuple):
    """Output of :meth:`RKEKF.predict` (the point the estimator also linearises at).

    ``x_pred`` = F(x̂[n−1], u[n−1], θ̂) [state units]; ``dtheta`` = ∂F/∂θ
    (nx x nθ, column-major flat); ``m_pred`` = h(x_pred); ``H`` = ∂h/∂x there
    (column-major flat).

    Attributes
    ----------
    x_pred : list of float
        F(x̂[n−1], u[n−1], θ̂) [state units].
    dtheta : list of float
        ∂F/∂θ, nx x nθ column-major [state unit / parameter unit].
    m_pred : list of float
        h(x_pred) [measurement units].
    H : list of float
        ∂h/∂x at x_pred, nm x nx column-major [measurement unit / state unit].
    """

    x_pred: list[float]
    dtheta: list[float]
    m_pred: list[float]
    H: list[float]


_new_prediction = tuple.__new__  # Prediction(...) without the Python-level __new__ of a NamedTuple (hot path)


@dataclass(frozen=True)
class EkfUpdate:
    """Diagnostics of the last :meth:`RKEKF.update`, one entry per measurement channel.

    Attributes
    ----------
    accepted : tuple of bool
        Channel used in the update.
    reason : tuple of str
        ``"ok"``, ``"missing"`` (NaN/inf or masked), ``"range"`` or ``"gate"``.
    """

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
    backend : {"auto", "compiled", "traced"}
        ``auto`` (default): the generated C steps of the model's ``objects``
        group where there are, else the traced Python; ``compiled``: those
        or ``ValueError``; ``traced``: the straight-line Python (same bits).

    Attributes
    ----------
    x : ndarray (nx,)
        Current estimate [state units].
    P : ndarray (nx, nx)
        Current covariance [state unit²].
    last : EkfUpdate or None
        Diagnostics of the last update.
    compiled : bool
        Predict and update run the generated C steps (False: the traced Python).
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
        backend: str = "auto",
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
        for flat, name in ((self._Q, "Q"), (self._P, "P0")):
            check_covariance_scale(flat, kernels.states, name, f"{xu}^2")
        check_variance_scale(self._R, kernels.measurements)
        g = check_gate_sigma(gate_sigma)
        self._gate2 = math.inf if g is None else g * g
        m = check_range_margin(range_margin)
        self._lo, self._hi = plausible_range(kernels.measurements, m)
        self._x = check_initial_estimate(x0, kernels.states, m)
        self._ones = [1.0] * nm
        self._predict_fn, self._update_fn, self._H_const = self._bind(backend)
        nth = kernels.ntheta
        o1 = nx + nx * nth
        self._cuts = (nx, o1, o1 + nm, o1 + nm + (0 if self._H_const else nm * nx))
        self.prediction: Prediction | None = None
        self._raw_flags: tuple[list[float], list[float]] | None = None

    def _bind(self, backend: str) -> tuple[Callable[..., list[float]], Callable[..., list[float]], list[float] | None]:
        """Predict and update: the compiled object steps where there are (and ``backend`` allows), else traced."""
        k = self.kernels
        nx, nu, nm, nth = k.nx, k.nu, k.nm, k.ntheta
        o3 = nx + nx * nx + nx * nth + nm
        const = k.constants("ekf_predict")
        h_idx = range(o3, o3 + nm * nx)
        H_const = [const[i] for i in h_idx] if all(i in const for i in h_idx) else None
        nH = 0 if H_const else nm * nx
        predict = k.bound_object_step("ekf_predict", self._Q, nx + nu + nth + nx * nx, backend)
        update = k.bound_object_step("ekf_update", [*self._R, *self._lo, *self._hi, self._gate2], nx + nx * nx + nm + nH + 2 * nm, backend)
        self.compiled = predict is not None and update is not None
        if not self.compiled:
            predict, update = self._compile(H_const)
        return predict, update, H_const

    def _compile(self, H_const: list[float] | None) -> tuple[Callable[..., list[float]], Callable[..., list[float]]]:
        """Trace predict and update into straight-line Python (:mod:`rkctl.algebra.trace`)."""
        k = self.kernels
        nx, nu, nm, nth = k.nx, k.nu, k.nm, k.ntheta
        o1, o2 = nx + nx * nx, nx + nx * nx + nx * nth
        o3 = o2 + nm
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
        return predict, update

    @classmethod
    def from_tuning(cls, kernels: Kernels, tuning: Tuning, x0: object, *, backend: str = "auto") -> "RKEKF":
        """The filter with the EKF settings of ``tuning`` (Q, R, P0, gate_sigma, range_margin), started at ``x0`` [state units].

        Parameters
        ----------
        kernels : Kernels
            Loaded kernels of the controller model.
        tuning : Tuning
            Resolved settings.
        x0 : array_like (nx,)
            Initial estimate [state units].
        backend : {"auto", "compiled", "traced"}
            As in :class:`RKEKF`.
        """
        return cls(kernels, Q=tuning.Q, R=tuning.R, P0=tuning.P0, x0=x0, gate_sigma=tuning.gate_sigma, range_margin=tuning.range_margin,
                   backend=backend)

    @property
    def x(self) -> np.ndarray:
        """Current estimate x̂, shape (nx,) [state units] (a copy)."""
        return np.array(self._x)

    @property
    def P(self) -> np.ndarray:
        """Current covariance, shape (nx, nx) [state unit²] (a copy)."""
        n = self.kernels.nx
        return np.array(self._P).reshape(n, n)

    @property
    def estimate(self) -> list[float]:
        """Current estimate x̂ as a list [state units] (a copy; cheaper than :attr:`x`)."""
        return list(self._x)

    @property
    def covariance(self) -> list[float]:
        """Current covariance, row-major flat list of nx·nx [state unit²] (a copy)."""
        return list(self._P)

    @property
    def Q(self) -> np.ndarray:
        """Process noise covariance, shape (nx, nx) [state unit²] (read-only copy)."""
        n = self.kernels.nx
        return np.array(self._Q).reshape(n, n)

    @property
    def R(self) -> np.ndarray:
        """Measurement noise variances, shape (nm,) [measurement unit²] (read-only copy)."""
        return np.array(self._R)

    @property
    def gate2(self) -> float:
        """Squared innovation gate [standard deviations²]; inf when off."""
        return self._gate2

    @property
    def meas_range(self) -> tuple[list[float], list[float]]:
        """Plausible measurement range (lo, hi) [measurement units]; a value outside is rejected."""
        return list(self._lo), list(self._hi)

    def predict(self, u: Sequence[float], theta: Sequence[float]) -> Prediction:
        """EKF prediction (eq. 20) from x̂[n−1] with u[n−1] and θ̂; one kernel call.

        Parameters
        ----------
        u : sequence (nu,)
            Input applied over the last sample [input units].
        theta : sequence (nθ,)
            Current parameter estimate.
        """
        nx, o1, o2, o3 = self._cuts
        out = self._predict_fn(*self._x, *u, *theta, *self._P)
        self._x = x = out[:nx]
        self._P = out[o3:]
        self.prediction = p = _new_prediction(Prediction, (x, out[nx:o1], out[o1:o2], self._H_const or out[o2:o3]))
        return p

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
        mk = self._ones if mask is None else list(mask)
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
