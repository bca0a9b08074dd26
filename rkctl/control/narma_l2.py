"""RK-NARMA-L2 controller (paper eq. 5-10) with the correction term (eq. 37-42).

NARMA-L2 writes the one-step-ahead output as affine in u[n] (eq. 4, 7):
ŷ[n+1] ≈ F[n] + G[n] u[n], with F the prediction at u[n] = 0 (eq. 5) and
G = ∂ŷ[n+1]/∂u[n] there (eq. 6, 34-36), both from one ``predict_1`` kernel
call at (x̂[n], 0, θ̂). The candidate (eq. 10) is

    u* = G⁻¹ (r[n+1] − F),   clipped to the input bounds,

and the Gauss-Newton correction of :mod:`rkctl.algebra.correction` starts there:
u[n] = clip(u* + δu). Option ``expand_about="previous"`` linearises about
u[n−1] instead of 0: u* = u[n−1] + G⁻¹(r[n+1] − ŷ(u[n−1])).

G is inverted through its normal equations with a guarded Cholesky: exact
for a well-conditioned G, regularised (and flagged) when G is near singular.
"""

from __future__ import annotations

from typing import Any, Sequence

from rkctl.algebra.steps import STEPS
from rkctl.control.base import PredictiveController
from rkctl.model.kernels import Kernels
from rkctl.settings import Settings
from rkctl.settings.consumers import uses_settings

__all__ = ["NarmaL2Controller"]


@uses_settings("controller")
class NarmaL2Controller(PredictiveController):
    """RK-NARMA-L2 with Gauss-Newton correction (eq. 5-10, 37-42): the step ``narma_l2`` of :mod:`rkctl.algebra.steps`.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels; needs as many controlled outputs as inputs (square G).
    **options
        ``u_init`` [input units], ``settings``, ``compiled`` and setting keywords: see
        :class:`~rkctl.control.base.PredictiveController`.
    """

    name = "narma-l2"
    step = STEPS["narma_l2"]

    def __init__(self, kernels: Kernels, **options: Any):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        if kernels.ny != kernels.nu:
            raise ValueError(
                f"kernels: NARMA-L2 needs a square G (as many controlled outputs as inputs); "
                f"model '{kernels.model}' has ny={kernels.ny}, nu={kernels.nu}. Use GPCController."
            )
        super().__init__(kernels, **options)


def build(kernels: Kernels, settings: Settings, x0: Sequence[float], u_init: Sequence[float], *, compiled: bool | None = None) -> NarmaL2Controller:
    """Registry factory (:mod:`rkctl.control.registry`): RK-NARMA-L2 from the resolved settings.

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
    return NarmaL2Controller(kernels, u_init=u_init, settings=settings, compiled=compiled)
