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

from typing import Any, Callable, Sequence

from rkctl.algebra.correction import corrected_input, safe_command
from rkctl.algebra.linalg import at_b, normal_equations, spd_solve
from rkctl.algebra.narma import G_REL_FLOOR
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.algebra.trace import Tracer, compile_traced
from rkctl.model.kernels import Kernels
from rkctl.settings import Tuning

__all__ = ["UncorrectedNarmaL2", "UnclippedNarmaL2"]


def _raw_candidate(tr: Tracer, k: Any, x: list, th: list, u0: list, r_next: list) -> tuple[list, Any]:
    """u* of eq. (10) about ``u0``, *not* clipped; returns (u*, G well-conditioned)."""
    pred = k.traced(tr, "predict_1")(*x, *u0, *th)
    f, G = pred[: k.ny], pred[k.ny:]
    b = [r_next[i] - f[i] for i in range(k.ny)]
    step, ok = spd_solve(tr.ops, normal_equations(G, k.ny, k.nu), at_b(G, b, k.ny, k.nu), k.nu, G_REL_FLOOR)
    return [u0[j] + step[j] for j in range(k.nu)], ok


class UncorrectedNarmaL2(NarmaL2Controller):
    """RK-NARMA-L2 without the correction term: u[n] = clip(u*) (eq. 10 only)."""

    name = "narma-l2-uncorrected"

    def _compile(self) -> Callable[..., list[float]]:
        k = self.kernels
        lo, hi = self.lo, self.hi

        def build(tr: Tracer, x: list, th: list, up: list, r: list) -> list:
            ustar, ill = self._start(tr, x, th, up, r)
            u, ok = safe_command(tr.ops, ustar, up, lo, hi)
            return [*u, *ustar, *([0.0] * k.nu), ill, ok]

        return compile_traced(build, [k.nx, k.ntheta, k.nu, self.K * k.ny], name=f"{k.model}_narma_uncorrected_step")


class UnclippedNarmaL2(NarmaL2Controller):
    """RK-NARMA-L2 whose correction starts from the unclipped u*; the command is still clipped."""

    name = "narma-l2-unclipped"

    def _compile(self) -> Callable[..., list[float]]:
        k = self.kernels
        lam, lo, hi, iters, K = self.lam, self.lo, self.hi, self.iterations, self.K
        w_y, du_max = self.objective_terms()

        def build(tr: Tracer, x: list, th: list, up: list, r: list) -> list:
            u0 = [0.0] * k.nu if self.expand_about == "zero" else up
            ustar, ok_g = _raw_candidate(tr, k, x, th, u0, r[: k.ny])
            predict_K = k.traced(tr, f"predict_{K}")
            u, du = corrected_input(tr.ops, predict_K, x, th, ustar, up, r, lam, K, iters, lo, hi, k.ny, k.nu, w_y, du_max)
            u, ok = safe_command(tr.ops, u, up, lo, hi)
            return [*u, *ustar, *du, 1 - ok_g, ok]

        return compile_traced(build, [k.nx, k.ntheta, k.nu, K * k.ny], name=f"{k.model}_narma_unclipped_step")


def build_uncorrected(kernels: Kernels, tuning: Tuning, x0: Sequence[float], u_init: Sequence[float]) -> UncorrectedNarmaL2:
    """Registry factory (:mod:`rkctl.control.registry`): RK-NARMA-L2 without the correction."""
    return UncorrectedNarmaL2.from_tuning(kernels, tuning, u_init)


def build_unclipped(kernels: Kernels, tuning: Tuning, x0: Sequence[float], u_init: Sequence[float]) -> UnclippedNarmaL2:
    """Registry factory (:mod:`rkctl.control.registry`): RK-NARMA-L2 correcting from the unclipped u*."""
    return UnclippedNarmaL2.from_tuning(kernels, tuning, u_init)
