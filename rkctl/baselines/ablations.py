"""Ablations of RK-NARMA-L2 for the study: what if the paper made other choices?

The paper does not say whether u* is clipped before the correction, and its
text (eq. 10 then "optimal control vector u* = u + δu") can be read as if the
correction were optional. These variants make those readings measurable; they
run in the same loop as the real controllers (``rkctl.baselines.registry``):

- :class:`UncorrectedNarmaL2`: u[n] = clip(u*), no Gauss-Newton correction
  (eq. 10 alone).
- :class:`UnclippedNarmaL2`: the correction starts from the *unclipped* u*;
  only the final command is clipped.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Sequence

from rkctl.algebra.correction import corrected_input, safe_command
from rkctl.algebra.linalg import at_b, normal_equations, spd_solve
from rkctl.algebra.narma import G_REL_FLOOR
from rkctl.algebra.steps import STEPS, StepContext, narma_start
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.model.kernels import Kernels
from rkctl.settings import Settings

__all__ = ["UncorrectedNarmaL2", "UnclippedNarmaL2"]

Values = dict[str, list]


def _uncorrected(ctx: StepContext, v: Values) -> Values:
    """u[n] = clip(u*): eq. (10) alone."""
    ustar, ill = narma_start(ctx, v)
    u, ok = safe_command(ctx.ops, ustar, v["u_prev"], v["u_lo"], v["u_hi"])
    return {"u": u, "ustar": ustar, "du": [0.0] * ctx.dims.nu, "status": [ill, ok]}


def _raw_candidate(ctx: StepContext, v: Values) -> tuple[list, Any]:
    """u* of eq. (10) about 0 or u[n−1], *not* clipped; returns (u*, G well-conditioned)."""
    d = ctx.dims
    u0 = [0.0] * d.nu if d.expand_about == "zero" else list(v["u_prev"])
    pred = ctx.kernel("predict_1")(*v["x_hat"], *u0, *v["theta"])
    f, G = pred[: d.ny], pred[d.ny:]
    b = [v["r"][i] - f[i] for i in range(d.ny)]
    step, ok = spd_solve(ctx.ops, normal_equations(G, d.ny, d.nu), at_b(G, b, d.ny, d.nu), d.nu, G_REL_FLOOR)
    return [u0[j] + step[j] for j in range(d.nu)], ok


def _unclipped(ctx: StepContext, v: Values) -> Values:
    """The correction from the unclipped u*; the command is still clipped."""
    d = ctx.dims
    ustar, ok_g = _raw_candidate(ctx, v)
    u, du = corrected_input(ctx.ops, ctx.kernel(f"predict_{d.K}"), v["x_hat"], v["theta"], ustar, v["u_prev"], v["r"], v["lam"], d.K,
                            d.iterations, v["u_lo"], v["u_hi"], d.ny, d.nu, v["w_y"], v["du_max"])
    u, ok = safe_command(ctx.ops, u, v["u_prev"], v["u_lo"], v["u_hi"])
    return {"u": u, "ustar": ustar, "du": du, "status": [1 - ok_g, ok]}


class UncorrectedNarmaL2(NarmaL2Controller):
    """RK-NARMA-L2 without the correction term: u[n] = clip(u*) (eq. 10 only)."""

    name = "narma-l2-uncorrected"
    step = replace(STEPS["narma_l2"], key="narma_l2_uncorrected", doc="u[n] = clip(u*), no correction (eq. 10 only).", body=_uncorrected)


class UnclippedNarmaL2(NarmaL2Controller):
    """RK-NARMA-L2 whose correction starts from the unclipped u*; the command is still clipped."""

    name = "narma-l2-unclipped"
    step = replace(STEPS["narma_l2"], key="narma_l2_unclipped", doc="the correction from the unclipped u*; the command clipped.",
                   body=_unclipped)


def build_uncorrected(kernels: Kernels, settings: Settings, x0: Sequence[float], u_init: Sequence[float]) -> UncorrectedNarmaL2:
    """Registry factory (:mod:`rkctl.control.registry`): RK-NARMA-L2 without the correction.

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
    """
    return UncorrectedNarmaL2(kernels, u_init=u_init, settings=settings)


def build_unclipped(kernels: Kernels, settings: Settings, x0: Sequence[float], u_init: Sequence[float]) -> UnclippedNarmaL2:
    """Registry factory (:mod:`rkctl.control.registry`): RK-NARMA-L2 correcting from the unclipped u*.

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
    """
    return UnclippedNarmaL2(kernels, u_init=u_init, settings=settings)
