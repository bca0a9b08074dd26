"""CasADi SX scalars that compute exactly what the Python runtime computes.

The runtime's algebra (:mod:`rkctl.algebra.ops`) is traced into straight-line Python
by :class:`rkctl.algebra.trace.Tracer`, which records every operation and folds only
identities (``x + 0``, ``x * 1``, ``x * 0``, ``x - x`` of one object, ...).
To generate C that gives the *same bits*, the same functions run here on
:class:`SXScalar`, which

- folds exactly the identities the Tracer folds, and nothing else;
- builds every other operation as one SX node with CasADi's on-the-fly
  simplification switched off (:func:`exact_sx`). CasADi's rewrites such as
  ``(a + b) - a -> b`` or ``x * (1/y) -> x / y`` are exact in real numbers but
  not in floating point, and would make the generated step differ from the
  runtime by a few ulps;
- gives ``min``/``max`` Python's semantics (``min(a, b) = b if b < a else a``:
  a NaN in ``a`` propagates; C's ``fmin`` would drop it), so a non-finite
  command reaches the same fallback as in Python instead of a bound.

Kernels called inside the algebra (:func:`sx_kernel`) are inlined: an SX
Function evaluated on SX arguments replays its algorithm node by node.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any, Callable, Iterator, Sequence

import casadi as ca

from rkctl.algebra.ops import Ops
from rkctl.algebra.trace import NO_FOLD, PY_OPS, fold

from .kernel_specs import Kernel

__all__ = ["SXScalar", "SX_EXACT", "exact_sx", "lift", "lower", "column", "sx_kernel"]

Number = (int, float)


@contextlib.contextmanager
def exact_sx() -> Iterator[None]:
    """Switch CasADi's on-the-fly SX simplification off (restored on exit)."""
    old = ca.GlobalOptions.getSimplificationOnTheFly()
    ca.GlobalOptions.setSimplificationOnTheFly(False)
    try:
        yield
    finally:
        ca.GlobalOptions.setSimplificationOnTheFly(old)


def lower(v: Any) -> ca.SX:
    """An SX (1x1) for a scalar: SXScalar, Python number or bool."""
    if isinstance(v, SXScalar):
        return v.sx
    if isinstance(v, Number):
        return ca.SX(float(v))
    if isinstance(v, ca.SX):
        return v
    raise TypeError(f"not a scalar: {v!r}")


def lift(v: ca.SX) -> "SXScalar":
    """Wrap a 1x1 SX."""
    return SXScalar(v)


def column(values: Sequence[Any]) -> ca.SX:
    """A dense SX column from scalars."""
    return ca.vertcat(*[lower(v) for v in values]) if len(values) else ca.SX(0, 1)


def binop(op: str, a: Any, b: Any) -> Any:
    """``a op b`` with the folding rules of :func:`rkctl.algebra.trace.fold`."""
    v = fold(op, a, b)
    if v is not NO_FOLD:
        return v
    return SXScalar(PY_OPS[op](lower(a), lower(b)))


class SXScalar:
    """One SX scalar of the traced algebra (see the module docstring)."""

    __slots__ = ("sx",)

    def __init__(self, sx: ca.SX):
        self.sx = sx

    def __repr__(self) -> str:
        return f"SXScalar({self.sx})"

    def __bool__(self) -> bool:
        raise TypeError("traced algebra must not branch on data: use ops.if_else")

    def __add__(self, o: Any) -> Any:
        return binop("+", self, o)

    def __radd__(self, o: Any) -> Any:
        return binop("+", o, self)

    def __sub__(self, o: Any) -> Any:
        return binop("-", self, o)

    def __rsub__(self, o: Any) -> Any:
        return binop("-", o, self)

    def __mul__(self, o: Any) -> Any:
        return binop("*", self, o)

    def __rmul__(self, o: Any) -> Any:
        return binop("*", o, self)

    def __truediv__(self, o: Any) -> Any:
        return binop("/", self, o)

    def __rtruediv__(self, o: Any) -> Any:
        return binop("/", o, self)

    def __neg__(self) -> Any:
        return SXScalar(-self.sx)

    def __lt__(self, o: Any) -> Any:
        return binop("<", self, o)

    def __le__(self, o: Any) -> Any:
        return binop("<=", self, o)

    def __gt__(self, o: Any) -> Any:
        return binop(">", self, o)

    def __ge__(self, o: Any) -> Any:
        return binop(">=", self, o)

    __hash__ = object.__hash__


class SymbolicSetting(SXScalar):
    """A setting that is an input of the generated step, where the algebra tests a Python value.

    ``update_sequential`` skips the gate test when ``gate2 == math.inf`` (a
    Python float); a symbolic gate compares unequal to every number, so the
    test is always generated, and gate² = inf passes every finite innovation.
    """

    __slots__ = ()

    def __eq__(self, other: object) -> bool:
        return False

    __hash__ = object.__hash__


def _sqrt(a: Any) -> Any:
    return math.sqrt(a) if isinstance(a, Number) else SXScalar(ca.sqrt(lower(a)))


def _select(c: Any, a: Any, b: Any) -> ca.SX:
    return ca.if_else(lower(c), lower(a), lower(b))


def _fmin(a: Any, b: Any) -> Any:
    if isinstance(a, Number) and isinstance(b, Number):
        return min(a, b)
    if isinstance(b, Number) and math.isinf(b) and b > 0:
        return a
    return SXScalar(_select(lower(b) < lower(a), b, a))  # Python's min(a, b)


def _fmax(a: Any, b: Any) -> Any:
    if isinstance(a, Number) and isinstance(b, Number):
        return max(a, b)
    if isinstance(b, Number) and math.isinf(b) and b < 0:
        return a
    return SXScalar(_select(lower(b) > lower(a), b, a))  # Python's max(a, b)


def _if_else(c: Any, a: Any, b: Any) -> Any:
    if isinstance(c, Number):
        return a if c else b
    return SXScalar(_select(c, a, b))


def _is_finite(a: Any) -> Any:
    if isinstance(a, Number):
        return math.isfinite(a)
    return SXScalar(ca.fabs(lower(a)) < ca.inf)  # false for NaN and +-inf


#: The scalar back end for generating C (use inside :func:`exact_sx`).
SX_EXACT = Ops("sx-exact", _sqrt, _fmin, _fmax, _if_else, _is_finite)


def sx_kernel(kernel: Kernel) -> Callable[..., list[Any]]:
    """Call a kernel on flat scalars, like :meth:`rkctl.model.kernels.Kernels.traced`.

    Arguments are the concatenation of the kernel's inputs (column-major); the
    result is the concatenation of its outputs, flattened column-major. Outputs
    that are constant (the manifest's ``constant_outputs``, e.g. H = I) come
    back as Python floats, exactly as the runtime folds them; all others as
    :class:`SXScalar`.
    """
    f = kernel.function
    sizes = [int(f.nnz_in(i)) for i in range(f.n_in())]
    total = sum(sizes)
    const: dict[int, float] = {}
    off = 0
    constants = kernel.constant_outputs()
    for p in kernel.outputs:
        for i, v in enumerate(constants.get(p.name, [])):
            const[off + i] = float(v)
        off += p.size

    def call(*args: Any) -> list[Any]:
        if len(args) != total:
            raise ValueError(f"{f.name()}: expected {total} scalar arguments, got {len(args)}")
        ins, off = [], 0
        for n in sizes:
            ins.append(column(args[off:off + n]))
            off += n
        flat = ca.vertcat(*[ca.vec(o) for o in f.call(ins)])
        return [const[i] if i in const else SXScalar(flat[i]) for i in range(flat.numel())]

    return call
