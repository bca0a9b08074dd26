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

from rkctl.control.base import PredictiveController
from rkctl.algebra.narma import narma_candidate
from rkctl.model.setting_checks import check_expand_about
from rkctl.settings import TUNING_DEFAULTS, Tuning
from rkctl.model.kernels import Kernels
from rkctl.algebra.trace import Tracer

__all__ = ["NarmaL2Controller"]

class NarmaL2Controller(PredictiveController):
    """RK-NARMA-L2 with Gauss-Newton correction (eq. 5-10, 37-42).

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels; needs as many controlled outputs as inputs (square G).
    expand_about : {"zero", "previous"}
        Taylor point of eq. (4): u[n] = 0 as in eq. (5) (default), or u[n−1].
    **settings
        ``u_init``, ``lam``, ``horizon``, ``iterations``, ``y_scale``, ``du_max``, ``backend``: see
        :class:`~rkctl.control.base.PredictiveController`.
    """

    name = "narma-l2"
    compiled_key = "narma_l2"

    def __init__(self, kernels: Kernels, *, expand_about: str = TUNING_DEFAULTS["expand_about"], **settings: Any):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        if kernels.ny != kernels.nu:
            raise ValueError(
                f"kernels: NARMA-L2 needs a square G (as many controlled outputs as inputs); "
                f"model '{kernels.model}' has ny={kernels.ny}, nu={kernels.nu}. Use GPCController."
            )
        self.expand_about = check_expand_about(expand_about)
        super().__init__(kernels, **settings)

    def _generated_for(self) -> dict[str, Any]:
        """K, iterations and the Taylor point, fixed in the generated step."""
        return {**super()._generated_for(), "expand_about": self.expand_about}

    @staticmethod
    def _extra(tuning: Tuning) -> dict[str, Any]:
        """NARMA-L2's Taylor point."""
        return {"expand_about": tuning.expand_about}

    def _start(self, tr: Tracer, x_hat: list, theta: list, u_prev: list, r_preview: list) -> tuple[list, Any]:
        k = self.kernels
        u0 = [0.0] * k.nu if self.expand_about == "zero" else u_prev
        ustar, ok = narma_candidate(tr.ops, k.traced(tr, "predict_1"), x_hat, theta, u0, r_preview[: k.ny], self.lo, self.hi, k.ny, k.nu)
        return ustar, 1 - ok


def build(kernels: Kernels, tuning: Tuning, x0: Sequence[float], u_init: Sequence[float], *, backend: str = "auto") -> NarmaL2Controller:
    """Registry factory (:mod:`rkctl.control.registry`): RK-NARMA-L2 from the resolved settings."""
    return NarmaL2Controller.from_tuning(kernels, tuning, u_init, backend=backend)
