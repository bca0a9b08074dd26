"""A recorded closed-loop run against a plant behind OPC UA (``rkctl connect``).

The sample loop, its recording and its summary are :func:`rkctl.runner.run_closed_loop`'s
(the same :class:`rkctl.loop.ClosedLoop`, the same trajectory and J); the
plant is an :class:`~rkctl.rig.plant.OpcUaPlant`, which paces the samples,
watches their deadlines and returns the fallback command it applied (the
runner records it and the loop predicts with it). Added here: the per-sample
timing (``timing.csv``) and the ``rig`` section of the summary (mode,
deadline misses, connection gaps, reconnects, latencies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from rkctl.model.store import load
from rkctl.rig.options import RigOptions, Security
from rkctl.rig.plant import OpcUaPlant
from rkctl.rig.mapping import load_mapping
from rkctl.metrics import performance_index
from rkctl.runner import ResolvedRun, RunConfig, RunResult, run_closed_loop, run_index_scales
from rkctl.sim.scenario import scenario_from_manifest

__all__ = ["ConnectedRun", "run_connected", "known_J"]


@dataclass
class ConnectedRun:
    """A run against a rig: the recorded run and its timing.

    Attributes
    ----------
    result : RunResult
        As :func:`rkctl.runner.run_closed_loop` returns it; ``summary["rig"]`` holds the rig's section.
    timing : dict of ndarray
        One row per sample, columns :data:`rkctl.rig.timing.TIMING_COLUMNS` (times in ms, ``release_s`` in s).
    stopped : str or None
        Why the rig ended the run early (connection lost for good, refused command), else None.
    """

    result: RunResult
    timing: dict[str, np.ndarray]
    stopped: str | None


def run_connected(
    config: RunConfig,
    endpoint: str,
    *,
    mapping_file: str | None = None,
    security: Security = Security(),
    options: RigOptions = RigOptions(),
    cache_dir: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> ConnectedRun:
    """Run ``config``'s controller against the plant at ``endpoint``; Ctrl-C ends it with the safe input written.

    Parameters
    ----------
    config : RunConfig
        Model, controller, case (its settings), scenario, reference, steps, mode; the plant's
        case, noise and faults are the server's.
    endpoint : str
        ``opc.tcp://HOST:PORT``.
    mapping_file : path, optional
        Node ids of a real server (:mod:`rkctl.rig.mapping`); default: the plant-server layout.
    security : Security
        Credentials and encryption.
    options : RigOptions
        Pacing, deadlines, patience.
    cache_dir : path, optional
        Library cache root.
    progress : callable, optional
        ``progress(n, N)`` every 100 samples.
    log : callable, optional
        ``log(line)`` for rig events (misses, lost and regained connections).
    """
    k = load(config.model, cache_dir=cache_dir)
    man = k.manifest
    sc = scenario_from_manifest(man, config.scenario)
    mapping = load_mapping(mapping_file, man) if mapping_file else None
    plant = OpcUaPlant(endpoint, man, sc.u_init, mapping=mapping, security=security, options=options, log=log)
    try:
        config, stuck_rule = quantised_stuck_rule(config, k, plant.quantisation)
        res = run_closed_loop(config, kernels=k, plant=plant, keep_partial=True, progress=progress, cache_dir=cache_dir)
    finally:
        plant.close()
    n = int(res.summary["samples"])
    res.summary["rig"] = plant.summary(n)
    res.summary["rig"]["J_known"] = known_J(res) if n > 2 else None
    res.summary["rig"]["fdi_stuck_rule"] = stuck_rule
    res.summary["plant_changed"] = res.summary["rig"]["plant_changed"]  # said at the top: the run's plant is not one plant
    return ConnectedRun(res, plant.timing_columns(n), plant.stopped_reason)


def quantised_stuck_rule(config: RunConfig, kernels: Any, quantisation: Sequence[float | None]) -> tuple[RunConfig, str]:
    """The run's settings with the sensor FDI's stuck rule off where a channel is quantised coarser than its noise.

    A reading quantised to q repeats itself for as long as the plant moves less
    than q, which the stuck rule (``fdi_flat`` unchanged samples) cannot tell
    from a stuck sensor when q exceeds the declared noise √R (each channel's
    quantisation is recorded in the summary; a per-channel rule belongs to the FDI).

    Parameters
    ----------
    config : RunConfig
        The run.
    kernels : Kernels
        Its model.
    quantisation : sequence of float or None
        Each measurement's resolution [measurement unit] (:attr:`rkctl.rig.OpcUaPlant.quantisation`).
    """
    R = ResolvedRun.resolve(config, kernels).settings.R
    names = [s.name for s in kernels.measurements]
    coarse = [f"{n} is quantised to {q:g}, above its noise sqrt(R) = {math.sqrt(r):g}"
              for n, q, r in zip(names, quantisation, R) if q is not None and q > math.sqrt(r)]
    if not coarse:
        return config, "on"
    return replace(config, settings={**dict(config.settings), "fdi_flat": 0}), "off (fdi_flat = 0): " + "; ".join(coarse)


def known_J(result: RunResult, start: int = 2) -> dict[str, float | int] | None:
    """J (the scenario's index) over the samples whose true outputs are known (a connection gap leaves them NaN).

    The tracking and θ terms sum over those samples only, the move term over all;
    ``samples`` says how many entered. None when the server reports no true outputs at all.

    Parameters
    ----------
    result : RunResult
        The recorded run.
    start : int
        First sample included [samples] (2, as in :func:`rkctl.metrics.performance_index`).
    """
    d = result.data
    ok = np.all(np.isfinite(d["y"]), axis=1)
    if not ok[start:].any():
        return None
    J = performance_index(d["r"], d["y"], d["u"], run_index_scales(result.kernels, result.scenario), d["theta_true"], d["theta_hat"],
                          start, known=ok)
    return {**J, "samples": int(ok[start:].sum())}
