"""What RK-NARMA-L2 and RK-GPC share: settings, the corrected input, safety, diagnostics.

Both controllers end with the same Gauss-Newton correction (eq. 37-42,
:mod:`rkctl.algebra.correction`); they differ only in where it starts: NARMA-L2 at
its candidate u* (eq. 10), GPC at u[n−1] (SPEC.md, item 6). The algebra is
written on scalars (:mod:`rkctl.algebra.ops`) so it also traces into the fused C step.

Each controller's step (start, correction, safety) runs the generated C
function ``<model>_obj_narma_l2`` / ``<model>_obj_gpc`` of the model's
``objects`` group (:mod:`rkctl.codegen.object_trace`, from the same algebra)
when its K, iterations and Taylor point are those the C was generated for;
otherwise (another horizon or iteration count, a subclass with its own
algebra such as the study's ablations, no compiler, or ``backend="traced"``)
the algebra traced into straight-line Python, which gives the same bits.

Safety: every command is clipped to the input bounds, and a non-finite value
(which the algebra should never produce) is replaced by the previous command;
both are reported in :class:`ControlStep`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from rkctl.algebra.correction import corrected_input, safe_command
from rkctl.model.setting_checks import as_penalty, check_iterations, check_output_scales, check_rate_limits, default_output_scales
from rkctl.settings import TUNING_DEFAULTS, Tuning
from rkctl.model.kernels import Kernels
from rkctl.algebra.trace import Tracer, compile_traced
from rkctl.model.checks import as_vector

__all__ = ["ControlStep", "PredictiveController", "as_initial_command"]

Scalar = Any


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
        out = []
        for s, d in zip(self.ustar, self.du):
            den = abs(s) + abs(d)
            out.append(100.0 * abs(s) / den if den > 0 else 100.0)
        return tuple(out)


class PredictiveController:
    """Common settings of the two RK controllers.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the controller model.
    u_init : array_like (nu,)
        u[−1], the command before the first step [input units].
    lam : float or array_like (nu,)
        Move penalties λ_r of eq. (37) [(output unit / input unit)²].
    horizon : int
        Prediction horizon K [samples], 1..kmax (default 1, as in the paper's comparison).
    iterations : int
        Gauss-Newton iterations per sample (default 1).
    y_scale : float or array_like (ny,), optional
        Output scales of objective (37), weights 1/s² [output units] (default:
        1 when the outputs share a unit, else their declared ranges).
    du_max : float or array_like (nu,), optional
        Rate limits |u[n] − u[n−1]| [input units per sample] (default: none).
    backend : {"auto", "compiled", "traced"}
        The generated C step where it applies (``auto``), only that (else
        ``ValueError``), or the traced Python (same bits).

    Attributes
    ----------
    compiled : bool
        :meth:`make_step` runs the generated C step (False: the traced Python).
    """

    name = "controller"
    #: Key of this class's step in ``manifest.objects.functions`` (None: none generated).
    compiled_key: str | None = None

    def __init__(self, kernels: Kernels, *, u_init: object, lam: object, horizon: int = TUNING_DEFAULTS["horizon"],
                 iterations: int = TUNING_DEFAULTS["iterations"], y_scale: object = None, du_max: object = None,
                 backend: str = "auto"):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        self.kernels = kernels
        self.K = kernels.check_horizon(horizon)
        self.iterations = check_iterations(iterations)
        self.lam = as_penalty(lam, kernels.nu, kernels.inputs)
        self.y_scale = check_output_scales(default_output_scales(kernels.outputs) if y_scale is None else y_scale, kernels.outputs)
        self.du_max = check_rate_limits(math.inf if du_max is None else du_max, kernels.inputs)
        self.lo, self.hi = list(kernels.u_lo), list(kernels.u_hi)
        self.u_prev: list[float] = as_initial_command(u_init, kernels)
        self._raw: list[float] | None = None
        fn = self._compiled_step(backend)
        self.compiled = fn is not None
        self._step_fn = fn if fn is not None else self._compile()

    def _generated_for(self) -> dict[str, Any]:
        """Settings fixed in the generated step that this controller must share (K, iterations; NARMA-L2 adds its Taylor point)."""
        return {"horizon": self.K, "iterations": self.iterations}

    def _compiled_step(self, backend: str) -> Callable[..., list[float]] | None:
        """The generated step of this class, if it computes what :meth:`_compile` would trace."""
        cls = type(self)
        mro = cls.__mro__
        i = next(i for i, c in enumerate(mro) if "compiled_key" in vars(c))  # the class the step was generated for
        owner = mro[i]
        # the same algebra: nothing below it redefines the start, nothing at or below it the trace
        same_algebra = owner.compiled_key and not any("_start" in vars(c) for c in mro[:i]) \
            and not any("_compile" in vars(c) for c in mro[:i + 1])
        info = self.kernels.manifest.objects
        fixed = info is not None and all(getattr(info, name) == value for name, value in self._generated_for().items())
        if backend != "traced" and not (same_algebra and fixed):
            if backend == "compiled":
                raise ValueError(f"backend: no compiled step for this {cls.__name__} (its algebra, or K/iterations/Taylor point, "
                                 "differ from the generated one); use backend='auto' or 'traced'")
            backend = "traced"
        k = self.kernels
        w_y, du_max = self.objective_terms()
        settings = [*self.lam, *self.lo, *self.hi, *(w_y or [1.0] * k.ny), *(du_max or [math.inf] * k.nu)]
        return k.bound_object_step(str(owner.compiled_key), settings, k.nx + k.ntheta + k.nu + self.K * k.ny, backend)

    @classmethod
    def from_tuning(cls, kernels: Kernels, tuning: Tuning, u_init: object, *, backend: str = "auto") -> "PredictiveController":
        """The controller with the settings of ``tuning`` (lam, horizon, iterations, and expand_about for NARMA-L2).

        Parameters
        ----------
        kernels : Kernels
            Loaded kernels of the controller model.
        tuning : Tuning
            Resolved settings.
        u_init : array_like (nu,)
            u[−1] [input units].
        backend : {"auto", "compiled", "traced"}
            As in :class:`PredictiveController`.
        """
        return cls(kernels, u_init=u_init, lam=tuning.lam, horizon=tuning.horizon, iterations=tuning.iterations,
                   y_scale=tuning.y_scale, du_max=tuning.du_max, backend=backend, **cls._extra(tuning))

    @staticmethod
    def _extra(tuning: Tuning) -> dict[str, Any]:
        """Settings only this controller has (none here)."""
        return {}

    def objective_terms(self) -> tuple[list[float] | None, list[float] | None]:
        """(output weights 1/s² [1/output unit²], rate limits [input units]) to trace, None where trivial.

        All-1 weights and no rate limit leave the paper's objective: it is then
        traced without them, which gives the same bits as with them.
        """
        w_y = None if all(s == 1.0 for s in self.y_scale) else [1.0 / (s * s) for s in self.y_scale]
        du_max = None if all(math.isinf(d) for d in self.du_max) else list(self.du_max)
        return w_y, du_max

    def _start(self, tr: Tracer, x_hat: list, theta: list, u_prev: list, r_preview: list) -> tuple[list, Any]:
        """Where the correction starts: (u_start, G ill-conditioned flag); traced."""
        raise NotImplementedError

    def _compile(self) -> Callable[..., list[float]]:
        """Trace start + correction + safety into one straight-line Python function."""
        k = self.kernels
        nx, nu, ny, nth, K = k.nx, k.nu, k.ny, k.ntheta, self.K
        lam, lo, hi, iters = self.lam, self.lo, self.hi, self.iterations
        w_y, du_max = self.objective_terms()

        def build(tr: Tracer, x: list, th: list, up: list, r: list) -> list:
            ustar, ill = self._start(tr, x, th, up, r)
            predict_K = k.traced(tr, f"predict_{K}")
            u, du = corrected_input(tr.ops, predict_K, x, th, ustar, up, r, lam, K, iters, lo, hi, ny, nu, w_y, du_max)
            u, ok = safe_command(tr.ops, u, up, lo, hi)
            return [*u, *ustar, *du, ill, ok]

        return compile_traced(build, [nx, nth, nu, K * ny], name=f"{k.model}_{self.name.replace('-', '_')}_step")

    def make_step(self, x_hat: Sequence[float], theta: Sequence[float], r_preview: Sequence[float]) -> list[float]:
        """u[n] from x̂[n], θ̂[n] and the reference preview r[n+1..n+K].

        Parameters
        ----------
        x_hat : sequence (nx,)
            State estimate [state units].
        theta : sequence (nθ,)
            Parameter estimate.
        r_preview : sequence (K·ny,)
            r[n+1], ..., r[n+K], k-major [output units].

        Returns
        -------
        list of float
            u[n], finite and within the input bounds; also stored in
            :attr:`u_prev` and described by :attr:`last`.
        """
        nu = self.kernels.nu
        if len(r_preview) != self.K * self.kernels.ny:
            raise ValueError(f"r_preview: expected K*ny = {self.K * self.kernels.ny} values (r[n+1..n+{self.K}]), got {len(r_preview)}")
        out = self._step_fn(*x_hat, *theta, *self.u_prev, *r_preview)
        self._raw = out
        self.u_prev = u = out[:nu]
        return u

    @property
    def last(self) -> ControlStep | None:
        """Diagnostics of the last step (built on access, off the hot path)."""
        out = self._raw
        if out is None:
            return None
        nu = self.kernels.nu
        u = out[:nu]
        return ControlStep(
            tuple(u), tuple(out[nu:2 * nu]), tuple(out[2 * nu:3 * nu]),
            tuple(v <= lo or v >= hi for v, lo, hi in zip(u, self.lo, self.hi)),
            bool(out[3 * nu]), not out[3 * nu + 1],
        )
