"""RK-GPC baseline (Iplikci 2013, as the paper compares with it; docs/assumptions.md).

The same Gauss-Newton correction as NARMA-L2 (eq. 37-42, same K, λ and
iterations), started from the previous command instead of a NARMA-L2
candidate: u[n] = clip(u[n−1] + δu). Works for ny >= nu (least squares).
"""

from __future__ import annotations

from typing import Any, Sequence

from rkctl.algebra.steps import STEPS
from rkctl.control.base import PredictiveController
from rkctl.model.kernels import Kernels
from rkctl.settings import Settings
from rkctl.settings.consumers import uses_settings

__all__ = ["GPCController"]


@uses_settings("controller")
class GPCController(PredictiveController):
    """RK-GPC: Gauss-Newton on eq. (37) from u[n−1]: the step ``gpc`` of :mod:`rkctl.algebra.steps`.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels; needs at least as many controlled outputs as inputs.
    **options
        ``u_init`` [input units], ``settings``, ``compiled`` and setting keywords: see
        :class:`~rkctl.control.base.PredictiveController`.
    """

    name = "gpc"
    step = STEPS["gpc"]

    def __init__(self, kernels: Kernels, **options: Any):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        if kernels.ny < kernels.nu:
            raise ValueError(
                f"kernels: GPC needs at least as many controlled outputs as inputs; "
                f"model '{kernels.model}' has ny={kernels.ny}, nu={kernels.nu}"
            )
        super().__init__(kernels, **options)


def build(kernels: Kernels, settings: Settings, x0: Sequence[float], u_init: Sequence[float], *, compiled: bool | None = None) -> GPCController:
    """Registry factory (:mod:`rkctl.control.registry`): RK-GPC from the resolved settings.

    Parameters
    ----------
    kernels : Kernels
        The model.
    settings : Settings
        Resolved settings.
    x0 : sequence (nx,)
        The scenario's initial state [state units] (not used).
    u_init : sequence (nu,)
        u[−1] [input units].
    compiled : bool or None
        As in :class:`~rkctl.control.base.PredictiveController`.
    """
    return GPCController(kernels, u_init=u_init, settings=settings, compiled=compiled)
