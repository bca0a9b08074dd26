"""Straight-line Python from the scalar algebra: the fast Python path.

The EKF, estimator and controller algebra is written once on scalars with a
back end (:mod:`rkctl.algebra.ops`). At 3x3 sizes, loops and index arithmetic cost
far more in CPython than the arithmetic itself, so each object traces its
algebra once, at construction, with :class:`Tracer`: every operation is
recorded as one line of Python on local variables, constants are folded
(structural zeros and ones of H, fixed tuning values), and the result is
compiled with ``exec`` into a function of flat floats. Compiled kernels called
inside the algebra become one call each, with their outputs unpacked into
locals.

The traced function computes what the loop code computes on floats: the same
operations in the same order, minus multiplications by constant 0 or 1 and
repeated subexpressions, so tests compare the two to the last bit.
"""

from __future__ import annotations

import math
import re
from typing import Any, Callable, Sequence

from rkctl.algebra.ops import Ops

__all__ = ["Tracer", "Sym", "compile_traced", "fold", "NO_FOLD", "PY_OPS"]

Number = (int, float)


#: Python's binary operators on two scalars, by symbol.
PY_OPS: dict[str, Callable[[Any, Any], Any]] = {
    "+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b, "/": lambda a, b: a / b,
    "<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b,
}
#: Returned by :func:`fold` when no identity applies.
NO_FOLD = object()


def fold(op: str, a: Any, b: Any) -> Any:
    """``a op b`` when it is known without a new operation, else :data:`NO_FOLD`.

    Two numbers are computed; otherwise only the identities that structural
    zeros/ones and fixed tunings create are folded: ``x + 0``, ``x - 0``,
    ``x - x`` (the same object: the algebra only subtracts finite values from
    themselves), ``x * 0``, ``x * 1``, ``x / 1``. The Python tracer and the SX
    tracer of :mod:`rkctl.codegen.sxops` both use this one rule set, which is what
    makes the generated C step equal the Python runtime bit for bit.
    """
    an, bn = isinstance(a, Number), isinstance(b, Number)
    if an and bn:
        return PY_OPS[op](a, b)
    if op == "+":
        if an and a == 0:
            return b
        if bn and b == 0:
            return a
    elif op == "-":
        if bn and b == 0:
            return a
        if a is b:
            return 0.0
    elif op == "*":
        if (an and a == 0) or (bn and b == 0):
            return 0.0
        if an and a == 1:
            return b
        if bn and b == 1:
            return a
    elif op == "/":
        if bn and b == 1:
            return a
    return NO_FOLD


class Sym:
    """A traced scalar: the name of a local variable in the generated code."""

    __slots__ = ("tr", "name")

    def __init__(self, tr: "Tracer", name: str):
        self.tr = tr
        self.name = name

    def __repr__(self) -> str:
        return self.name

    def __bool__(self) -> bool:
        raise TypeError("traced algebra must not branch on data: use ops.if_else")

    # arithmetic -----------------------------------------------------------
    def __add__(self, o: Any) -> Any:
        return self.tr.binop("+", self, o)

    def __radd__(self, o: Any) -> Any:
        return self.tr.binop("+", o, self)

    def __sub__(self, o: Any) -> Any:
        return self.tr.binop("-", self, o)

    def __rsub__(self, o: Any) -> Any:
        return self.tr.binop("-", o, self)

    def __mul__(self, o: Any) -> Any:
        return self.tr.binop("*", self, o)

    def __rmul__(self, o: Any) -> Any:
        return self.tr.binop("*", o, self)

    def __truediv__(self, o: Any) -> Any:
        return self.tr.binop("/", self, o)

    def __rtruediv__(self, o: Any) -> Any:
        return self.tr.binop("/", o, self)

    def __neg__(self) -> Any:
        return self.tr.emit(f"-{self.name}")

    # comparisons give 0/1 flags (bools in the generated code) --------------
    def __lt__(self, o: Any) -> Any:
        return self.tr.binop("<", self, o)

    def __le__(self, o: Any) -> Any:
        return self.tr.binop("<=", self, o)

    def __gt__(self, o: Any) -> Any:
        return self.tr.binop(">", self, o)

    def __ge__(self, o: Any) -> Any:
        return self.tr.binop(">=", self, o)

    __hash__ = object.__hash__


def _lit(v: Any) -> str:
    if isinstance(v, Sym):
        return v.name
    if isinstance(v, bool):
        return "True" if v else "False"
    f = float(v)
    if math.isinf(f):
        return "_inf" if f > 0 else "(-_inf)"
    return repr(f)


class Tracer:
    """Records scalar operations as lines of Python; folds constants."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.n = 0
        self._memo: dict[tuple[str, str, str], Sym] = {}
        self.env: dict[str, Any] = {"_sqrt": math.sqrt, "_min": min, "_max": max, "_isfinite": math.isfinite, "_inf": math.inf}
        self.ops = Ops("trace", self.sqrt, self.fmin, self.fmax, self.if_else, self.is_finite)

    def new(self, prefix: str = "t") -> str:
        self.n += 1
        return f"{prefix}{self.n}"

    def emit(self, expr: str) -> Sym:
        name = self.new()
        self.lines.append(f"{name} = {expr}")
        return Sym(self, name)

    def binop(self, op: str, a: Any, b: Any) -> Any:
        v = fold(op, a, b)
        if v is not NO_FOLD:
            return v
        la, lb = _lit(a), _lit(b)
        key = (op, *sorted((la, lb))) if op in "+*" else (op, la, lb)
        hit = self._memo.get(key)  # common subexpressions: compute once
        if hit is None:
            hit = self._memo[key] = self.emit(f"{la} {op} {lb}")
        return hit

    # Ops ------------------------------------------------------------------
    def sqrt(self, a: Any) -> Any:
        return math.sqrt(a) if isinstance(a, Number) else self.emit(f"_sqrt({_lit(a)})")

    def fmin(self, a: Any, b: Any) -> Any:
        if isinstance(a, Number) and isinstance(b, Number):
            return min(a, b)
        if isinstance(b, Number) and math.isinf(b) and b > 0:
            return a
        return self.emit(f"_min({_lit(a)}, {_lit(b)})")

    def fmax(self, a: Any, b: Any) -> Any:
        if isinstance(a, Number) and isinstance(b, Number):
            return max(a, b)
        if isinstance(b, Number) and math.isinf(b) and b < 0:
            return a
        return self.emit(f"_max({_lit(a)}, {_lit(b)})")

    def if_else(self, c: Any, a: Any, b: Any) -> Any:
        if isinstance(c, Number):
            return a if c else b
        return self.emit(f"({_lit(a)} if {_lit(c)} else {_lit(b)})")

    def is_finite(self, a: Any) -> Any:
        return math.isfinite(a) if isinstance(a, Number) else self.emit(f"_isfinite({_lit(a)})")

    # kernels ----------------------------------------------------------------
    def kernel(self, fast: Callable[..., list[float]], n_out: int, constants: dict[int, float] | None = None) -> Callable[..., list[Any]]:
        """Wrap a compiled kernel so that calling it emits one call line.

        ``constants`` maps output indices whose value never changes (known
        from the manifest, e.g. H = I) to that value, so they fold.
        """
        key = self.new("_k")
        self.env[key] = fast
        constants = constants or {}

        def call(*args: Any) -> list[Any]:
            outs = [self.new("o") for _ in range(n_out)]
            self.lines.append(f"{', '.join(outs)}, = {key}({', '.join(_lit(a) for a in args)})")
            return [constants[i] if i in constants else Sym(self, o) for i, o in enumerate(outs)]

        return call


_IDENT = re.compile(r"\b[a-z_][a-z_0-9]*\b")


def _live_lines(lines: list[str], ret: str) -> list[str]:
    """Dead-code elimination: keep only lines whose results reach the outputs."""
    live = set(_IDENT.findall(ret))
    kept: list[str] = []
    for line in reversed(lines):
        lhs, rhs = line.split(" = ", 1)
        targets = [t.strip() for t in lhs.split(",") if t.strip()]
        if any(t in live for t in targets):
            kept.append(line)
            live.update(_IDENT.findall(rhs))
    kept.reverse()
    return kept


def compile_traced(
    build: Callable[..., Sequence[Any]],
    arg_sizes: Sequence[int],
    *,
    name: str = "traced",
) -> Callable[..., list[float]]:
    """Trace ``build(tr, *args)`` and compile it to a Python function.

    Parameters
    ----------
    build : callable
        ``build(tracer, *arg_lists) -> flat sequence`` of outputs; each
        ``arg_lists[i]`` is a list of :class:`Sym` of length ``arg_sizes[i]``.
    arg_sizes : sequence of int
        Sizes of the flat arguments of the compiled function.
    name : str
        Name of the generated function (for tracebacks).

    Returns
    -------
    callable
        ``f(*flat_floats) -> list``: arguments concatenated in order.
    """
    tr = Tracer()
    args, params = [], []
    for size in arg_sizes:
        syms = []
        for _ in range(size):
            nm = tr.new("a")
            params.append(nm)
            syms.append(Sym(tr, nm))
        args.append(syms)
    outs = list(build(tr, *args))
    ret = ", ".join(_lit(o) for o in outs)
    lines = _live_lines(tr.lines, ret)
    src = f"def {name}({', '.join(params)}):\n    " + "\n    ".join(lines or ["pass"]) + f"\n    return [{ret}]\n"
    code = compile(src, f"<rkctl.algebra.trace:{name}>", "exec")
    ns: dict[str, Any] = dict(tr.env)
    exec(code, ns)
    fn = ns[name]
    fn.source = src  # type: ignore[attr-defined]
    return fn
