"""Closed-loop runs: simulator → sensors → EKF → estimator → controller, per sample.

The loop is written out plainly in :func:`run_closed_loop` (do-mpc style): each
object owns its own state and they meet only through the values passed
between them. Settings resolve in this order: the plant's declared tuning
(manifest), the case's overrides (e.g. R in the noise case), then the
caller's overrides.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from rkctl.baselines.registry import BASELINE_FACTORIES, BASELINE_TUNING_KEYS
from rkctl.settings import TUNING_DEFAULTS
from rkctl.estimation.ekf import RKEKF
from rkctl.estimation.estimator import RKEstimator
from rkctl.sim.faults import fault_from_manifest
from rkctl.control.gpc import GPCController
from rkctl.model.kernels import Kernels
from rkctl.algebra.linalg import is_identity
from rkctl.metrics import performance_index, task_share, timing_stats, tracking_after_steps
from rkctl.model.store import load
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.sim.scenario import Scenario, reference_from_csv, scenario_from_manifest
from rkctl.sim.sensors import SensorFault, Sensors
from rkctl.sim.simulator import PlantSimulator

__all__ = ["RunConfig", "RunResult", "run_closed_loop", "CONTROLLERS", "resolve_tuning"]

CONTROLLERS = {"narma-l2": NarmaL2Controller, "gpc": GPCController}

#: Settings a run understands, with their meaning (units are the plant's).
TUNING_KEYS = {
    "lam": "move penalty per input [(output unit / input unit)^2]",
    "Q": "EKF process noise covariance [state unit^2]",
    "R": "EKF measurement noise variances [measurement unit^2]",
    "P0": "EKF initial covariance [state unit^2]",
    "theta0": "initial parameter estimate",
    "mu": "estimator step size (0, 1]",
    "delta": "estimator regularisation",
    "horizon": "prediction horizon K [samples]",
    "iterations": "Gauss-Newton iterations per sample",
    "expand_about": "NARMA-L2 Taylor point: 'zero' or 'previous'",
    "gate_sigma": "EKF innovation gate [standard deviations] or None",
    "hold_tol": "estimator observability threshold",
    **BASELINE_TUNING_KEYS,
}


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
        Overrides of :data:`TUNING_KEYS` entries.
    fault : str, optional
        A fault the plant declares (``manifest["faults"]``, :mod:`rkctl.sim.faults`).
    fault_time : float, optional
        Onset of ``fault`` [s] (default: the declared one).
    mode : {"object", "fused"}
        ``"object"``: EKF, estimator and controller objects (traced Python
        around the kernels). ``"fused"``: the whole step in one generated C
        call (:class:`rkctl.control.fused.FusedController`, the code of
        ``embedded/``); same results to the last bit, ~10x faster.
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


@dataclass
class RunResult:
    """Trajectories (one row per sample) and the summary of a closed-loop run."""

    config: RunConfig
    settings: dict[str, Any]
    kernels: Kernels
    scenario: Scenario
    data: dict[str, np.ndarray]
    summary: dict[str, Any]


def resolve_tuning(kernels: Kernels, case_tuning: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Manifest tuning, then case overrides, then caller overrides; unknown keys raise."""
    out: dict[str, Any] = dict(TUNING_DEFAULTS)
    out.update(kernels.manifest.raw.get("tuning", {}))
    for src, what in ((case_tuning, "case tuning"), (overrides, "tuning")):
        if not isinstance(src, Mapping):
            raise ValueError(f"{what}: expected a mapping of setting names to values, got {type(src).__name__}")
        for key, value in src.items():
            if key not in TUNING_KEYS:
                raise ValueError(f"{what}: unknown setting {key!r} (known: {', '.join(TUNING_KEYS)})")
            if value is not None or key == "gate_sigma":
                out[key] = value
    missing = [k for k in ("lam", "Q", "R", "P0", "theta0") if k not in out]
    if missing:
        raise ValueError(f"tuning: model '{kernels.model}' declares no default for {', '.join(missing)}; pass them")
    return out


def _initial_estimate(kernels: Kernels, m0: Sequence[float], x0: Sequence[float]) -> list[float]:
    """x̂[0] = y[0] when the states are measured directly (H = I), else the scenario's x0.

    A reading that is missing or outside the state's declared bounds (a faulty
    first sample, e.g. 1e300) is replaced by the scenario's x0 for that state.
    """
    const = kernels.constants("measure")
    nx, nm = kernels.nx, kernels.nm
    H = [const.get(nm + i) for i in range(nm * nx)]  # after the nm entries of m
    if nm == nx and is_identity(H, nx):
        return [m if s.lo <= m <= s.hi else x for m, x, s in zip(m0, x0, kernels.states)]  # NaN fails the test
    return list(x0)


def run_closed_loop(
    config: RunConfig,
    *,
    kernels: Kernels | None = None,
    progress: Callable[[int, int], None] | None = None,
    sensor_faults: Sequence[SensorFault] = (),
    plant_params: Mapping[str, Any] | None = None,
    cache_dir: str | Path | None = None,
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

    Returns
    -------
    RunResult
    """
    if config.controller not in CONTROLLERS and config.controller not in BASELINE_FACTORIES:
        raise ValueError(f"controller: expected one of {', '.join([*CONTROLLERS, *BASELINE_FACTORIES])}, got {config.controller!r}")
    k = kernels if kernels is not None else load(config.model, cache_dir=cache_dir)
    man = k.manifest
    sc = scenario_from_manifest(man, config.scenario)
    case = sc.case(config.case)
    if config.reference_file is not None:
        ref, changes = reference_from_csv(config.reference_file, man, config.steps)
        sc = sc.with_reference(ref, changes, f"{sc.name}:{Path(config.reference_file).name}")
    elif config.steps is not None:
        sc = sc.with_steps(config.steps)
    st = resolve_tuning(k, case.tuning, config.tuning)

    params = case.param_functions()
    params.update(plant_params or {})
    if config.fault_time is not None and config.fault is None:
        raise ValueError("fault_time: an onset [s] was given without a fault")
    fault = fault_from_manifest(man, config.fault, time=config.fault_time) if config.fault is not None else None
    if fault is not None:  # issue 8: true-plant parameter change or sensor fault (rkctl.sim.faults)
        params = fault.plant_params(params, {p.name: p.value for p in man.parameters})
        sensor_faults = [*sensor_faults, *fault.sensor_faults(k.measurements)]
    sim = PlantSimulator(man, sc.x0, params=params, cache_dir=cache_dir)
    sensors = Sensors(k.measurements, case.noise_std, seed=config.seed, faults=sensor_faults)
    ctrl = build_controller(k, config.controller, st, sc)
    K = ctrl.K
    est = build_estimator(k, st)

    N, nx, nu, ny, nm, nth = sc.steps, k.nx, k.nu, k.ny, k.nm, k.ntheta
    rec = {
        "t": np.arange(N) * k.Ts, "r": sc.reference[:N], "y": np.empty((N, ny)), "y_meas_true": np.empty((N, nm)),
        "m": np.empty((N, nm)), "u": np.empty((N, nu)), "ustar": np.empty((N, nu)), "du": np.empty((N, nu)),
        "xhat": np.empty((N, nx)), "x": np.empty((N, nx)), "theta_hat": np.empty((N, nth)), "theta_true": np.empty((N, nth)),
        "t_ctrl_us": np.empty(N), "accepted": np.empty((N, nm), bool), "saturated": np.empty((N, nu), bool),
        "ill_conditioned": np.empty(N, bool), "fallback": np.empty(N, bool),
    }
    u_prev = list(sc.u_init)
    y, m_true = sim.outputs(u_prev)
    m = sensors.measure(0.0, m_true)
    ekf = build_ekf(k, st, m, sc.x0)
    fused = _fused_controller(config, k, st, sc, cache_dir)
    for n in range(N):
        t = n * k.Ts
        if n > 0:
            y, m_true = sim.outputs(u_prev)
            m = sensors.measure(t, m_true)
        r_prev = sc.preview(n, K)
        t0 = time.perf_counter_ns()
        if fused is not None:  # the same step in one generated C call (rkctl.control.fused)
            u = fused.make_step(m, r_prev)
            x_hat, theta = fused.x_hat, fused.theta
        else:
            u, x_hat, theta = controller_step(ekf, est, ctrl, n, m, u_prev, r_prev)
        t_ctrl = (time.perf_counter_ns() - t0) * 1e-3
        # --- record
        cs = ctrl.last if fused is None else fused.last
        rec["y"][n], rec["y_meas_true"][n], rec["m"][n] = y, m_true, m
        rec["u"][n], rec["ustar"][n], rec["du"][n] = u, cs.ustar, cs.du
        rec["xhat"][n], rec["x"][n], rec["theta_hat"][n] = x_hat, sim._x, theta
        rec["theta_true"][n] = [sim.param(name, t) for name in k.theta_names]
        rec["t_ctrl_us"][n] = t_ctrl
        upd = ekf.last if fused is None else fused.ekf_last
        rec["accepted"][n] = upd.accepted if (n > 0 and upd) else [True] * nm
        rec["saturated"][n], rec["ill_conditioned"][n], rec["fallback"][n] = cs.saturated, cs.ill_conditioned, cs.fallback
        sim.make_step(u)
        u_prev = u
        if progress is not None and (n % 100 == 99 or n == N - 1):
            progress(n + 1, N)
    summary = summarize(rec, k, sc, st, config)
    summary["fault"] = fault.to_dict() if fault is not None else None
    return RunResult(config, st, k, sc, rec, summary)


def build_controller(k: Kernels, name: str, st: Mapping[str, Any], sc: Scenario) -> Any:
    """The controller ``name`` (RK-NARMA-L2, RK-GPC or a baseline) with the resolved settings ``st``."""
    if name in BASELINE_FACTORIES:  # PI, NMPC, ablations (rkctl.baselines.registry)
        return BASELINE_FACTORIES[name](k, sc, st)
    cls = CONTROLLERS[name]
    extra = {"expand_about": st["expand_about"]} if cls is NarmaL2Controller else {}
    return cls(k, u_init=sc.u_init, lam=st["lam"], horizon=st["horizon"], iterations=st["iterations"], **extra)


def build_estimator(k: Kernels, st: Mapping[str, Any]) -> RKEstimator:
    """The RK parameter estimator with the resolved settings ``st``."""
    return RKEstimator(k, theta0=st["theta0"], mu=st["mu"], delta=st["delta"], hold_tol=st["hold_tol"])


def build_ekf(k: Kernels, st: Mapping[str, Any], m0: Sequence[float], x0: Sequence[float]) -> RKEKF:
    """The RK-EKF with the resolved settings ``st``, started from the first measurement ``m0``."""
    return RKEKF(k, Q=st["Q"], R=st["R"], P0=st["P0"], x0=_initial_estimate(k, m0, x0), gate_sigma=st["gate_sigma"])


def controller_step(ekf: RKEKF, est: RKEstimator, ctrl: Any, n: int, m: list[float], u_prev: list[float], r_preview: list[float]) -> tuple[list[float], list[float], list[float]]:
    """One controller sample: EKF (eq. 20-21) -> estimator (eq. 29) -> controller (eq. 10, 41).

    At n = 0 there is no prediction: x̂[0] is the EKF's initial estimate.
    Returns (u[n], x̂[n], θ̂[n]).
    """
    if n > 0:
        pred = ekf.predict(u_prev, est.theta)
        x_hat = ekf.update(m)
        theta = est.update(x_hat, pred.x_pred, pred.dtheta)
    else:
        x_hat, theta = ekf._x, est.theta
    return ctrl.make_step(x_hat, theta, r_preview), x_hat, theta


def _fused_controller(config: RunConfig, k: Kernels, st: Mapping[str, Any], sc: Scenario, cache_dir: str | Path | None) -> Any:
    """The fast-mode step for ``config.mode == "fused"`` (None in object mode)."""
    if config.mode == "object":
        return None
    if config.mode != "fused":
        raise ValueError(f"mode: expected 'object' or 'fused', got {config.mode!r}")
    from rkctl.control.fused import FUSED_KEYS, FusedController

    if config.controller not in FUSED_KEYS:
        raise ValueError(f"mode: 'fused' exists for {', '.join(FUSED_KEYS)}, not for controller {config.controller!r}")
    return FusedController.from_settings(k, config.controller, st, x0=sc.x0, u_init=sc.u_init, cache_dir=cache_dir)


def summarize(rec: Mapping[str, np.ndarray], k: Kernels, sc: Scenario, st: Mapping[str, Any], config: RunConfig) -> dict[str, Any]:
    """The JSON summary of a run (keys of issue 4 plus diagnostics and every setting)."""
    J = performance_index(rec["r"], rec["y"], rec["u"], k.u_hi, rec["theta_true"], rec["theta_hat"])
    share = task_share(rec["ustar"], rec["du"])
    err = tracking_after_steps(rec["t"], rec["r"], rec["y"], sc.changes)
    th_err = rec["theta_hat"] - rec["theta_true"]
    return {
        **J,
        "share": [float(v) for v in share.mean(axis=0)],
        "share_mean": float(share.mean()),
        **timing_stats(rec["t_ctrl_us"]),
        "theta_rmse": [float(v) for v in np.sqrt(np.mean(th_err**2, axis=0))],
        "worst_error_60s_after_step_m": err["worst_error_after_settle"],
        "steady_state_error_m": err["steady_state_error"],
        # the two keys above are named for the TTS (metres); these hold the same in any plant's output units
        "worst_error_after_settle": err["worst_error_after_settle"],
        "steady_state_error": err["steady_state_error"],
        "steady_state_error_rel": err["steady_state_error_rel"],
        "output_units": [s.unit for s in k.outputs],
        "saturated_fraction": [float(v) for v in rec["saturated"].mean(axis=0)],
        "ill_conditioned_samples": int(rec["ill_conditioned"].sum()),
        "fallback_samples": int(rec["fallback"].sum()),
        "rejected_measurements": int((~rec["accepted"]).sum()),
        "model": k.model,
        "controller": config.controller,
        "case": config.case,
        "scenario": sc.name,
        "steps": sc.steps,
        "seed": config.seed,
        "Ts": k.Ts,
        "eps": k.eps,
        "theta_names": list(k.theta_names),
        "settings": {key: (list(v) if isinstance(v, tuple) else v) for key, v in st.items()},
    }
