"""``rkctl identify`` as a function: data → fit → uncertainty → validation, one result object.

::

    source = resolve_plant("tts")                      # the symbolic plant (and its model)
    result = identify(source, ["log.csv"], ["az13", "az32"], validate=["val.csv"])
    result.table()                                     # estimates, standard errors, intervals

The noise the residuals are weighted by is the declared measurement noise:
``R`` of the plant's settings, or of a case (``case="noise"``), or given per
channel (``sigma``). Intervals: Gauss-Newton always, and profile likelihood
(``intervals="profile"``, the default): the report's interval is the
profile one, the honest one where the model is not linear in θ over the
Gauss-Newton interval (:mod:`rkctl.identify.profile`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from rkctl.identify.data import load_experiment
from rkctl.identify.experiment import Experiment
from rkctl.identify.fit import FitOptions, FitResult, fit
from rkctl.identify.problem import fit_model
from rkctl.identify.profile import ProfileIntervals, profile_intervals
from rkctl.identify.quality import Whiteness, fit_percent, whiteness
from rkctl.identify.source import PlantSource
from rkctl.identify.uncertainty import GaussNewton, Identifiability, correlated_pairs, gauss_newton, identifiability
from rkctl.plant import Plant

__all__ = ["INTERVALS", "Identification", "Validation", "identify", "declared_sigma", "validate"]

#: Interval methods of :func:`identify`.
INTERVALS = ("profile", "gauss-newton")


@dataclass(frozen=True)
class Validation:
    """The identified model on one data set (initial state fitted to it, parameters fixed).

    Attributes
    ----------
    experiment : Experiment
        The data.
    simulated : ndarray (N, nm)
        The model's free simulation [measurement units].
    fit_percent : tuple of float
        NRMSE fit per measurement channel [%].
    whiteness : tuple of Whiteness
        Residual whiteness per channel.
    x0 : ndarray (nx,)
        The fitted initial state [state units].
    """

    experiment: Experiment
    simulated: np.ndarray
    fit_percent: tuple[float, ...]
    whiteness: tuple[Whiteness, ...]
    x0: np.ndarray


@dataclass
class Identification:
    """Everything ``rkctl identify`` found.

    Attributes
    ----------
    source : PlantSource
        The plant.
    fit : FitResult
        The fit on the estimation data.
    gn : GaussNewton
        Gauss-Newton covariance, standard errors and intervals.
    profile : ProfileIntervals or None
        Profile-likelihood intervals (None with ``intervals="gauss-newton"``).
    identifiability : Identifiability
        Rank and weak directions.
    estimation : tuple of Validation
        The model on each estimation experiment (fit %, whiteness).
    validation : tuple of Validation
        The model on each validation experiment.
    start : ndarray (p,)
        Where the fit started [parameter units].
    seconds : dict
        Wall time of each phase [s].
    """

    source: PlantSource
    fit: FitResult
    gn: GaussNewton
    profile: ProfileIntervals | None
    identifiability: Identifiability
    estimation: tuple[Validation, ...]
    validation: tuple[Validation, ...]
    start: np.ndarray
    seconds: dict = field(default_factory=dict)

    @property
    def names(self) -> tuple[str, ...]:
        """Estimated parameters."""
        return self.fit.model.estimate

    @property
    def interval(self) -> np.ndarray:
        """The reported 95 % intervals (p, 2) [parameter units]: profile likelihood where computed, else Gauss-Newton."""
        out = self.gn.interval.copy()
        if self.profile is not None:
            ok = np.all(np.isfinite(self.profile.interval), axis=1)
            out[ok] = self.profile.interval[ok]
        return out

    @property
    def interval_method(self) -> str:
        """How :attr:`interval` was computed."""
        return "profile likelihood" if self.profile is not None else "Gauss-Newton"

    def identifiable(self, name: str) -> bool:
        """Whether the data determine ``name`` (not in a structurally undetermined direction)."""
        return name not in self.identifiability.unidentifiable

    def correlated(self, limit: float = 0.9) -> list[tuple[str, str, float]]:
        """Pairs of estimates correlated beyond ``limit``, strongest first."""
        return correlated_pairs(self.gn.corr, self.names, limit)

    def table(self) -> list[dict]:
        """One row per parameter: name, unit, start, estimate, se, interval, identifiable."""
        rows = []
        I, G = self.interval, self.gn.interval
        for i, n in enumerate(self.names):
            q = self.source.plant.parameter(n)
            rows.append({"name": n, "unit": q.unit, "start": float(self.start[i]), "value": float(self.fit.theta[i]),
                         "se": float(self.gn.se[i]), "interval": [float(I[i, 0]), float(I[i, 1])],
                         "interval_gn": [float(G[i, 0]), float(G[i, 1])], "identifiable": self.identifiable(n),
                         "at_bound": bool(self.fit.at_bound[i])})
        return rows


def declared_sigma(plant: Plant, manifest=None, case: str | None = None) -> np.ndarray:
    """Noise standard deviation per measurement channel from the declared R (the case's if named) [measurement units].

    Parameters
    ----------
    plant : Plant
        The declaration (its settings' R).
    manifest : Manifest, optional
        The generated model (its settings and scenarios).
    case : str, optional
        A case of the default scenario whose settings' R to use.
    """
    from rkctl.settings.checks import as_diagonal

    settings = dict(manifest.settings if manifest is not None else plant.settings)
    if case is not None:
        if manifest is not None:
            from rkctl.sim.scenario import scenario_from_manifest

            settings.update(scenario_from_manifest(manifest, None).case(case).settings)
        else:
            cases = dict(next(iter(plant.scenarios.values()), {}).get("cases", {}))
            if case not in cases:
                raise ValueError(f"--case: unknown case {case!r} (cases: {', '.join(cases) or 'none'})")
            settings.update(dict(cases[case]).get("settings", {}))
    if "R" not in settings:
        raise ValueError("--noise: the plant declares no measurement noise R; give --noise")
    unit = plant.measurements[0].unit
    return np.sqrt(np.array(as_diagonal(settings["R"], plant.nm, "R", f"{unit}^2")))


def _assess(model_fit: FitResult, sims: Sequence[np.ndarray], exps: Sequence[Experiment], x0s: np.ndarray) -> tuple[Validation, ...]:
    out = []
    for e, s, x0 in zip(exps, sims, x0s):
        fp = tuple(fit_percent(e.m[:, j], s[:, j]) for j in range(e.m.shape[1]))
        wh = tuple(whiteness(e.m[:, j] - s[:, j]) for j in range(e.m.shape[1]))
        out.append(Validation(e, s, fp, wh, x0))
    return tuple(out)


def validate(result: FitResult, experiments: Sequence[Experiment]) -> tuple[Validation, ...]:
    """The fitted model on other data: the initial state fitted to each data set, the parameters fixed.

    Parameters
    ----------
    result : FitResult
        The fit.
    experiments : sequence of Experiment
        Validation data.
    """
    out: list[Validation] = []
    fixed = dict(zip(result.model.estimate, result.theta))
    for e in experiments:
        r = fit(result.model, [e], result.sigma, result.theta, x0=[result.x0[0]], fixed=fixed)
        out.extend(_assess(r, r.simulated, [e], r.x0))
    return tuple(out)


def identify(
    source: PlantSource,
    data: Sequence[str | Path | Experiment],
    estimate: Sequence[str],
    *,
    validate_on: Sequence[str | Path | Experiment] = (),
    column_map: Mapping | None = None,
    sigma: Sequence[float] | None = None,
    case: str | None = None,
    start: Mapping[str, float] | None = None,
    eps: float | None = None,
    intervals: str = "profile",
    cache_dir: str | Path | None = None,
    options: FitOptions = FitOptions(),
) -> Identification:
    """Fit ``estimate`` (and every experiment's initial state) to ``data``; assess the result.

    Parameters
    ----------
    source : PlantSource
        The plant (:func:`rkctl.identify.source.resolve_plant`).
    data : sequence of path or Experiment
        Estimation data (CSV files, :mod:`rkctl.identify.data`).
    estimate : sequence of str
        Parameters to estimate.
    validate_on : sequence of path or Experiment
        Validation data.
    column_map : mapping, optional
        Column map for the CSV files (:func:`rkctl.identify.data.read_column_map`).
    sigma : sequence (nm,), optional
        Measurement noise standard deviations [measurement units] (default: the declared R).
    case : str, optional
        Take the declared R of this case.
    start : mapping, optional
        Start values [parameter units] (default: the model's values).
    eps : float, optional
        Smoothing width of the fit's model [state units] (default: the plant's).
    intervals : {"profile", "gauss-newton"}
        Interval method (Gauss-Newton intervals are always computed too).
    cache_dir : path, optional
        Library cache root.
    options : FitOptions
        Stopping rules.
    """
    if intervals not in INTERVALS:
        raise ValueError(f"--intervals: expected one of {', '.join(INTERVALS)}, got {intervals!r}")
    plant = source.plant
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    exps = [d if isinstance(d, Experiment) else load_experiment(d, plant, column_map=column_map) for d in data]
    vals = [d if isinstance(d, Experiment) else load_experiment(d, plant, column_map=column_map) for d in validate_on]
    if not exps:
        raise ValueError("--data: give at least one data file")
    sig = declared_sigma(plant, source.manifest, case) if sigma is None else np.asarray(sigma, float)
    theta0 = _start(plant, estimate, start)
    times["load"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = fit_model(plant, estimate, eps=eps, cache_dir=cache_dir)
    times["model"] = time.perf_counter() - t0
    res = fit(model, exps, sig, theta0, options=options)
    times["fit"] = res.seconds
    if not res.converged:
        raise RuntimeError(f"identify: the fit did not converge ({res.message}); try other --start values or more informative data")
    gn, ident = gauss_newton(res), identifiability(res)
    t0 = time.perf_counter()
    prof = profile_intervals(res, gn) if intervals == "profile" else None
    times["intervals"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    est = _assess(res, res.simulated, res.experiments, res.x0)
    val = validate(res, vals) if vals else ()
    times["validation"] = time.perf_counter() - t0
    return Identification(source, res, gn, prof, ident, est, val, theta0, times)


def _start(plant: Plant, estimate: Sequence[str], start: Mapping[str, float] | None) -> np.ndarray:
    start = dict(start or {})
    bad = [n for n in start if n not in estimate]
    if bad:
        raise ValueError(f"--start: {', '.join(bad)} not among the estimated parameters ({', '.join(estimate)})")
    out = []
    for n in estimate:
        q = plant.parameter(n)
        v = float(start.get(n, q.value))
        if not (math.isfinite(v) and q.lo <= v <= q.hi):
            raise ValueError(f"--start: {n} = {v:g} [{q.unit}] is not within its bounds [{q.lo:g}, {q.hi:g}]")
        out.append(v)
    return np.array(out)
