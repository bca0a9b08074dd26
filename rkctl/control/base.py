"""What RK-NARMA-L2 and RK-GPC share: settings, the corrected input, safety, diagnostics.

Both controllers end with the same Gauss-Newton correction (eq. 37-42,
:mod:`rkctl.algebra.correction`); they differ only in where it starts: NARMA-L2 at
its candidate u* (eq. 10), GPC at u[n−1] (docs/assumptions.md). The algebra is
written on scalars (:mod:`rkctl.algebra.ops`) so it also traces into the fused C step.

Each controller's step (start, correction, safety) is a step of
:mod:`rkctl.algebra.steps` (``narma_l2``, ``gpc``; the study's ablations define
their own), bound to its generated C function ``<model>_obj_<key>`` where the
model has one for this horizon, iteration count and Taylor point, else traced
into straight-line Python (:class:`rkctl.model.steps.BoundStep`; the same bits).

Safety: every command is clipped to the input bounds, and a non-finite value
(which the algebra should never produce) is replaced by the previous command;
both are reported in :class:`ControlStep`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from rkctl.algebra.decode import saturated, task_share
from rkctl.algebra.steps import Step
from rkctl.model.checks import as_vector
from rkctl.model.kernels import Kernels
from rkctl.model.steps import BoundStep, model_dims
from rkctl.settings import Settings
from rkctl.settings.consumers import settings_of, uses_settings
from rkctl.settings.targets import p_blocks

__all__ = ["ControlStep", "PredictiveController", "as_initial_command"]


def as_initial_command(u_init: object, kernels: Kernels, name: str = "u_init") -> list[float]:
    """u[−1] (or any command called ``name``): nu finite values within the input bounds [input units], else ``ValueError``."""
    u0 = as_vector(u_init, kernels.nu, name, kernels.inputs)
    for j, s in enumerate(kernels.inputs):
        if not s.lo <= u0[j] <= s.hi:
            raise ValueError(f"{name}: {s.name} = {u0[j]} [{s.unit}] outside its bounds [{s.lo}, {s.hi}]")
    return u0


@dataclass(frozen=True)
class ControlStep:
    """Diagnostics of one controller step.

    Attributes
    ----------
    u : tuple
        Applied command u[n] [input units], within bounds and finite.
    ustar : tuple
        Where the correction started: NARMA-L2's u* (eq. 10, clipped), or u[n−1] for GPC.
    du : tuple
        Total Gauss-Newton correction Σδu (eq. 41).
    saturated : tuple of bool
        Input at a bound after clipping.
    ill_conditioned : bool
        NARMA-L2's G was near singular and a regularised solve was used.
    fallback : bool
        A non-finite value was replaced by the previous command.
    share : tuple
        Control task share of u* per input, 100·|u*|/(|u*| + |δu|) [%] (Fig. 5).
    """

    u: tuple[float, ...]
    ustar: tuple[float, ...]
    du: tuple[float, ...]
    saturated: tuple[bool, ...]
    ill_conditioned: bool
    fallback: bool

    @property
    def share(self) -> tuple[float, ...]:
        """Control task share of u* per input [%] (:func:`rkctl.algebra.decode.task_share`)."""
        return tuple(float(v) for v in task_share(self.ustar, self.du))


@uses_settings("controller")
class PredictiveController:
    """What the two RK controllers share: settings, the step, the safe command, diagnostics.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the controller model.
    u_init : array_like (nu,)
        u[−1], the command before the first step [input units].
    settings : Settings, optional
        Resolved settings (default: the plant's declared ones); keyword settings below override them.
    compiled : bool or None
        The generated C step where it applies (None), only that (True, else ``ValueError``), or the traced Python (False; same bits).

    Attributes
    ----------
    K : int
        Prediction horizon [samples].
    u_prev : list of float
        The last command [input units].
    settings : Settings
        The settings it runs with.
    compiled : bool
        :meth:`make_step` runs the generated C step (False: the traced Python).
    """

    name = "controller"
    #: The controller's step (:data:`rkctl.algebra.steps.STEPS`); a subclass with other algebra defines its own.
    step: Step | None = None

    def __init__(self, kernels: Kernels, *, u_init: object, settings: Settings | None = None, compiled: bool | None = None, **overrides: Any):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        if self.step is None:
            raise TypeError(f"{type(self).__name__}: no step (a subclass of PredictiveController sets one)")
        self.kernels = kernels
        self.settings = s = settings_of(kernels.manifest, settings, overrides, self.SETTINGS)  # type: ignore[attr-defined]
        self.K = kernels.check_horizon(s.horizon, "horizon")
        self.lo, self.hi = list(kernels.u_lo), list(kernels.u_hi)
        self.u_prev: list[float] = as_initial_command(u_init, kernels)
        self._raw: list[float] | None = None
        dims = model_dims(kernels, K=self.K, iterations=s.iterations, expand_about=s.expand_about)
        self._step = BoundStep(kernels, self.step, dims, p_blocks(s), compiled=compiled)
        self.compiled = self._step.compiled
        sl = self._step.slices
        self._cuts = (sl["u"], sl["ustar"], sl["du"], sl["status"])

    def make_step(self, x_hat: Sequence[float], theta: Sequence[float], r_preview: Sequence[float]) -> list[float]:
        """u[n] from x̂[n], θ̂[n] and the reference preview r[n+1..n+K].

        Parameters
        ----------
        x_hat : sequence (nx,)
            State estimate [state units].
        theta : sequence (nθ,)
            Parameter estimate [parameter units].
        r_preview : sequence (K·ny,)
            r[n+1], ..., r[n+K], k-major [output units].

        Returns
        -------
        list of float
            u[n], finite and within the input bounds; also stored in
            :attr:`u_prev` and described by :attr:`last`.
        """
        if len(r_preview) != self.K * self.kernels.ny:
            raise ValueError(f"r_preview: expected K*ny = {self.K * self.kernels.ny} values (r[n+1..n+{self.K}]) [output units], "
                             f"got {len(r_preview)}")
        out = self._step.fn(*x_hat, *theta, *self.u_prev, *r_preview)
        self._raw = out
        self.u_prev = u = out[self._cuts[0]]
        return u

    def raw_outputs(self, *names: str) -> list[list[float]]:
        """The last step's outputs ``names`` (``u``, ``ustar``, ``du``, ``status``) as lists (before the first step: zeros, finite)."""
        out = self._raw
        if out is None:
            nu = self.kernels.nu
            return [[0.0, 1.0] if n == "status" else [0.0] * nu for n in names]
        return [out[self._step.slices[n]] for n in names]

    @property
    def status(self) -> list[float] | None:
        """The last step's raw status: ill-conditioned, all finite (0/1; None before the first step)."""
        return None if self._raw is None else self._raw[self._cuts[3]]

    @property
    def last(self) -> ControlStep | None:
        """Diagnostics of the last step (built on access, off the hot path)."""
        out = self._raw
        if out is None:
            return None
        cu, cs, cd, cst = self._cuts
        u, st = out[cu], out[cst]
        return ControlStep(tuple(u), tuple(out[cs]), tuple(out[cd]), tuple(bool(v) for v in saturated(u, self.lo, self.hi)),
                           bool(st[0]), not st[1])

