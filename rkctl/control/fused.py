"""Fast mode: the whole controller sample step in one generated C call.

:class:`FusedController` runs RK-EKF + RK estimator + RK-NARMA-L2 (or RK-GPC)
+ correction + safety through the fused C function of the model's
``controller`` source group (``generated/<model>/<model>_ctrl.c``, written by
:mod:`rkctl.codegen.fused_trace` from the same scalar algebra the object-mode classes
trace). It computes what :class:`~rkctl.estimation.ekf.RKEKF`,
:class:`~rkctl.estimation.estimator.RKEstimator` and the controller classes compute in
:func:`rkctl.runner.run_closed_loop`, to the last bit, in about a tenth of the
time (``make bench``). This is also exactly what ``embedded/rkctl_ctrl.c``
runs on a microcontroller.

The settings come resolved and checked in a :class:`rkctl.settings.Tuning`
(the same object the object-mode classes are built from), so both modes
accept and reject the same values; the C settings vector is packed from it
by the names the manifest gives (``manifest.controller.params``).
Fixed in the generated function: the horizon K, the number of Gauss-Newton
iterations and NARMA-L2's Taylor point (the plant's declared tuning);
others raise ``ValueError``.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np

from rkctl.control.base import ControlStep, as_initial_command
from rkctl.control.registry import FUSED
from rkctl.estimation.ekf import EkfUpdate
from rkctl.estimation.estimator import EstimatorUpdate
from rkctl.estimation.fdi import ChannelHealth, channel_health
from rkctl.model.build import build_library
from rkctl.model.checks import as_vector
from rkctl.model.kernels import Kernels
from rkctl.model.setting_checks import check_initial_estimate
from rkctl.settings import Tuning

__all__ = ["FusedController"]


class FusedController:
    """EKF + estimator + controller in one compiled call per sample (do-mpc style ``make_step``).

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the model (:func:`rkctl.load`); its manifest must have
        a ``controller`` source group (regenerate with ``make codegen`` if not).
    controller : {"narma-l2", "gpc"}
        A controller with a fused step (:data:`rkctl.controllers.FUSED`).
    tuning : Tuning
        Resolved settings (:class:`rkctl.settings.Tuning`); ``horizon``,
        ``iterations`` and ``expand_about`` must equal those the fused step was
        generated for (``manifest.controller``). The settings vector of the C
        step is packed from it by name (:meth:`Tuning.fused_parameters`).
    x0 : array_like (nx,)
        Initial estimate where y[0] gives none [state units] (x̂[0] = y[0] when
        the states are measured directly, as in :class:`rkctl.loop.ClosedLoop`).
    u_init : array_like (nu,)
        u[−1] [input units].
    cache_dir : path, optional
        Library cache root.

    Attributes
    ----------
    x_hat, theta, u_prev, P, last, ekf_last, estimator_last
        State and diagnostics (read-only properties).
    tuning : Tuning
        The settings it runs with.
    samples : int
        Steps taken.
    """

    def __init__(
        self,
        kernels: Kernels,
        controller: str = "narma-l2",
        *,
        tuning: Tuning,
        x0: object,
        u_init: object,
        cache_dir: str | Path | None = None,
    ):
        if controller not in FUSED:
            raise ValueError(f"controller: expected one of {', '.join(FUSED)} (the controllers with a fused step), got {controller!r}")
        if not isinstance(tuning, Tuning):
            raise ValueError(f"tuning: expected an rkctl.settings.Tuning (Tuning.resolve(manifest, ...)), got {type(tuning).__name__}")
        man = kernels.manifest
        info = man.controller
        key = FUSED[controller]
        if info is None:
            raise ValueError(f"kernels: model '{kernels.model}' has no fused controller step; regenerate it ('make codegen')")
        if key not in info.functions:
            raise ValueError(f"controller: model '{kernels.model}' has no fused {controller} step (has {', '.join(info.functions)})")
        fixed = {"horizon": (tuning.horizon, info.horizon), "iterations": (tuning.iterations, info.iterations)}
        if controller == "narma-l2":
            fixed["expand_about"] = (tuning.expand_about, info.expand_about)
        for name, (value, generated) in fixed.items():
            if value != generated:
                raise ValueError(
                    f"{name}: the fused step of '{kernels.model}' was generated for {name} = {generated!r}, got {value!r} "
                    "(set it in the plant's tuning and regenerate, or use the object mode)"
                )
        self.kernels = kernels
        self.controller = controller
        self.tuning = tuning
        self.K = tuning.horizon
        x_init = check_initial_estimate(x0, kernels.states, tuning.range_margin)
        u0 = as_initial_command(u_init, kernels)
        self._initial = (x_init, tuning.P0, tuning.theta0, u0)
        p = tuning.fused_parameters(info.params)
        lib = build_library(man, "controller", Path(cache_dir) if cache_dir is not None else None)
        self._bind = _Binding(ca.external(info.functions[key], str(lib)), kernels.nm, self.K * kernels.ny)
        self._bind.const[:] = [1.0] * kernels.nm + p
        self._nm, self._nr, self._nu, self._nx = kernels.nm, self.K * kernels.ny, kernels.nu, kernels.nx
        self._u_lo, self._u_hi = list(kernels.u_lo), list(kernels.u_hi)
        self.reset()

    @classmethod
    def from_settings(
        cls,
        kernels: Kernels,
        controller: str,
        settings: Tuning | Mapping[str, Any],
        *,
        x0: object,
        u_init: object,
        cache_dir: str | Path | None = None,
    ) -> "FusedController":
        """From a :class:`Tuning`, or from setting overrides resolved against the plant's declared tuning."""
        tuning = settings if isinstance(settings, Tuning) else Tuning.resolve(kernels.manifest, settings)
        return cls(kernels, controller, tuning=tuning, x0=x0, u_init=u_init, cache_dir=cache_dir)

    def reset(self) -> None:
        """Back to the initial state: x̂ = x0, P = P0, θ̂ = θ0, u[n−1] = u_init, first sample next."""
        x0, P0, theta0, u0 = self._initial
        self._bind.set_state(x0, P0, theta0, u0)
        self.samples = 0
        self._first = True
        self._was_first = True
        self._hot = [*u0, *x0, *theta0]

    def restart(self) -> None:
        """A first sample again at the next step: x̂ from its measurement (else x0), P = P0, sensor FDI cleared; θ̂, u[n−1] kept."""
        x0, P0, _, _ = self._initial
        self._bind.set_state(x0, P0, self.theta, self.u_prev)
        self._first = True

    # -- state ------------------------------------------------------------------
    @property
    def u_prev(self) -> list[float]:
        """The last command u[n] (before the first step: u_init) [input units]."""
        return self._hot[: self._nu]

    @property
    def x_hat(self) -> list[float]:
        """State estimate x̂[n] [state units]."""
        return self._hot[self._nu: self._nu + self._nx]

    @property
    def theta(self) -> list[float]:
        """Parameter estimate θ̂[n]."""
        return self._hot[self._nu + self._nx:]

    @property
    def P(self) -> np.ndarray:
        """EKF covariance P[n], shape (nx, nx) [state unit²]."""
        n = self._nx
        return self._bind.last()[1][: n * n].reshape(n, n).copy()

    @property
    def mask(self) -> list[float]:
        """1 to use a measurement channel, 0 to skip it (default: all 1)."""
        return self._bind.const[: self._nm].tolist()

    @mask.setter
    def mask(self, value: Sequence[float]) -> None:
        vals = as_vector(value, self._nm, "mask", self.kernels.measurements)
        if any(v not in (0.0, 1.0) for v in vals):
            raise ValueError(f"mask: entries must be 0 or 1, got {vals}")
        self._bind.const[: self._nm] = vals

    def c_settings(self) -> dict[str, Any]:
        """The resolved settings as the fields of the C ``<model>_ctrl_params`` (embedded/rkctl_ctrl.h), each a list."""
        x0, P0, theta0, u0 = self._initial
        return self.tuning.c_params(x0, P0, theta0, u0)

    def override_command(self, u: Sequence[float]) -> None:
        """Make ``u`` the u[n−1] of the next step (the plant applied it instead of the last command).

        Parameters
        ----------
        u : sequence (nu,)
            The command applied over the last sample, within the input bounds [input units].
        """
        uu = as_initial_command(u, self.kernels, "u")
        self._bind.set_command(uu)
        self._hot = [*uu, *self._hot[self._nu:]]

    @property
    def all_finite(self) -> bool:
        """False when the last command had a non-finite value replaced by the previous one."""
        return bool(self._status()[1]) if self.samples else True

    def make_step(self, m: Sequence[float], r_preview: Sequence[float]) -> list[float]:
        """u[n] from the measurement y[n] and the reference preview r[n+1..n+K].

        Parameters
        ----------
        m : sequence (nm,)
            Measurements y[n] [measurement units]; NaN or inf marks a missing value.
        r_preview : sequence (K·ny,)
            r[n+1], ..., r[n+K], k-major [output units].

        Returns
        -------
        list of float
            u[n], finite and within the input bounds; x̂[n], θ̂[n] are then in
            :attr:`x_hat`, :attr:`theta`, the diagnostics in :attr:`last`.
        """
        if len(m) != self._nm or len(r_preview) != self._nr:
            raise ValueError(
                f"m, r_preview: expected {self._nm} measurements and K*ny = {self._nr} reference values "
                f"(r[n+1..n+{self.K}]), got {len(m)} and {len(r_preview)}"
            )
        self._hot = hot = self._bind.step(m, r_preview, 1.0 if self._first else 0.0)
        self._was_first = self._first
        self._first = False
        self.samples += 1
        return hot[: self._nu]

    # -- diagnostics, built on access (off the hot path) --------------------------
    def _status(self) -> list[float]:
        n = self._nx * self._nx + 2 * self._nu
        return self._bind.last()[1][n:].tolist()

    @property
    def last(self) -> ControlStep | None:
        """Diagnostics of the last step, as the object-mode controller gives them."""
        if self.samples == 0:
            return None
        cold = self._bind.last()[1].tolist()
        n, nu = self._nx * self._nx, self._nu
        u, ustar, du, status = self.u_prev, cold[n: n + nu], cold[n + nu: n + 2 * nu], cold[n + 2 * nu:]
        return ControlStep(
            tuple(u), tuple(ustar), tuple(du),
            tuple(v <= lo or v >= hi for v, lo, hi in zip(u, self._u_lo, self._u_hi)),
            bool(status[0]), not status[1],
        )

    @property
    def ekf_last(self) -> EkfUpdate | None:
        """Which measurement channels the last EKF update used (None until the second sample)."""
        if self.samples == 0 or self._was_first:
            return None
        status = self._status()
        mask = [m and h.used for m, h in zip(self.mask, self.sensor_health)]  # the user's mask and the sensor FDI's
        acc, why = [], []
        for i in range(self._nm):
            fin, rng, gate = status[2 + 3 * i: 5 + 3 * i]
            ok = bool(mask[i] and fin and rng and gate)
            acc.append(ok)
            why.append("ok" if ok else "missing" if not (fin and mask[i]) else "range" if not rng else "gate")
        return EkfUpdate(tuple(acc), tuple(why))

    @property
    def fdi_memory(self) -> list[float]:
        """The sensor FDI's memory after the last step (before the first: all channels healthy, no history)."""
        return self._bind.last_fdi().tolist()

    @property
    def sensor_health(self) -> tuple[ChannelHealth, ...]:
        """Per measurement channel after the last step: FDI state, used or excluded, corrected offset."""
        return channel_health(self._bind.last_fdi().tolist(), self.tuning.fdi_bias_samples, self._nm)

    @property
    def estimator_last(self) -> EstimatorUpdate | None:
        """Held and at-bound flags of the last estimator step (None until the second sample)."""
        if self.samples == 0 or self._was_first:
            return None
        held = self._status()[2 + 3 * self._nm:]
        return EstimatorUpdate(
            tuple(bool(h) for h in held),
            tuple(v <= lo or v >= hi for v, lo, hi in zip(self.theta, self.tuning.theta_lo, self.tuning.theta_hi)),
        )


class _Binding:
    """The fused function bound to preallocated buffers, its state fed back in place.

    Two CasADi ``FunctionBuffer`` s alternate: each reads x̂, P, θ̂, u[n−1]
    from the other's outputs and writes its own, so per sample Python packs
    only y[n], r and the first-sample flag, and reads back only u, x̂, θ̂
    (``hot``); P, u*, δu and the status flags (``cold``) stay in NumPy until
    asked for. The settings vector and the mask live in one shared array.
    """

    def __init__(self, function: ca.Function, nm: int, nr: int):
        self.function = function
        si = [int(function.nnz_in(i)) for i in range(function.n_in())]
        so = [int(function.nnz_out(i)) for i in range(function.n_out())]
        nx, nP, nth, nu = so[:4]
        if si[:4] != so[:4] or si[4] != nm or si[6] != nr or si[8] != 1 or len(so) != 8 or si[9] != so[7]:
            raise RuntimeError(f"{function.name()}: unexpected port sizes {si} -> {so}; regenerate the model")
        self.sizes = (nx, nP, nth, nu)
        # hot: u, x_hat, theta; cold: P, ustar, du, status; fdi: the sensor monitor's memory
        self.hot = [np.zeros(nu + nx + nth) for _ in range(2)]
        self.cold = [np.zeros(nP + so[4] + so[5] + so[6]) for _ in range(2)]
        self.fdi = [np.zeros(so[7]) for _ in range(2)]
        self.dyn = [np.zeros(nm + nr + 1) for _ in range(2)]
        self.const = np.zeros(si[5] + si[7])  # mask, then p
        self.pack = struct.Struct(f"={nm + nr + 1}d").pack_into
        self.bytes = [memoryview(d).cast("B") for d in self.dyn]
        self.tolist = [h.tolist for h in self.hot]
        self._bufs, self.eval = [], []

        def views(hot: np.ndarray, cold: np.ndarray) -> list[memoryview]:
            """x_hat, P, theta, u, ustar, du, status inside (hot, cold)."""
            cuts = np.cumsum([0, nP, so[4], so[5], so[6]]).tolist()
            c = [memoryview(cold[cuts[i]: cuts[i + 1]]) for i in range(4)]
            return [memoryview(hot[nu: nu + nx]), c[0], memoryview(hot[nu + nx:]), memoryview(hot[:nu]), c[1], c[2], c[3]]

        for b in (0, 1):
            buf, ev = function.buffer()
            prev = views(self.hot[1 - b], self.cold[1 - b])
            for i in range(4):  # x_prev, P_prev, theta_prev, u_prev <- the other buffer's x_hat, P, theta, u
                buf.set_arg(i, prev[i])
            buf.set_arg(4, memoryview(self.dyn[b][:nm]))
            buf.set_arg(5, memoryview(self.const[:nm]))
            buf.set_arg(6, memoryview(self.dyn[b][nm: nm + nr]))
            buf.set_arg(7, memoryview(self.const[nm:]))
            buf.set_arg(8, memoryview(self.dyn[b][nm + nr:]))
            buf.set_arg(9, memoryview(self.fdi[1 - b]))  # fdi_prev <- the other buffer's fdi_mem
            for i, v in enumerate(views(self.hot[b], self.cold[b])):
                buf.set_res(i, v)
            buf.set_res(7, memoryview(self.fdi[b]))
            self._bufs.append(buf)
            self.eval.append(ev)
        self.cur = 0
        self.step = self._steps()[0]

    def _steps(self) -> tuple[Any, Any]:
        """The per-sample calls of the two buffers, each a closure over its locals (the hot path)."""
        pack, ev, by, tl = self.pack, self.eval, self.bytes, self.tolist
        me = self

        def step0(m: Sequence[float], r: Sequence[float], first: float, _p=pack, _b=by[0], _e=ev[0], _t=tl[0]) -> list[float]:
            _p(_b, 0, *m, *r, first)
            _e()
            me.cur, me.step = 1, step1
            return _t()

        def step1(m: Sequence[float], r: Sequence[float], first: float, _p=pack, _b=by[1], _e=ev[1], _t=tl[1]) -> list[float]:
            _p(_b, 0, *m, *r, first)
            _e()
            me.cur, me.step = 0, step0
            return _t()

        return step0, step1

    def set_state(self, x: Sequence[float], P: Sequence[float], theta: Sequence[float], u: Sequence[float]) -> None:
        """x̂, P, θ̂, u[n−1] for the next step."""
        nx, nP, nth, nu = self.sizes
        b = 1 - self.cur
        self.hot[b][:] = [*u, *x, *theta]
        self.cold[b][:nP] = P
        self.fdi[b][:] = 0.0  # every channel healthy, no history (rkctl.algebra.fdi.initial_memory)

    def set_command(self, u: Sequence[float]) -> None:
        """u[n−1] for the next step (the other fields as the last step left them)."""
        self.hot[1 - self.cur][: self.sizes[3]] = u

    def last(self) -> tuple[np.ndarray, np.ndarray]:
        """(hot, cold) of the last step."""
        return self.hot[1 - self.cur], self.cold[1 - self.cur]

    def last_fdi(self) -> np.ndarray:
        """The sensor monitor's memory after the last step."""
        return self.fdi[1 - self.cur]
