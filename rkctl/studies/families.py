"""Tables 2-3 as families: every case and controller over many measurement-noise seeds.

Table 2 is one realisation of the measurement noise (seed 0). Here the same
runs are repeated over ``seeds`` in the C loop (:func:`rkctl.batch.run`,
each run bit-identical to ``rkctl run`` with that seed) and summarised per
case and controller: the median and interquartile range of J (eq. 45) and
of the worst true tracking error |r − y| from the settling window after each
reference change until the next (``worst_error_after_settle``), its 90th
percentile, and the share of runs whose worst error exceeds a threshold
(5 mm on the three-tank plant). A case without random inputs (no
measurement noise) gives the same run for every seed: the table says so
when every seed gave the same J to the last bit.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from rkctl.control.registry import label
from rkctl.model.kernels import Kernels
from rkctl.runner import RunConfig

__all__ = ["Spread", "spread", "share_above", "run_family", "family_stats", "family_table", "family_note", "THRESHOLD"]

#: Default threshold on the worst tracking error after settling [output units] (5 mm for levels in m).
THRESHOLD = 5e-3


class Spread(dict):
    """Statistics of one measure over a family: ``median``, ``q1``, ``q3``, ``p90``, ``worst``, ``n``, ``same``.

    ``same`` is True when every value is the same to the last bit (a deterministic case).
    """


def spread(values: Sequence[float]) -> Spread:
    """Median, quartiles (linear interpolation, NumPy's default), 90th percentile and maximum of ``values``.

    Parameters
    ----------
    values : sequence of float
        One value per run (at least one, all finite).
    """
    v = np.asarray(values, float)
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError(f"values: expected at least one finite value, got {v.size} values")
    q1, med, q3, p90 = np.percentile(v, [25, 50, 75, 90])
    return Spread(median=float(med), q1=float(q1), q3=float(q3), p90=float(p90), worst=float(v.max()), n=int(v.size),
                  same=bool(np.all(v == v[0])))


def share_above(values: Sequence[float], threshold: float) -> float:
    """Fraction of ``values`` strictly above ``threshold`` [-]."""
    v = np.asarray(values, float)
    return float(np.mean(v > threshold)) if v.size else float("nan")


def run_family(kernels: Kernels, seeds: Sequence[int], cases: Sequence[str], controllers: Sequence[str], *,
               steps: int | None = None, settings: Mapping[str, Any] | None = None, threads: int = 1,
               trajectories: bool = False) -> dict[tuple[str, str], list[Any]]:
    """Every (controller, case) over ``seeds`` in the C loop; the :class:`rkctl.batch.BatchRun` s per pair, in seed order.

    Parameters
    ----------
    kernels : Kernels
        The model.
    seeds : sequence of int
        Measurement-noise seeds.
    cases, controllers : sequence of str
        What to run (controllers with a fused step).
    steps : int, optional
        Samples per run (the scenario's if None).
    settings : mapping, optional
        Settings for every run (on top of each case's).
    threads : int
        Chunks run at once.
    trajectories : bool
        Keep every run's samples.
    """
    from rkctl.batch import run

    configs = [RunConfig(model=kernels.model, controller=c, case=cs, steps=steps, seed=int(s), settings=dict(settings or {}))
               for c in controllers for cs in cases for s in seeds]
    out: dict[tuple[str, str], list[Any]] = {}
    for r in run(kernels, configs, threads=threads, timed=False, trajectories=trajectories):
        out.setdefault((r.config.controller, r.config.case), []).append(r)
    return out


def _iqr(s: Spread, f: float, nd: int) -> str:
    return f"{f * s['median']:.{nd}f} [{f * s['q1']:.{nd}f}, {f * s['q3']:.{nd}f}]"


def family_stats(runs: Sequence[Any], threshold: float = THRESHOLD) -> dict[str, Any]:
    """J and worst-error statistics of one (controller, case) family (``runs``: objects with a ``summary``)."""
    J = [r.summary["J"] for r in runs]
    worst = [r.summary["worst_error_after_settle"] for r in runs]
    return {"J": spread(J), "worst": spread(worst), "share_above": share_above(worst, threshold), "seeds": len(runs)}


def family_table(family: Mapping[tuple[str, str], Sequence[Any]], seed0: Mapping[tuple[str, str], Mapping[str, Any]],
                 cases: Sequence[str], controllers: Sequence[str], *, paper: Mapping[str, Sequence[float]] | None = None,
                 threshold: float = THRESHOLD, scale: float = 1e3, unit: str = "mm") -> str:
    """Markdown: per case and controller the paper's J, seed 0's, the family's median [IQR] and p90, the worst error's, the share above.

    Parameters
    ----------
    family : mapping
        (controller, case) → runs over the seeds (:func:`run_family`).
    seed0 : mapping
        (controller, case) → the summary of the seed-0 run as Table 2 shows it.
    cases, controllers : sequence of str
        Rows, in this order.
    paper : mapping, optional
        case → the paper's J per controller (in ``controllers`` order); without it there is no paper column.
    threshold : float
        On the worst error [output units].
    scale, unit : float, str
        Display of the errors.
    """
    thr = f"{scale * threshold:g} {unit}"
    lines = [f"| case | controller |{' paper J |' if paper else ''} J seed 0 | J median [IQR] | J p90 | worst \\|r − y\\| seed 0 [{unit}] | "
             f"worst median [IQR] [{unit}] | worst p90 [{unit}] | runs > {thr} |",
             "|---|---|" + ("---:|" if paper else "") + "---:|---:|---:|---:|---:|---:|---:|---:|"]
    for case in cases:
        for i, ctrl in enumerate(controllers):
            st = family_stats(family[(ctrl, case)], threshold)
            s0 = seed0[(ctrl, case)]
            p = (f" {paper[case][i]} |" if case in paper else " - |") if paper else ""
            det = " (deterministic)" if st["J"]["same"] and st["worst"]["same"] else ""
            lines.append(
                f"| {case}{det} | {label(ctrl)} |{p} {s0['J']:.4f} | {_iqr(st['J'], 1.0, 4)} | {st['J']['p90']:.4f} | "
                f"{scale * s0['worst_error_after_settle']:.2f} | {_iqr(st['worst'], scale, 2)} | {scale * st['worst']['p90']:.2f} | "
                f"{100 * st['share_above']:.0f} % |")
    return "\n".join(lines) + "\n"


def family_note(family: Mapping[tuple[str, str], Sequence[Any]], cases: Sequence[str], controllers: Sequence[str]) -> str:
    """One paragraph: how many seeds, which cases are deterministic (every seed the same run)."""
    n = min(len(v) for v in family.values())
    det = [c for c in cases if all(family_stats(family[(k, c)])["J"]["same"] for k in controllers)]
    seeds = sorted({r.config.seed for v in family.values() for r in v})
    text = (f"Each row is one case and controller over {n} measurement-noise seeds ({seeds[0]}-{seeds[-1]}), run in the C loop "
            "(`rkctl.batch`, each run bit-identical to `rkctl run --seed`); \"worst |r − y|\" is the largest true tracking "
            "error from the settling window after each reference change until the next.")
    if det:
        names = " and ".join([", ".join(det[:-1]), det[-1]] if len(det) > 1 else det)
        text += (f" The {names} case{'s' if len(det) > 1 else ''} {'have' if len(det) > 1 else 'has'} no random input "
                 "(no measurement noise): every seed gives the same run to the last bit, so the family is that one run.")
    return text + "\n"
