"""The JSON summary of a run (``summary.json``): J and its parts, per-output tracking, timing, flags, FDI episodes, settings."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from rkctl.algebra.decode import MEAS_REASONS
from rkctl.metrics.index import IndexScales, index_scales, performance_index
from rkctl.analysis.step_response import step_metrics
from rkctl.metrics.tracking import output_metrics, timing_stats, tracking_after_steps

__all__ = ["run_index_scales", "summarize", "clipped_samples"]


def run_index_scales(kernels: Any, scenario: Any) -> IndexScales:
    """The scales of index J for runs of ``scenario``: its index kind, the plant's signals and declared output scales.

    Parameters
    ----------
    kernels : Kernels
        The model.
    scenario : Scenario
        The scenario (its ``index``: eq45 or scaled).
    """
    return index_scales(scenario.index, kernels.outputs, kernels.inputs, kernels.theta_info, y_scale=kernels.manifest.settings.get("y_scale"))


def _index(rec: Mapping[str, np.ndarray], scales: IndexScales) -> dict[str, Any]:
    if rec["truth"].all():  # a NaN in a known true output is an error (performance_index raises), never a silent null
        return performance_index(rec["r"], rec["y"], rec["u"], scales, rec["theta_true"], rec["theta_hat"])
    return {"J": None, "J_track": None, "J_du": None, "J_theta": None,  # undefined, and said so: a real rig
            "J_undefined": f"the plant reported its true outputs and parameters at {int(rec['truth'].sum())} of {len(rec['truth'])} samples"}


def summarize(rec: Mapping[str, np.ndarray], kernels: Any, scenario: Any, settings: Any, *, controller: str, case: str,
              seed: int) -> dict[str, Any]:
    """The summary of a decoded run (:class:`rkctl.record.Trajectory`, at least 3 samples).

    Parameters
    ----------
    rec : mapping
        The run's signals (:data:`rkctl.record.SIGNALS`).
    kernels : Kernels
        The model.
    scenario : Scenario
        The scenario as run (its steps, changes, settle window and bands).
    settings : Settings
        The resolved settings.
    controller, case : str
        What ran.
    seed : int
        The measurement noise seed.
    """
    from rkctl.estimation.fdi import sensor_events  # the episodes' reasons are the monitor's

    k, sc = kernels, scenario
    scales = run_index_scales(k, sc)
    lead = float(settings.horizon) * k.Ts  # a controller with preview moves K samples before a step
    settle, tail = sc.settle_window_s, sc.steady_window_s
    err = tracking_after_steps(rec["t"], rec["r"], rec["y"], sc.changes, settle=settle, tail=tail, lead=lead)
    names = [s.name for s in k.outputs]
    per_output = output_metrics(rec["t"], rec["r"], rec["y"], names, [sc.bands[n] for n in names], settle=settle, tail=tail, lead=lead)
    steps = step_metrics(rec["t"], rec["r"], rec["y"], names, [sc.bands[n] for n in names], lead=lead)  # rise, peak, overshoot [%]
    one_unit = len({s.unit for s in k.outputs}) == 1
    th_err = rec["theta_hat"] - rec["theta_true"]
    reasons = np.asarray(rec["meas_reason"])
    return {
        **_index(rec, scales),
        "index": scales.kind,
        "share": [float(v) for v in rec["share"].mean(axis=0)],
        "share_mean": float(rec["share"].mean()),
        **timing_stats(rec["t_ctrl_us"]),
        "theta_rmse": [float(v) for v in np.sqrt(np.mean(th_err**2, axis=0))],
        # per output, in its own unit and relative to its step (any plant)
        "outputs": {n: {**m, **steps[n], "unit": s.unit, "band": sc.bands[n]} for (n, m), s in zip(per_output.items(), k.outputs)},
        "settle_window_s": settle,
        "steady_window_s": tail,
        "preview_lead_s": lead,
        # one figure over all outputs: only where they share a unit (else None; see "outputs")
        "worst_error_after_settle": err["worst_error_after_settle"] if one_unit else None,
        "steady_state_error": err["steady_state_error"] if one_unit else None,
        "steady_state_error_rel": err["steady_state_error_rel"] if one_unit else None,
        "output_units": [s.unit for s in k.outputs],
        "saturated_fraction": [float(v) for v in rec["saturated"].mean(axis=0)],
        "ill_conditioned_samples": int(rec["ill_conditioned"].sum()),
        "fallback_samples": int(rec["fallback"].sum()),
        # samples in which the simulator held a state at its declared bound (None: the plant does not say)
        "clipped": clipped_samples(rec["clipped"], [s.name for s in k.states]),
        "rejected_measurements": int((~rec["accepted"]).sum()),
        "rejected_by_reason": {why: int((reasons == i).sum()) for i, why in enumerate(MEAS_REASONS) if i},
        # sensor FDI: every episode with its channel, kind, detection and clearing times [s]
        "sensor_faults": sensor_events(rec["t"], rec["sensor_state"], [s.name for s in k.measurements]),
        "model": k.model,
        "controller": controller,
        "case": case,
        "scenario": sc.name,
        "steps": sc.steps,
        "seed": seed,
        "Ts": k.Ts,
        "eps": k.eps,
        "theta_names": list(k.theta_names),
        "settings": settings.as_dict(),
    }


def clipped_samples(clipped: np.ndarray, names: Sequence[str]) -> dict[str, int] | None:
    """Per state, the samples in which the true plant's simulator clipped it to its declared bounds.

    Parameters
    ----------
    clipped : ndarray, shape (N, nx)
        Sub-steps per sample at which each state was clipped (signal ``clipped``; NaN: not reported).
    names : sequence of str
        The states' names.

    Returns
    -------
    dict or None
        State name -> samples with at least one clipped sub-step; None when the plant
        reports no clipping at all (a rig, an FMU written elsewhere).
    """
    c = np.asarray(clipped, dtype=float)
    if c.size == 0 or bool(np.isnan(c).all()):
        return None
    return {name: int(np.count_nonzero(c[:, i] > 0)) for i, name in enumerate(names)}
