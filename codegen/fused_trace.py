"""The whole controller sample step as one generated C function per controller.

The sample is composed once, in :func:`rkctl.algebra.steps.fused_body`, of
the object steps' bodies (:data:`rkctl.algebra.steps.STEPS`): EKF predict,
sensor FDI, update, estimator, then NARMA-L2's candidate or u[n−1], the
Gauss-Newton correction, clipping and the fallback, in the order of
:class:`rkctl.loop.ClosedLoop`. Here that body runs on CasADi SX scalars, with
the controller-model kernels of :mod:`rkctl.codegen.kernel_specs` called
symbolically (their expressions are inlined), and CasADi writes one C
function per controller that does a whole sample.

On the first sample (``first`` = 1) the EKF and estimator steps are replaced
by the loop's initial estimate (``rkctl.loop.initial_estimate``): x̂[0] = y[0]
where the states are measured directly and y[0] lies within the state's
declared bounds, else the given x̂; θ̂ and P pass through.

Settings are inputs (the vector ``p``, its blocks :data:`rkctl.settings.P_BLOCKS`),
so retuning needs no regeneration. Fixed per generated function: the horizon
K, the number of Gauss-Newton iterations and NARMA-L2's Taylor point, taken
from the plant's declared settings (default K = 1, one iteration, about 0).

The scalars are :class:`rkctl.codegen.sxops.SXScalar`: they fold exactly what the
runtime's tracer folds and build everything else with CasADi's algebraic
simplification off, so the generated C performs the runtime's operations in
the runtime's order and gives the same bits (``tests/test_fused.py``);
``min``/``max`` keep Python's NaN semantics, so a non-finite command reaches
the same fallback as in Python.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import casadi as ca

from rkctl.algebra.linalg import is_identity
from rkctl.algebra.steps import FUSED_INPUTS, FUSED_OUTPUTS, fused_body, status_names
from rkctl.control.registry import FUSED
from rkctl.plant import Plant
from rkctl.settings.signals import ModelSignals
from rkctl.settings.targets import p_layout

from .kernel_specs import Kernel, ModelSymbols, Port
from .steps_sx import FusedSettings, kernel_port, step_dims, sx_context
from .sxops import SXScalar, column, exact_sx

__all__ = ["status_layout", "fused_step", "fused_kernels"]


def _identity_measurement(plant: Plant, kernels: Mapping[str, Kernel]) -> bool:
    """True when m = x (H = I, constant): then x̂[0] = y[0] (rkctl.loop.initial_estimate)."""
    if plant.nm != plant.nx:
        return False
    H = kernels["measure"].constant_outputs().get("H")
    return H is not None and is_identity(H, plant.nx)


def fused_step(plant: Plant, theta: Sequence[str], kernels: Sequence[Kernel], controller: str, settings: FusedSettings,
               signals: ModelSignals) -> Kernel:
    """The fused sample step of ``controller`` ("narma_l2" or "gpc") as a :class:`Kernel`."""
    if controller not in FUSED.values():
        raise ValueError(f"controller: expected one of {', '.join(FUSED.values())}, got {controller!r}")
    ks = {k.key: k for k in kernels}
    d = step_dims(plant, theta, kernels, settings)
    layout = p_layout(signals)
    n_p = sum(b["size"] for b in layout)
    ctx = sx_context(plant, kernels, d)
    ins = [kernel_port(p, d, signals) if p.name != "p" else Port("p", n_p, 1, p.unit, p.doc) for p in FUSED_INPUTS]  # p: the settings layout
    outs = [kernel_port(p, d, signals) for p in FUSED_OUTPUTS]
    ops = ctx.ops
    identity = _identity_measurement(plant, ks)

    def x_init(m: list, x_prev: list) -> list:
        if not identity:  # y[0] where it lies within the state's declared bounds (NaN does not)
            return list(x_prev)
        return [ops.if_else((m[i] >= s.lo) * (m[i] <= s.hi), m[i], x_prev[i]) for i, s in enumerate(plant.states)]

    with exact_sx():
        syms, vals = [], {}
        for p in ins:
            sym = ca.SX.sym(p.name, p.size)
            syms.append(sym)
            vals[p.name] = [SXScalar(sym[i]) for i in range(p.size)]
        pv = vals.pop("p")
        pb = {b["name"]: pv[b["offset"]: b["offset"] + b["size"]] for b in layout}
        res = fused_body(ctx, controller, vals, pb, x_init)
        name = f"{plant.name}_ctrl_{controller}"
        fn = ca.Function(name, syms, [column(res[p.name]) for p in outs], [p.name for p in ins], [p.name for p in outs], {"cse": True})
    title = "RK-NARMA-L2" if controller == "narma_l2" else "RK-GPC"
    start = "the NARMA-L2 candidate u* (eq. 5-10)" if controller == "narma_l2" else "u[n-1]"
    doc = (
        f"{title}, one whole sample step: EKF predict + update (eq. 20-28), estimator (eq. 29-33), "
        f"Gauss-Newton correction from {start} (eq. 37-42; K = {d.K}, {d.iterations} iteration(s)), clipping, "
        "non-finite fallback to u[n-1]."
    )
    return Kernel(controller, fn, tuple(ins), tuple(outs), doc)


def status_layout(plant: Plant, theta: Sequence[str]) -> list[str]:
    """Names of the entries of the ``status`` output, in order (each 0 or 1)."""
    return status_names([s.name for s in plant.measurements], theta)


def fused_kernels(ms: ModelSymbols, kernels: Sequence[Kernel], settings: FusedSettings, signals: ModelSignals) -> list[Kernel]:
    """The fused steps this plant supports: NARMA-L2 (needs ny == nu) and GPC (ny >= nu)."""
    plant, theta = ms.plant, ms.theta_names
    out = []
    if plant.ny == plant.nu:
        out.append(fused_step(plant, theta, kernels, FUSED["narma-l2"], settings, signals))
    if plant.ny >= plant.nu:
        out.append(fused_step(plant, theta, kernels, FUSED["gpc"], settings, signals))
    return out
