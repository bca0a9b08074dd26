"""RK parameter estimator (paper eq. 29-33).

After the EKF update, the one-step model error e = x̂[n] − F(x̂[n−1], u[n−1], θ̂)
(eq. 31) drives a regularised Gauss-Newton step on θ with J0 = −∂F/∂θ (eq. 30),
both taken from the EKF's prediction call (no extra kernel call):

    θ̂ ← clip(θ̂ − μ (J0ᵀJ0 + δI)⁻¹ J0ᵀ e, θmin, θmax)        (eq. 29)

A parameter whose column of J0 is nearly zero (unobservable, e.g. az13 when
h1 ≈ h3) is held instead of being pushed by noise through a tiny denominator.

The step is ``estimator`` of :mod:`rkctl.algebra.steps`, bound to its generated
C function ``<model>_obj_estimator`` or traced to Python (:class:`rkctl.model.steps.BoundStep`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from rkctl.model.kernels import Kernels
from rkctl.model.steps import BoundStep, model_dims
from rkctl.settings import Settings
from rkctl.settings.consumers import settings_of, uses_settings
from rkctl.settings.targets import p_blocks

__all__ = ["RKEstimator", "EstimatorUpdate"]

Scalar = Any


@dataclass(frozen=True)
class EstimatorUpdate:
    """Diagnostics of the last :meth:`RKEstimator.update`.

    Attributes
    ----------
    held : tuple of bool
        Parameter held this sample (unobservable: (J0ᵀJ0)_jj below ``hold_tol``).
    at_bound : tuple of bool
        Estimate at one of its bounds.
    """

    held: tuple[bool, ...]  #: parameter held (unobservable this sample)
    at_bound: tuple[bool, ...]  #: θ̂ clipped to a bound


@uses_settings("estimator")
class RKEstimator:
    """Online estimate of the uncertain parameters θ (eq. 29-33).

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels; θ is the set chosen at generation time.
    settings : Settings, optional
        Resolved settings (default: the plant's declared ones); keyword settings below override them.
    compiled : bool or None
        The generated C step where there is one (None), only that (True), or the traced Python (False; same bits).

    Attributes
    ----------
    theta : list of float
        Current estimate θ̂ [parameter units].
    last : EstimatorUpdate or None
        Diagnostics of the last update.
    settings : Settings
        The settings it runs with.
    compiled : bool
        :meth:`update` runs the generated C step (False: the traced Python).
    """

    def __init__(self, kernels: Kernels, *, settings: Settings | None = None, compiled: bool | None = None, **overrides: Any):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        self.kernels = kernels
        self.settings = s = settings_of(kernels.manifest, settings, overrides, self.SETTINGS)  # type: ignore[attr-defined]
        self.theta: list[float] = s.theta0
        self._lo, self._hi = s.theta_lo, s.theta_hi
        self._held: list[float] | None = None
        self._step = BoundStep(kernels, "estimator", model_dims(kernels), p_blocks(s), compiled=compiled)
        self.compiled = self._step.compiled
        self._cut = self._step.slices["theta_next"]
        self._cut_held = self._step.slices["held"]

    def update(self, x_hat: Sequence[float], x_pred: Sequence[float], dtheta: Sequence[float]) -> list[float]:
        """θ̂[n] from the EKF estimate and its prediction (eq. 29-31).

        Parameters
        ----------
        x_hat : sequence (nx,)
            x̂[n] after the EKF update [state units].
        x_pred : sequence (nx,)
            F(x̂[n−1], u[n−1], θ̂) from the same sample's prediction [state units].
        dtheta : sequence (nx·nθ,)
            ∂F/∂θ at that point, column-major (``Prediction.dtheta``) [state unit / parameter unit].
        """
        out = self._step.fn(*self.theta, *x_hat, *x_pred, *dtheta)
        self.theta = new = out[self._cut]
        self._held = out[self._cut_held]
        return new

    @property
    def held(self) -> list[float] | None:
        """The last update's raw held flags, 1 per parameter held (None before the first update)."""
        return None if self._held is None else list(self._held)

    @property
    def last(self) -> EstimatorUpdate | None:
        """Diagnostics of the last update (built on access, off the hot path)."""
        if self._held is None:
            return None
        return EstimatorUpdate(tuple(bool(h) for h in self._held), tuple(v <= lo or v >= hi for v, lo, hi in zip(self.theta, self._lo, self._hi)))
