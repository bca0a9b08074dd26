"""RK-NARMA-L2's candidate input on scalars (eq. 5-10).

Written once on :class:`~rkctl.algebra.ops.Ops` scalars: :class:`rkctl.control.NarmaL2Controller`
traces it into straight-line Python, ``codegen/fused_trace.py`` into the fused C step.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

from rkctl.algebra.correction import clip
from rkctl.algebra.linalg import at_b, normal_equations, spd_solve
from rkctl.algebra.ops import Ops

__all__ = ["narma_candidate", "G_REL_FLOOR"]

Scalar = Any
#: Pivot floor relative to the mean diagonal of GᵀG: cond(G) up to ~1e6 is solved exactly.
G_REL_FLOOR = 1e-12


def narma_candidate(
    ops: Ops,
    predict_1: Callable[..., Sequence[Scalar]],
    x_hat: Sequence[Scalar],
    theta: Sequence[Scalar],
    u0: Sequence[Scalar],
    r_next: Sequence[Scalar],
    lo: Sequence[float],
    hi: Sequence[float],
    ny: int,
    nu: int,
) -> tuple[list[Scalar], Scalar]:
    """u* of eq. (10) expanded about ``u0``; returns (clipped u*, G well-conditioned).

    Parameters
    ----------
    ops : Ops
        Scalar back end (:data:`rkctl.algebra.ops.FLOAT`, the tracer, or CasADi SX).
    predict_1 : callable
        The ``predict_1`` kernel: (x, u, θ) -> ŷ[n+1] and ∂ŷ/∂u.
    x_hat : sequence (nx,)
        State estimate [state units].
    theta : sequence (nθ,)
        Parameter estimate [parameter units].
    u0 : sequence (nu,)
        Taylor point: 0 (eq. 5) or u[n−1] [input units].
    r_next : sequence (ny,)
        r[n+1] [output units].
    lo, hi : sequence (nu,)
        Input bounds [input units].
    ny, nu : int
        Sizes (ny == nu).
    """
    pred = predict_1(*x_hat, *u0, *theta)
    f, G = pred[:ny], pred[ny:]
    b = [r_next[i] - f[i] for i in range(ny)]
    step, ok = spd_solve(ops, normal_equations(G, ny, nu), at_b(G, b, ny, nu), nu, G_REL_FLOOR)
    return clip(ops, [u0[j] + step[j] for j in range(nu)], lo, hi), ok
