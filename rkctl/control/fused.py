"""Fast mode: the whole controller sample step in one generated C call.

:class:`FusedController` runs RK-EKF + sensor FDI + RK estimator + RK-NARMA-L2
(or RK-GPC) + correction + safety through the fused C function of the
model's ``controller`` source group (``generated/<model>/<model>_ctrl.c``),
composed by :func:`rkctl.algebra.steps.fused_body` of the same step bodies the
object-mode classes run. It computes what :class:`~rkctl.estimation.ekf.RKEKF`,
:class:`~rkctl.estimation.fdi.SensorMonitor`,
:class:`~rkctl.estimation.estimator.RKEstimator` and the controller classes
compute in :class:`rkctl.loop.ClosedLoop`, to the last bit, in a fraction of
the time (``make bench``). This is also exactly what ``embedded/rkctl_ctrl.c``
runs on a microcontroller.

The settings come resolved and checked in a :class:`rkctl.settings.Settings`
(the same object the object-mode classes are built from), so both modes
accept and reject the same values; the C settings vector ``p`` is packed
from it by :func:`rkctl.settings.targets.fused_p`. Fixed in the generated
function: the horizon K, the number of Gauss-Newton iterations and
NARMA-L2's Taylor point (the plant's declared settings); others raise ``ValueError``.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any, Sequence

import casadi as ca
import numpy as np

from rkctl.algebra.decode import saturated, status_fields
from rkctl.algebra.steps import FUSED_ROLES, port_roles
from rkctl.control.base import ControlStep, as_initial_command
from rkctl.control.registry import FUSED
from rkctl.estimation.ekf import EkfUpdate
from rkctl.estimation.estimator import EstimatorUpdate
from rkctl.estimation.fdi import ChannelHealth
from rkctl.model.build import build_library
from rkctl.model.checks import as_vector
from rkctl.model.kernels import Kernels
from rkctl.settings import Settings
from rkctl.settings.checks import check_initial_estimate
from rkctl.settings.consumers import settings_of
from rkctl.settings.targets import c_values, fused_p

__all__ = ["FusedController"]


class FusedController:
    """EKF + sensor FDI + estimator + controller in one compiled call per sample (do-mpc style ``make_step``).

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the model (:func:`rkctl.load`); its manifest must have
        a ``controller`` source group (regenerate with ``make codegen`` if not).
    controller : {"narma-l2", "gpc"}
        A controller with a fused step (:data:`rkctl.control.registry.FUSED`).
    x0 : array_like (nx,)
        Initial estimate where m[0] gives none [state units] (x̂[0] = m[0] when
        the states are measured directly, as in :class:`rkctl.loop.ClosedLoop`).
    u_init : array_like (nu,)
        u[−1] [input units].
    settings : Settings, optional
        Resolved settings (default: the plant's declared ones); ``horizon``,
        ``iterations`` and ``expand_about`` must equal those the fused step was
        generated for (``manifest.controller``). Keyword settings override them.
    cache_dir : path, optional
        Library cache root.

    Attributes
    ----------
    x_hat, theta, u_prev, P, last, ekf_last, estimator_last, sensor_health
        State and diagnostics (read-only properties).
    settings : Settings
        The settings it runs with.
    samples : int
        Steps taken.
    """

    def __init__(self, kernels: Kernels, controller: str = "narma-l2", *, x0: object, u_init: object, settings: Settings | None = None,
                 cache_dir: str | Path | None = None, **overrides: Any):
        if controller not in FUSED:
            raise ValueError(f"controller: expected one of {', '.join(FUSED)} (the controllers with a fused step), got {controller!r}")
        man = kernels.manifest
        info = man.controller
        if info is None:
            raise ValueError(f"kernels: model '{kernels.model}' has no fused controller step; regenerate it ('make codegen')")
        key = FUSED[controller]
        if key not in info.functions:
            raise ValueError(f"controller: model '{kernels.model}' has no fused {controller} step (has {', '.join(info.functions)})")
        self.settings = s = settings_of(man, settings, overrides)
        fixed = {"horizon": (s.horizon, info.horizon), "iterations": (s.iterations, info.iterations)}
        if controller == "narma-l2":
            fixed["expand_about"] = (s.expand_about, info.expand_about)
        for name, (value, generated) in fixed.items():
            if value != generated:
                raise ValueError(
                    f"{name}: the fused step of '{kernels.model}' was generated for {name} = {generated!r}, got {value!r} "
                    "(set it in the plant's settings and regenerate, or use the object mode)"
                )
        self.kernels = kernels
        self.controller = controller
        self.K = s.horizon
        x_init = check_initial_estimate(x0, kernels.states, s.range_margin)
        u0 = as_initial_command(u_init, kernels)
        self._initial = (x_init, s.P0, s.theta0, u0)
        p = fused_p(s, info.params)
        lib = build_library(man, "controller", Path(cache_dir) if cache_dir is not None else None)
        self._bind = _Binding(ca.external(info.functions[key], str(lib)))
        self._bind.set_constant("mask", [1.0] * kernels.nm)
        self._bind.set_constant("p", p)
        self._nm, self._nr, self._nu, self._nx, self._nth = kernels.nm, self.K * kernels.ny, kernels.nu, kernels.nx, kernels.ntheta
        self._u_lo, self._u_hi = list(kernels.u_lo), list(kernels.u_hi)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: x̂ = x0, P = P0, θ̂ = θ0, u[n−1] = u_init, FDI memory clear, first sample next."""
        x0, _, theta0, u0 = self._initial
        self._start(theta0, u0)
        self.samples = 0
        self._was_first = True
        self._hot = [*u0, *x0, *theta0]

    def restart(self) -> None:
        """A first sample again at the next step: x̂ from its measurement (else x0), P = P0, sensor FDI cleared; θ̂, u[n−1] kept."""
        self._start(self.theta, self.u_prev)

    def _start(self, theta: Sequence[float], u: Sequence[float]) -> None:
        x0, P0, _, _ = self._initial
        self._bind.set_state({"x_hat": x0, "P": P0, "theta": theta, "u": u, "fdi_mem": [0.0] * self._bind.size_out("fdi_mem")})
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
        """Parameter estimate θ̂[n] [parameter units]."""
        return self._hot[self._nu + self._nx:]

    @property
    def P(self) -> np.ndarray:
        """EKF covariance P[n], shape (nx, nx) [state unit²]."""
        n = self._nx
        return self._bind.last("P").reshape(n, n).copy()

    @property
    def mask(self) -> list[float]:
        """1 to use a measurement channel, 0 to skip it (default: all 1)."""
        return self._bind.constant("mask").tolist()

    @mask.setter
    def mask(self, value: Sequence[float]) -> None:
        vals = as_vector(value, self._nm, "mask", self.kernels.measurements)
        if any(v not in (0.0, 1.0) for v in vals):
            raise ValueError(f"mask: entries must be 0 or 1, got {vals}")
        self._bind.set_constant("mask", vals)

    def c_params(self) -> dict[str, list[float]]:
        """The resolved settings as the fields of the C ``<model>_ctrl_params`` (each a flat list; :func:`rkctl.settings.targets.c_values`)."""
        x0, _, _, u0 = self._initial
        return c_values(self.settings, x0, u0)

    def override_command(self, u: Sequence[float]) -> None:
        """Make ``u`` the u[n−1] of the next step (the plant applied it instead of the last command).

        Parameters
        ----------
        u : sequence (nu,)
            The command applied over the last sample, within the input bounds [input units].
        """
        uu = as_initial_command(u, self.kernels, "u")
        self._bind.set_state({"u": uu})
        self._hot = [*uu, *self._hot[self._nu:]]

    def make_step(self, m: Sequence[float], r_preview: Sequence[float]) -> list[float]:
        """u[n] from the measurement m[n] and the reference preview r[n+1..n+K].

        Parameters
        ----------
        m : sequence (nm,)
            Measurements m[n] [measurement units]; NaN or inf marks a missing value.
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
                f"m, r_preview: expected {self._nm} measurements [measurement units] and K*ny = {self._nr} reference values "
                f"(r[n+1..n+{self.K}]) [output units], got {len(m)} and {len(r_preview)}"
            )
        self._hot = hot = self._bind.step(m, r_preview, 1.0 if self._first else 0.0)
        self._was_first = self._first
        self._first = False
        self.samples += 1
        return hot[: self._nu]

    def constant_input(self, name: str) -> list[float]:
        """The values of the fused step's constant input ``name`` (``mask``, ``p``)."""
        return self._bind.constant(name).tolist()

    def raw_outputs(self, *names: str) -> list[list[float]]:
        """The last step's outputs ``names`` (``ustar``, ``du``, ``status``, ``fdi_mem``, ...), as lists."""
        return [self._bind.last(n).tolist() for n in names]

    def feedback_state(self) -> dict[str, list[float]]:
        """The outputs the next step is fed from (``x_hat``, ``P``, ``theta``, ``u``, ``fdi_mem``), by output name."""
        return {src: self._bind.last(src).tolist() for role, src in FUSED_ROLES.values() if role == "feedback"}

    # -- raw outputs of the last step, and diagnostics built from them on access (off the hot path) --
    @property
    def status(self) -> list[float]:
        """The last step's raw ``status`` output (layout :func:`rkctl.algebra.steps.status_names`)."""
        return self._bind.last("status").tolist()

    @property
    def fdi_memory(self) -> list[float]:
        """The sensor FDI's memory after the last step (before the first: all channels healthy, no history)."""
        return self._bind.last("fdi_mem").tolist()

    @property
    def last(self) -> ControlStep | None:
        """Diagnostics of the last step, as the object-mode controller gives them."""
        if self.samples == 0:
            return None
        st = status_fields(self._bind.last("status"), self._nm, self._nth)
        u = self.u_prev
        return ControlStep(tuple(u), tuple(self._bind.last("ustar").tolist()), tuple(self._bind.last("du").tolist()),
                           tuple(bool(v) for v in saturated(u, self._u_lo, self._u_hi)), bool(st["ill_conditioned"]),
                           not bool(st["all_finite"]))

    @property
    def ekf_last(self) -> EkfUpdate | None:
        """Which measurement channels the last EKF update used, and why not (None until the second sample)."""
        if self.samples == 0 or self._was_first:
            return None
        return EkfUpdate.from_status(self._bind.last("status"), self._bind.last("fdi_mem"), self.mask, self.settings.fdi_bias_samples,
                                     self._nm, self._nth)

    @property
    def sensor_health(self) -> tuple[ChannelHealth, ...]:
        """Per measurement channel after the last step: FDI state, used or excluded, corrected offset."""
        return ChannelHealth.of_memory(self._bind.last("fdi_mem"), self.settings.fdi_bias_samples, self._nm)

    @property
    def estimator_last(self) -> EstimatorUpdate | None:
        """Held and at-bound flags of the last estimator step (None until the second sample)."""
        if self.samples == 0 or self._was_first:
            return None
        held = status_fields(self._bind.last("status"), self._nm, self._nth)["held"]
        s = self.settings
        return EstimatorUpdate(tuple(bool(h) for h in held),
                               tuple(v <= lo or v >= hi for v, lo, hi in zip(self.theta, s.theta_lo, s.theta_hi)))


class _Binding:
    """The fused function bound to preallocated buffers by port name, its state fed back in place.

    Two CasADi ``FunctionBuffer`` s alternate: each reads the feedback inputs
    (:data:`rkctl.algebra.steps.FUSED_ROLES`) from the other's outputs and writes
    its own, so per sample Python packs only the measurement and the streams
    (r, first) and reads back only u, x̂, θ̂ (``hot``); every other output stays
    in NumPy until asked for. The constants (mask, settings) live in one array.
    """

    HOT = ("u", "x_hat", "theta")

    def __init__(self, function: ca.Function):
        self.function = function
        names_in = [function.name_in(i) for i in range(function.n_in())]
        names_out = [function.name_out(i) for i in range(function.n_out())]
        roles = port_roles(names_in, names_out, function.name())
        self.n_in = {n: int(function.nnz_in(i)) for i, n in enumerate(names_in)}
        self.n_out = {n: int(function.nnz_out(i)) for i, n in enumerate(names_out)}
        for name, (role, src) in FUSED_ROLES.items():
            if role == "feedback" and name in self.n_in and self.n_in[name] != self.n_out[src]:
                raise RuntimeError(f"{function.name()}: input {name} ({self.n_in[name]}) is fed from {src} ({self.n_out[src]}); regenerate the model")
        # one flat array per buffer: the hot outputs first (u, x_hat, theta), then the others in port order
        order = [*self.HOT, *[n for n in names_out if n not in self.HOT]]
        self.out_off = dict(zip(order, np.cumsum([0, *[self.n_out[n] for n in order]]).tolist()))
        n_hot, n_out = sum(self.n_out[n] for n in self.HOT), sum(self.n_out.values())
        self.outs = [np.zeros(n_out) for _ in range(2)]
        dyn_names = [n for n, (role, _) in zip(names_in, roles) if role in ("measurement", "stream")]
        self.dyn_off = dict(zip(dyn_names, np.cumsum([0, *[self.n_in[n] for n in dyn_names]]).tolist()))
        self.dyn = [np.zeros(sum(self.n_in[n] for n in dyn_names)) for _ in range(2)]
        const_names = [n for n, (role, _) in zip(names_in, roles) if role == "constant"]
        self.const_off = dict(zip(const_names, np.cumsum([0, *[self.n_in[n] for n in const_names]]).tolist()))
        self.const = np.zeros(sum(self.n_in[n] for n in const_names))
        if dyn_names != ["m", "r", "first"]:  # the order step() packs them in
            raise RuntimeError(f"{function.name()}: per-sample inputs {dyn_names}, expected m, r, first; regenerate the model")
        self.pack = struct.Struct(f"={len(self.dyn[0])}d").pack_into
        self.bytes = [memoryview(d).cast("B") for d in self.dyn]
        self.tolist = [o[:n_hot].tolist for o in self.outs]
        self._bufs, self.eval = [], []
        for b in (0, 1):
            buf, ev = function.buffer()
            for i, (name, (role, _)) in enumerate(zip(names_in, roles)):
                if role == "feedback":  # <- the other buffer's output
                    buf.set_arg(i, self._view(self.outs[1 - b], self.out_off[FUSED_ROLES[name][1]], self.n_in[name]))
                elif role == "constant":
                    buf.set_arg(i, self._view(self.const, self.const_off[name], self.n_in[name]))
                else:
                    buf.set_arg(i, self._view(self.dyn[b], self.dyn_off[name], self.n_in[name]))
            for i, name in enumerate(names_out):
                buf.set_res(i, self._view(self.outs[b], self.out_off[name], self.n_out[name]))
            self._bufs.append(buf)
            self.eval.append(ev)
        self.cur = 0
        self.step = self._steps()[0]

    @staticmethod
    def _view(a: np.ndarray, off: int, n: int) -> memoryview:
        return memoryview(a[off: off + n])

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

    def size_out(self, name: str) -> int:
        """Length of output ``name``."""
        return self.n_out[name]

    def set_constant(self, name: str, values: Sequence[float]) -> None:
        """The values of constant input ``name`` (mask, p)."""
        off = self.const_off[name]
        self.const[off: off + self.n_in[name]] = values

    def constant(self, name: str) -> np.ndarray:
        """The values of constant input ``name`` (a view)."""
        off = self.const_off[name]
        return self.const[off: off + self.n_in[name]]

    def set_state(self, values: dict[str, Sequence[float]]) -> None:
        """Outputs fed back to the next step (by output name: x_hat, P, theta, u, fdi_mem), the others as the last step left them."""
        b = 1 - self.cur
        for name, v in values.items():
            off = self.out_off[name]
            self.outs[b][off: off + self.n_out[name]] = v

    def last(self, name: str) -> np.ndarray:
        """Output ``name`` of the last step (a view)."""
        off = self.out_off[name]
        return self.outs[1 - self.cur][off: off + self.n_out[name]]
