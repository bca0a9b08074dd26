"""A co-simulation FMU (FMI 2.0 or 3.0) as the true plant of a closed loop (needs FMPy).

:class:`FmuPlant` has the runtime's plant interface: ``reset(x0)``, ``read()``
for (y, m_true) at the current time, ``write(u)`` to apply u and advance one
sample Ts, ``t``, ``set_parameter`` and ``close``. It plays the part of
:class:`rkctl.sim.simulator.PlantSimulator` (``outputs`` / ``make_step``) with
the same order of operations: read the outputs at t_n, then apply u[n] over
[t_n, t_n + Ts) (clipped to the model's input bounds); a parameter given as a
function of t is evaluated at the middle of each sample. Variables are matched
to the model by name or by a mapping file (:mod:`rkctl.fmi.matching`).
"""

from __future__ import annotations

import math
import os
import shutil
import weakref
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence, Union

from rkctl.model.manifest import Manifest
from rkctl.model.store import load_manifest
from rkctl.fmi.archive import extract
from rkctl.fmi.matching import load_mapping
from rkctl.fmi.matching import match_variables
from rkctl.fmi.matching import read_fmu
from rkctl.fmi.slaves import open_slave

__all__ = ["FmuPlant"]

ParamValue = Union[float, Callable[[float], float]]


def _fmpy() -> Any:
    try:
        import fmpy
        import fmpy.fmi2
        import fmpy.fmi3
    except ImportError:
        raise ImportError("FmuPlant needs FMPy: pip install fmpy") from None
    return fmpy


def _number(value: object, what: str) -> float:
    v = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
    if not math.isfinite(v):
        raise ValueError(f"{what}: expected a finite number, got {value!r}")
    return v


class FmuPlant:
    """The true plant simulated by an FMU (FMI 2.0 or 3.0 co-simulation, through FMPy's ``FMU2Slave`` or ``FMU3Slave``).

    Parameters
    ----------
    path : path
        The ``.fmu`` file.
    manifest : Manifest, str or path
        The model the loop is built for (its inputs, outputs, measurements,
        states and parameters, by name, with units).
    Ts : float
        Sample time of the loop [s]: each :meth:`write` advances the FMU by Ts.
    mapping : path or mapping, optional
        Model name -> FMU variable name per group (:mod:`rkctl.fmi.matching`).
    params : mapping, optional
        Parameter values (constants, or functions of t [s] evaluated at the
        middle of each sample, which need a tunable FMU parameter).
    instance_name : str, optional

    Raises
    ------
    ValueError
        Missing or corrupt file, not FMI 2.0 or 3.0 co-simulation, or variables that
        cannot be matched (one message naming all of them).
    """

    def __init__(self, path: str | os.PathLike, manifest: Manifest | str | os.PathLike, *, Ts: float,
                 mapping: str | os.PathLike | Mapping[str, Any] | None = None,
                 params: Mapping[str, ParamValue] | None = None, instance_name: str | None = None):
        _fmpy()  # a clear ImportError without FMPy
        self.manifest = manifest if isinstance(manifest, Manifest) else load_manifest(manifest)
        self.Ts = _number(Ts, "Ts [s]")
        if self.Ts <= 0:
            raise ValueError(f"Ts: the sample time must be > 0 [s], got {Ts!r}")
        self.path = Path(path)
        self._fmu: Any = None
        md = read_fmu(self.path)
        maps = load_mapping(mapping)
        if params is not None and not isinstance(params, Mapping):
            raise ValueError(f"params: expected a mapping of parameter names to values or functions of t [s], got {type(params).__name__}")
        self._params: dict[str, ParamValue] = {}
        known = [p.name for p in self.manifest.parameters]
        for name, value in (params or {}).items():
            if name not in known:
                raise ValueError(f"params: unknown parameter {name!r} of model '{self.manifest.model}' (known: {', '.join(known)})")
            self._params[name] = value if callable(value) else _number(value, f"params: {name}")
        found, problems = match_variables(md, self.manifest, maps, used=self._params)
        if problems:
            raise ValueError(f"FMU {os.fspath(path)!r} as the plant of model '{self.manifest.model}': " + "; ".join(problems)
                             + " (map FMU variables with a mapping file, docs/fmi.md)")
        self._conv = found.pop("conversions")  # per group: (scale, offset), rkctl value = scale·FMU value + offset
        self._var = found
        slow = [v.name for name, v in zip(known, found["parameters"]) if callable(self._params.get(name)) and v.variability != "tunable"]
        if slow:
            raise ValueError(f"params: {', '.join(slow)} of FMU {self.path.name} are not tunable, so they cannot follow a function of t")
        self._vr = {g: [v.valueReference if v is not None else None for v in vs] for g, vs in found.items()}
        self._pindex = {name: i for i, name in enumerate(known)}
        self._inputs = self.manifest.signals("inputs")
        self._log: list[str] = []
        self._bufs: dict[str, tuple[Any, Any]] = {}
        self._active = False
        self._n = 0
        self.notes: list[str] = []
        self._unzip = os.fspath(extract(self.path))
        self._cleanup = weakref.finalize(self, shutil.rmtree, self._unzip, True)  # also if close() is never called
        try:
            self._fmu = open_slave(md, self._unzip, instance_name or f"{self.manifest.model}_plant", self._log)
            self._fn = self._fmu.names
            self._call(self._fn["instantiate"], self._fmu.instantiate)
            self.reset(None)
        except BaseException:
            self.close()
            raise

    # -- FMI plumbing ------------------------------------------------------------------
    def _call(self, what: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """Call FMPy; an FMI error becomes a RuntimeError carrying the FMU's own messages."""
        from fmpy.fmi1 import FMICallException

        del self._log[:]
        try:
            return fn(*args, **kwargs)
        except FMICallException as exc:
            detail = "; ".join(self._log) or str(exc)
            raise RuntimeError(f"FMU {self.path.name}: {what} failed at t = {self.t} s: {detail}") from None
        except Exception as exc:
            if what == self._fn["instantiate"]:  # FMPy raises a bare Exception; the FMU's log says why
                raise RuntimeError(f"FMU {self.path.name}: {what} failed: {'; '.join(self._log) or exc}") from None
            raise

    def _buffers(self, group: str) -> tuple[Any, Any]:
        """Preallocated ctypes arrays (value references, values) of a group: no new ctypes types per sample."""
        if group not in self._bufs:
            from ctypes import c_double, c_uint

            vrs = self._vr[group]
            self._bufs[group] = ((c_uint * len(vrs))(*vrs), (c_double * len(vrs))())
        return self._bufs[group]

    def _set(self, group: str, values: Sequence[float]) -> None:
        vr, buf = self._buffers(group)
        buf[:] = [(v - b) / a for v, (a, b) in zip(values, self._conv[group])]
        self._call(self._fn["set"], self._fmu.set, vr, buf, len(vr))

    def _get(self, group: str) -> list[float]:
        vr, buf = self._buffers(group)
        self._call(self._fn["get"], self._fmu.get, vr, buf, len(vr))
        return [a * v + b for v, (a, b) in zip(buf[:], self._conv[group])]

    def _apply_params(self, t: float, *, callables_only: bool) -> None:
        vrs, vals = [], []
        for name, value in self._params.items():
            if callables_only and not callable(value):
                continue
            v = _number(value(t), f"params: {name}(t={t} s)") if callable(value) else value
            a, b = self._conv["parameters"][self._pindex[name]]
            vrs.append(self._vr["parameters"][self._pindex[name]])
            vals.append((v - b) / a)
        if vrs:
            self._call(self._fn["set"], self._fmu.set_list, vrs, vals)

    # -- the plant protocol -------------------------------------------------------------
    @property
    def t(self) -> float:
        """Current time [s]."""
        return self._n * self.Ts

    @property
    def variables(self) -> dict[str, dict[str, str | None]]:
        """The FMU variable matched to each model name, per group (None: not found)."""
        sig = {g: (self.manifest.parameters if g == "parameters" else self.manifest.signals("states" if g in ("x0", "states") else g))
               for g in self._var}
        return {g: {s.name: (v.name if v is not None else None) for s, v in zip(sig[g], vs)} for g, vs in self._var.items()}

    def reset(self, x0: Sequence[float] | None = None) -> None:
        """Back to t = 0 with the initial state x0 [state units] (None: the FMU's start values).

        An FMU without start-state parameters (``x0.<state>``, or mapped under
        ``"x0"``) starts from its own initial state; :attr:`notes` says so.
        """
        if self._active:
            self._call(self._fn["reset"], self._fmu.reset)
        self._active = False
        self._n = 0
        self._call(self._fn["start"], self._fmu.start, 0.0)
        if x0 is not None:
            states = self.manifest.signals("states")
            if len(x0) != len(states):
                raise ValueError(f"x0: expected {len(states)} values ({', '.join(s.name for s in states)}), got {len(x0)}")
            vals = [_number(v, f"x0: {s.name} [{s.unit}]") for v, s in zip(x0, states)]
            for v, s in zip(vals, states):
                if not s.lo <= v <= s.hi:
                    raise ValueError(f"x0: {s.name} = {v} [{s.unit}] lies outside its bounds [{s.lo}, {s.hi}]")
            missing = [f"x0.{s.name}" for s, vr in zip(states, self._vr["x0"]) if vr is None]
            if missing:  # its own initial state: the loop's estimate starts from the first readings, as at any first sample
                note = (f"FMU {self.path.name} has no start-state parameter for {', '.join(missing)}: it runs from its own initial "
                        "state, not the scenario's x0 (map them under \"x0\" to set it)")
                if note not in self.notes:
                    self.notes.append(note)
            else:
                self._set("x0", vals)
        self._apply_params(0.0, callables_only=False)
        self._apply_params(0.5 * self.Ts, callables_only=True)
        self._call(self._fn["enter_init"], self._fmu.enter_init)
        self._call(self._fn["exit_init"], self._fmu.exit_init)
        self._active = True

    def read(self) -> tuple[list[float], list[float]]:
        """(y, m_true): controlled outputs and noise-free measurements at :attr:`t`."""
        y, m = self._get("outputs"), self._get("measurements")
        return y, m

    @property
    def x(self) -> list[float] | None:
        """True state at :attr:`t`, where the FMU exposes it (``x.<state>`` or mapped), else None."""
        if any(vr is None for vr in self._vr["states"]):
            return None
        return self._get("states")

    def write(self, u: Sequence[float]) -> None:
        """Apply u [input units] over [t, t + Ts) (clipped to the input bounds) and advance one sample."""
        if len(u) != len(self._inputs):
            raise ValueError(f"u: expected {len(self._inputs)} inputs ({', '.join(s.name for s in self._inputs)}), got {len(u)}")
        uu = []
        for v, s in zip(u, self._inputs):
            v = float(v)
            if not math.isfinite(v):
                raise ValueError(f"u: non-finite actuator command {v} for {s.name} [{s.unit}]")
            uu.append(min(max(v, s.lo), s.hi))
        self._set("inputs", uu)
        self._apply_params(self.t + 0.5 * self.Ts, callables_only=True)
        stop = self._call(self._fn["step"], self._fmu.step, self.t, self.Ts)
        if stop is not None:
            raise RuntimeError(f"FMU {self.path.name}: {self._fn['step']} at t = {self.t} s: {stop}")
        self._n += 1

    def parameter(self, name: str, t: float) -> float:
        """The value of plant parameter ``name`` at time t [s]: as set, else the FMU's start value, else the model's nominal one."""
        if name not in self._pindex:
            raise ValueError(f"parameter: unknown parameter {name!r} of model '{self.manifest.model}'")
        value = self._params.get(name)
        if value is not None:
            return float(value(t)) if callable(value) else float(value)
        var = self._var["parameters"][self._pindex[name]]
        start = getattr(var, "start", None) if var is not None else None
        try:
            a, b = self._conv["parameters"][self._pindex[name]]
            return a * float(start) + b
        except (TypeError, ValueError):
            return float(self.manifest.parameters[self._pindex[name]].value)

    def set_parameter(self, name: str, value: ParamValue) -> None:
        """Set a plant parameter [its unit] from now on: a constant, or a function of t [s] (tunable FMU parameters only)."""
        if name not in self._pindex:
            raise ValueError(f"set_parameter: unknown parameter {name!r} of model '{self.manifest.model}'")
        var = self._var["parameters"][self._pindex[name]]
        if var is None:
            raise ValueError(f"set_parameter: FMU {self.path.name} has no variable for parameter {name!r} (map it under \"parameters\")")
        if (self._active or callable(value)) and var.variability != "tunable":
            raise ValueError(f"set_parameter: {var.name} is a {var.variability} parameter of FMU {self.path.name}: it can only be "
                             "given as a constant in params= (applied at reset())")
        self._params[name] = value if callable(value) else _number(value, f"set_parameter: {name}")
        if self._active and not callable(value):
            a, b = self._conv["parameters"][self._pindex[name]]
            self._call(self._fn["set"], self._fmu.set_list, [var.valueReference], [(self._params[name] - b) / a])

    def close(self) -> None:
        """Free the FMU instance and its unzipped files (idempotent)."""
        fmu, self._fmu = self._fmu, None
        try:
            if fmu is not None:
                try:
                    if self._active:
                        fmu.terminate()
                finally:
                    fmu.free()  # also unloads the library
        finally:
            self._active = False
            cleanup = getattr(self, "_cleanup", None)
            if cleanup is not None:
                cleanup()

    def __enter__(self) -> "FmuPlant":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
