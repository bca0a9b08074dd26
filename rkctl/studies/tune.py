"""``rkctl tune``: a sweep over K × λ scale × iterations × output scales on the plant's scenario, and a suggested tuning.

A grid point is *good* when, for every seed, the loop is stable (J and the
trajectory finite, no fallback sample) and every output settles within its
band after every set-point step (:func:`rkctl.metrics.output_metrics`, via
:func:`rkctl.studies.sweep_table.sweep_row`). The good points are the region;
the suggestion is the good point best on the stated criteria (:data:`CRITERIA`:
tracking, settling, moves and robustness over the seeds, each ranked over the
good points, the least sum of ranks wins; ties by median J), written as a
``SETTINGS = {...}`` dict (the plant's declared settings with K, iterations, λ and
``y_scale`` replaced) that can be pasted into the plant file and passes
:meth:`rkctl.settings.Settings.resolve`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from rkctl.atomic import write_text
from rkctl.model.manifest import Manifest
from rkctl.settings import Settings
from rkctl.studies.sweep_grid import SweepSpec

__all__ = ["tune_spec", "Candidate", "region", "suggestion", "suggested_tuning", "suggested_tuning_text", "region_table", "write_tune_outputs", "KEYS",
           "CRITERIA", "edge_notes"]

KEYS = ("K", "iterations", "lam_scale", "set:y_scale")  #: the columns that make one candidate tuning

#: What the suggestion ranks on, each the smaller the better: (attribute of :class:`Candidate`, what it measures).
CRITERIA = (
    ("median_J_track", "tracking: median J_track over the seeds"),
    ("worst_settling_s", "settling: slowest settling time over seeds, outputs and steps [s]"),
    ("median_J_du", "moves: median J_du over the seeds"),
    ("J_spread", "robustness: largest J over the seeds / median J"),
)


def tune_spec(manifest: Manifest, *, model: str, controller: str = "narma-l2", case: str | None = None,
              horizons: Sequence[int] | None = None, lam_scales: Sequence[float] = (0.25, 0.5, 1.0, 2.0, 4.0),
              iterations: Sequence[int] = (1, 2), output_scales: bool = True, seeds: Sequence[int] = (0,),
              steps: int | None = None, mode: str = "fused") -> SweepSpec:
    """The sweep of a tuning study.

    Parameters
    ----------
    manifest : Manifest
        The generated model (its kmax bounds K, its outputs give the ``y_scale`` candidates).
    model : str
        Model name or folder.
    controller : str
        Controller to tune.
    case : str, optional
        Case of the scenario (default: its first).
    horizons : sequence of int, optional
        K [samples] (default 1, 2, 3, 5 up to kmax).
    lam_scales : sequence of float
        Multiples of the plant's λ [-].
    iterations : sequence of int
        Gauss-Newton iterations.
    output_scales : bool
        Also try each output's scale s_q of objective (37) doubled (its weight 1/s_q² quartered), for plants with more than one output.
    seeds : sequence of int
        Measurement noise seeds (every seed must be good).
    steps : int, optional
        Samples per run (default: the scenario's).
    mode : {"fused", "object"}
        Preferred mode.
    """
    from rkctl.sim.scenario import scenario_from_manifest

    case = case or next(iter(scenario_from_manifest(manifest).cases))
    Ks = tuple(horizons) if horizons else tuple(k for k in (1, 2, 3, 5) if k <= manifest.kmax)
    axes: dict[str, tuple[Any, ...]] = {}
    ny = len(manifest.signals("outputs"))
    if output_scales and ny > 1:
        base = [float(v) for v in Settings.resolve(manifest).y_scale]
        axes["y_scale"] = (base, *([v * (2.0 if q == j else 1.0) for j, v in enumerate(base)] for q in range(ny)))
    return SweepSpec(model=model, controllers=(controller,), cases=(case,), seeds=tuple(seeds), lam_scales=tuple(lam_scales),
                     horizons=Ks, iterations=tuple(iterations), steps=steps, mode=mode, setting_axes=axes)


@dataclass(frozen=True)
class Candidate:
    """One tuning of the grid, over its seeds.

    Attributes
    ----------
    K, iterations : int
        Horizon [samples] and Gauss-Newton iterations.
    lam_scale : float
        λ / plant λ [-].
    y_scale : list of float or None
        Output scales s_q [output units] (None: the plant's).
    median_J : float or None
        Median J over the seeds [-] (None when no run has a finite J).
    stable, settled : bool
        Every seed stable / every seed settled within the bands.
    runs : int
        Number of runs (seeds).
    median_J_track, median_J_du : float or None
        Median tracking and input-move parts of J over the seeds [-].
    worst_settling_s : float or None
        Slowest settling time over seeds, outputs and steps [s] (None: some run never settles).
    J_spread : float or None
        Largest J over the seeds / median J [-] (1 for one seed).
    """

    K: int
    iterations: int
    lam_scale: float
    y_scale: list[float] | None
    median_J: float | None
    stable: bool
    settled: bool
    runs: int
    median_J_track: float | None = None
    median_J_du: float | None = None
    worst_settling_s: float | None = None
    J_spread: float | None = None

    @property
    def good(self) -> bool:
        """Stable and settled for every seed."""
        return self.stable and self.settled


def region(rows: Sequence[Mapping[str, Any]]) -> list[Candidate]:
    """Group the rows of a tuning sweep into candidates (one per K, iterations, λ scale, y_scale), in grid order.

    Parameters
    ----------
    rows : sequence of dict
        Rows of the sweep (:func:`rkctl.studies.sweep_table.sweep_row` plus axes).
    """
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in KEYS), []).append(r)
    out = []
    for (K, it, ls, ys), rs in groups.items():
        js = _finite(rs, "J")
        settle = [r.get("settling_time_s") for r in rs]
        out.append(Candidate(int(K), int(it), float(ls), json.loads(ys) if ys else None, float(np.median(js)) if js else None,
                             all(r["stable"] for r in rs), all(r["settled"] for r in rs), len(rs),
                             _median(_finite(rs, "J_track")), _median(_finite(rs, "J_du")),
                             None if any(v is None for v in settle) else max(float(v) for v in settle),
                             max(js) / float(np.median(js)) if js and float(np.median(js)) > 0 else None))
    return out


def _finite(rows: Sequence[Mapping[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if r.get(key) is not None and math.isfinite(float(r[key]))]


def _median(v: Sequence[float]) -> float | None:
    return float(np.median(v)) if v else None


def _ranks(values: Sequence[float | None]) -> list[float]:
    """Rank of each value, 0 = best (smallest); ties share their mean rank; None ranks last."""
    key = [math.inf if v is None else v for v in values]
    order = sorted(key)
    return [order.index(v) + (order.count(v) - 1) / 2 for v in key]


def suggestion(cands: Sequence[Candidate]) -> Candidate | None:
    """The good candidate of least sum of ranks over :data:`CRITERIA` (ties: least median J, smaller K, fewer
    iterations, first in grid order), or None. An unstable or unsettled candidate is never suggested.

    Parameters
    ----------
    cands : sequence of Candidate
        From :func:`region`.
    """
    good = [c for c in cands if c.good and c.median_J is not None]
    if not good:
        return None
    total = [sum(col) for col in zip(*(_ranks([getattr(c, name) for c in good]) for name, _ in CRITERIA))]
    return min(zip(total, good), key=lambda tc: (tc[0], tc[1].median_J, tc[1].K, tc[1].iterations))[1]


def edge_notes(best: Candidate, cands: Sequence[Candidate], kmax: int | None = None) -> list[str]:
    """Where ``best`` lies on the edge of the grid that was tried, one line per axis, with how to extend it.

    An axis with one value tried is not an edge (nothing was compared); K at 1 and one
    iteration are the smallest possible and not reported; K at the model's ``kmax`` can only
    grow with a model generated for a larger kmax.
    """
    axes = (("K", "--horizon", 1), ("iterations", "--iterations", 1), ("lam_scale", "--lam-scale", None))
    notes = []
    for name, flag, floor in axes:
        tried = sorted({getattr(c, name) for c in cands})
        v = getattr(best, name)
        if len(tried) < 2 or tried[0] < v < tried[-1]:
            continue
        if name == "K" and kmax is not None and v == tried[-1] >= kmax:
            notes.append(f"K = {v} is the largest tried and the model's kmax: the best may lie beyond it; generate the model with a larger "
                         f"kmax (rkctl codegen --kmax, or Plant(kmax=...)) to try more")
        elif v == tried[-1]:
            nxt = v * 2 if isinstance(v, float) else max(v + 1, 2 * v)
            notes.append(f"{name} = {v:g} is the largest tried: the best may lie beyond the grid; extend it, e.g. {flag} "
                         f"{','.join(f'{t:g}' for t in tried[-2:])},{nxt:g}")
        elif v != floor:
            nxt = v / 2 if isinstance(v, float) else max(1, v // 2)
            notes.append(f"{name} = {v:g} is the smallest tried: the best may lie beyond the grid; extend it, e.g. {flag} "
                         f"{nxt:g},{','.join(f'{t:g}' for t in tried[:2])}")
    return notes


def suggested_tuning(manifest: Manifest, best: Candidate) -> dict[str, Any]:
    """The plant's declared settings with ``best``'s K, iterations, λ and output scales."""
    base = Settings.resolve(manifest)
    out = {k: v for k, v in manifest.settings.items()}
    out.update({"horizon": best.K, "iterations": best.iterations, "lam": [float(v) * best.lam_scale for v in base.lam]})
    if best.y_scale is not None:
        out["y_scale"] = [float(v) for v in best.y_scale]
    return out


def suggested_tuning_text(manifest: Manifest, best: Candidate, cands: Sequence[Candidate], command: str) -> str:
    """A Python snippet ``SETTINGS = {...}`` to paste into the plant file, with how it was found.

    Parameters
    ----------
    manifest : Manifest
        The model tuned.
    best : Candidate
        The suggestion (:func:`suggestion`).
    cands : sequence of Candidate
        Every candidate (for the comment).
    command : str
        The command that found it.
    """
    tuning = suggested_tuning(manifest, best)
    good = sum(c.good for c in cands)
    info = manifest.controller
    lines = [f"# Suggested tuning for {manifest.model}, found by `{command}`:",
             f"# {good} of {len(cands)} candidates stable and settled within the bands; this one ranks best on "
             f"{', '.join(name for name, _ in CRITERIA)} (median J {best.median_J:.6g}).",
             *(f"# Note: {n}." for n in edge_notes(best, cands, manifest.kmax)),
             "# Paste it as the plant file's settings (Plant(settings=...)) and regenerate (make codegen)."]
    if info is not None and (best.K, best.iterations) != (info.horizon, info.iterations):
        lines.append(f"# The fused C step is generated for K and iterations: regenerating makes it K = {best.K}, {best.iterations} iteration(s).")
    lines.append("SETTINGS = {")
    lines += [f"    {k!r}: {_literal(v)}," for k, v in tuning.items()]
    lines.append("}")
    return "\n".join(lines) + "\n"


def _literal(v: Any) -> str:
    """A Python literal of a setting (floats with repr: the value round-trips exactly)."""
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_literal(x) for x in v) + "]"
    if isinstance(v, float) and not math.isfinite(v):
        return f"float({str(v)!r})"
    return repr(v)


def region_table(cands: Sequence[Candidate], best: Candidate | None) -> str:
    """Markdown table of every candidate: settings, median J, stable, settled, in the region, the suggestion marked.

    Parameters
    ----------
    cands : sequence of Candidate
        From :func:`region`.
    best : Candidate or None
        The suggestion.
    """
    lines = ["| K | iterations | λ scale | y_scale | median J | median J_track | slowest settling [s] | median J_du | J max/median "
             "| stable | settled | region |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def num(v: float | None, f: str) -> str:
        return "-" if v is None else format(v, f)
    for c in cands:
        ys = "plant's" if c.y_scale is None else ", ".join(f"{v:g}" for v in c.y_scale)
        mark = "**suggested**" if c == best else ("yes" if c.good else "no")
        lines.append(f"| {c.K} | {c.iterations} | {c.lam_scale:g} | {ys} | {num(c.median_J, '.4f')} | {num(c.median_J_track, '.4f')} | "
                     f"{num(c.worst_settling_s, '.4g')} | {num(c.median_J_du, '.3g')} | {num(c.J_spread, '.3f')} | "
                     f"{'yes' if c.stable else 'no'} | {'yes' if c.settled else 'no'} | {mark} |")
    return "\n".join(lines) + "\n"


def write_tune_outputs(folder: str | Path, manifest: Manifest, cands: Sequence[Candidate], command: str) -> list[Path]:
    """``region.md`` and, when a candidate is good, ``suggested_tuning.py`` in ``folder``; returns the paths written.

    Parameters
    ----------
    folder : path
        Output folder.
    manifest : Manifest
        The model tuned.
    cands : sequence of Candidate
        From :func:`region`.
    command : str
        The command, for the files' comments.
    """
    folder = Path(folder)
    best = suggestion(cands)
    head = f"# Tuning region of {manifest.model}\n\nBy `{command}`. A candidate is in the region when every seed's run is stable " \
           "(finite, no fallback) and settles within the bands after every step; the suggestion ranks best on: " \
           + "; ".join(what for _, what in CRITERIA) + " (the least sum of ranks).\n\n"
    if best is not None:
        head += "".join(f"Note: {n}.\n\n" for n in edge_notes(best, cands, manifest.kmax))
    out = [write_text(folder / "region.md", head + region_table(cands, best))]
    if best is not None:
        out.append(write_text(folder / "suggested_tuning.py", suggested_tuning_text(manifest, best, cands, command)))
    return out
