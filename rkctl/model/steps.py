"""An object's step (:mod:`rkctl.algebra.steps`) bound to a model: its compiled C, or its body traced to Python.

:class:`BoundStep` is what :class:`~rkctl.estimation.RKEKF`,
:class:`~rkctl.estimation.SensorMonitor`, :class:`~rkctl.estimation.RKEstimator`
and the RK controllers call every sample. It looks the generated function
``<model>_obj_<key>`` up in the model's ``objects`` source group and checks
its ports against the step's, by name and size; it writes the step's
settings inputs once; and where there is no such function (a model
generated without it, another horizon, no compiler, ``compiled=False``) it
traces the same body into straight-line Python on floats (same bits).
"""

from __future__ import annotations

from typing import Callable, Mapping, Sequence

from rkctl.algebra.steps import STEPS, Dims, Step, StepContext
from rkctl.algebra.trace import Tracer, compile_traced
from rkctl.model.kernels import KernelCall, Kernels

__all__ = ["BoundStep", "model_dims", "h_fixed"]


def h_fixed(kernels: Kernels) -> list[float] | None:
    """H (column-major) where the measurement Jacobian at the predicted state is constant, else None."""
    nx, nm, nth = kernels.nx, kernels.nm, kernels.ntheta
    o3 = nx + nx * nx + nx * nth + nm
    const = kernels.constants("ekf_predict")
    idx = range(o3, o3 + nm * nx)
    return [const[i] for i in idx] if all(i in const for i in idx) else None


def model_dims(kernels: Kernels, *, K: int = 1, iterations: int = 1, expand_about: str = "zero") -> Dims:
    """The sizes of ``kernels``' model, with a controller's fixed settings (horizon [samples], iterations, Taylor point)."""
    return Dims(kernels.nx, kernels.nu, kernels.ny, kernels.nm, kernels.ntheta, K, iterations, expand_about, h_fixed(kernels) is not None)


class BoundStep:
    """One object's step, bound once: call :attr:`fn` with the per-call inputs, flat, in port order.

    Parameters
    ----------
    kernels : Kernels
        The model.
    step : Step or str
        The step (or its key in :data:`rkctl.algebra.steps.STEPS`).
    dims : Dims
        Sizes and fixed settings (:func:`model_dims`).
    settings : mapping
        Values of the step's settings inputs by port name (blocks of ``p``, floats).
    compiled : bool or None
        None: the generated C where there is a matching one, else the traced
        Python; True: the C or ``ValueError``; False: the traced Python.

    Attributes
    ----------
    fn : callable
        ``fn(*values) -> list`` of every output, concatenated.
    slices : dict
        Output name -> its slice of the result.
    compiled : bool
        :attr:`fn` is the generated C.
    """

    def __init__(self, kernels: Kernels, step: Step | str, dims: Dims, settings: Mapping[str, Sequence[float]], *,
                 compiled: bool | None = None):
        self.step = STEPS[step] if isinstance(step, str) else step
        self.dims = dims
        self.slices = self.step.slices(dims)
        missing = [p.name for p in self.step.ins(dims, settings=True) if p.name not in settings]
        if missing:
            raise ValueError(f"{self.step.owner}: settings inputs {missing} not given")
        values = {p.name: [float(v) for v in settings[p.name]] for p in self.step.ins(dims, settings=True)}
        fn = None if compiled is False else self._compiled(kernels, values)
        if fn is None and compiled:
            raise ValueError(f"compiled: model '{kernels.model}' has no compiled step {self.step.key!r} for these sizes and fixed settings "
                             "(regenerate it with 'make codegen', or a C compiler is missing); use compiled=None or False")
        self.compiled = fn is not None
        self.fn: Callable[..., list[float]] = fn if fn is not None else self._traced(kernels, values)

    def _compiled(self, kernels: Kernels, settings: Mapping[str, list[float]]) -> Callable[..., list[float]] | None:
        """The generated function, if its ports are the step's (by name, in order, by size) and it was made for these dims."""
        info = kernels.manifest.objects
        if info is None or self.step.key not in info.functions:
            return None
        d = self.dims
        if self.step.key in ("narma_l2", "gpc") and ((info.horizon, info.iterations) != (d.K, d.iterations)
                                                     or (self.step.key == "narma_l2" and info.expand_about != d.expand_about)):
            return None
        call = kernels.object_step(self.step.key)
        if call is None or not self._ports_match(call):
            return None
        return call.with_settings([v for p in self.step.ins(self.dims, settings=True) for v in settings[p.name]])

    def _ports_match(self, call: KernelCall) -> bool:
        f, d = call.function, self.dims
        ins = [(p.name, p.size(d)) for p in self.step.ins(d)]
        outs = [(p.name, p.size(d)) for p in self.step.outs(d)]
        return (ins == [(f.name_in(i), call.in_sizes[i]) for i in range(f.n_in())]
                and outs == [(f.name_out(i), call.out_sizes[i]) for i in range(f.n_out())])

    def _traced(self, kernels: Kernels, settings: Mapping[str, list[float]]) -> Callable[..., list[float]]:
        """The step's body traced into straight-line Python, its settings folded in as constants."""
        d, step = self.dims, self.step
        per_call = step.ins(d, settings=False)
        lo, hi = [c.lo for c in kernels.measurements], [c.hi for c in kernels.measurements]
        H = h_fixed(kernels)

        def build(tr: Tracer, *lists: list) -> list:
            ctx = StepContext(tr.ops, d, lambda key: kernels.traced(tr, key), lo, hi, H)
            return step.run(ctx, {**{p.name: v for p, v in zip(per_call, lists)}, **settings})

        return compile_traced(build, [p.size(d) for p in per_call], name=f"{kernels.model}_{step.key}")
