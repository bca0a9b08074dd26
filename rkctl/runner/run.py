"""One closed-loop run: :func:`run_closed_loop` (resolve → plant → drive → summarise) and its :class:`RunResult`."""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from rkctl.metrics.summary import summarize
from rkctl.model.kernels import Kernels
from rkctl.model.store import load
from rkctl.record import Trajectory
from rkctl.runner.config import RunConfig
from rkctl.runner.drive import compile_run, drive_c, drive_python
from rkctl.runner.resolve import ResolvedRun
from rkctl.settings import Settings
from rkctl.sim.plant_io import PlantIO, TruePlant
from rkctl.sim.scenario import Scenario
from rkctl.sim.sensors import SensorFault

__all__ = ["RunResult", "run_closed_loop", "result_of"]


@dataclass
class RunResult:
    """Trajectories (one row per sample) and the summary of a closed-loop run.

    Attributes
    ----------
    config : RunConfig
        What was run.
    settings : Settings
        The resolved settings.
    kernels : Kernels
        The model's kernels.
    scenario : Scenario
        The scenario as run (reference, steps).
    data : Trajectory
        One row per sample, by the names of :data:`rkctl.record.SIGNALS` (``t`` [s], ``r``, ``y`` [output
        units], ``m`` [measurement units], ``u`` [input units], ``x_hat`` [state units], ...).
    summary : dict
        J and its parts, timing, flags, settings (``summary.json``).
    """

    config: RunConfig
    settings: Settings
    kernels: Kernels
    scenario: Scenario
    data: Trajectory
    summary: dict[str, Any]


def run_closed_loop(
    config: RunConfig,
    *,
    kernels: Kernels | None = None,
    plant: PlantIO | TruePlant | None = None,
    progress: Callable[[int, int], None] | None = None,
    sensor_faults: Sequence[SensorFault] = (),
    plant_params: Mapping[str, Any] | None = None,
    cache_dir: str | Path | None = None,
    keep_partial: bool = False,
) -> RunResult:
    """Run one closed loop and measure it.

    Parameters
    ----------
    config : RunConfig
        What to run.
    kernels : Kernels, optional
        Already loaded kernels of ``config.model`` (loaded if omitted).
    plant : PlantIO or TruePlant, optional
        The plant: one with its sensors (a rig, :class:`rkctl.sim.PlantIO`), or a true-plant
        model (e.g. :class:`rkctl.fmi.FmuPlant`, :class:`rkctl.sim.TruePlant`: the case's
        parameters are set on it and its sensors put in front). Default: the built-in
        simulator with the case's parameters, faults and sensor noise.
    progress : callable, optional
        ``progress(n, N)`` every 100 samples and at the end.
    sensor_faults : sequence, optional
        Extra sensor faults (see :mod:`rkctl.sim.sensors`).
    plant_params : mapping, optional
        Extra true-plant parameter overrides (constants or functions of t [s]).
    cache_dir : path, optional
        Library cache root (default: the user cache).
    keep_partial : bool
        On Ctrl-C (``KeyboardInterrupt``) or a plant that cannot go on
        (:class:`rkctl.sim.PlantStopped`), return what was recorded with
        ``summary["complete"] = False`` instead of raising (the CLI writes it).

    Returns
    -------
    RunResult
    """
    k = kernels if kernels is not None else load(config.model, cache_dir=cache_dir, with_groups=_groups_of(config, simulated=plant is None))
    run = ResolvedRun.resolve(config, k, sensor_faults=sensor_faults, plant_params=plant_params)
    if plant is None:
        compiled = compile_run(run, cache_dir=cache_dir, shared=_shared(k, cache_dir))
        if compiled is not None:
            return result_of(run, drive_c(compiled, progress=progress, keep_partial=keep_partial), engine="c")
        plant = run.simulated_plant(cache_dir)
    elif isinstance(plant, TruePlant):  # a model of the true plant (set_parameter, reset): the case's sensors in front
        plant = run.sensed(plant)
    elif not isinstance(plant, PlantIO):
        raise ValueError(f"plant: expected a plant with sensors (rkctl.sim.PlantIO: read(), write(u), t, Ts, close()) or a true plant "
                         f"(rkctl.sim.TruePlant: also reset(x0), set_parameter(name, value)), got {type(plant).__name__}")
    return result_of(run, drive_python(run, plant, progress=progress, keep_partial=keep_partial, cache_dir=cache_dir), engine="python")


def _groups_of(config: RunConfig, *, simulated: bool) -> tuple[str, ...]:
    """The source groups a run of ``config`` uses besides the kernels (built together on a first use); ``simulated``: the built-in plant."""
    step = {"fused": ("controller",), "fused-python": ("controller",), "object": ("objects",)}.get(config.mode, ())
    return ("plant", *step) if simulated else step


#: The C engine's bound functions and fused controllers of recent runs, per loaded Kernels (dropped with them): a run of the
#: same model, controller and settings as one before binds nothing again (as :func:`rkctl.batch.run` shares them in a batch).
_SHARED: "weakref.WeakKeyDictionary[Kernels, dict[Any, dict[Any, Any]]]" = weakref.WeakKeyDictionary()
_SHARED_MAX = 8  #: configurations kept per Kernels and library cache (a tuning sweep runs thousands)


def _shared(kernels: Kernels, cache_dir: str | Path | None) -> dict[Any, Any]:
    """The ``shared`` dict of :func:`compile_run` for ``kernels`` and ``cache_dir``, emptied when it holds too many configurations."""
    per = _SHARED.setdefault(kernels, {})
    shared = per.setdefault(str(cache_dir), {})
    if len(shared) > _SHARED_MAX:
        shared.clear()
    return shared


def provenance(kernels: Kernels) -> dict[str, str]:
    """What a result came from: the model's name, folder and content hash, and the versions of rkctl, the
    CasADi that generated the model, Python and NumPy."""
    import platform

    import numpy as np

    from rkctl import __version__

    man = kernels.manifest
    return {"model": kernels.model, "model_folder": str(man.directory), "content_hash": man.content_hash, "rkctl": __version__,
            "casadi": man.casadi_version, "python": platform.python_version(), "numpy": np.__version__}


def result_of(run: ResolvedRun, traj: Trajectory, *, engine: str) -> RunResult:
    """The result of a driven run (all its samples, or those before a stop), summarised.

    Parameters
    ----------
    run : ResolvedRun
        What was run.
    traj : Trajectory
        Its decoded samples.
    engine : {"c", "python"}
        Which loop ran them.
    """
    cfg, sc, done = run.config, run.scenario, traj.done
    complete = done == sc.steps
    if not complete and done >= 3:
        sc = sc.with_steps(done)
    if done > 2:
        summary = summarize(traj, run.kernels, sc, run.settings, controller=cfg.controller, case=cfg.case, seed=cfg.seed)
    else:
        summary = {"model": run.kernels.model, "controller": cfg.controller, "case": cfg.case}
    summary.update(complete=complete, samples=done, fault=run.fault.to_dict() if run.fault is not None else None, mode=cfg.mode,
                   engine=engine, provenance=provenance(run.kernels))
    if traj.stopped:  # why the plant ended the run early
        summary["stopped"] = traj.stopped
    return RunResult(cfg, run.settings, run.kernels, sc, traj, summary)

