"""Scalar back ends for the controller algebra: Python floats, or CasADi SX symbols.

The EKF, estimator and controller algebra (:mod:`rkctl.algebra.kalman`,
:mod:`rkctl.algebra.parameter`, :mod:`rkctl.algebra.narma`, :mod:`rkctl.algebra.correction`,
:mod:`rkctl.algebra.linalg`) is written once on lists of scalars and a back end
``ops``. With :data:`FLOAT` it runs in the Python runtime on plain floats
(numpy's per-call overhead dominates at these sizes); with :data:`SX` the same
source is traced by CasADi, which generates the fused C controller step
(:mod:`rkctl.codegen.fused_trace`). The two cannot drift apart: they are one code.

Comparisons (``a < b``) work natively in both (bool or SX 0/1), and a 0/1
weight times a finite value selects without branching.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import casadi as ca

__all__ = ["Ops", "FLOAT", "SX"]


@dataclass(frozen=True)
class Ops:
    """The scalar operations the algebra may use beyond + - * / and comparisons."""

    name: str
    sqrt: Callable[[Any], Any]
    fmin: Callable[[Any, Any], Any]
    fmax: Callable[[Any, Any], Any]
    if_else: Callable[[Any, Any, Any], Any]
    is_finite: Callable[[Any], Any]


def _if_else(c: Any, a: Any, b: Any) -> Any:
    return a if c else b


FLOAT = Ops("float", math.sqrt, min, max, _if_else, math.isfinite)


SX = Ops(
    "sx",
    ca.sqrt,
    ca.fmin,
    ca.fmax,
    lambda c, a, b: ca.if_else(c, a, b),
    lambda v: ca.fabs(v) < ca.inf,  # false for NaN and +-inf
)
