"""One controller sample, from the plant's measurement to the actuator command.

::

    m[n] ──► RKEKF.predict(u[n−1], θ̂) ─► RKEKF.update(m[n]) ─► x̂[n]
                                                                 │
             RKEstimator.update(x̂[n], prediction) ─► θ̂[n] ◄──────┘
                                                      │
             controller.make_step(x̂[n], θ̂[n], r[n+1..n+K]) ─► u[n] ──► actuator

:class:`ClosedLoop` is that sample, shared by every loop rkctl runs (the
simulation runner, soak runs, the fused mode). In the object mode each object
calls its own generated C step (``<model>_objects.c``) and stays a separate,
swappable object; ``backend="traced"`` runs their straight-line Python traces
instead. With ``mode="fused"`` the same sample runs as one generated C call
(:class:`rkctl.control.FusedController`). All three give the same bits. The plant side (simulator, sensors, or a real rig) is not
here: a loop only sees measurements and returns commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

from rkctl.algebra.linalg import is_identity
from rkctl.control.base import ControlStep, as_initial_command
from rkctl.control.registry import FUSED, spec
from rkctl.estimation.ekf import RKEKF, EkfUpdate
from rkctl.estimation.estimator import RKEstimator
from rkctl.estimation.fdi import ChannelHealth, SensorMonitor
from rkctl.model.checks import check_backend
from rkctl.model.kernels import Kernels
from rkctl.settings import Tuning

__all__ = ["ClosedLoop", "initial_estimate", "MODES"]

#: ``object``: the Python classes around the kernels; ``fused``: the whole sample in one C call.
MODES = ("object", "fused")


def initial_estimate(kernels: Kernels, m0: Sequence[float], x0: Sequence[float]) -> list[float]:
    """x̂[0] = y[0] when the states are measured directly (H = I), else ``x0``.

    A reading that is missing or outside the state's declared bounds (a faulty
    first sample, e.g. 1e300) is replaced by ``x0`` for that state [state units].

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the model.
    m0 : sequence (nm,)
        First measurement [measurement units].
    x0 : sequence (nx,)
        Fallback initial state [state units].
    """
    const = kernels.constants("measure")
    nx, nm = kernels.nx, kernels.nm
    H = [const.get(nm + i) for i in range(nm * nx)]  # after the nm entries of m
    if nm == nx and is_identity(H, nx):
        return [m if s.lo <= m <= s.hi else x for m, x, s in zip(m0, x0, kernels.states)]  # NaN fails the test
    return list(x0)


class ClosedLoop:
    """EKF → estimator → controller for one sample per :meth:`step`.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the controller model (:func:`rkctl.load`).
    controller : str
        A name of :data:`rkctl.control.registry.CONTROLLERS` (``narma-l2``, ``gpc``, ``pi``, ``nmpc``, ...).
    tuning : Tuning
        Resolved settings (:meth:`rkctl.settings.Tuning.resolve`).
    x0 : array_like (nx,)
        The scenario's initial state: x̂[0] where the first measurement gives
        none, and the baselines' operating point [state units].
    u_init : array_like (nu,)
        u[−1], the command before the first sample [input units].
    mode : {"object", "fused"}
        Python objects (default), or the generated fused C step (RK-NARMA-L2 and RK-GPC only).
    cache_dir : path, optional
        Library cache root (fused mode).
    backend : {"auto", "compiled", "traced"}
        Object mode: each object's generated C step where there is one
        (``auto``, default), only those (``compiled``), or the traced Python
        of every object (``traced``). The baselines (PI, NMPC, ablations) take ``auto`` only.
    controller_options : mapping, optional
        Keyword arguments for the controller's factory (e.g. ``schedule`` for ``open-loop``).

    Attributes
    ----------
    K : int
        Reference preview the controller needs [samples].
    samples : int
        Samples taken.
    """

    def __init__(
        self,
        kernels: Kernels,
        controller: str,
        tuning: Tuning,
        *,
        x0: Sequence[float],
        u_init: Sequence[float],
        mode: str = "object",
        cache_dir: str | Path | None = None,
        backend: str = "auto",
        controller_options: Mapping[str, Any] | None = None,
    ):
        if mode not in MODES:
            raise ValueError(f"mode: expected 'object' or 'fused', got {mode!r}")
        sp = spec(controller)
        if not isinstance(tuning, Tuning):
            raise ValueError(f"tuning: expected an rkctl.settings.Tuning, got {type(tuning).__name__}")
        self.kernels, self.controller, self.tuning, self.mode = kernels, controller, tuning, mode
        self._x0, self._u_init = list(x0), list(u_init)
        self._fused: Any = None
        if mode == "fused":
            if controller not in FUSED:
                raise ValueError(f"mode: 'fused' exists for {', '.join(FUSED)}, not for controller {controller!r}")
            from rkctl.control.fused import FusedController

            self._fused = FusedController(kernels, controller, tuning=tuning, x0=x0, u_init=u_init, cache_dir=cache_dir)
            self.K = self._fused.K
        else:
            backend = check_backend(backend)
            if backend != "auto" and controller not in FUSED:
                raise ValueError(f"backend: {backend!r} applies to {', '.join(FUSED)}; controller {controller!r} takes 'auto'")
            options = {**(controller_options or {}), **({} if backend == "auto" else {"backend": backend})}
            self._ctrl = sp.build(kernels, tuning, self._x0, self._u_init, **options)
            self.K = self._ctrl.K
            self._est = RKEstimator.from_tuning(kernels, tuning, backend=backend)
            self._fdi = SensorMonitor.from_tuning(kernels, tuning, backend=backend)
            self._ekf: RKEKF | None = None
            self._backend = backend
        self.samples = 0
        self._u_prev = list(u_init)

    def step(self, m: Sequence[float], r_preview: Sequence[float]) -> list[float]:
        """u[n] from the measurement m[n] and the reference preview r[n+1..n+K].

        At the first sample there is no prediction: x̂[0] is the initial
        estimate (:func:`initial_estimate`).

        Parameters
        ----------
        m : sequence (nm,)
            Measurements m[n] [measurement units]; NaN or inf marks a missing value.
        r_preview : sequence (K·ny,)
            r[n+1], ..., r[n+K], k-major [output units].

        Returns
        -------
        list of float
            u[n], finite and within the input bounds [input units].
        """
        if self._fused is not None:
            u = self._fused.make_step(m, r_preview)
        else:
            ekf, est = self._ekf, self._est
            if ekf is None:
                self._ekf = ekf = RKEKF.from_tuning(self.kernels, self.tuning, initial_estimate(self.kernels, m, self._x0), backend=self._backend)
                x_hat = ekf.estimate
            else:
                pred = ekf.predict(self._u_prev, est.theta)
                z, mask = self._fdi.step(m, pred.m_pred, pred.H, ekf.covariance)  # sensor FDI on the prior innovations
                x_hat = ekf.update(z, mask)
                est.update(x_hat, pred.x_pred, pred.dtheta)
            u = self._ctrl.make_step(x_hat, est.theta, r_preview)
        self._u_prev = u
        self.samples += 1
        return u

    def override_command(self, u: Sequence[float]) -> None:
        """The plant applied ``u`` instead of the last command (a rig's watchdog fallback).

        The next prediction (EKF, and the controllers' u[n−1]) uses ``u``, so the
        model sees what the plant got. Also :attr:`u_prev` from then on.

        Parameters
        ----------
        u : sequence (nu,)
            The command applied over the last sample, finite and within the input bounds [input units].
        """
        uu = as_initial_command(u, self.kernels, "u")
        if self._fused is not None:
            self._fused.override_command(uu)
        else:
            self._ctrl.u_prev = list(uu)
        self._u_prev = list(uu)

    # -- state (read-only) -------------------------------------------------------
    @property
    def u_prev(self) -> list[float]:
        """The last command u[n] (before the first step: u_init) [input units]."""
        return list(self._u_prev)

    @property
    def x_hat(self) -> list[float]:
        """State estimate x̂[n] [state units] (before the first step: x0)."""
        if self._fused is not None:
            return self._fused.x_hat
        return self._ekf.estimate if self._ekf is not None else list(self._x0)

    @property
    def theta(self) -> list[float]:
        """Parameter estimate θ̂[n] [parameter units]."""
        return self._fused.theta if self._fused is not None else list(self._est.theta)

    @property
    def P(self) -> list[float]:
        """EKF covariance P[n], row-major flat nx·nx [state unit²] (before the first step: P0)."""
        if self._fused is not None:
            return self._fused.P.ravel().tolist()
        return self._ekf.covariance if self._ekf is not None else self.tuning.P0

    @property
    def last(self) -> ControlStep | None:
        """Diagnostics of the last command (None before the first step)."""
        return self._fused.last if self._fused is not None else self._ctrl.last

    @property
    def fdi_memory(self) -> list[float]:
        """The sensor FDI's memory after the last sample (:data:`rkctl.algebra.fdi.MEMORY` per channel, then the shared entries)."""
        return self._fused.fdi_memory if self._fused is not None else self._fdi.memory

    @property
    def sensor_health(self) -> tuple[ChannelHealth, ...]:
        """Per measurement channel after the last sample: FDI state, used or excluded, corrected offset."""
        if self._fused is not None:
            return self._fused.sensor_health
        return self._fdi.health

    @property
    def ekf_last(self) -> EkfUpdate | None:
        """Which channels the last EKF update used (None at the first sample)."""
        if self._fused is not None:
            return self._fused.ekf_last
        return self._ekf.last if self._ekf is not None else None
