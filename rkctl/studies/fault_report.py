"""Fault benchmark: every declared fault, both controllers, a table and one figure per fault.

``rkctl faults --doc docs/faults.md`` (``make faults``) runs, for each fault
the plant declares (:mod:`rkctl.sim.faults`) and for each controller, the
scenario's case with the fault injected, plus a fault-free baseline, and
writes the table between the markers ``<!-- fault-table:begin -->`` and
``<!-- fault-table:end -->`` of the document, and the figures next to it.
Every number in the table comes from that run.

Measures, each output in its own unit (levels in m are printed in mm); the
windows and bands are the scenario's, so they hold for any plant and Ts:

- J of the scenario's index over the whole run (y = true outputs).
- Maximum error per output: max |r_q − y_q| at the *checked* samples, i.e.
  from the fault onset t_f on, leaving out the scenario's settling window
  (:attr:`rkctl.sim.scenario.Scenario.settle_window_s`, 60 s for TTS-A) after
  each set-point change (a set-point transient is not a fault effect; the same
  convention as :func:`rkctl.metrics.tracking_after_steps`).
- Back within the band (the scenario's recovery band per output,
  :meth:`rkctl.sim.scenario.Scenario.recovery_band`, 5 mm for TTS-A): the time
  from t_f to the first checked sample after the last checked sample where
  some output is outside its band; "not recovered" when the last checked
  sample is still outside; 0 when no output ever left its band. When the last
  excursion runs into a set-point change, the next checked sample is one
  settling window after that change, so the time is an upper bound.

Accommodation check: for every parameter or actuator fault whose parameter is
not in the model's θ, the same run is repeated with kernels generated for
θ + that parameter (estimated online like az13), to show what an estimator
with the right structure does; J there counts only the original θ, so the
two J columns compare.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from rkctl.atomic import write_text
from rkctl.control.registry import PAPER_CONTROLLERS, label
from rkctl.sim.faults import KINDS, Fault, declared_faults
from rkctl.model.kernels import Kernels
from rkctl.metrics import performance_index
from rkctl.model.store import load
from rkctl.settings import FDI_OFF
from rkctl.record import Trajectory
from rkctl.runner import ResolvedRun, RunConfig, RunResult, run_index_scales
from rkctl.sim.scenario import scenario_from_manifest
from rkctl.studies.results import error_scale, per_output_text, unit_scale

__all__ = ["fault_response", "FaultRun", "run_fault_benchmark", "extended_theta_runs", "fault_table", "write_fault_report", "fault_run_row",
           "recovery_bands"]

BEGIN, END = "<!-- fault-table:begin -->", "<!-- fault-table:end -->"


def fault_response(
    t: np.ndarray, r: np.ndarray, y: np.ndarray, t_fault: float, changes: Sequence[float], *, tol: float | Sequence[float], settle: float,
    lead: float = 0.0,
) -> dict[str, Any]:
    """Maximum error and time back within ``tol`` after a fault at ``t_fault`` [s].

    Parameters
    ----------
    t : ndarray (N,)
        Sample times [s].
    r, y : ndarray (N, ny)
        Reference and true controlled outputs [output units].
    t_fault : float
        Fault onset [s].
    changes : sequence of float
        Set-point change times [s]; the ``settle`` s after each are not checked.
    tol : float or sequence of float (ny,)
        Recovery band, one for all outputs or one per output [output units].
    settle : float
        Settling window after each change [s].
    lead : float
        Samples this long before each change are not checked either [s]: a controller with a K-sample
        preview moves the outputs from (K − 1)·Ts before a step (0 for K = 1).

    Returns
    -------
    dict
        ``max_error`` (over outputs) and ``max_error_by_output`` (one per
        output) [output units], ``recovery_s`` (float, or None when not
        recovered), ``never_left`` (bool), ``end_error`` and
        ``end_error_by_output`` (error at the last checked sample).
    """
    t = np.asarray(t, float)
    err = np.abs(np.asarray(r, float) - np.asarray(y, float))
    band = np.broadcast_to(np.asarray(tol, float), err.shape[1:])
    checked = t >= t_fault
    for c in changes:
        start = c - lead - 1e-9 if lead > 0 else c  # the preview's first moved sample, with a float margin
        checked &= ~((t >= start) & (t < c + settle))
    idx = np.flatnonzero(checked)
    if idx.size == 0:
        raise ValueError(f"t_fault: no checked sample after the fault at {t_fault} s (each set-point change is followed by a "
                         f"{settle:g} s settling window that is not checked; changes at {', '.join(f'{c:g}' for c in changes) or 'none'} s)")
    e = err.max(axis=1)
    bad = idx[np.any(err[idx] > band, axis=1)]
    out = {"max_error": float(e[idx].max()), "end_error": float(e[idx[-1]]), "never_left": bad.size == 0,
           "max_error_by_output": err[idx].max(axis=0).tolist(), "end_error_by_output": err[idx[-1]].tolist()}
    if bad.size == 0:
        out["recovery_s"] = 0.0
    elif bad[-1] == idx[-1]:
        out["recovery_s"] = None
    else:
        nxt = idx[np.searchsorted(idx, bad[-1], side="right")]
        out["recovery_s"] = float(t[nxt] - t_fault)
    return out


@dataclass
class FaultRun:
    """One closed-loop run of the benchmark and its measures."""

    fault: Fault | None  #: None for the fault-free baseline
    controller: str
    result: RunResult
    J: float
    J_theta: float
    response: dict[str, Any]
    theta: str = ""  #: "" for the model's own θ, else the extended θ names
    fdi: bool = True  #: False: the same run with the sensor FDI off (:data:`rkctl.settings.FDI_OFF`)

    @property
    def label(self) -> str:
        name = self.fault.name if self.fault else "none (baseline)"
        return name if self.fdi else f"{name}, FDI off"


def recovery_bands(kernels: Kernels, scenario: Any) -> list[float]:
    """The scenario's recovery band of each output, in the model's output order [output units]."""
    return [scenario.recovery_band(s.name) for s in kernels.outputs]


def _measure(res: RunResult, fault: Fault | None, t_fault: float, n_theta: int | None = None) -> tuple[float, float, dict[str, Any]]:
    d = res.data
    th = slice(0, n_theta)
    sc = run_index_scales(res.kernels, res.scenario)  # the scenario's index, over the first n_theta parameters
    sc = replace(sc, theta=sc.theta[th] if sc.theta else None, theta_range=sc.theta_range[th] if sc.theta_range else None)
    J = performance_index(d["r"], d["y"], d["u"], sc, d["theta_true"][:, th], d["theta_hat"][:, th])
    sc0 = res.scenario
    lead = (int(res.settings.horizon) - 1) * res.kernels.Ts  # the first sample a K-sample preview moves: (K - 1)·Ts early
    return J["J"], J["J_theta"], fault_response(d["t"], d["r"], d["y"], t_fault, sc0.changes, tol=recovery_bands(res.kernels, sc0),
                                                 settle=sc0.settle_window_s, lead=lead)


def run_fault_benchmark(
    model: str = "tts",
    *,
    case: str | None = None,
    controllers: Sequence[str] = PAPER_CONTROLLERS,
    faults: Sequence[str] | None = None,
    steps: int | None = None,
    kernels: Kernels | None = None,
    cache_dir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
    workers: int = 0,
) -> list[FaultRun]:
    """Baseline and every declared fault (or ``faults``) for each controller, in ``case`` (default: the scenario's first).

    The runs go through the sweep engine (:func:`rkctl.studies.sweep.run_sweep`): in this process
    (``workers=0``) or on a Dask LocalCluster of ``workers`` processes; the same numbers either way.
    """
    k = kernels if kernels is not None else load(model, cache_dir=cache_dir)
    case = case or next(iter(scenario_from_manifest(k.manifest).cases))
    declared = declared_faults(k.manifest)
    names = sorted(declared, key=lambda n: list(KINDS).index(declared[n].kind)) if faults is None else list(faults)
    unknown = [n for n in names if n not in declared]
    if unknown:
        raise ValueError(f"faults: unknown fault(s) {', '.join(unknown)} (known: {', '.join(declared) or 'none'})")
    onset = min((declared[n].time for n in names), default=0.0)
    todo = []
    for name in [None, *names]:
        f = declared[name] if name else None
        # sensor faults also run with the sensor FDI off: the table shows both
        for fdi in ((False, True) if f is not None and f.is_sensor_fault else (True,)):
            for ctrl in controllers:
                cfg = RunConfig(model=model, controller=ctrl, case=case, steps=steps, fault=name, settings={} if fdi else dict(FDI_OFF))
                todo.append((f"{name or 'baseline'} / {ctrl}" + ("" if fdi else " / FDI off"), cfg, (f, ctrl, fdi)))
    runs = []
    for (f, ctrl, fdi), res in zip((w for _, _, w in todo), _sweep_runs(k, todo, workers, cache_dir, progress)):
        J, Jt, resp = _measure(res, f, f.time if f else onset)
        runs.append(FaultRun(f, ctrl, res, J, Jt, resp, fdi=fdi))
    return runs


#: What the report needs of a run's recorded arrays (a sweep worker sends them back).
_KEYS = ("t", "r", "y", "m", "m_true", "u", "x_hat", "theta_hat", "theta_true", "saturated", "fallback", "accepted", "sensor_state")


def fault_run_row(res: RunResult) -> dict[str, Any]:
    """The sweep row of one benchmark run: its arrays and what the table reads of its summary (module level: Dask workers import it)."""
    return {"data": {key: res.data[key] for key in _KEYS}, "sensor_faults": res.summary.get("sensor_faults", [])}


def _sweep_runs(k: Kernels, todo: Sequence[tuple[str, RunConfig, Any]], workers: int, cache_dir: str | Path | None,
                progress: Callable[[str], None] | None) -> list[RunResult]:
    """The runs ``todo`` (label, config, tag) of one model on the sweep engine (:func:`rkctl.studies.sweep.run_sweep`), in order."""
    from rkctl.studies.sweep import Point, run_sweep

    points = [Point(i, cfg) for i, (_, cfg, _) in enumerate(todo)]
    labels = [label for label, _, _ in todo]

    def done(rows: list[dict[str, Any]]) -> None:
        for row in rows:
            if progress:
                progress(labels[row["index"]])

    rows = run_sweep(points, workers=workers, chunk_size=1, measure=fault_run_row, progress=False, on_rows=done,
                     cache_dir=cache_dir, kernels=k if workers == 0 else None).rows
    out = []
    for (_, cfg, _), row in zip(todo, rows):
        run = ResolvedRun.resolve(cfg, k)  # as the run resolved them
        data = {key: np.asarray(row["data"][key], dtype=bool if key in ("saturated", "fallback", "accepted") else float) for key in _KEYS}
        summary = {"sensor_faults": row["sensor_faults"], "fault": run.fault.to_dict() if run.fault is not None else None}
        n = len(data["t"])
        out.append(RunResult(cfg, run.settings, k, run.scenario, Trajectory(data, n, n), summary))
    return out


def _detections(fr: FaultRun) -> str:
    """The sensor FDI's episodes of a run, relative to the fault onset: "m2 bias +0 s", or "-"."""
    if not fr.fdi:
        return "off"
    t0 = fr.fault.time if fr.fault else 0.0
    ev = fr.result.summary.get("sensor_faults") or []
    if not ev:
        return "none"
    def one(e: dict[str, Any]) -> str:
        end = "" if e["cleared_s"] is None else f", cleared +{e['cleared_s'] - t0:.0f} s"
        return f"{e['channel']} {'/'.join(e['states'])} +{e['detected_s'] - t0:.0f} s{end}"
    return "; ".join(one(e) for e in ev)


def extended_theta_runs(
    model: str = "tts",
    *,
    case: str | None = None,
    controllers: Sequence[str] = PAPER_CONTROLLERS,
    faults: Sequence[str] | None = None,
    steps: int | None = None,
    kernels: Kernels | None = None,
    work_dir: str | Path,
    cache_dir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
    workers: int = 0,
) -> list[FaultRun]:
    """Parameter/actuator faults outside θ, rerun with kernels generated for θ + the faulted parameter.

    The kernels are generated into ``work_dir`` (never into ``generated/``).
    J counts only the model's original θ, so it compares with the default runs.
    """
    from rkctl.codegen import generate, load_plant

    k = kernels if kernels is not None else load(model, cache_dir=cache_dir)
    case = case or next(iter(scenario_from_manifest(k.manifest).cases))
    declared = declared_faults(k.manifest)
    names = list(declared) if faults is None else list(faults)
    base_theta = list(k.theta_names)
    nominal = {p.name: p.value for p in k.manifest.parameters}
    plant = load_plant(k.model)
    theta0 = list(k.manifest.settings.get("theta0", [nominal[n] for n in base_theta]))
    runs = []
    for name in names:
        f = declared[name]
        if f.is_sensor_fault or f.target in base_theta:
            continue
        theta = [*base_theta, f.target]
        # the extended plant's own settings start the new parameter at its nominal value
        ext_plant = replace(plant, settings={**plant.settings, "theta0": [*theta0, nominal[f.target]]})
        folder = generate(ext_plant, Path(work_dir) / f"theta-{'-'.join(theta)}", theta=theta)
        kx = load(folder, cache_dir=cache_dir)
        todo = [(f"{name} / {ctrl} / theta = {', '.join(theta)}", RunConfig(model=str(folder), controller=ctrl, case=case, steps=steps, fault=name), ctrl)
                for ctrl in controllers]
        with np.errstate(divide="ignore", invalid="ignore"):  # the run's own J divides by a true S_leak = 0
            results = _sweep_runs(kx, todo, workers, cache_dir, progress)
        for (_, _, ctrl), res in zip(todo, results):
            J, Jt, resp = _measure(res, f, f.time, n_theta=len(base_theta))
            runs.append(FaultRun(f, ctrl, res, J, Jt, resp, theta=", ".join(theta)))
    return runs


# --------------------------------------------------------------------------- table
def _errors(k: Kernels, resp: dict[str, Any], key: str) -> str:
    """An error of the response in the outputs' units: one number where they share a unit, else one per output."""
    units = {s.unit for s in k.outputs}
    if len(units) == 1:
        return f"{unit_scale(units.pop())[0] * resp[key]:.1f}"
    return per_output_text([s.name for s in k.outputs], [s.unit for s in k.outputs], resp[f"{key}_by_output"])


def _band_text(k: Kernels, bands: Sequence[float]) -> str:
    """"5 mm" where every output shares a unit and a band, else one per output."""
    if len({s.unit for s in k.outputs}) == 1 and len(set(bands)) == 1:
        f, unit = unit_scale(k.outputs[0].unit)
        return f"{f * bands[0]:g} {unit}"
    return per_output_text([s.name for s in k.outputs], [s.unit for s in k.outputs], bands, "g")


def _r_units(k: Kernels) -> str:
    """The unit of R: the measurements' unit squared (one per measurement where they differ)."""
    units = list(dict.fromkeys(f"{m.unit}^2" for m in k.measurements))
    return ", ".join(units)


def _recovery(k: Kernels, resp: dict[str, Any]) -> str:
    if resp["never_left"]:
        return "0 (never left)"
    if resp["recovery_s"] is None:
        one = len({s.unit for s in k.outputs}) == 1
        return f"not recovered ({_errors(k, resp, 'end_error')}{' ' + error_scale(k)[1] if one else ''} at the end)"
    return f"{resp['recovery_s']:.0f} s"


def fault_table(runs: Sequence[FaultRun], *, extended: bool = False) -> str:
    """Markdown table of the runs (one row per fault and controller), errors in the outputs' units."""
    k = runs[0].result.kernels
    th = k.theta_info[0]
    one = len({s.unit for s in k.outputs}) == 1
    band = _band_text(k, recovery_bands(k, runs[0].result.scenario))
    head = ["fault", "kind", "controller"] + (["estimated θ"] if extended else [])
    head += ["J", "J_θ", f"max error [{error_scale(k)[1]}]" if one else "max error", f"back within {band}", f"final {th.name} estimate (true)",
             "final estimate of the faulted parameter (true)" if extended else "inputs at a bound [%]"]
    head += [] if extended else ["sensor FDI (from onset)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for fr in runs:
        d = fr.result.data
        row = [fr.label, fr.fault.kind if fr.fault else "-", label(fr.controller)]
        if extended:
            row.append(fr.theta)
        row += [f"{fr.J:.3f}", f"{fr.J_theta:.3f}", _errors(k, fr.response, "max_error"), _recovery(k, fr.response),
                f"{d['theta_hat'][-1, 0]:.3f} ({d['theta_true'][-1, 0]:.3f})"]
        if extended:
            j = fr.result.kernels.theta_names.index(fr.fault.target)
            p = fr.result.kernels.theta_info[j]
            row.append(f"{p.name} = {d['theta_hat'][-1, j]:.4g} ({d['theta_true'][-1, j]:.4g}) [{p.unit}]")
        else:
            sat = 100 * d["saturated"].mean(axis=0)
            row.append(", ".join(f"{v:.0f}" for v in sat))
            row.append(_detections(fr))
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- report
def _replace_block(text: str, block: str) -> str:
    if BEGIN not in text or END not in text or text.index(BEGIN) > text.index(END):
        raise ValueError(f"doc: needs the markers {BEGIN} and {END} around the generated part")
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    return text[:a] + "\n" + block.strip() + "\n" + text[b:]


def _json_row(fr: FaultRun) -> dict[str, Any]:
    d = fr.result.data
    return {
        "fault": fr.fault.to_dict() if fr.fault else None, "controller": fr.controller, "theta": fr.theta or ", ".join(fr.result.kernels.theta_names),
        "J": fr.J, "J_theta": fr.J_theta, **fr.response,
        "theta_hat_end": d["theta_hat"][-1].tolist(), "theta_true_end": d["theta_true"][-1].tolist(),
        "saturated_fraction": d["saturated"].mean(axis=0).tolist(), "fallback_samples": int(d["fallback"].sum()),
        "fdi": fr.fdi, "sensor_faults": fr.result.summary.get("sensor_faults", []),
    }


def write_fault_report(
    doc: str | Path,
    model: str = "tts",
    *,
    cases: Sequence[str] | None = None,
    steps: int | None = None,
    extended: bool = True,
    cache_dir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
    workers: int = 0,
) -> list[FaultRun]:
    """Run the benchmark for each case (default: every case of the scenario); figures into
    ``<doc folder>/faults/``, tables into ``doc``.

    Only the part of ``doc`` between the markers is replaced (a missing
    ``doc`` is created with just the markers); the raw numbers also go to
    ``<doc folder>/faults/faults.json``.
    """
    import tempfile

    from rkctl.studies.fault_plots import plot_fault

    doc = Path(doc)
    text = doc.read_text() if doc.exists() else f"# Faults\n\n{BEGIN}\n{END}\n"
    _replace_block(text, "")  # fail before the runs if the markers are missing
    k = load(model, cache_dir=cache_dir)
    cases = list(cases) if cases else list(scenario_from_manifest(k.manifest).cases)
    fig_dir = doc.parent / "faults"
    parts, every = [], []
    with tempfile.TemporaryDirectory(prefix="rkctl-faults-") as tmp:
        for case in cases:
            runs = run_fault_benchmark(model, case=case, steps=steps, kernels=k, cache_dir=cache_dir, progress=progress, workers=workers)
            ext = (extended_theta_runs(model, case=case, steps=steps, kernels=k, work_dir=tmp, cache_dir=cache_dir, progress=progress, workers=workers)
                   if extended else [])
            every += runs + ext
            base = [fr for fr in runs if fr.fault is None]
            figures = []
            for f in dict.fromkeys(fr.fault.name for fr in runs if fr.fault):
                mine = [fr for fr in runs if fr.fault and fr.fault.name == f]
                figures.append(plot_fault(mine, base, fig_dir / f"{case}-{f}.png", bands=recovery_bands(k, mine[0].result.scenario)))
            sc = runs[0].result.scenario
            R = ", ".join(f"{v:.3g}" for v in dict.fromkeys(np.atleast_1d(np.asarray(runs[0].result.settings["R"], float)).tolist()))
            onset = sorted({fr.fault.time for fr in runs if fr.fault})
            parts += [
                f"### Case `{case}`: {sc.case(case).description}; EKF R = {R} [{_r_units(k)}]",
                "",
                f"Scenario {sc.name}, {sc.steps} samples, fault onset t = {', '.join(f'{v:.0f}' for v in onset)} s.",
                "",
                fault_table(runs),
                "",
                "Figures: " + ", ".join(f"[{p.stem}](faults/{p.name})" for p in figures) + ".",
                "",
            ]
            if ext:
                parts += [f"Parameter and actuator faults with the faulted parameter added to θ (case `{case}`; J counts only "
                          f"{', '.join(k.theta_names)}, as above):", "", fault_table(ext, extended=True), ""]
    sc = scenario_from_manifest(k.manifest)
    bands = recovery_bands(k, sc)
    cmd = " ".join(["rkctl faults", *(f"--case {c}" for c in cases), f"--doc {doc.as_posix()}"])
    head = (f"Generated by `make faults` (`{cmd}`). Max error and recovery over the samples from "
            f"the fault onset on, without the {sc.settle_window_s:g} s after each set-point change; band ±{_band_text(k, bands)}.")
    write_text(doc, _replace_block(text, "\n".join([head, "", *parts])))
    rows = [{"case": fr.result.config.case, **_json_row(fr)} for fr in every]
    write_text(fig_dir / "faults.json", json.dumps({"model": k.model, "tol": bands, "settle_s": sc.settle_window_s, "runs": rows}, indent=1, allow_nan=False) + "\n")
    return every
