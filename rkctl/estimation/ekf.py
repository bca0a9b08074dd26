"""RK-EKF: extended Kalman filter on the Runge-Kutta model (paper eq. 19-28).

The prediction uses one call of the generated ``ekf_predict`` kernel, which
returns F(x̂, u, θ̂), A = ∂F/∂x (eq. 22-28), ∂F/∂θ for the estimator (eq. 30)
and the predicted measurement with H = ∂h/∂x (eq. 21-22).

The update processes measurement channels one at a time (R is diagonal), in
Joseph form, which is symmetric by construction and stays positive definite
for any gain. A channel is skipped, and the filter keeps predicting, when its
value is NaN/inf (sensor dropout), outside the plausible range, or outside
an optional Mahalanobis gate; :attr:`RKEKF.last` says which and why.

Predict and update are the steps ``ekf_predict`` and ``ekf_update`` of
:mod:`rkctl.algebra.steps`, each bound once (:class:`rkctl.model.steps.BoundStep`)
to its generated C function (``<model>_objects.c``) with the settings written
in at construction, or, where there is none or with ``compiled=False``, to
the same body traced into straight-line Python on floats (same bits).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

import numpy as np

from rkctl.algebra.decode import MEAS_REASONS, measurement_reasons, sensor_health, status_fields
from rkctl.model.kernels import Kernels
from rkctl.model.steps import BoundStep, h_fixed, model_dims
from rkctl.settings import Settings
from rkctl.settings.checks import check_initial_estimate
from rkctl.settings.consumers import settings_of, uses_settings
from rkctl.settings.targets import p_blocks

__all__ = ["RKEKF", "EkfUpdate", "Prediction"]



# --------------------------------------------------------------------------- filter
class Prediction(NamedTuple):
    """Output of :meth:`RKEKF.predict` (the point the estimator also linearises at).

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
    P_pred : list of float
        The prior covariance A P Aᵀ + Q, row-major nx·nx [state unit²].
    """

    x_pred: list[float]
    dtheta: list[float]
    m_pred: list[float]
    H: list[float]
    P_pred: list[float]


_new_prediction = tuple.__new__  # Prediction(...) without the Python-level __new__ of a NamedTuple (hot path)


@dataclass(frozen=True)
class EkfUpdate:
    """Diagnostics of the last :meth:`RKEKF.update`, one entry per measurement channel.

    Attributes
    ----------
    accepted : tuple of bool
        Channel used in the update.
    reason : tuple of str
        One of :data:`rkctl.algebra.decode.MEAS_REASONS` (``ok``, ``missing``, ``range``, ``gate``, ``fdi``).
    """

    accepted: tuple[bool, ...]
    reason: tuple[str, ...]

    @property
    def any_skipped(self) -> bool:
        """Some channel was not used."""
        return not all(self.accepted)

    @classmethod
    def from_codes(cls, codes: Sequence[int]) -> "EkfUpdate":
        """From the reason codes of :func:`rkctl.algebra.decode.measurement_reasons`."""
        return cls(tuple(int(c) == 0 for c in codes), tuple(MEAS_REASONS[int(c)] for c in codes))

    @classmethod
    def from_status(cls, status: Sequence[float], fdi_memory: Sequence[float], mask: Sequence[float], bias_samples: float,
                    nm: int, nth: int) -> "EkfUpdate":
        """From a sample's raw status flags and sensor-FDI memory (the fused step's outputs, or a loop's).

        Parameters
        ----------
        status : sequence
            The status flags (:func:`rkctl.algebra.steps.status_names`).
        fdi_memory : sequence
            The sensor FDI's memory after the sample.
        mask : sequence (nm,)
            The application's channel mask.
        bias_samples : float
            ``fdi_bias_samples`` [samples].
        nm, nth : int
            Numbers of measurement channels and parameters.
        """
        _, _, used = sensor_health(np.asarray(fdi_memory, dtype=float), bias_samples, nm)
        return cls.from_codes(measurement_reasons(status_fields(np.asarray(status, dtype=float), nm, nth)["meas_flags"], mask, used))


@uses_settings("ekf")
class RKEKF:
    """Extended Kalman filter on the RK model (eq. 19-28), filterpy style.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the controller model.
    x0 : array_like (nx,)
        Initial estimate x̂[0] [state units] (x̂[0] = y[0] where the states are
        measured directly, docs/assumptions.md); must lie in the plausible
        range (declared state bounds widened by ``range_margin``).
    settings : Settings, optional
        Resolved settings (default: the plant's declared ones); keyword
        settings below override them.
    compiled : bool or None
        None (default): the generated C steps where there are, else the
        traced Python; True: those or ``ValueError``; False: the traced Python (same bits).

    Attributes
    ----------
    x : ndarray (nx,)
        Current estimate [state units] (a copy).
    P : ndarray (nx, nx)
        Current covariance [state unit²] (a copy).
    prediction : Prediction or None
        The last prediction.
    last : EkfUpdate or None
        Diagnostics of the last update.
    settings : Settings
        The settings it runs with.
    compiled : bool
        Predict and update run the generated C steps (False: the traced Python).
    """

    def __init__(self, kernels: Kernels, *, x0: object, settings: Settings | None = None, compiled: bool | None = None, **overrides: Any):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        self.kernels = kernels
        self.settings = s = settings_of(kernels.manifest, settings, overrides, self.SETTINGS)  # type: ignore[attr-defined]
        self._P = s.P0
        self._x = check_initial_estimate(x0, kernels.states, s.range_margin)
        blocks = p_blocks(s)
        dims = model_dims(kernels)
        self._predict = BoundStep(kernels, "ekf_predict", dims, blocks, compiled=compiled)
        self._update = BoundStep(kernels, "ekf_update", dims, blocks, compiled=compiled)
        self.compiled = self._predict.compiled and self._update.compiled
        sl = self._predict.slices
        self._pcuts = (sl["x_pred"], sl["dtheta"], sl["m_pred"], sl.get("H"), sl["P_pred"])
        self._ucuts = (self._update.slices["x_hat"], self._update.slices["P_upd"], self._update.slices["flags"])
        self._H = h_fixed(kernels)  # constant H (then not an output of the predict step), else None
        self._ones = [1.0] * kernels.nm
        self.prediction: Prediction | None = None
        self._raw_flags: tuple[list[float], list[float]] | None = None

    def reset(self, x0: object) -> list[float]:
        """Start again at ``x0`` [state units] with the covariance P0; returns x̂ as a list.

        Parameters
        ----------
        x0 : array_like (nx,)
            The new estimate, within the plausible range [state units].
        """
        self._x = check_initial_estimate(x0, self.kernels.states, self.settings.range_margin)
        self._P = self.settings.P0
        self.prediction = None
        self._raw_flags = None
        return list(self._x)

    @property
    def x(self) -> np.ndarray:
        """Current estimate x̂, shape (nx,) [state units] (a copy)."""
        return np.array(self._x)

    @property
    def P(self) -> np.ndarray:
        """Current covariance, shape (nx, nx) [state unit²] (a copy)."""
        n = self.kernels.nx
        return np.array(self._P).reshape(n, n)

    def predict(self, u: Sequence[float], theta: Sequence[float]) -> Prediction:
        """EKF prediction (eq. 20) from x̂[n−1] with u[n−1] and θ̂; one kernel call.

        Parameters
        ----------
        u : sequence (nu,)
            Input applied over the last sample [input units].
        theta : sequence (nθ,)
            Current parameter estimate [parameter units].
        """
        cx, cd, cm, cH, cP = self._pcuts
        out = self._predict.fn(*self._x, *u, *theta, *self._P)
        self._x = x = out[cx]
        self._P = P = out[cP]
        self.prediction = p = _new_prediction(Prediction, (x, out[cd], out[cm], self._H or out[cH], P))
        return p

    def update(self, m: Sequence[float], mask: Sequence[float] | None = None) -> list[float]:
        """Measurement update (eq. 21) with m[n]; returns x̂[n] as a list [state units].

        Parameters
        ----------
        m : sequence (nm,)
            Measurements m[n] [measurement units]; NaN or inf marks a missing value.
        mask : sequence (nm,), optional
            1 to use a channel, 0 to skip it.
        """
        p = self.prediction
        if p is None:
            raise RuntimeError("RKEKF.update: call predict() first")
        if len(m) != self.kernels.nm:
            raise ValueError(f"m: expected {self.kernels.nm} measurements [measurement units], got {len(m)}")
        mk = self._ones if mask is None else list(mask)
        H = () if self._H else p.H
        cx, cP, cf = self._ucuts
        out = self._update.fn(*self._x, *self._P, *p.m_pred, *H, *m, *mk)
        self._x = out[cx]
        self._P = out[cP]
        self._raw_flags = (out[cf], mk)
        return self._x

    @property
    def flags(self) -> list[float] | None:
        """The last update's raw flags: (finite, in range, in gate) per channel, 0/1 (None before the first update)."""
        return None if self._raw_flags is None else list(self._raw_flags[0])

    @property
    def last(self) -> EkfUpdate | None:
        """Diagnostics of the last update (built on access, off the hot path)."""
        if self._raw_flags is None:
            return None
        f, mk = self._raw_flags
        nm = self.kernels.nm
        codes = measurement_reasons(np.reshape(f, (nm, 3)), mk, np.ones(nm, bool))
        return EkfUpdate.from_codes(codes)

    def make_step(self, m: Sequence[float], u_prev: Sequence[float], theta: Sequence[float]) -> list[float]:
        """``predict(u_prev, theta)`` then ``update(m)``: x̂[n] [state units] from m[n].

        Parameters
        ----------
        m : sequence (nm,)
            Measurements m[n] [measurement units].
        u_prev : sequence (nu,)
            u[n−1] [input units].
        theta : sequence (nθ,)
            Parameter estimate [parameter units].
        """
        self.predict(u_prev, theta)
        return self.update(m)
