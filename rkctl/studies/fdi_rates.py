"""Sensor-FDI rates over seeded families of faults and noise seeds, in the C loop (``rkctl faults --benchmark``).

A family is drawn from one seed (:func:`draw_family`): per run a sensor fault
kind (:data:`KINDS`), channel, size in units of the channel's reference σ
(:func:`reference_sigma`: the largest EKF √R or sensor noise σ over the
scenario's cases, so 1σ is the noise case's 3 cm on every tank level), sign,
onset (anywhere from 5 % to 85 % of the run, set-point transients included),
controller, case and noise seed. Each faulty run is run with the FDI on and
off; each (case, controller, seed) also without a fault (J₀, false alarms).

Every fault is a list of :mod:`rkctl.sim.faults` sensor faults the C loop
applies (:func:`sensor_faults`): a drift is one single-sample offset per
sample, spikes single-sample offsets, a noisy stuck reading a held value plus
single-sample offsets (the same bits in the Python loop).

Rates (:func:`rates`): per kind and size, detection (the faulty channel leaves
``healthy`` after the onset, or a spike is excluded by the EKF's or the FDI's
gate), correct channel (the first
channel flagged after the onset is the faulty one), correct kind, median and
95th-percentile delay [samples], J/J₀ with the FDI on and off and the share of
runs where the FDI makes J worse than off by more than 2 %; over the
fault-free runs, alarm episodes per 10⁵ samples (all channels together,
start-up included).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from rkctl.algebra.decode import MEAS_FDI, MEAS_GATE
from rkctl.atomic import write_text
from rkctl.engine import run_loops
from rkctl.model.store import load
from rkctl.runner import ResolvedRun, RunConfig, compile_run, result_of
from rkctl.settings import FDI_OFF
from rkctl.sim.faults import SensorBias, SensorDropout, SensorStuck
from rkctl.sim.scenario import scenario_from_manifest

__all__ = ["KINDS", "SIZES", "FaultSpec", "draw_family", "reference_sigma", "sensor_faults", "run_benchmark", "rates", "rate_table",
           "write_rates"]

#: Fault kinds of a family; the FDI state code each should be isolated as (None: any).
KINDS: dict[str, int | None] = {"bias": 1, "drift": 1, "stuck": 2, "stuck_noisy": 2, "spikes": None, "dropout": 3}
#: Sizes drawn [reference σ] (bias, drift: the final offset; spikes: each spike's height).
SIZES = (0.5, 1.0, 2.0, 4.0, 8.0)
#: meas_reason codes of a reading excluded for its own sample: the EKF's innovation gate, the FDI (its outlier gate)
_EXCLUDED = (MEAS_GATE, MEAS_FDI)


@dataclass(frozen=True)
class FaultSpec:
    """One faulty run of a family.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    channel : int
        Measurement channel index.
    size : float
        Size in reference σ (bias, drift, spikes; 0 for the others).
    sign : int
        +1 or −1.
    onset : float
        Onset [s], a multiple of Ts.
    duration : float
        Seconds the fault lasts (inf: to the end; drift: its ramp).
    seed, controller, case
        The run's noise seed, controller and case.
    """

    kind: str
    channel: int
    size: float
    sign: int
    onset: float
    duration: float
    seed: int
    controller: str
    case: str


def reference_sigma(model: str, scenario: str | None = None) -> list[float]:
    """Per channel, the largest of the EKF's √R and the sensor noise σ over the scenario's cases [channel unit]."""
    k = load(model)
    sc = scenario_from_manifest(k.manifest, scenario)
    out = [0.0] * len(k.measurements)
    for case in sc.cases:
        run = ResolvedRun.resolve(RunConfig(model=model, scenario=sc.name, case=case, mode="fused"), k)
        R = np.broadcast_to(np.asarray(run.settings.as_dict()["R"], float), (len(out),))
        noise = run.scenario.case(case).noise_std or {}
        for i, c in enumerate(k.measurements):
            out[i] = max(out[i], math.sqrt(float(R[i])), float(noise.get(c.name, 0.0)))
    return out


def draw_family(seed: int, n: int, *, nm: int, Ts: float, steps: int, cases: Sequence[str], controllers: Sequence[str],
                seeds: int, kinds: Sequence[str] = tuple(KINDS)) -> list[FaultSpec]:
    """``n`` faulty runs drawn from ``numpy.random.default_rng(seed)``: kind, channel, size, sign, onset, duration, seed."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        kind = str(kinds[rng.integers(len(kinds))])
        size = float(SIZES[rng.integers(len(SIZES))]) if kind in ("bias", "drift", "spikes") else 0.0
        if kind == "spikes":
            size = max(size, 4.0)  # a spike worth the name: >= 4 σ
        onset = Ts * int(rng.integers(int(0.05 * steps), int(0.85 * steps)))
        duration = {"drift": Ts * int(rng.integers(50, 400)), "dropout": Ts * int(rng.integers(5, 60))}.get(kind, math.inf)
        out.append(FaultSpec(kind, int(rng.integers(nm)), size, int(rng.choice([-1, 1])), onset, duration, int(rng.integers(seeds)),
                             str(controllers[rng.integers(len(controllers))]), str(cases[rng.integers(len(cases))])))
    return out


def sensor_faults(spec: FaultSpec, sigma: Sequence[float], noise: Sequence[float], Ts: float, steps: int) -> list[Any]:
    """The run's sensor faults as :mod:`rkctl.sim.faults` objects the C loop applies.

    ``sigma``: reference σ per channel; ``noise``: the case's sensor noise σ per channel (a noisy stuck
    reading keeps that noise, or 1 % of the reference σ on an exact channel).
    """
    i, s = spec.channel, spec.sign * spec.size * sigma[spec.channel]
    end = spec.onset + spec.duration
    n0 = int(round(spec.onset / Ts))
    one = [(n * Ts - 0.5 * Ts, n * Ts + 0.5 * Ts) for n in range(n0, steps)]  # single-sample windows
    if spec.kind == "bias":
        return [SensorBias(i, s, spec.onset, end)]
    if spec.kind == "dropout":
        return [SensorDropout(i, spec.onset, end)]
    if spec.kind == "drift":
        return [SensorBias(i, s * min(1.0, (a + 0.5 * Ts - spec.onset) / spec.duration), a, b) for a, b in one]
    rng = np.random.default_rng(10_000 + spec.seed)
    if spec.kind == "spikes":
        picks = [0] + sorted(1 + rng.choice(len(one) - 1, size=min(9, len(one) - 1), replace=False))  # the first at the onset
        return [SensorBias(i, s * float(rng.choice([-1, 1])), *one[p]) for p in picks]
    held: list[Any] = [SensorStuck(i, spec.onset, end)]
    if spec.kind == "stuck_noisy":
        sd = noise[i] if noise[i] > 0 else 0.01 * sigma[i]
        held += [SensorBias(i, sd * float(v), a, b) for (a, b), v in zip(one, rng.standard_normal(len(one)))]
    return held


def _outcome(spec: FaultSpec | None, data: dict[str, np.ndarray], Ts: float) -> dict[str, Any]:
    """Detection, channel, kind and delay of one run (fault-free: its alarm episodes)."""
    st = np.asarray(data["sensor_state"], float)
    flagged = st > 0.5
    episodes = int(np.sum(flagged[1:] & ~flagged[:-1]) + np.sum(flagged[0]))
    if spec is None:
        return {"episodes": episodes, "samples": int(st.shape[0]), "excluded": int(np.sum(np.asarray(data["meas_reason"]) == 4))}
    n0 = int(round(spec.onset / Ts))
    after = flagged[n0:]
    if spec.kind == "spikes":
        after = after | np.isin(np.asarray(data["meas_reason"])[n0:], _EXCLUDED)
    rows = np.flatnonzero(after.any(axis=1))
    hit = np.flatnonzero(after[:, spec.channel])
    first_ch = int(np.argmax(after[rows[0]])) if rows.size else -1
    want = KINDS[spec.kind]
    kind_ok = bool(hit.size) and (want is None or bool(np.any(st[n0:, spec.channel] == want)))
    return {"detected": bool(hit.size), "channel_ok": bool(rows.size) and first_ch == spec.channel, "kind_ok": kind_ok,
            "delay": int(hit[0]) if hit.size else None, "before_onset": int(np.any(flagged[:n0]))}


def _run_all(model: str, jobs: Sequence[tuple[RunConfig, list[Any]]], progress: Callable[[str], None] | None,
             chunk: int = 32) -> list[tuple[dict[str, Any], dict[str, np.ndarray]]]:
    """Run (config, extra sensor faults) pairs in the C loop; each run's summary and samples."""
    k = load(model)
    shared: dict[Any, Any] = {}
    out = []
    for start in range(0, len(jobs), chunk):
        part = []
        for cfg, extra in jobs[start: start + chunk]:
            comp = compile_run(ResolvedRun.resolve(cfg, k, sensor_faults=extra), shared=shared, timed=False)
            if comp is None:
                raise ValueError(f"{cfg.controller}/{cfg.case}: this run cannot run in the C loop")
            part.append(comp)
        for m in {id(r.loop.model): r.loop.model for r in part}.values():
            run_loops(m, [r.loop for r in part if r.loop.model is m], check=False)
        for r in part:
            res = result_of(r.run, r.loop.result(), engine="c")
            out.append((res.summary, {"sensor_state": res.data["sensor_state"], "meas_reason": res.data["meas_reason"]}))
        if progress is not None:
            progress(f"fdi benchmark: {len(out)}/{len(jobs)} runs")
    return out


def run_benchmark(model: str = "tts", *, runs: int = 600, seeds: int = 50, family_seed: int = 0, cases: Sequence[str] | None = None,
                  controllers: Sequence[str] = ("narma-l2", "gpc"), kinds: Sequence[str] = tuple(KINDS),
                  settings: dict[str, Any] | None = None, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run a family: ``runs`` faulty runs (FDI on and off) and every (case, controller, seed < ``seeds``) fault-free.

    Returns the raw outcomes (``faulty``: spec, outcome, J on, J off, J₀; ``clean``: per run) and :func:`rates`.
    """
    k = load(model)
    sc = scenario_from_manifest(k.manifest, None)
    cases = list(cases or sc.cases)
    Ts, steps, nm = float(k.manifest.Ts), int(sc.steps), len(k.measurements)
    sigma = reference_sigma(model, sc.name)
    base = dict(settings or {})
    cfg = lambda ctrl, case, seed, extra=None: RunConfig(model=model, controller=ctrl, case=case, seed=seed, mode="fused",  # noqa: E731
                                                        settings={**base, **(extra or {})})
    clean_keys = [(c, ctrl, s) for c in cases for ctrl in controllers for s in range(seeds)]
    specs = draw_family(family_seed, runs, nm=nm, Ts=Ts, steps=steps, cases=cases, controllers=controllers, seeds=seeds, kinds=kinds)
    noise = {c: [float((sc.case(c).noise_std or {}).get(ch.name, 0.0)) for ch in k.measurements] for c in cases}
    jobs = [(cfg(ctrl, c, s), []) for c, ctrl, s in clean_keys]
    for sp in specs:
        f = sensor_faults(sp, sigma, noise[sp.case], Ts, steps)
        jobs += [(cfg(sp.controller, sp.case, sp.seed), f), (cfg(sp.controller, sp.case, sp.seed, dict(FDI_OFF)), _fresh(f))]
    done = _run_all(model, jobs, progress)
    clean = {key: (s["J"], _outcome(None, d, Ts)) for key, (s, d) in zip(clean_keys, done)}
    faulty = []
    for j, sp in enumerate(specs):
        (s_on, d_on), (s_off, _) = done[len(clean_keys) + 2 * j], done[len(clean_keys) + 2 * j + 1]
        faulty.append({"spec": asdict(sp), **_outcome(sp, d_on, Ts), "J": s_on["J"], "J_off": s_off["J"],
                       "J0": clean[(sp.case, sp.controller, sp.seed)][0]})
    raw = {"model": model, "Ts": Ts, "steps": steps, "sigma": sigma, "settings": base, "family_seed": family_seed,
           "faulty": faulty, "clean": [{"case": c, "controller": ctrl, "seed": s, "J": v[0], **v[1]} for (c, ctrl, s), v in clean.items()]}
    raw["rates"] = rates(raw)
    return raw


def _fresh(faults: Sequence[Any]) -> list[Any]:
    """New instances of the same faults (a stuck fault keeps state per run)."""
    return [SensorStuck(f.index, f.start, f.end) if type(f) is SensorStuck else f for f in faults]


def _pct(x: Sequence[float], q: float) -> float | None:
    return float(np.percentile(x, q)) if len(x) else None


def _group(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    delays = [r["delay"] for r in rows if r["delay"] is not None]
    j_on = [r["J"] / r["J0"] for r in rows]
    j_off = [r["J_off"] / r["J0"] for r in rows]
    n = max(len(rows), 1)
    return {"runs": len(rows), "detected": sum(r["detected"] for r in rows) / n, "channel_ok": sum(r["channel_ok"] for r in rows) / n,
            "kind_ok": sum(r["kind_ok"] for r in rows) / n, "delay_median": _pct(delays, 50), "delay_p95": _pct(delays, 95),
            "J_ratio_median": _pct(j_on, 50), "J_ratio_p95": _pct(j_on, 95), "J_off_ratio_median": _pct(j_off, 50),
            "J_off_ratio_p95": _pct(j_off, 95), "worse_than_off": sum(r["J"] > 1.02 * r["J_off"] for r in rows) / n,
            "flagged_before_onset": sum(r["before_onset"] for r in rows) / n}


def rates(raw: dict[str, Any]) -> dict[str, Any]:
    """Per case and kind (bias and drift also per size) the rates of :func:`_group`; per case the false alarms."""
    out: dict[str, Any] = {}
    for case in sorted({r["spec"]["case"] for r in raw["faulty"]} | {c["case"] for c in raw["clean"]}):
        rows = [r for r in raw["faulty"] if r["spec"]["case"] == case]
        groups: dict[str, Any] = {}
        for kind in KINDS:
            sel = [r for r in rows if r["spec"]["kind"] == kind]
            if not sel:
                continue
            groups[kind] = _group(sel)
            if kind in ("bias", "drift"):
                for size in SIZES:
                    by = [r for r in sel if r["spec"]["size"] == size]
                    if by:
                        groups[f"{kind} {size:g}σ"] = _group(by)
        groups["all"] = _group(rows) if rows else None
        clean = [c for c in raw["clean"] if c["case"] == case]
        samples = sum(c["samples"] for c in clean)
        eps = sum(c["episodes"] for c in clean)
        out[case] = {"groups": groups, "false_alarms": {"episodes": eps, "samples": samples, "runs": len(clean),
                                                        "per_1e5": 1e5 * eps / samples if samples else None,
                                                        "runs_with_alarm": sum(c["episodes"] > 0 for c in clean)}}
    return out


def _f(x: float | None, fmt: str = "{:.0%}") -> str:
    return "-" if x is None else fmt.format(x)


def rate_table(rt: dict[str, Any], title: str) -> str:
    """Markdown: one row per case and group, then the false alarms per case."""
    lines = [f"#### {title}", "", "| case | faults | runs | detected | right channel | right kind | delay median / p95 [samples] | "
             "J/J₀ median / p95, FDI on | FDI off | FDI worse than off by > 2 % |", "|---|---|---|---|---|---|---|---|---|---|"]
    for case, v in rt.items():
        for name, g in v["groups"].items():
            if g is None:
                continue
            lines.append(f"| {case} | {name} | {g['runs']} | {_f(g['detected'])} | {_f(g['channel_ok'])} | {_f(g['kind_ok'])} | "
                         f"{_f(g['delay_median'], '{:.0f}')} / {_f(g['delay_p95'], '{:.0f}')} | "
                         f"{_f(g['J_ratio_median'], '{:.2f}')} / {_f(g['J_ratio_p95'], '{:.2f}')} | "
                         f"{_f(g['J_off_ratio_median'], '{:.2f}')} / {_f(g['J_off_ratio_p95'], '{:.2f}')} | {_f(g['worse_than_off'], '{:.1%}')} |")
    lines += ["", "| case | fault-free runs | samples | alarm episodes | per 10⁵ samples | runs with an alarm |", "|---|---|---|---|---|---|"]
    for case, v in rt.items():
        fa = v["false_alarms"]
        lines.append(f"| {case} | {fa['runs']} | {fa['samples']} | {fa['episodes']} | {_f(fa['per_1e5'], '{:.2f}')} | {fa['runs_with_alarm']} |")
    return "\n".join(lines) + "\n"


def write_rates(path: str | Path, raw: dict[str, Any]) -> None:
    """The rates and what was run as JSON (atomic), every run's outcome beside it (``.runs.json``), and the table (``.md``)."""
    p = Path(path)
    write_text(p, json.dumps({k: v for k, v in raw.items() if k not in ("faulty", "clean")}, indent=1, default=float) + "\n")
    write_text(p.with_suffix(".runs.json"), json.dumps({"faulty": raw["faulty"], "clean": raw["clean"]}, default=float) + "\n")
    write_text(p.with_suffix(".md"), rate_table(raw["rates"], f"{raw['model']}, family seed {raw['family_seed']}"))

