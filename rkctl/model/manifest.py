"""The manifest written next to generated C: what the kernels are and a content hash.

The manifest is the contract between the generator (``codegen``) and the runtime:
function names, argument order and shapes, units, θ names, ε, Ts, the CasADi
version, and a SHA-256 over the manifest and every source file. The runtime
recomputes the hash before building, so hand-edited or stale sources are
detected instead of silently compiled.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

__all__ = ["MANIFEST_NAME", "FORMAT", "FusedInfo", "Manifest", "ObjectsInfo", "SafetyInfo", "SignalInfo", "ParameterInfo", "content_hash", "dumps", "read_manifest"]

MANIFEST_NAME = "manifest.json"
FORMAT = 2


def _finite_or_none(v: float) -> float | None:
    return None if math.isinf(v) else v


def _none_to_inf(v: float | None, sign: float) -> float:
    return sign * math.inf if v is None else float(v)


def dumps(obj: Mapping[str, Any]) -> str:
    """Canonical JSON text (sorted keys, fixed indentation, trailing newline)."""
    return json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"


def content_hash(manifest: Mapping[str, Any], sources: Mapping[str, bytes]) -> str:
    """SHA-256 over the manifest (without its hash field) and the named sources."""
    h = hashlib.sha256()
    body = {k: v for k, v in manifest.items() if k != "content_hash"}
    h.update(dumps(body).encode())
    for name in sorted(sources):
        h.update(b"\0" + name.encode() + b"\0")
        h.update(sources[name])
    return h.hexdigest()


@dataclass(frozen=True)
class SignalInfo:
    """A named channel with unit and bounds, as read from the manifest.

    Attributes
    ----------
    name : str
        C identifier.
    unit : str
        Physical unit.
    lo, hi : float
        Bounds [unit] (``-inf``/``inf`` when unbounded).
    description : str
        One line.
    display : (str, float) or None
        The declared display unit of figures and the factor to it (``"display"`` in the manifest only when declared).
    """

    name: str
    unit: str
    lo: float
    hi: float
    description: str
    display: tuple[str, float] | None = field(default=None, kw_only=True)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "SignalInfo":
        disp = d.get("display")
        return cls(d["name"], d["unit"], _none_to_inf(d.get("lo"), -1.0), _none_to_inf(d.get("hi"), 1.0), d.get("description", ""),
                   display=(str(disp["unit"]), float(disp["scale"])) if disp else None)

    def to_dict(self) -> dict[str, Any]:
        out = {"name": self.name, "unit": self.unit, "lo": _finite_or_none(self.lo), "hi": _finite_or_none(self.hi), "description": self.description}
        if self.display is not None:
            out["display"] = {"unit": self.display[0], "scale": float(self.display[1])}
        return out


@dataclass(frozen=True)
class ParameterInfo(SignalInfo):
    """A plant parameter: nominal value, unit and admissible range.

    Attributes
    ----------
    name, unit, lo, hi, description
        As :class:`SignalInfo` (``lo``, ``hi``: the admissible range [unit]).
    value : float
        Nominal value [unit].
    display : (str, float) or None
        As :class:`SignalInfo` (parameters declare none).
    """

    value: float = 0.0

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "ParameterInfo":
        return cls(d["name"], d["unit"], _none_to_inf(d.get("lo"), -1.0), _none_to_inf(d.get("hi"), 1.0), d.get("description", ""), float(d["value"]))

    def to_dict(self) -> dict[str, Any]:
        out = super().to_dict()
        out["value"] = self.value
        return out


@dataclass(frozen=True)
class FusedInfo:
    """What the manifest says of the fused controller steps.

    Attributes
    ----------
    functions : dict
        Controller key (``narma_l2``, ``gpc``) -> exported C symbol.
    params : tuple of dict
        Blocks of the settings vector ``p``: ``name``, ``offset``, ``size``, ``unit``, ``description``.
    status : tuple of str
        Names of the entries of the status output.
    horizon, iterations, expand_about
        What the steps were generated for (fixed in the C).
    defaults : dict
        Default values of the C parameter struct, by field (floats; inf and NaN restored).
    """

    functions: Mapping[str, str]
    params: tuple[Mapping[str, Any], ...]
    status: tuple[str, ...]
    horizon: int
    iterations: int
    expand_about: str
    defaults: Mapping[str, Any]


@dataclass(frozen=True)
class ObjectsInfo:
    """What the manifest says of the object-mode steps (``<model>_objects.c``, :mod:`rkctl.codegen.object_trace`).

    Attributes
    ----------
    functions : dict
        Object key (``ekf_predict``, ``sensor_monitor``, ``ekf_update``, ``estimator``, ``narma_l2``, ``gpc``)
        -> its manifest entry (``symbol``, ``inputs``, ``outputs``: per-call values first, then settings).
    horizon, iterations, expand_about
        What the controller functions were generated for (fixed in the C) [samples, -, -].
    """

    functions: Mapping[str, Mapping[str, Any]]
    horizon: int
    iterations: int
    expand_about: str


@dataclass(frozen=True)
class SafetyInfo:
    """What the plant file declares a rig client does when it cannot control the plant (``Plant(safety=...)``).

    Attributes
    ----------
    fallback : {"safe", "hold"}
        For a sample that misses its deadline: ``"safe"`` sends :attr:`u_safe`,
        ``"hold"`` holds the last command that reached the plant in time.
    u_safe : tuple of float
        The safe input, one value per input, within the input bounds [input
        units]; also sent when a run stops (Ctrl-C, end of run).
    description : str
        One line: why this input is safe.
    lost_connection : {"safe", "hold"}
        The same choice for the samples of a lost connection (default: as ``fallback``).
    """

    fallback: str
    u_safe: tuple[float, ...]
    description: str = ""
    lost_connection: str = ""

    def __post_init__(self) -> None:
        if not self.lost_connection:
            object.__setattr__(self, "lost_connection", self.fallback)


@dataclass(frozen=True)
class Manifest:
    """Parsed ``manifest.json`` of one generated model.

    Attributes
    ----------
    directory : Path
        Folder holding the manifest and the C sources.
    model : str
        Model name (prefix of every exported C symbol).
    Ts : float
        Sample time [s].
    eps : float
        Smoothing width of the controller model [state units].
    kmax : int
        Largest prediction horizon with a generated kernel [samples].
    theta : tuple of str
        Names of the uncertain parameters, in kernel argument order.

    directory : Path
        (constructor) Folder holding the manifest and the C sources.
    document : mapping
        (constructor) The parsed ``manifest.json``; read it through the properties.
    """

    directory: Path
    document: Mapping[str, Any]  #: the parsed JSON; read it through the properties below
    #: the last verification: (size, mtime) of every source -> the digest it gave (a re-check of unchanged files is free)
    _verified: dict = field(default_factory=dict, compare=False, repr=False)
    #: the signal groups and parameters as parsed once (tuples of frozen records: what every run's set-up reads again)
    _parsed: dict = field(default_factory=dict, init=False, compare=False, repr=False)

    @property
    def model(self) -> str:
        return str(self.document["model"])

    @property
    def Ts(self) -> float:
        return float(self.document["Ts"])

    @property
    def eps(self) -> float:
        return float(self.document["eps"])

    @property
    def kmax(self) -> int:
        return int(self.document["kmax"])

    @property
    def theta(self) -> tuple[str, ...]:
        return tuple(self.document["theta"])

    def signals(self, group: str) -> tuple[SignalInfo, ...]:
        """``states``, ``inputs``, ``outputs`` or ``measurements``."""
        got = self._parsed.get(group)
        if got is None:
            got = self._parsed[group] = tuple(SignalInfo.from_dict(d) for d in self.document[group])
        return got

    @property
    def parameters(self) -> tuple[ParameterInfo, ...]:
        got = self._parsed.get("parameters")
        if got is None:
            got = self._parsed["parameters"] = tuple(ParameterInfo.from_dict(d) for d in self.document["parameters"])
        return got

    @property
    def theta_info(self) -> tuple[ParameterInfo, ...]:
        by_name = {p.name: p for p in self.parameters}
        return tuple(by_name[n] for n in self.theta)

    @property
    def description(self) -> str:
        """One line about the plant."""
        return str(self.document.get("description", ""))

    @property
    def casadi_version(self) -> str:
        """Version of CasADi that generated the C."""
        return str(self.document.get("casadi_version", "?"))

    @property
    def content_hash(self) -> str:
        """SHA-256 the generator recorded over the manifest and the sources."""
        return str(self.document.get("content_hash", ""))

    @property
    def plant_source(self) -> str | None:
        """The plant file the model was generated from (relative to the repository, or absolute), if recorded."""
        src = self.document.get("plant_source")
        return str(src) if src else None

    @property
    def parameter_sources(self) -> Mapping[str, Mapping[str, Any]]:
        """Per parameter, where its value came from: ``{"file": "plant file"}`` or the ``--parameters`` file
        (``file``, ``sha256``, ``plant_file_value``), as ``rkctl codegen --parameters`` recorded it."""
        recorded = self.document.get("parameter_sources") or {}
        return {p.name: dict(recorded.get(p.name, {"file": "plant file", "value": p.value})) for p in self.parameters}

    @property
    def kernels(self) -> Mapping[str, Mapping[str, Any]]:
        """Controller-model kernels: key -> ``{"symbol", "inputs", "outputs", ...}``."""
        return self.document["kernels"]

    @property
    def plant_kernels(self) -> Mapping[str, Mapping[str, Any]]:
        """True-plant kernels (``<model>_plant.c``): key -> kernel description."""
        return self.document["plant_kernels"]

    @property
    def n_sub_plant(self) -> int:
        """RK4 sub-steps per sample of the true-plant simulator."""
        return int(self.document["n_sub_plant"])

    @property
    def sources(self) -> Mapping[str, Mapping[str, str]]:
        """Source groups (``kernels``, ``plant``, ``controller``, ``objects``) -> ``{"c": file, "h": file}``."""
        return self.document["sources"]

    def has_group(self, group: str) -> bool:
        """Whether the source group ``group`` was generated."""
        return group in self.document.get("sources", {})

    @property
    def settings(self) -> Mapping[str, Any]:
        """The plant's declared settings, by name (:class:`rkctl.settings.Settings` resolves them)."""
        return self.document.get("settings", {}) or {}

    @property
    def scenarios(self) -> Mapping[str, Mapping[str, Any]]:
        """Declared scenarios by name (:func:`rkctl.sim.scenario_from_manifest` reads them)."""
        return self.document.get("scenarios") or {}

    @property
    def default_scenario(self) -> str | None:
        """Name of the scenario used when none is asked for."""
        return self.document.get("default_scenario")

    @property
    def faults(self) -> Mapping[str, Mapping[str, Any]]:
        """Declared faults by name (:mod:`rkctl.sim.faults` parses them)."""
        return self.document.get("faults") or {}

    @property
    def safety(self) -> SafetyInfo | None:
        """The declared safe behaviour for a real rig (:mod:`rkctl.rig`), or None when the plant declares none."""
        d = self.document.get("safety")
        if not d:
            return None
        return SafetyInfo(str(d["fallback"]), tuple(float(v) for v in d["u_safe"]), str(d.get("description", "")),
                          str(d.get("lost_connection") or d["fallback"]))

    @property
    def x_nominal(self) -> tuple[float, ...]:
        """Nominal operating point of the states [state units]."""
        return tuple(float(v) for v in self.document.get("x_nominal", ()))

    @property
    def slowest_samples(self) -> float:
        """The slowest stable time constant of the linearisation at the default scenario's start, in samples
        (``slowest_s`` / Ts; inf when no mode is stable or the manifest predates it)."""
        v = self.document.get("slowest_s")
        return math.inf if v is None else float(v) / float(self.document["Ts"])

    @property
    def u_nominal(self) -> tuple[float, ...]:
        """Nominal inputs [input units]."""
        return tuple(float(v) for v in self.document.get("u_nominal", ()))

    @property
    def controller(self) -> "FusedInfo | None":
        """The fused controller steps (``<model>_ctrl.c``), or None when not generated."""
        info = self.document.get("controller")
        if not info or not self.has_group("controller"):
            return None
        return FusedInfo(
            functions={k: str(v["symbol"]) for k, v in info["functions"].items()},
            params=tuple(info["params"]), status=tuple(info["status"]),
            horizon=int(info["horizon"]), iterations=int(info["iterations"]), expand_about=str(info["expand_about"]),
            defaults={k: [float(v) for v in vals] for k, vals in info.get("defaults", {}).items()},  # "inf"/"nan" in JSON
        )

    @property
    def objects(self) -> ObjectsInfo | None:
        """The object-mode steps (``<model>_objects.c``), or None when the model was generated without them."""
        info = self.document.get("objects")
        if not info or not self.has_group("objects"):
            return None
        return ObjectsInfo(functions=dict(info["functions"]), horizon=int(info["horizon"]),
                           iterations=int(info["iterations"]), expand_about=str(info["expand_about"]))

    @property
    def symbolic_model(self) -> Path | None:
        """The serialised CasADi Function ``(x, u, θ) -> (x⁺, y)`` of the controller model, if generated."""
        name = self.document.get("symbolic_model")
        return self.directory / name if name else None

    def source_bytes(self) -> dict[str, bytes]:
        """Every generated file the content hash covers, by name."""
        out: dict[str, bytes] = {}
        names = [f for group in self.document["sources"].values() for f in group.values()]
        if self.document.get("symbolic_model"):
            names.append(self.document["symbolic_model"])
        for fname in names:
            path = self.directory / fname
            if not path.is_file():
                raise FileNotFoundError(f"generated source {path} listed in the manifest is missing; run 'make codegen'")
            out[fname] = path.read_bytes()
        return out

    def verify(self) -> str:
        """Recompute the content hash; raise ``RuntimeError`` if the sources changed.

        The files' sizes and modification times are remembered with the digest: while
        they are unchanged, a second call returns it without reading and hashing again.
        """
        names = [f for group in self.document["sources"].values() for f in group.values()]
        if self.document.get("symbolic_model"):
            names.append(self.document["symbolic_model"])
        try:
            stamp = tuple((n, (s := (self.directory / n).stat()).st_size, s.st_mtime_ns) for n in names)
        except OSError:
            stamp = None  # a missing file: source_bytes() says which
        if stamp is not None and self._verified.get("stamp") == stamp:
            return self._verified["digest"]
        actual = content_hash(self.document, self.source_bytes())
        if actual != self.document.get("content_hash"):
            raise RuntimeError(
                f"generated sources in {self.directory} do not match their manifest hash "
                "(edited by hand or partly regenerated); run 'make codegen'"
            )
        self._verified.update(stamp=stamp, digest=actual)
        return actual


def read_manifest(directory: Path) -> Manifest:
    """Read and minimally check ``directory/manifest.json``."""
    path = Path(directory) / MANIFEST_NAME
    raw = json.loads(path.read_text())
    if raw.get("format") != FORMAT:
        raise RuntimeError(f"{path}: manifest format {raw.get('format')!r}, this rkctl reads format {FORMAT}; run 'make codegen'")
    return Manifest(Path(directory), raw)
