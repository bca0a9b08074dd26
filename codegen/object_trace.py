"""The object-mode steps as generated C: one function per object, from its step definition.

The object mode (:class:`rkctl.loop.ClosedLoop` with ``mode="object"``) keeps
its separate objects: :class:`~rkctl.estimation.RKEKF` (predict, update),
:class:`~rkctl.estimation.SensorMonitor`, :class:`~rkctl.estimation.RKEstimator`
and the controllers. Each object's step is defined once, in
:data:`rkctl.algebra.steps.STEPS` (ports by name, the composition of the
algebra); here its body runs on :class:`~rkctl.codegen.sxops.SXScalar` and
CasADi writes one C function per step into ``<model>_objects.c``, named
``<model>_obj_<key>`` with the step's port names. The runtime objects bind
those functions by name, or trace the same body into Python where there is
no compiled twin (``tests/test_objects.py``: the same bits).

Settings are inputs, as in the fused step, so any tuning runs compiled;
fixed per generated controller function: the horizon K, the Gauss-Newton
iterations and NARMA-L2's Taylor point (the plant's declared settings;
other values run the traced Python).
"""

from __future__ import annotations

from typing import Any, Sequence

import casadi as ca

from rkctl.algebra.steps import STEPS, Step, StepContext, controller_supported
from rkctl.settings.signals import ModelSignals

from .kernel_specs import Kernel, ModelSymbols, Port
from .steps_sx import FusedSettings, kernel_port, step_dims, sx_context
from .sxops import SXScalar, column, exact_sx

__all__ = ["object_kernels", "manifest_section"]


def _symbols(ports: Sequence[Port]) -> tuple[list[ca.SX], dict[str, list[SXScalar]]]:
    syms, vals = [], {}
    for p in ports:
        sym = ca.SX.sym(p.name, p.size)
        syms.append(sym)
        vals[p.name] = [SXScalar(sym[i]) for i in range(p.size)]
    return syms, vals


def _function(name: str, step: Step, ctx: StepContext, signals: ModelSignals) -> Kernel:
    d = ctx.dims
    ins = [kernel_port(p, d, signals) for p in step.ins(d)]
    outs = [kernel_port(p, d, signals) for p in step.outs(d)]
    with exact_sx():
        syms, vals = _symbols(ins)
        res = step.body(ctx, vals)
        fn = ca.Function(name, syms, [column(res[p.name]) for p in outs], [p.name for p in ins], [p.name for p in outs], {"cse": True})
    fixed = f" (K = {d.K}, {d.iterations} iteration(s))" if step.key in ("narma_l2", "gpc") else ""
    return Kernel(step.key, fn, tuple(ins), tuple(outs), f"{step.owner}: {step.doc}{fixed}")


def object_kernels(ms: ModelSymbols, kernels: Sequence[Kernel], settings: FusedSettings, signals: ModelSignals) -> list[Kernel]:
    """The object steps of this plant, in :data:`~rkctl.algebra.steps.STEPS` order (a controller only where it applies)."""
    dims = step_dims(ms.plant, ms.theta_names, kernels, settings)
    ctx = sx_context(ms.plant, kernels, dims)
    name = ms.plant.name
    return [_function(f"{name}_obj_{key}", step, ctx, signals) for key, step in STEPS.items()
            if key not in ("narma_l2", "gpc") or controller_supported(key, dims)]


def manifest_section(settings: FusedSettings, objects: Sequence[Kernel]) -> dict[str, Any]:
    """The manifest's ``objects`` entry: what the controller functions were generated for, and the functions."""
    return {**settings.as_dict(), "functions": {k.key: k.as_dict() for k in objects}}
