"""What a sweep's summary says first: the runs that failed, per controller and case.

A median J over a family hides its bad runs. :func:`failure_lines` counts, for
each controller and case of a sweep's rows (:func:`rkctl.studies.sweep_table.sweep_row`
plus the grid point's fields), the unstable runs (J or the trajectory not
finite, or a fallback sample), the unsettled ones (some output never inside its
band after some step), the runs with fallback samples, and names the worst run
(an unstable one first, else the largest J) with its largest error after
settling relative to its step.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

__all__ = ["failure_counts", "failure_lines", "worst_run"]

#: Grid point fields that identify a run in a summary line (those that vary within its group), in this order.
_POINT_KEYS = ("seed", "fault", "lam_scale", "K", "iterations", "theta0_scale")


def failure_counts(rows: Sequence[dict[str, Any]]) -> dict[str, int]:
    """``runs``, ``unstable``, ``unsettled`` and ``fallback`` counts of ``rows``."""
    return {
        "runs": len(rows),
        "unstable": sum(not r.get("stable", False) for r in rows),
        "unsettled": sum(not r.get("settled", False) for r in rows),
        "fallback": sum(int(r.get("fallback_samples") or 0) > 0 for r in rows),
    }


def _badness(r: dict[str, Any]) -> tuple[int, float]:
    J = r.get("J")
    return (0 if r.get("stable", False) else 1, math.inf if J is None or not math.isfinite(J) else float(J))


def worst_run(rows: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """The worst row: an unstable run before any stable one, then the largest J (a non-finite J is the largest)."""
    return max(rows, key=_badness) if rows else None


def _label(r: dict[str, Any], group: Sequence[dict[str, Any]]) -> str:
    keys = [k for k in _POINT_KEYS if len({str(g.get(k)) for g in group}) > 1]
    keys += [k for k in r if (k.startswith("param:") or k.startswith("set:")) and len({str(g.get(k)) for g in group}) > 1]
    parts = [f"{k} {r[k]}" for k in keys]
    J = r.get("J")
    parts.append(f"J {J:.4g}" if J is not None else "J not finite")
    if r.get("max_error_rel") is not None:
        parts.append(f"largest error after settling {100 * r['max_error_rel']:.0f} % of its step")
    return ", ".join(parts)


def failure_lines(rows: Sequence[dict[str, Any]]) -> list[str]:
    """One line per controller and case, failures first: ``narma-l2 / noise: 20 runs, 0 unstable, 7 unsettled, ...``."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r.get("controller", "")), str(r.get("case", ""))), []).append(r)
    lines = []
    for (ctrl, case), rs in groups.items():
        c = failure_counts(rs)
        w = worst_run(rs)
        lines.append(f"{ctrl} / {case}: {c['unstable']} unstable, {c['unsettled']} unsettled, {c['fallback']} with fallback samples "
                     f"of {c['runs']} runs; worst: {_label(w, rs) if w else '-'}")
    return lines
