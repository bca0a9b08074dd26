"""Tiny dense linear algebra on flat lists of scalars, for any back end (:mod:`rkctl.algebra.ops`).

Matrices are flat lists. Kernel outputs are column-major (CasADi's layout);
symmetric matrices (covariances, normal equations) are the same either way.
Sizes here are 1-10, where plain loops beat numpy's per-call overhead and can
be traced into C by CasADi.
"""

from __future__ import annotations

from typing import Any, Sequence

from rkctl.algebra.ops import Ops

__all__ = ["spd_solve", "normal_equations", "at_b", "is_identity"]

Scalar = Any


def spd_solve(ops: Ops, M: Sequence[Scalar], b: Sequence[Scalar], n: int, rel_floor: float) -> tuple[list[Scalar], Scalar]:
    """Solve M x = b for symmetric positive (semi)definite M by a guarded Cholesky.

    Each Cholesky pivot is floored at ``rel_floor`` times the mean diagonal of
    M (plus the smallest normal double), so a singular or indefinite M gives a
    regularised, finite solution instead of NaN or an exception.

    Parameters
    ----------
    ops : Ops
        Scalar back end.
    M : sequence, length n*n
        The matrix (symmetric; only the lower triangle is read).
    b : sequence, length n
        Right-hand side.
    n : int
        Size.
    rel_floor : float
        Relative pivot floor (dimensionless), e.g. 1e-12.

    Returns
    -------
    x : list
        The solution.
    ok : scalar
        True/1 when no pivot hit the floor (M was safely positive definite).
    """
    trace = M[0]
    for i in range(1, n):
        trace = trace + M[i * n + i]
    # fmax(0, trace), not fmax(trace, 0): a NaN trace then gives the tiny floor in both back ends
    # (Python's max returns its first argument when the other is NaN, C's fmax the non-NaN one),
    # so no pivot can be 0 or negative: no ZeroDivisionError or sqrt domain error on NaN input.
    floor = ops.fmax(0.0, trace) * (rel_floor / n) + 2.2250738585072014e-308
    L = [0.0] * (n * n)
    inv: list[Scalar] = [0.0] * n  # 1 / L[j][j]
    ok: Scalar = True
    for j in range(n):
        d = M[j * n + j]
        for k in range(j):
            d = d - L[j * n + k] * L[j * n + k]
        ok = ok * (d > floor)
        ljj = ops.sqrt(ops.fmax(d, floor))
        L[j * n + j] = ljj
        inv[j] = 1.0 / ljj
        for i in range(j + 1, n):
            s = M[i * n + j]
            for k in range(j):
                s = s - L[i * n + k] * L[j * n + k]
            L[i * n + j] = s * inv[j]
    # forward: L y = b ; backward: L^T x = y
    y = [0.0] * n
    for i in range(n):
        s = b[i]
        for k in range(i):
            s = s - L[i * n + k] * y[k]
        y[i] = s * inv[i]
    x = [0.0] * n
    for i in reversed(range(n)):
        s = y[i]
        for k in range(i + 1, n):
            s = s - L[k * n + i] * x[k]
        x[i] = s * inv[i]
    return x, ok


def is_identity(M_cm: Sequence[float | None], n: int) -> bool:
    """True when the flat ``n x n`` matrix is exactly the identity (None entries: not known, so False).

    Parameters
    ----------
    M_cm : sequence (n·n,)
        Flat matrix; None entries are unknown.
    n : int
        Size.
    """
    return len(M_cm) == n * n and all(M_cm[j * n + i] == (1.0 if i == j else 0.0) for i in range(n) for j in range(n))


def normal_equations(J_cm: Sequence[Scalar], rows: int, cols: int, w: Sequence[Scalar] | None = None) -> list[Scalar]:
    """JᵀJ, or JᵀWJ with W = diag(w) (cols x cols, flat) for a column-major ``rows x cols`` J.

    With weights each product is (w_r·J_ra)·J_rb, summed in the same order, so
    w = 1 gives JᵀJ to the last bit.

    Parameters
    ----------
    J_cm : sequence (rows·cols,)
        J, column-major.
    rows, cols : int
        Its shape.
    w : sequence (rows,), optional
        Row weights (None: all 1, nothing multiplied).
    """
    out = [0.0] * (cols * cols)
    for a in range(cols):
        ca_ = J_cm[a * rows:(a + 1) * rows]
        if w is not None:
            ca_ = [w[r] * ca_[r] for r in range(rows)]
        for b in range(a + 1):
            cb = J_cm[b * rows:(b + 1) * rows]
            s = ca_[0] * cb[0]
            for r in range(1, rows):
                s = s + ca_[r] * cb[r]
            out[a * cols + b] = s
            out[b * cols + a] = s
    return out


def at_b(J_cm: Sequence[Scalar], v: Sequence[Scalar], rows: int, cols: int) -> list[Scalar]:
    """Jᵀv (length cols) for a column-major ``rows x cols`` J.

    Parameters
    ----------
    J_cm : sequence (rows·cols,)
        J, column-major.
    v : sequence (rows,)
        The vector.
    rows, cols : int
        The shape of J.
    """
    out = []
    for a in range(cols):
        col = J_cm[a * rows:(a + 1) * rows]
        s = col[0] * v[0]
        for r in range(1, rows):
            s = s + col[r] * v[r]
        out.append(s)
    return out
