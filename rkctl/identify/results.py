"""What ``rkctl identify`` writes: the parameter file ``identified.json`` and the report ``report.md``.

``identified.json`` is what ``rkctl codegen PLANT.py --parameters identified.json``
reads: ``{"format": 1, "model", "parameters": {name: {"value", "unit", "se",
"interval", "interval_method", "identifiable"}}, ...}`` plus what the fit
saw and found (data files with their SHA-256, noise, initial states, fit %,
whiteness, correlations, identifiability). Every number is finite or null.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from rkctl.atomic import write_text
from rkctl.identify.identify import Identification

__all__ = ["FORMAT", "identified_document", "write_identified", "report_markdown", "read_parameters"]

#: Format of ``identified.json``.
FORMAT = 1


def _num(v: Any) -> Any:
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_num(x) for x in v]
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


def _sha(path: str) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def identified_document(r: Identification, data_files: list[str], validation_files: list[str]) -> dict:
    """The content of ``identified.json``.

    Parameters
    ----------
    r : Identification
        The result.
    data_files, validation_files : list of str
        The files it came from (recorded with their SHA-256).
    """
    plant, fit = r.source.plant, r.fit
    params = {}
    for row in r.table():
        params[row["name"]] = {
            "value": row["value"], "unit": row["unit"], "start": row["start"], "se": _num(row["se"]),
            "interval": _num(row["interval"]) if row["identifiable"] else None, "interval_gauss_newton": _num(row["interval_gn"]),
            "interval_method": r.interval_method, "identifiable": row["identifiable"], "at_bound": row["at_bound"],
        }
    idf = r.identifiability
    return {
        "format": FORMAT, "model": plant.name, "plant": r.source.label, "generator": "rkctl identify",
        "parameters": params,
        "fixed": {q.name: q.value for q in plant.parameters if q.name not in r.names},
        "data": [{"file": Path(f).name, "sha256": _sha(f), "samples": e.N} for f, e in zip(data_files, fit.experiments)],
        "validation": [{"file": Path(f).name, "sha256": _sha(f), "samples": v.experiment.N,
                        "fit_percent": dict(zip([s.name for s in plant.measurements], _num(v.fit_percent)))}
                       for f, v in zip(validation_files, r.validation)],
        "noise_sigma": dict(zip([s.name for s in plant.measurements], _num(fit.sigma))),
        "reduced_chi2": _num(r.gn.s2),
        "initial_states": [dict(zip([s.name for s in plant.states], _num(x))) for x in fit.x0],
        "estimation_fit_percent": [dict(zip([s.name for s in plant.measurements], _num(v.fit_percent))) for v in r.estimation],
        "whiteness_p": [dict(zip([s.name for s in plant.measurements], _num([w.p_value for w in v.whiteness]))) for v in r.estimation],
        "correlation": {"names": list(r.names), "matrix": _num(r.gn.corr)},
        "identifiability": {"rank": idf.rank, "unknowns": idf.n, "unidentifiable": list(idf.unidentifiable),
                            "poorly_determined": list(idf.poorly_determined),
                            "directions": [{**d, "combination": [[n, _num(w)] for n, w in d["combination"]],
                                            "singular_value": _num(d["singular_value"]), "relative_se": _num(d["relative_se"])}
                                           for d in idf.directions]},
        "solver": {"iterations": fit.iterations, "converged": fit.converged, "message": fit.message,
                   "seconds": _num(r.seconds), "eps": fit.model.eps},
    }


def write_identified(doc: dict, path: str | Path) -> Path:
    """Write ``identified.json`` atomically.

    Parameters
    ----------
    doc : dict
        :func:`identified_document`'s result.
    path : path
        The file.
    """
    return write_text(path, json.dumps(doc, indent=2, sort_keys=False, allow_nan=False) + "\n")


def read_parameters(path: str | Path) -> dict[str, float]:
    """The parameter values of a parameter file: ``identified.json`` or a plain ``{"name": value}`` [parameter units].

    Parameters
    ----------
    path : path
        The JSON file.

    Raises
    ------
    ValueError
        Not readable, not JSON, or a value that is not a finite number (the message names it).
    """
    p = Path(path)
    try:
        raw = json.loads(p.read_text())
    except OSError as exc:
        raise ValueError(f"--parameters: cannot read {p} ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise ValueError(f"--parameters: {p} is not JSON ({exc})") from None
    items = raw.get("parameters", raw) if isinstance(raw, dict) else None
    if not isinstance(items, dict) or not items:
        raise ValueError(f"--parameters: {p} must map parameter names to values (or be an rkctl identify result)")
    out = {}
    for name, v in items.items():
        val = v.get("value") if isinstance(v, dict) else v
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
            raise ValueError(f"--parameters: {p}: {name} must be a finite number, got {val!r}")
        out[str(name)] = float(val)
    return out


def _g(v: float) -> str:
    return "—" if v is None or not np.isfinite(v) else f"{v:.5g}"


def report_markdown(r: Identification, doc: dict, figures: list[str]) -> str:
    """A one-page report: estimates, intervals, correlations, fit, whiteness, identifiability.

    Parameters
    ----------
    r : Identification
        The result.
    doc : dict
        Its ``identified.json`` content.
    figures : list of str
        Figure file names to show.
    """
    plant = r.source.plant
    lines = [f"# Identification of {plant.name}", "", f"Plant: `{r.source.label}`. Data: " +
             ", ".join(f"`{d['file']}` ({d['samples']} samples)" for d in doc["data"]) + ".", ""]
    lines += _warnings(r)
    lines += ["| parameter | unit | start | estimate | se | 95 % interval (" + r.interval_method + ") | Gauss-Newton interval |",
              "|---|---|---:|---:|---:|---|---|"]
    for row in r.table():
        iv = f"[{_g(row['interval'][0])}, {_g(row['interval'][1])}]" if row["identifiable"] else "not identifiable"
        gi = f"[{_g(row['interval_gn'][0])}, {_g(row['interval_gn'][1])}]"
        lines.append(f"| {row['name']} | {row['unit']} | {_g(row['start'])} | {_g(row['value'])} | {_g(row['se'])} | {iv} | {gi} |")
    lines += ["", f"Reduced χ² s² = {r.gn.s2:.4g} (1 when the declared noise σ = "
              + ", ".join(f"{s.name} {v:.3g} {s.unit}" for s, v in zip(plant.measurements, r.fit.sigma))
              + " is the data's; the intervals are scaled by s). "
              f"Fit: {r.fit.iterations} Gauss-Newton iterations, {r.fit.seconds * 1e3:.0f} ms ({r.fit.message}).", ""]
    lines += _fit_table(r)
    lines += ["", "Correlations of the estimates:", "", "| | " + " | ".join(r.names) + " |", "|---|" + "---:|" * len(r.names)]
    for i, n in enumerate(r.names):
        lines.append(f"| {n} | " + " | ".join(_g(v) for v in r.gn.corr[i]) + " |")
    lines += [""] + [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def _warnings(r: Identification) -> list[str]:
    out = []
    for d in r.identifiability.directions:
        comb = " ".join(f"{w:+.2f}·{n}" for n, w in d["combination"])
        if d["structural"]:
            out.append(f"- **Not identifiable** from these data: the direction {comb} (relative change) has singular value "
                       f"{d['singular_value']:.2e} (rank {r.identifiability.rank} of {r.identifiability.n}); only the other "
                       "combinations are determined.")
        else:
            out.append(f"- Poorly determined: {comb} has relative standard error {d['relative_se']:.3g} (> 1).")
    for a, b, c in r.correlated(0.9):
        out.append(f"- {a} and {b} correlate at {c:+.3f}.")
    return out + ([""] if out else [])


def _fit_table(r: Identification) -> list[str]:
    names = [s.name for s in r.source.plant.measurements]
    lines = ["| data | " + " | ".join(f"fit {n} [%]" for n in names) + " | " + " | ".join(f"whiteness p {n}" for n in names) + " |",
             "|---|" + "---:|" * (2 * len(names))]
    for label, group in (("estimation", r.estimation), ("validation", r.validation)):
        for v in group:
            lines.append(f"| {label}: {v.experiment.name} | " + " | ".join(_g(x) for x in v.fit_percent) + " | "
                         + " | ".join(_g(w.p_value) for w in v.whiteness) + " |")
    return lines
