"""What the generated steps share: what is fixed in them, their sizes, their SX back end, their ports.

:class:`FusedSettings` (the horizon, iterations and Taylor point a generated
controller step is built for) and the helpers that run a step definition of
:mod:`rkctl.algebra.steps` on CasADi SX (:mod:`rkctl.codegen.object_trace`,
:mod:`rkctl.codegen.fused_trace`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from rkctl.algebra.steps import Dims, Port as StepPort, StepContext
from rkctl.model.checks import check_horizon
from rkctl.plant import Plant
from rkctl.settings import SETTINGS
from rkctl.settings.checks import check_expand_about, check_iterations
from rkctl.settings.signals import ModelSignals

from .kernel_specs import Kernel, Port
from .sxops import SX_EXACT, SXScalar, SymbolicSetting, sx_kernel

__all__ = ["FusedSettings", "fused_settings", "step_dims", "sx_context", "kernel_port"]


@dataclass(frozen=True)
class FusedSettings:
    """What is fixed in a generated fused step (everything else is in ``p``).

    Attributes
    ----------
    horizon : int
        Prediction horizon K [samples].
    iterations : int
        Gauss-Newton iterations per sample.
    expand_about : {"zero", "previous"}
        NARMA-L2 Taylor point.
    kmax : int
        Largest horizon of the model's prediction kernels [samples] (not in the manifest entry).
    """

    horizon: int
    iterations: int
    expand_about: str
    kmax: int = 1

    def as_dict(self) -> dict[str, Any]:
        return {"horizon": self.horizon, "iterations": self.iterations, "expand_about": self.expand_about}


def fused_settings(plant: Plant, kmax: int) -> FusedSettings:
    """K, iterations and Taylor point from the plant's declared settings (runtime defaults otherwise), checked as the runtime checks them."""
    t = {k: SETTINGS[k].default for k in ("horizon", "iterations", "expand_about")} | dict(plant.settings)
    checks = {"horizon": lambda v: check_horizon(v, kmax, plant.name), "iterations": check_iterations, "expand_about": check_expand_about}
    vals = {}
    for name, check in checks.items():
        try:
            vals[name] = check(t[name])
        except ValueError as exc:
            hint = f" (kmax = {kmax}: declare kmax in the plant file or pass --kmax to codegen)" if name == "horizon" else ""
            raise ValueError(f"settings.{name}: the fused step needs it valid: {exc}{hint}") from None
    return FusedSettings(vals["horizon"], vals["iterations"], vals["expand_about"], kmax)


def step_dims(plant: Plant, theta: Sequence[str], kernels: Sequence[Kernel], settings: FusedSettings) -> Dims:
    """The sizes and fixed settings the steps of this plant are generated for (H left out where it is constant)."""
    ks = {k.key: k for k in kernels}
    pred = ks["ekf_predict"]
    h_const = pred.outputs[-1].name in pred.constant_outputs()  # H at the predicted state, the kernel's last output
    return Dims(plant.nx, plant.nu, plant.ny, plant.nm, len(theta), settings.horizon, settings.iterations,
                settings.expand_about, h_const)


def sx_context(plant: Plant, kernels: Sequence[Kernel], dims: Dims) -> StepContext:
    """The back end a step's body runs on here: exact SX scalars and the model's kernels inlined."""
    ks = {k.key: k for k in kernels}
    pred = ks["ekf_predict"]
    h_fixed = [float(v) for v in pred.constant_outputs().get(pred.outputs[-1].name, [])] if dims.h_const else None
    return StepContext(SX_EXACT, dims, lambda key: sx_kernel(ks[key]), [c.lo for c in plant.measurements], [c.hi for c in plant.measurements],
                       h_fixed, lambda v: SymbolicSetting(v.sx) if isinstance(v, SXScalar) else v)


def kernel_port(p: StepPort, dims: Dims, signals: ModelSignals) -> Port:
    """A step's port as the manifest and header describe it (sizes and units in the model's)."""
    return Port(p.name, dims.value(p.rows), dims.value(p.cols), signals.format_unit(p.unit), p.doc)


