"""One controller sample, from the plant's measurement to the actuator command.

::

    m[n] ──► RKEKF.predict(u[n−1], θ̂) ─► SensorMonitor.step ─► RKEKF.update ─► x̂[n]
                                                                               │
             RKEstimator.update(x̂[n], prediction) ─► θ̂[n] ◄────────────────────┘
                                                      │
             controller.make_step(x̂[n], θ̂[n], r[n+1..n+K]) ─► u[n] ──► actuator

:class:`ClosedLoop` is that sample, shared by every loop rkctl runs (the
simulation runner, soak runs, a rig). ``mode`` says how it runs (:data:`MODES`):
``object``, separate objects each calling its own generated C step where it
has one (``<model>_objects.c``); ``traced``, the same objects on their
straight-line Python traces; ``fused``, the whole sample as one generated C
call (:class:`rkctl.control.FusedController`). All three give the same bits.
The plant side (simulator, sensors, or a real rig) is not here: a loop only
sees measurements and returns commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

from rkctl.algebra.linalg import is_identity
from rkctl.control.base import ControlStep, as_initial_command
from rkctl.control.fused import FusedController
from rkctl.control.registry import FUSED, spec
from rkctl.estimation.ekf import RKEKF, EkfUpdate
from rkctl.estimation.estimator import RKEstimator
from rkctl.estimation.fdi import ChannelHealth, SensorMonitor
from rkctl.model.kernels import Kernels
from rkctl.settings import Settings

__all__ = ["ClosedLoop", "initial_estimate", "MODES"]

#: How a loop runs its sample: ``object`` (the objects' compiled C steps where there are), ``traced``
#: (the objects' traced Python), ``fused`` (one generated C call).
MODES = ("object", "traced", "fused")


def initial_estimate(kernels: Kernels, m0: Sequence[float], x0: Sequence[float]) -> list[float]:
    """x̂[0] = m[0] when the states are measured directly (H = I), else ``x0`` [state units].

    A reading that is missing or outside the state's declared bounds (a faulty
    first sample, e.g. 1e300) is replaced by ``x0`` for that state.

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
    """EKF → sensor FDI → estimator → controller for one sample per :meth:`step`.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the controller model (:func:`rkctl.load`).
    controller : str
        A name of :data:`rkctl.control.registry.CONTROLLERS` (``narma-l2``, ``gpc``, ``pi``, ``nmpc``, ...).
    settings : Settings
        Resolved settings (:meth:`rkctl.settings.Settings.resolve`).
    x0 : array_like (nx,)
        The scenario's initial state: x̂[0] where the first measurement gives
        none, and the baselines' operating point [state units].
    u_init : array_like (nu,)
        u[−1], the command before the first sample [input units].
    mode : {"object", "traced", "fused"}
        How the sample runs (:data:`MODES`); ``fused`` for RK-NARMA-L2 and RK-GPC
        only, ``traced`` only for the controllers with a generated step.
    cache_dir : path, optional
        Library cache root (fused mode).
    controller_options : mapping, optional
        Keyword arguments for the controller's factory (e.g. ``schedule`` for ``open-loop``).

    Attributes
    ----------
    K : int
        Reference preview the controller needs [samples].
    samples : int
        Samples taken.
    """

    def __init__(self, kernels: Kernels, controller: str, settings: Settings, *, x0: Sequence[float], u_init: Sequence[float],
                 mode: str = "object", cache_dir: str | Path | None = None, controller_options: Mapping[str, Any] | None = None):
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
        sp = spec(controller)
        if not isinstance(settings, Settings):
            raise ValueError(f"settings: expected an rkctl.settings.Settings, got {type(settings).__name__}")
        if mode != "object" and controller not in FUSED:
            raise ValueError(f"mode: {mode!r} exists for {', '.join(FUSED)}, not for controller {controller!r}")
        self.kernels, self.controller, self.settings, self.mode = kernels, controller, settings, mode
        self._x0, self._u_init = list(x0), list(u_init)
        self._fused: FusedController | None = None
        if mode == "fused":
            self._fused = FusedController(kernels, controller, settings=settings, x0=x0, u_init=u_init, cache_dir=cache_dir)
            self.K = self._fused.K
        else:
            compiled = False if mode == "traced" else None
            options = {**(controller_options or {}), **({} if controller not in FUSED else {"compiled": compiled})}
            self._ctrl = sp.build(kernels, settings, self._x0, self._u_init, **options)
            self.K = self._ctrl.K
            self._ekf = RKEKF(kernels, x0=self._x0, settings=settings, compiled=compiled)
            self._est = RKEstimator(kernels, settings=settings, compiled=compiled)
            self._fdi = SensorMonitor(kernels, settings=settings, compiled=compiled)
            self._first_flags = [1.0] * (3 * kernels.nm)  # the first sample makes no update: every channel counts as used
            self._no_held = [0.0] * kernels.ntheta
        self.samples = 0
        self._first_next = True  # the next step is a first sample (the start, or after restart())
        self._last_first = False  # the last step was one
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
            if self._first_next:
                x_hat = ekf.reset(initial_estimate(self.kernels, m, self._x0))
            else:
                pred = ekf.predict(self._u_prev, est.theta)
                m_used, mask = self._fdi.step(m, pred.m_pred, pred.H, pred.P_pred)  # sensor FDI on the prior innovations
                x_hat = ekf.update(m_used, mask)
                est.update(x_hat, pred.x_pred, pred.dtheta)
            u = self._ctrl.make_step(x_hat, est.theta, r_preview)
        self._u_prev = u
        self.samples += 1
        self._last_first, self._first_next = self._first_next, False
        return u

    def restart(self) -> None:
        """Start the estimate again at the next step, from its measurement (after a gap, a restarted or reset plant).

        The next :meth:`step` is a first sample again: x̂ is the initial
        estimate from its measurement (:func:`initial_estimate`), P is P0
        again, the sensor FDI's memories are cleared; θ̂ and u[n−1] are kept.
        """
        self._first_next = True
        if self._fused is not None:
            self._fused.restart()
        else:
            self._fdi.reset()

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
        return self._ekf.x.tolist()

    @property
    def theta(self) -> list[float]:
        """Parameter estimate θ̂[n] [parameter units]."""
        return self._fused.theta if self._fused is not None else list(self._est.theta)

    @property
    def P(self) -> list[float]:
        """EKF covariance P[n], row-major flat nx·nx [state unit²] (before the first step: P0)."""
        if self._fused is not None:
            return self._fused.P.ravel().tolist()
        return self._ekf.P.ravel().tolist()

    @property
    def last(self) -> ControlStep | None:
        """Diagnostics of the last command (None before the first step)."""
        return self._fused.last if self._fused is not None else self._ctrl.last

    @property
    def status(self) -> list[float]:
        """The last sample's raw status flags, laid out as the fused step's (:func:`rkctl.algebra.steps.status_names`)."""
        return self.raw_outputs()[2]

    def raw_outputs(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """The last sample's (u*, δu [input units], status flags, sensor-FDI memory) as lists: what a run records raw."""
        if self._fused is not None:
            ustar, du, status, mem = self._fused.raw_outputs("ustar", "du", "status", "fdi_mem")
            return ustar, du, status, mem
        ustar, du, ctrl = self._controller_outputs()
        first = self._last_first
        status = [*ctrl, *(self._first_flags if first else self._ekf.flags), *(self._no_held if first else self._est.held)]
        return ustar, du, status, self._fdi.memory

    def _controller_outputs(self) -> tuple[list[float], list[float], list[float]]:
        """(u*, δu, [ill-conditioned, all finite]) of the last step; a baseline reports them in its ``last``."""
        raw = getattr(self._ctrl, "raw_outputs", None)
        if raw is not None:
            ustar, du, status = raw("ustar", "du", "status")
            return ustar, du, status
        cs = self._ctrl.last
        if cs is None:
            return [0.0] * self.kernels.nu, [0.0] * self.kernels.nu, [0.0, 1.0]
        return list(cs.ustar), list(cs.du), [float(cs.ill_conditioned), float(not cs.fallback)]

    @property
    def fdi_memory(self) -> list[float]:
        """The sensor FDI's memory after the last sample (:data:`rkctl.algebra.fdi.MEMORY` per channel, then the shared entries)."""
        return self._fused.fdi_memory if self._fused is not None else self._fdi.memory

    @property
    def mask(self) -> list[float]:
        """The application's channel mask (1 use, 0 skip; all 1 unless set on a fused loop)."""
        return self._fused.mask if self._fused is not None else [1.0] * self.kernels.nm

    @property
    def sensor_health(self) -> tuple[ChannelHealth, ...]:
        """Per measurement channel after the last sample: FDI state, used or excluded, corrected offset."""
        if self._fused is not None:
            return self._fused.sensor_health
        return self._fdi.health

    @property
    def ekf_last(self) -> EkfUpdate | None:
        """Which channels the last EKF update used (None at the first sample)."""
        if self._last_first:
            return None
        k = self.kernels
        return EkfUpdate.from_status(self.status, self.fdi_memory, self.mask, self.settings.fdi_bias_samples, k.nm, k.ntheta)

    @property
    def parts(self) -> dict[str, Any]:
        """The loop's objects by role (object modes: ``ekf``, ``monitor``, ``estimator``, ``controller``; fused: ``fused``)."""
        if self._fused is not None:
            return {"fused": self._fused}
        return {"ekf": self._ekf, "monitor": self._fdi, "estimator": self._est, "controller": self._ctrl}
