"""Closed-loop runs: simulator → sensors → EKF → estimator → controller, per sample.

The loop is written out plainly in :func:`run_closed_loop` (do-mpc style): each
object owns its own state and they meet only through the values passed
between them. Settings resolve once, into a :class:`rkctl.settings.Tuning`: the plant's
declared tuning (manifest), the case's overrides (e.g. R in the noise
case), then the caller's overrides. The sample itself is
:class:`rkctl.loop.ClosedLoop`'s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from rkctl.control.fused import FusedController
from rkctl.control.registry import FUSED, spec
from rkctl.engine import CompiledModel, LoopRun, fault_table, run_loops
from rkctl.estimation.fdi import health_arrays, sensor_events
from rkctl.loop import ClosedLoop
from rkctl.metrics import IndexScales, index_scales, output_metrics, performance_index, task_share, timing_stats, tracking_after_steps
from rkctl.model.build import CompilerNotFoundError
from rkctl.model.kernels import Kernels
from rkctl.model.store import load
from rkctl.settings import Tuning
from rkctl.model.manifest import Manifest
from rkctl.sim.faults import Fault, fault_from_manifest
from rkctl.sim.scenario import Scenario, reference_from_csv, scenario_from_manifest
from rkctl.sim.sensors import SensorFault, Sensors
from rkctl.sim.plant_io import PlantIO, PlantStopped, SensedPlant, SimulatedPlant
from rkctl.sim.simulator import PlantSimulator

__all__ = ["RunConfig", "RunResult", "ENGINES", "CompiledRun", "resolve_run", "compile_run", "compiled_result", "run_closed_loop", "requested_fault", "simulated_plant", "plant_conditions", "run_index_scales"]


@dataclass(frozen=True)
class RunConfig:
    """What to run. ``None`` means: take it from the plant's manifest.

    Parameters
    ----------
    model : str
        Generated model name or folder.
    controller : {"narma-l2", "gpc"}
    case : str
        A case of the scenario: ``nominal``, ``noise``, ``param`` for TTS-A.
    scenario : str, optional
        Declared scenario name (default: the plant's first).
    reference_file : path, optional
        CSV with columns t, r1, ..., replacing the scenario's reference.
    steps : int, optional
        Number of samples (default: the scenario's).
    seed : int
        Measurement noise seed.
    tuning : mapping
        Overrides of :data:`rkctl.settings.TUNING_KEYS` entries.
    fault : str, optional
        A fault the plant declares (``manifest["faults"]``, :mod:`rkctl.sim.faults`).
    fault_time : float, optional
        Onset of ``fault`` [s] (default: the declared one).
    mode : {"object", "fused"}
        ``"object"``: EKF, estimator and controller objects (traced Python
        around the kernels). ``"fused"``: the whole step in one generated C
        call (:class:`rkctl.control.fused.FusedController`, the code of
        ``embedded/``); same results to the last bit, ~10x faster.
    engine : {"auto", "c", "python"}
        Who runs the samples of a fused run against the built-in simulator:
        ``"c"`` the closed loop in C (:mod:`rkctl.engine`: plant, sensors,
        fused step and recording in one call), ``"python"`` the loop of
        :func:`run_closed_loop` around the fused call, ``"auto"`` (default)
        C where it can (the built-in plant, sensor faults of
        :mod:`rkctl.sim.faults`, a C compiler or a cached engine), else
        Python. Same samples and summary to the last bit; ``t_ctrl_us`` is
        timed around the C call of the fused step in C, around
        ``ClosedLoop.step`` in Python.
    input_file : path, optional
        The input schedule the ``open-loop`` controller plays (``t``, ``u.<input>`` columns
        with units, e.g. from ``rkctl excite``); for no other controller.
    """

    model: str = "tts"
    controller: str = "narma-l2"
    case: str = "nominal"
    scenario: str | None = None
    reference_file: str | None = None
    steps: int | None = None
    seed: int = 0
    tuning: Mapping[str, Any] = field(default_factory=dict)
    fault: str | None = None
    fault_time: float | None = None
    mode: str = "object"
    engine: str = "auto"
    input_file: str | None = None


#: Values of :attr:`RunConfig.engine`.
ENGINES = ("auto", "c", "python")


@dataclass
class RunResult:
    """Trajectories (one row per sample) and the summary of a closed-loop run.

    Attributes
    ----------
    config : RunConfig
        What was run.
    settings : Tuning
        The resolved settings.
    kernels : Kernels
        The model's kernels.
    scenario : Scenario
        The scenario as run (reference, steps).
    data : dict of ndarray
        One row per sample: ``t`` [s], ``r``, ``y`` [output units], ``m`` [measurement units], ``u``, ``ustar``, ``du``
        [input units], ``xhat``, ``x`` [state units], ``theta_hat``, ``theta_true``, ``t_ctrl_us`` [µs] and flags.
    summary : dict
        J and its parts, timing, settings (``summary.json``).
    """

    config: RunConfig
    settings: Tuning
    kernels: Kernels
    scenario: Scenario
    data: dict[str, np.ndarray]
    summary: dict[str, Any]


def run_closed_loop(
    config: RunConfig,
    *,
    kernels: Kernels | None = None,
    progress: Callable[[int, int], None] | None = None,
    sensor_faults: Sequence[SensorFault] = (),
    plant_params: Mapping[str, Any] | None = None,
    cache_dir: str | Path | None = None,
    keep_partial: bool = False,
    plant: PlantIO | None = None,
    true_plant: Any | None = None,
) -> RunResult:
    """Run one closed loop and measure it.

    Parameters
    ----------
    config : RunConfig
        What to run.
    kernels : Kernels, optional
        Already loaded kernels of ``config.model`` (loaded if omitted).
    progress : callable, optional
        ``progress(n, N)`` called every 100 samples and at the end.
    sensor_faults : sequence, optional
        Extra sensor faults (see :mod:`rkctl.sim.sensors`).
    plant_params : mapping, optional
        Extra true-plant parameter overrides (constants or functions of t).
    cache_dir : path, optional
        Library cache root (default: the user cache).
    keep_partial : bool
        On Ctrl-C (``KeyboardInterrupt``) or a plant that cannot go on
        (:class:`rkctl.sim.PlantStopped`), return what was recorded with
        ``summary["complete"] = False`` instead of raising (the CLI writes it).
    plant : PlantIO, optional
        The plant to run against, measurements included (a rig); default:
        the built-in simulator with the case's parameters, faults and sensor noise.
    true_plant : object, optional
        A true-plant model in place of the built-in simulator (e.g.
        :class:`rkctl.fmi.FmuPlant`: ``reset(x0)``, ``set_parameter``,
        ``read() -> (y, m_true)``, ``write(u)``); the case's parameters are set on
        it and its sensors put in front (:class:`rkctl.sim.plant_io.SensedPlant`).

    Returns
    -------
    RunResult
    """
    spec(config.controller)  # a known controller, before any work
    if (config.input_file is not None) != (config.controller == "open-loop"):
        raise ValueError("input_file: the open-loop controller plays an input schedule (--input FILE), and only it does")
    if config.engine not in ENGINES:
        raise ValueError(f"engine: expected one of {', '.join(ENGINES)}, got {config.engine!r}")
    k = kernels if kernels is not None else load(config.model, cache_dir=cache_dir)
    man = k.manifest
    sc, st, fault = resolve_run(config, k)
    if plant is None and true_plant is None:
        compiled = compile_run(config, k, resolved=(sc, st, fault), sensor_faults=sensor_faults, plant_params=plant_params, cache_dir=cache_dir)
        if compiled is not None:
            try:
                run_loops(compiled.loop.model, [compiled.loop], samples=100 if progress is not None else 10_000, progress=progress)
            except KeyboardInterrupt:  # Ctrl-C between two segments: what was recorded
                if not keep_partial:
                    raise
            return compiled_result(compiled, k)
    if config.engine == "c":
        raise ValueError("engine: 'c' runs the built-in simulator in fused mode only (got a plant or true_plant; use 'auto' or 'python')")
    if plant is None and true_plant is not None:  # e.g. an FMU: the case's parameters on it, its sensors in front
        params, sensors = plant_conditions(config, man, sc, fault=fault, sensor_faults=sensor_faults, plant_params=plant_params)
        for name, value in params.items():
            true_plant.set_parameter(name, value)
        true_plant.reset(sc.x0)
        plant = SensedPlant(true_plant, sensors, k.theta_names)
    if plant is None:
        plant = simulated_plant(config, man, sc, fault=fault, sensor_faults=sensor_faults, plant_params=plant_params, cache_dir=cache_dir)
    elif not isinstance(plant, PlantIO):
        raise ValueError(f"plant: expected an object with read(), write(u), t, Ts and close() (rkctl.sim.PlantIO), got {type(plant).__name__}")
    options = {"schedule": config.input_file} if config.input_file is not None else None
    loop = ClosedLoop(k, config.controller, st, x0=sc.x0, u_init=sc.u_init, mode=config.mode, cache_dir=cache_dir, controller_options=options)

    N, nx, nu, ny, nm, nth = sc.steps, k.nx, k.nu, k.ny, k.nm, k.ntheta
    rec = {
        "t": np.arange(N) * k.Ts, "r": sc.reference[:N], "y": np.empty((N, ny)), "y_meas_true": np.empty((N, nm)),
        "m": np.empty((N, nm)), "u": np.empty((N, nu)), "ustar": np.empty((N, nu)), "du": np.empty((N, nu)),
        "xhat": np.empty((N, nx)), "x": np.empty((N, nx)), "theta_hat": np.empty((N, nth)), "theta_true": np.empty((N, nth)),
        "t_ctrl_us": np.empty(N), "accepted": np.empty((N, nm), bool), "saturated": np.empty((N, nu), bool),
        "ill_conditioned": np.empty(N, bool), "fallback": np.empty(N, bool), "truth": np.empty(N, bool),
        "fdi_mem": np.empty((N, len(loop.fdi_memory))),  # the sensor FDI's memory, turned into states below
    }
    done, stopped = 0, None
    try:
        done = _loop(N, plant, loop, sc, rec, progress)
    except (KeyboardInterrupt, PlantStopped) as exc:  # Ctrl-C / SIGTERM, or a plant that cannot go on (a lost rig)
        if not keep_partial:
            raise
        done = int(rec.pop("_done", 0))
        stopped = str(exc) if isinstance(exc, PlantStopped) else None
    rec.pop("_done", None)
    complete = done == N
    if not complete:  # cut short (Ctrl-C / SIGTERM): what was recorded, marked incomplete
        rec = {key: arr[:done] for key, arr in rec.items()}
    # states and corrected offsets per sample, by the rule the C loop's records go through too
    rec["sensor_state"], rec["sensor_bias"], _ = health_arrays(rec.pop("fdi_mem"), st.fdi_bias_samples, nm)
    res = _result(config, k, sc, st, fault, rec, done)
    if stopped is not None:  # why the run ended early (a lost rig, an open loop at a state bound)
        res.summary["stopped"] = stopped
    return res


def _result(config: RunConfig, k: Kernels, sc: Scenario, st: Tuning, fault: Fault | None, rec: dict[str, np.ndarray], done: int) -> RunResult:
    """The run's result from its records (``done`` samples of ``sc.steps``): the summary computed here."""
    complete = done == sc.steps
    if not complete:
        sc = sc.with_steps(done) if done >= 3 else sc
    summary = summarize(rec, k, sc, st, config) if done > 2 else {"model": k.model, "controller": config.controller, "case": config.case}
    summary["complete"] = complete
    summary["samples"] = done
    summary["fault"] = fault.to_dict() if fault is not None else None
    return RunResult(config, st, k, sc, rec, summary)


def resolve_run(config: RunConfig, kernels: Kernels) -> tuple[Scenario, Tuning, Fault | None]:
    """What a run's configuration resolves to: the scenario as run, the settings, the fault.

    Parameters
    ----------
    config : RunConfig
        What to run.
    kernels : Kernels
        The model's kernels.
    """
    man = kernels.manifest
    sc = scenario_from_manifest(man, config.scenario)
    case = sc.case(config.case)
    if config.reference_file is not None:
        ref, changes = reference_from_csv(config.reference_file, man, config.steps, index=sc.index, default_steps=sc.steps)
        sc = sc.with_reference(ref, changes, f"{sc.name}:{Path(config.reference_file).name}")
    elif config.steps is not None:
        sc = sc.with_steps(config.steps)
    st = Tuning.resolve(man, case.tuning, config.tuning, names=("case tuning", "tuning"))
    return sc, st, requested_fault(config, man)


@dataclass(frozen=True)
class CompiledRun:
    """A run laid out for the C loop (:mod:`rkctl.engine`): what its configuration resolved to, and the loop.

    Attributes
    ----------
    config : RunConfig
        What is run.
    scenario : Scenario
        The scenario as run.
    settings : Tuning
        The resolved settings.
    fault : Fault or None
        The injected fault.
    loop : LoopRun
        Its inputs and records (run it with :func:`rkctl.engine.run_loops`).
    """

    config: RunConfig
    scenario: Scenario
    settings: Tuning
    fault: Fault | None
    loop: LoopRun


def compile_run(
    config: RunConfig,
    kernels: Kernels,
    *,
    resolved: tuple[Scenario, Tuning, Fault | None] | None = None,
    sensor_faults: Sequence[SensorFault] = (),
    plant_params: Mapping[str, Any] | None = None,
    cache_dir: str | Path | None = None,
    shared: dict[Any, Any] | None = None,
    timed: bool = True,
) -> CompiledRun | None:
    """The run of ``config`` against the built-in simulator, laid out for the C loop; None where the Python loop must run it.

    None when ``config.engine`` is ``"python"``, the mode is not fused, a
    sensor fault is not one of :mod:`rkctl.sim.faults`, or (engine ``"auto"``)
    no C compiler can build the engine; with engine ``"c"`` these raise ``ValueError``.

    Parameters
    ----------
    config : RunConfig
        What to run.
    kernels : Kernels
        The model's kernels.
    resolved : tuple, optional
        ``resolve_run(config, kernels)``, if already at hand.
    sensor_faults : sequence, optional
        Extra sensor faults.
    plant_params : mapping, optional
        Extra true-plant parameter overrides (constants or functions of t [s]).
    cache_dir : path, optional
        Library cache root.
    shared : dict, optional
        The bound functions and fused controllers built so far, keyed by what
        they depend on; pass one dict to many calls to build each once (:func:`rkctl.batch.run`).
    timed : bool
        Time each controller call (``t_ctrl_us``; else NaN).
    """
    if config.engine not in ENGINES:
        raise ValueError(f"engine: expected one of {', '.join(ENGINES)}, got {config.engine!r}")
    if config.engine == "python" or config.mode != "fused" or config.controller not in FUSED:
        if config.engine == "c":
            raise ValueError(f"engine: 'c' needs mode='fused' and a controller with a fused step ({', '.join(FUSED)}), "
                             f"got mode={config.mode!r}, controller={config.controller!r}")
        return None
    sc, st, fault = resolved if resolved is not None else resolve_run(config, kernels)
    params, sensors = plant_conditions(config, kernels.manifest, sc, fault=fault, sensor_faults=sensor_faults, plant_params=plant_params)
    if fault_table(sensors.faults) is None:
        if config.engine == "c":
            raise ValueError("sensor_faults: engine 'c' applies the sensor faults of rkctl.sim.faults only (bias, dropout, stuck)")
        return None
    shared = {} if shared is None else shared
    try:
        key = ("model", kernels.model, config.controller)
        model = shared[key] = shared.get(key) or CompiledModel(kernels, config.controller, cache_dir=cache_dir)
    except CompilerNotFoundError:
        if config.engine == "c":
            raise
        return None
    key = ("fused", kernels.model, config.controller, repr(st.as_dict()), tuple(sc.x0), tuple(sc.u_init))
    fused = shared[key] = shared.get(key) or FusedController(kernels, config.controller, tuning=st, x0=sc.x0, u_init=sc.u_init, cache_dir=cache_dir)
    return CompiledRun(config, sc, st, fault, LoopRun(model, fused, sc, params, sensors, timed=timed))


def compiled_result(run: CompiledRun, kernels: Kernels) -> RunResult:
    """The result of a run the C loop has run (all its samples, or those before a Ctrl-C), summarised.

    Parameters
    ----------
    run : CompiledRun
        The run, after :func:`rkctl.engine.run_loops`.
    kernels : Kernels
        The model's kernels.
    """
    return _result(run.config, kernels, run.scenario, run.settings, run.fault, run.loop.data(run.scenario.reference), run.loop.done)


def requested_fault(config: RunConfig, manifest: Manifest) -> Fault | None:
    """The declared fault ``config.fault`` with its onset (``config.fault_time`` or the declared one), or None.

    Parameters
    ----------
    config : RunConfig
        What to run (``fault``, ``fault_time`` [s]).
    manifest : Manifest
        The generated model whose faults are looked up.
    """
    if config.fault_time is not None and config.fault is None:
        raise ValueError("fault_time: an onset [s] was given without a fault")
    return fault_from_manifest(manifest, config.fault, time=config.fault_time) if config.fault is not None else None


def simulated_plant(
    config: RunConfig,
    manifest: Manifest,
    scenario: Scenario,
    *,
    fault: Fault | None = None,
    sensor_faults: Sequence[SensorFault] = (),
    plant_params: Mapping[str, Any] | None = None,
    cache_dir: str | Path | None = None,
) -> SimulatedPlant:
    """The built-in true plant of a run: the case's parameters, the fault, sensors with the case's noise and seed.

    The plant :func:`run_closed_loop` runs against when it is given none, and
    the one ``rkctl plant-server`` serves.

    Parameters
    ----------
    config : RunConfig
        What to run (``case``, ``seed``).
    manifest : Manifest
        The generated model.
    scenario : Scenario
        The scenario (x0 [state units], u_init [input units], cases).
    fault : Fault, optional
        A fault to inject (:func:`requested_fault`).
    sensor_faults : sequence, optional
        Extra sensor faults (see :mod:`rkctl.sim.sensors`).
    plant_params : mapping, optional
        Extra true-plant parameter overrides (constants or functions of t [s]).
    cache_dir : path, optional
        Library cache root.
    """
    params, sensors = plant_conditions(config, manifest, scenario, fault=fault, sensor_faults=sensor_faults, plant_params=plant_params)
    sim = PlantSimulator(manifest, scenario.x0, params=params, cache_dir=cache_dir)
    return SimulatedPlant(sim, sensors, scenario.u_init, manifest.theta)


def plant_conditions(
    config: RunConfig,
    manifest: Manifest,
    scenario: Scenario,
    *,
    fault: Fault | None = None,
    sensor_faults: Sequence[SensorFault] = (),
    plant_params: Mapping[str, Any] | None = None,
) -> tuple[dict[str, Any], Sensors]:
    """The true plant's parameters (constants or functions of t [s]) and the sensors of a run's case and fault.

    Parameters
    ----------
    config : RunConfig
        What to run (``case``, ``seed``).
    manifest : Manifest
        The generated model.
    scenario : Scenario
        The scenario (its cases).
    fault : Fault, optional
        A fault to inject (:func:`requested_fault`).
    sensor_faults : sequence, optional
        Extra sensor faults.
    plant_params : mapping, optional
        Extra true-plant parameter overrides.
    """
    case = scenario.case(config.case)
    measurements = manifest.signals("measurements")
    params = case.param_functions()
    params.update(plant_params or {})
    if fault is not None:  # issue 8: true-plant parameter change or sensor fault (rkctl.sim.faults)
        params = fault.plant_params(params, {p.name: p.value for p in manifest.parameters})
        sensor_faults = [*sensor_faults, *fault.sensor_faults(measurements)]
    return params, Sensors(measurements, case.noise_std, seed=config.seed, faults=sensor_faults)


def _loop(N: int, plant: PlantIO, loop: ClosedLoop, sc: Scenario, rec: dict[str, Any], progress: Callable[[int, int], None] | None) -> int:
    """The samples of :func:`run_closed_loop`; returns how many were recorded (``rec["_done"]`` as it goes)."""
    K, nm = loop.K, rec["m"].shape[1]
    nan = float("nan")
    rec["_done"] = 0
    for n in range(N):
        rd = plant.read()
        r_preview = sc.preview(n, K)
        t0 = time.perf_counter_ns()
        u = loop.step(rd.m, r_preview)
        t_ctrl = (time.perf_counter_ns() - t0) * 1e-3
        # --- record (what the plant does not report is NaN)
        cs, upd = loop.last, loop.ekf_last
        rec["y"][n] = rd.y if rd.y is not None else nan
        rec["truth"][n] = (rd.y is not None and rd.theta is not None  # a real rig may not know its true outputs and parameters
                           and all(v == v for v in rd.y) and all(v == v for v in rd.theta))
        rec["y_meas_true"][n] = rd.m_true if rd.m_true is not None else nan
        rec["m"][n] = rd.m
        rec["u"][n], rec["ustar"][n], rec["du"][n] = u, cs.ustar, cs.du
        rec["xhat"][n], rec["theta_hat"][n] = loop.x_hat, loop.theta
        rec["x"][n] = rd.x if rd.x is not None else nan
        rec["theta_true"][n] = rd.theta if rd.theta is not None else nan
        rec["t_ctrl_us"][n] = t_ctrl
        rec["accepted"][n] = upd.accepted if upd else [True] * nm
        rec["saturated"][n], rec["ill_conditioned"][n], rec["fallback"][n] = cs.saturated, cs.ill_conditioned, cs.fallback
        rec["fdi_mem"][n] = loop.fdi_memory
        rec["_done"] = n + 1
        applied = plant.write(u)
        if applied is not None:  # the plant applied another command (a rig's watchdog fallback): record it, predict with it
            rec["u"][n] = applied
            loop.override_command(applied)
        if progress is not None and (n % 100 == 99 or n == N - 1):
            progress(n + 1, N)
    return N


def run_index_scales(kernels: Kernels, scenario: Scenario) -> IndexScales:
    """The scales of index J for runs of ``scenario``: its index kind, the plant's signals and declared output scales.

    Parameters
    ----------
    kernels : Kernels
        The model.
    scenario : Scenario
        The scenario (its ``index``: eq45 or scaled).
    """
    return index_scales(scenario.index, kernels.outputs, kernels.inputs, kernels.theta_info, y_scale=kernels.manifest.tuning.get("y_scale"))


def summarize(rec: Mapping[str, np.ndarray], k: Kernels, sc: Scenario, st: Tuning, config: RunConfig) -> dict[str, Any]:
    """The JSON summary of a run (keys of issue 4 plus diagnostics and every setting)."""
    scales = run_index_scales(k, sc)
    if rec["truth"].all():  # a NaN in a known true output is an error (performance_index raises), never a silent null
        J: dict[str, Any] = performance_index(rec["r"], rec["y"], rec["u"], scales, rec["theta_true"], rec["theta_hat"])
    else:  # undefined, and said so: the plant did not report its true outputs and parameters (a real rig)
        J = {"J": None, "J_track": None, "J_du": None, "J_theta": None,
             "J_undefined": f"the plant reported its true outputs and parameters at {int(rec['truth'].sum())} of {len(rec['truth'])} samples"}
    share = task_share(rec["ustar"], rec["du"])
    lead = float(st.horizon) * k.Ts  # a controller with preview moves K samples before a step
    err = tracking_after_steps(rec["t"], rec["r"], rec["y"], sc.changes, settle=sc.settle_s, lead=lead)
    names = [s.name for s in k.outputs]
    per_output = output_metrics(rec["t"], rec["r"], rec["y"], names, [sc.bands[n] for n in names], settle=sc.settle_s, lead=lead)
    one_unit = len({s.unit for s in k.outputs}) == 1
    th_err = rec["theta_hat"] - rec["theta_true"]
    return {
        **J,
        "index": scales.kind,
        "share": [float(v) for v in share.mean(axis=0)],
        "share_mean": float(share.mean()),
        **timing_stats(rec["t_ctrl_us"]),
        "theta_rmse": [float(v) for v in np.sqrt(np.mean(th_err**2, axis=0))],
        # per output, in its own unit and relative to its step (any plant)
        "outputs": {n: {**m, "unit": s.unit, "band": sc.bands[n]} for (n, m), s in zip(per_output.items(), k.outputs)},
        "settle_window_s": sc.settle_s,
        "preview_lead_s": lead,
        # one figure over all outputs: only where they share a unit (else None; see "outputs")
        "worst_error_after_settle": err["worst_error_after_settle"] if one_unit else None,
        "steady_state_error": err["steady_state_error"] if one_unit else None,
        "steady_state_error_rel": err["steady_state_error_rel"] if one_unit else None,
        "output_units": [s.unit for s in k.outputs],
        "saturated_fraction": [float(v) for v in rec["saturated"].mean(axis=0)],
        "ill_conditioned_samples": int(rec["ill_conditioned"].sum()),
        "fallback_samples": int(rec["fallback"].sum()),
        "rejected_measurements": int((~rec["accepted"]).sum()),
        # sensor FDI (issue 14): every episode with its channel, kind, detection and clearing times [s]
        "sensor_faults": sensor_events(rec["t"], rec["sensor_state"], [s.name for s in k.measurements]),
        "model": k.model,
        "controller": config.controller,
        "case": config.case,
        "scenario": sc.name,
        "steps": sc.steps,
        "seed": config.seed,
        "Ts": k.Ts,
        "eps": k.eps,
        "theta_names": list(k.theta_names),
        "settings": st.as_dict(),
    }
