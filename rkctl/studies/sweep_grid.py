"""The points of a sweep: one closed-loop run each, and the grid that makes them (:class:`SweepSpec`).

:func:`grid_points` checks every axis against the model (controllers, cases,
faults, parameters, settings) before any run, and picks each point's mode
(:func:`point_mode`: the fused C step only where it was generated for the
point's K, iterations and Taylor point).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from rkctl.control.registry import FUSED, spec as controller_spec
from rkctl.model.manifest import Manifest
from rkctl.model.store import load_manifest
from rkctl.runner import RunConfig
from rkctl.settings import Settings
from rkctl.sim.faults import declared_faults
from rkctl.sim.scenario import scenario_from_manifest

__all__ = ["Point", "SweepSpec", "grid_points", "point_mode", "plain"]

_ANY_HORIZON = ("nmpc", "pi")  #: controllers whose K is not bounded by the kernels' kmax (rkctl.control.registry)


@dataclass(frozen=True)
class Point:
    """One closed-loop run of a sweep.

    Attributes
    ----------
    index : int
        Position in the sweep (rows are sorted by it).
    config : RunConfig
        What to run (its ``mode`` is the one that runs: see :func:`point_mode`).
    params : mapping
        True-plant parameter overrides, constants [parameter units] (``run_closed_loop(plant_params=)``).
    axes : mapping
        The axis values of this point, as they appear in the table.
    """

    index: int
    config: RunConfig
    params: Mapping[str, float] = field(default_factory=dict)
    axes: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Canonical, JSON-ready form (what the cache key hashes)."""
        cfg = self.config.as_dict()
        cfg["settings"] = {k: plain(v) for k, v in sorted(dict(self.config.settings).items())}
        return {"index": self.index, "config": cfg, "params": {k: float(v) for k, v in sorted(self.params.items())},
                "axes": {k: plain(v) for k, v in self.axes.items()}}


@dataclass(frozen=True)
class SweepSpec:
    """A grid over the axes of a sweep; every combination is one point.

    Attributes
    ----------
    model : str
        Generated model name or folder.
    controllers, cases : tuple of str
        Controllers (:mod:`rkctl.control.registry`) and cases of the scenario.
    faults : tuple of (str or None)
        Declared faults; None: no fault.
    seeds : tuple of int
        Measurement noise seeds.
    lam_scales : tuple of float
        Multiples of the resolved move penalty λ [-].
    horizons, iterations : tuple of (int or None)
        K [samples] and Gauss-Newton iterations; None: the plant's.
    params : mapping
        Parameter name -> fractions of its nominal value [-] in the true plant.
    theta0_scales : tuple of float
        Multiples of the initial parameter estimate θ0 [-].
    steps : int or None
        Samples per run (None: the scenario's).
    mode : {"fused", "object"}
        Preferred mode; ``fused`` falls back to ``object`` where no fused step exists.
    settings : mapping
        Fixed setting overrides of every run (:data:`rkctl.settings.SETTINGS`).
    scenario : str or None
        Declared scenario (None: the plant's first).
    setting_axes : mapping
        More axes: setting name -> candidate values (e.g. ``{"y_scale": ([1, 1], [2, 1])}``), column ``set:NAME``.
    """

    model: str = "tts"
    controllers: tuple[str, ...] = ("narma-l2",)
    cases: tuple[str, ...] = ("nominal",)
    faults: tuple[str | None, ...] = (None,)
    seeds: tuple[int, ...] = (0,)
    lam_scales: tuple[float, ...] = (1.0,)
    horizons: tuple[int | None, ...] = (None,)
    iterations: tuple[int | None, ...] = (None,)
    params: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    theta0_scales: tuple[float, ...] = (1.0,)
    steps: int | None = None
    mode: str = "fused"
    settings: Mapping[str, Any] = field(default_factory=dict)
    scenario: str | None = None
    setting_axes: Mapping[str, tuple[Any, ...]] = field(default_factory=dict)


def point_mode(manifest: Manifest, controller: str, settings: Settings, preferred: str = "fused") -> str:
    """``"fused"`` when ``preferred`` is and the model has a fused step generated for these settings, else ``"object"``.

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    controller : str
        Controller name.
    settings : Settings
        The run's resolved settings (K, iterations, Taylor point are fixed in the fused C).
    preferred : {"fused", "object"}
        The mode asked for.
    """
    info = manifest.controller
    if preferred != "fused" or info is None or FUSED.get(controller) not in info.functions:
        return "object"
    same = (settings.horizon, settings.iterations) == (info.horizon, info.iterations)
    if controller == "narma-l2":
        same = same and settings.expand_about == info.expand_about
    return "fused" if same else "object"


def grid_points(spec: SweepSpec) -> list[Point]:
    """Every combination of ``spec``'s axes, checked against the model before any run.

    Parameters
    ----------
    spec : SweepSpec
        The grid.

    Raises
    ------
    ValueError
        An unknown controller, case, fault or parameter, a fraction <= 0, or settings the model refuses.
    """
    man = load_manifest(spec.model)
    sc = scenario_from_manifest(man, spec.scenario)
    for c in spec.controllers:
        controller_spec(c)
    for c in spec.cases:
        sc.case(c)
    known = declared_faults(man)
    bad = [f for f in spec.faults if f is not None and f not in known]
    if bad:
        raise ValueError(f"fault: unknown fault(s) {', '.join(bad)} for {man.model} (known: {', '.join(known) or 'none'})")
    nominal = {p.name: p.value for p in man.parameters}
    for name, fracs in spec.params.items():
        if name not in nominal:
            raise ValueError(f"param: {man.model} has no parameter {name!r} (known: {', '.join(nominal)})")
        if not fracs or min(fracs) <= 0:
            raise ValueError(f"param: fractions of {name} must be > 0, got {list(fracs)}")
    if min(spec.lam_scales, default=0) <= 0 or min(spec.theta0_scales, default=0) <= 0:
        raise ValueError("lam-scale, theta0: scales must be > 0")
    pnames, tnames = list(spec.params), list(spec.setting_axes)
    axes = itertools.product(spec.controllers, spec.cases, spec.faults, spec.horizons, spec.iterations, spec.lam_scales,
                             spec.theta0_scales, itertools.product(*(spec.params[n] for n in pnames)),
                             itertools.product(*(spec.setting_axes[n] for n in tnames)), spec.seeds)
    points = []
    for i, (ctrl, case, fault, K, it, ls, ts, fracs, tvals, seed) in enumerate(axes):
        fixed = {**spec.settings, **dict(zip(tnames, tvals))}
        base = Settings.resolve(man, fixed, names=("settings",), case=sc.case(case))
        over = {**fixed, "lam": [float(v) * ls for v in base.lam], "theta0": [float(v) * ts for v in base.theta0]}
        if K is not None:
            over["horizon"] = int(K)
        if it is not None:
            over["iterations"] = int(it)
        st = Settings.resolve(man, over, names=("sweep",), case=sc.case(case))
        if st.horizon > man.kmax and ctrl not in _ANY_HORIZON:  # checked here too, so that it fails before any run
            raise ValueError(f"K: prediction horizon must be an integer in 1..{man.kmax} [samples] (the generated kernels of "
                             f"'{man.model}'), got {st.horizon}")
        mode = point_mode(man, ctrl, st, spec.mode)
        cfg = RunConfig(model=spec.model, controller=ctrl, case=case, scenario=spec.scenario, steps=spec.steps, seed=int(seed),
                        settings=over, fault=fault, mode=mode)
        ax = {"controller": ctrl, "case": case, "fault": fault or "none", "seed": int(seed), "lam_scale": float(ls), "K": st.horizon,
              "iterations": st.iterations, "theta0_scale": float(ts), **{f"param:{n}": float(f) for n, f in zip(pnames, fracs)},
              **{f"set:{n}": json.dumps(plain(v)) for n, v in zip(tnames, tvals)}}
        points.append(Point(i, cfg, {n: nominal[n] * float(f) for n, f in zip(pnames, fracs)}, ax))
    return points


def plain(v: Any) -> Any:
    """A JSON-ready copy of ``v`` (NumPy scalars and arrays to Python)."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Mapping):
        return {str(k): plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    return v
