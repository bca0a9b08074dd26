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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

__all__ = ["MANIFEST_NAME", "FORMAT", "Manifest", "SignalInfo", "content_hash", "dumps", "read_manifest"]

MANIFEST_NAME = "manifest.json"
FORMAT = 1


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
    """A named channel with unit and bounds, as read from the manifest."""

    name: str
    unit: str
    lo: float
    hi: float
    description: str

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "SignalInfo":
        return cls(d["name"], d["unit"], _none_to_inf(d.get("lo"), -1.0), _none_to_inf(d.get("hi"), 1.0), d.get("description", ""))

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "unit": self.unit, "lo": _finite_or_none(self.lo), "hi": _finite_or_none(self.hi), "description": self.description}


@dataclass(frozen=True)
class ParameterInfo(SignalInfo):
    """A plant parameter: nominal value, unit and admissible range."""

    value: float = 0.0

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "ParameterInfo":
        return cls(d["name"], d["unit"], _none_to_inf(d.get("lo"), -1.0), _none_to_inf(d.get("hi"), 1.0), d.get("description", ""), float(d["value"]))

    def to_dict(self) -> dict[str, Any]:
        out = super().to_dict()
        out["value"] = self.value
        return out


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
    """

    directory: Path
    raw: Mapping[str, Any]

    @property
    def model(self) -> str:
        return str(self.raw["model"])

    @property
    def Ts(self) -> float:
        return float(self.raw["Ts"])

    @property
    def eps(self) -> float:
        return float(self.raw["eps"])

    @property
    def kmax(self) -> int:
        return int(self.raw["kmax"])

    @property
    def theta(self) -> tuple[str, ...]:
        return tuple(self.raw["theta"])

    def signals(self, group: str) -> tuple[SignalInfo, ...]:
        """``states``, ``inputs``, ``outputs`` or ``measurements``."""
        return tuple(SignalInfo.from_dict(d) for d in self.raw[group])

    @property
    def parameters(self) -> tuple[ParameterInfo, ...]:
        return tuple(ParameterInfo.from_dict(d) for d in self.raw["parameters"])

    @property
    def theta_info(self) -> tuple[ParameterInfo, ...]:
        by_name = {p.name: p for p in self.parameters}
        return tuple(by_name[n] for n in self.theta)

    def source_bytes(self) -> dict[str, bytes]:
        out: dict[str, bytes] = {}
        for group in self.raw["sources"].values():
            for fname in group.values():
                path = self.directory / fname
                if not path.is_file():
                    raise FileNotFoundError(f"generated source {path} listed in the manifest is missing; run 'make codegen'")
                out[fname] = path.read_bytes()
        return out

    def verify(self) -> str:
        """Recompute the content hash; raise ``RuntimeError`` if the sources changed."""
        actual = content_hash(self.raw, self.source_bytes())
        if actual != self.raw.get("content_hash"):
            raise RuntimeError(
                f"generated sources in {self.directory} do not match their manifest hash "
                "(edited by hand or partly regenerated); run 'make codegen'"
            )
        return actual


def read_manifest(directory: Path) -> Manifest:
    """Read and minimally check ``directory/manifest.json``."""
    path = Path(directory) / MANIFEST_NAME
    raw = json.loads(path.read_text())
    if raw.get("format") != FORMAT:
        raise RuntimeError(f"{path}: manifest format {raw.get('format')!r}, this rkctl reads format {FORMAT}; run 'make codegen'")
    return Manifest(Path(directory), raw)
