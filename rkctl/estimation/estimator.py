"""RK parameter estimator (paper eq. 29-33).

After the EKF update, the one-step model error e = x̂[n] − F(x̂[n−1], u[n−1], θ̂)
(eq. 31) drives a regularised Gauss-Newton step on θ with J0 = −∂F/∂θ (eq. 30),
both taken from the EKF's prediction call (no extra kernel call):

    θ̂ ← clip(θ̂ − μ (J0ᵀJ0 + δI)⁻¹ J0ᵀ e, θmin, θmax)        (eq. 29)

A parameter whose column of J0 is nearly zero (unobservable, e.g. az13 when
h1 ≈ h3) is held instead of being pushed by noise through a tiny denominator.

The step runs the generated C function ``<model>_obj_estimator``
(:mod:`rkctl.codegen.object_trace`, from :func:`rkctl.algebra.parameter.estimator_update`);
without it (a model generated without the ``objects`` group, no compiler, or
``backend="traced"``) the same function traced into straight-line Python.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from rkctl.model.setting_checks import check_nonnegative, check_step_size, check_theta0, check_theta_bounds

from rkctl.settings import TUNING_DEFAULTS, Tuning
from rkctl.model.kernels import Kernels
from rkctl.algebra.parameter import estimator_update
from rkctl.algebra.trace import Tracer, compile_traced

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


class RKEstimator:
    """Online estimate of the uncertain parameters θ (eq. 29-33).

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels; θ is the set chosen at generation time.
    theta0 : float or array_like (nθ,)
        Initial estimate [parameter units] (SPEC: az13 = 0.52 [-]).
    mu : float
        Step size in (0, 1] (dimensionless; SPEC 0.5).
    delta : float
        Regularisation of J0ᵀJ0 [(state unit / θ unit)²], >= 0 (SPEC 1e-7).
    bounds : (lo, hi), optional
        θ bounds, each scalar or (nθ,); default: the parameters' declared
        ranges (TTS az13: [0.05, 1.5]).
    hold_tol : float
        Hold a parameter while (J0ᵀJ0)_jj < hold_tol [(state unit / θ unit)²]
        (default 1e-9; at the TTS-A operating point it is ~6e-5).
    backend : {"auto", "compiled", "traced"}
        The generated C step where there is one (``auto``), only that, or the traced Python (same bits).

    Attributes
    ----------
    theta : list of float
        Current estimate θ̂.
    last : EstimatorUpdate or None
    compiled : bool
        :meth:`update` runs the generated C step (False: the traced Python).
    """

    def __init__(
        self,
        kernels: Kernels,
        *,
        theta0: object,
        mu: float = TUNING_DEFAULTS["mu"],
        delta: float = TUNING_DEFAULTS["delta"],
        bounds: tuple[object, object] | None = None,
        hold_tol: float = TUNING_DEFAULTS["hold_tol"],
        backend: str = "auto",
    ):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        self.kernels = kernels
        info = kernels.theta_info
        lo, hi = check_theta_bounds(bounds, info)
        self._lo, self._hi = lo, hi
        th = check_theta0(theta0, info, lo, hi)
        mu = check_step_size(mu)
        delta = check_nonnegative(delta, "delta", "(state unit/theta unit)^2", "regularisation")
        hold_tol = check_nonnegative(hold_tol, "hold_tol", "(state unit/theta unit)^2", "")
        self.theta: list[float] = th
        self.mu, self.delta, self.hold_tol = float(mu), float(delta), float(hold_tol)
        self._held: list[float] | None = None
        n, nth = kernels.nx, kernels.ntheta
        consts = (self.mu, self.delta, self.hold_tol, self._lo, self._hi)
        fn = kernels.bound_object_step("estimator", [self.mu, self.delta, self.hold_tol, *self._lo, *self._hi], nth + 2 * n + n * nth, backend)
        self.compiled = fn is not None
        if fn is not None:
            self._update_fn = fn
            return

        def build(tr: Tracer, theta: list, x_hat: list, x_pred: list, dth: list) -> list:
            new, held = estimator_update(tr.ops, theta, x_hat, x_pred, dth, *consts, n, nth)
            return [*new, *held]

        self._update_fn = compile_traced(build, [nth, n, n, n * nth], name=f"{kernels.model}_estimator_update")

    @classmethod
    def from_tuning(cls, kernels: Kernels, tuning: Tuning, *, backend: str = "auto") -> "RKEstimator":
        """The estimator with the settings of ``tuning`` (theta0, mu, delta, hold_tol, theta bounds).

        Parameters
        ----------
        kernels : Kernels
            Loaded kernels of the controller model.
        tuning : Tuning
            Resolved settings.
        backend : {"auto", "compiled", "traced"}
            As in :class:`RKEstimator`.
        """
        return cls(kernels, theta0=tuning.theta0, mu=tuning.mu, delta=tuning.delta, hold_tol=tuning.hold_tol,
                   bounds=(tuning.theta_lo, tuning.theta_hi), backend=backend)

    @property
    def bounds(self) -> tuple[list[float], list[float]]:
        """(lo, hi) of the parameter estimates [parameter units] (copies)."""
        return list(self._lo), list(self._hi)

    def update(self, x_hat: Sequence[float], x_pred: Sequence[float], dtheta: Sequence[float]) -> list[float]:
        """θ̂[n] from the EKF estimate and its prediction (eq. 29-31).

        Parameters
        ----------
        x_hat : sequence (nx,)
            x̂[n] after the EKF update [state units].
        x_pred : sequence (nx,)
            F(x̂[n−1], u[n−1], θ̂) from the same sample's prediction.
        dtheta : sequence (nx·nθ,)
            ∂F/∂θ at that point, column-major (``Prediction.dtheta``).
        """
        nth = self.kernels.ntheta
        out = self._update_fn(*self.theta, *x_hat, *x_pred, *dtheta)
        self.theta = new = out[:nth]
        self._held = out[nth:]
        return new

    @property
    def last(self) -> EstimatorUpdate | None:
        """Diagnostics of the last update (built on access, off the hot path)."""
        if self._held is None:
            return None
        return EstimatorUpdate(tuple(bool(h) for h in self._held), tuple(v <= lo or v >= hi for v, lo, hi in zip(self.theta, self._lo, self._hi)))
