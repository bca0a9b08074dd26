"""RK-GPC baseline (Iplikci 2013, as the paper compares with it; SPEC.md item 6).

The same Gauss-Newton correction as NARMA-L2 (eq. 37-42, same K, λ and
iterations), started from the previous command instead of a NARMA-L2
candidate: u[n] = clip(u[n−1] + δu). Works for ny >= nu (least squares).
"""

from __future__ import annotations

from typing import Any, Sequence

from rkctl.control.base import PredictiveController
from rkctl.model.kernels import Kernels
from rkctl.settings import Tuning
from rkctl.algebra.trace import Tracer

__all__ = ["GPCController"]


class GPCController(PredictiveController):
    """RK-GPC: Gauss-Newton on eq. (37) from u[n−1].

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels; needs at least as many controlled outputs as inputs.
    **settings
        ``u_init``, ``lam``, ``horizon``, ``iterations``, ``y_scale``, ``du_max``, ``backend``: see
        :class:`~rkctl.control.base.PredictiveController`.
    """

    name = "gpc"
    compiled_key = "gpc"

    def __init__(self, kernels: Kernels, **settings: Any):
        if not isinstance(kernels, Kernels):
            raise ValueError(f"kernels: expected the loaded kernels of a model (rkctl.load), got {type(kernels).__name__}")
        if kernels.ny < kernels.nu:
            raise ValueError(
                f"kernels: GPC needs at least as many controlled outputs as inputs; "
                f"model '{kernels.model}' has ny={kernels.ny}, nu={kernels.nu}"
            )
        super().__init__(kernels, **settings)

    def _start(self, tr: Tracer, x_hat: list, theta: list, u_prev: list, r_preview: list) -> tuple[list, Any]:
        return list(u_prev), False


def build(kernels: Kernels, tuning: Tuning, x0: Sequence[float], u_init: Sequence[float], *, backend: str = "auto") -> GPCController:
    """Registry factory (:mod:`rkctl.control.registry`): RK-GPC from the resolved settings."""
    return GPCController.from_tuning(kernels, tuning, u_init, backend=backend)
