"""The variables of the plant and controller FMUs: names, kinds, units, start values.

Naming (``variableNamingConvention="structured"``):

* Plant signals and parameters keep their manifest names (``u1``, ``y1``,
  ``m1``, ``az13``). A name used in more than one group gets its group's
  prefix in every group where it appears (``y.h1`` and ``m.h1``); the
  prefixes are :data:`GROUP_PREFIX`.
* Per-state, per-input, ... settings are ``<setting>.<name>`` (``x0.h1``,
  ``lam.u1``, ``theta_hat.az13``), the states of the plant ``x.<state>``,
  covariance entries ``Q[i,j]``, ``P0[i,j]`` (1-based state indices), the
  reference preview ``r[k].<output>`` = r[n+k] for that output.

These names never clash with a manifest name, which is a C identifier.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any, Mapping, Sequence


__all__ = ["GROUP_PREFIX", "Variable", "FmuSpec", "plain_names", "c_double", "xml_double", "fmi_unit"]

#: Prefix of each group's plain names when they clash (see the module docstring).
GROUP_PREFIX = {"inputs": "u", "outputs": "y", "measurements": "m", "parameters": "p"}

#: kind -> (causality, variability or None for the type's default, initial, C code FMU_KIND_*)
_KINDS = {
    "input": ("input", None, None, 0),
    "fixed": ("parameter", "fixed", "exact", 1),
    "tunable": ("parameter", "tunable", "exact", 2),
    "output": ("output", None, "calculated", 3),
    "local": ("local", None, "calculated", 3),
    "constant": ("local", "constant", "exact", 4),
}


def plain_names(groups: Mapping[str, Sequence[str]], reserved: Sequence[str] = ()) -> dict[str, list[str]]:
    """FMU names of plain manifest names: the name, or ``<prefix>.<name>`` where it clashes.

    Parameters
    ----------
    groups : mapping
        Group (a key of :data:`GROUP_PREFIX`) -> manifest names, in order.
    reserved : sequence of str
        Other plain FMU names (``flags``, ``mu``, ...) a signal must not take.
    """
    count = Counter(reserved)
    for names in groups.values():
        count.update(names)
    return {g: [n if count[n] == 1 else f"{GROUP_PREFIX[g]}.{n}" for n in names] for g, names in groups.items()}


def fmi_unit(unit: str | None) -> str | None:
    """The FMI unit name of a manifest unit; dimensionless (``-``, ``1``, empty) has none."""
    return None if unit in (None, "", "-", "1") else unit


@dataclass(frozen=True)
class Variable:
    """One FMI scalar variable.

    Parameters
    ----------
    name : str
    kind : {"input", "fixed", "tunable", "output", "local", "constant"}
    description : str
    unit : str, optional
        Manifest unit (``-`` means dimensionless).
    start : float or int, optional
        Start value (required for inputs, parameters and constants).
    type : {"Real", "Integer"}
    discrete : bool
        Changes only at communication points (sampled controller outputs).
    lo, hi : float, optional
        ``min``/``max`` (infinite ones are left out).
    finite : bool
        The FMU rejects non-finite values in ``fmi2SetReal`` / ``fmi3SetFloat64``.
    depends : tuple of str, optional
        For outputs: names of the inputs it depends on at a communication point
        (``()``: none, ``None``: all).
    """

    name: str
    kind: str
    description: str
    unit: str | None = None
    start: float | int | None = None
    type: str = "Real"
    discrete: bool = False
    lo: float | None = None
    hi: float | None = None
    finite: bool = False
    depends: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValueError(f"variable {self.name}: unknown kind {self.kind!r}")
        if (self.start is None) != (self.kind in ("output", "local")):
            raise ValueError(f"variable {self.name}: a {self.kind} {'needs no' if self.start is not None else 'needs a'} start value")

    @property
    def causality(self) -> str:
        return _KINDS[self.kind][0]

    @property
    def variability(self) -> str:
        v = _KINDS[self.kind][1]
        if v is not None:
            return v
        return "discrete" if self.discrete or self.type != "Real" else "continuous"

    @property
    def initial(self) -> str | None:
        return _KINDS[self.kind][2]

    @property
    def c_kind(self) -> int:
        return _KINDS[self.kind][3]


@dataclass
class FmuSpec:
    """Everything one FMU is made of, before it is built.

    Attributes
    ----------
    identifier : str
        modelIdentifier = modelName = name of the shared library.
    description : str
    variables : list of Variable
        In ModelVariables order; value references count up per type in this order.
    groups : dict
        C macro suffix (``U`` for ``FMU_VR_U``) -> the first variable of the group.
    config : dict
        Further C macros for ``fmu_config.h`` (name -> replacement text).
    sources : dict
        File name in ``sources/`` -> path of the file to copy there.
    compile : list of str
        The files of ``sources/`` to compile (``SourceFiles``), in order.
    Ts : float
        Sample time [s].
    stop_time : float
        DefaultExperiment stopTime [s].
    max_samples : int
        Samples per ``DoStep``: 0 for any whole number, 1 for exactly one.
    fmi_version : {2, 3}
        The FMI version the FMU is built for (the variables are the same in both).
    """

    identifier: str
    description: str
    variables: list[Variable]
    groups: dict[str, str]
    config: dict[str, str]
    sources: dict[str, Any]
    compile: list[str]
    Ts: float
    stop_time: float
    max_samples: int
    fmi_version: int = 2

    def type_index(self) -> dict[str, int]:
        """Variable name -> position among the variables of its type (the index into the C arrays)."""
        counters: Counter[str] = Counter()
        out = {}
        for v in self.variables:
            out[v.name] = counters[v.type]
            counters[v.type] += 1
        names = [v.name for v in self.variables]
        dup = sorted(n for n, c in Counter(names).items() if c > 1)
        if dup:
            raise ValueError(f"FMU {self.identifier}: duplicate variable names {', '.join(dup)}")
        return out

    def type_base(self) -> dict[str, int]:
        """Type -> value reference of its first variable: FMI 2.0 counts each type from 0; FMI 3.0 value references are
        unique across types, 0 being the independent variable ``time``, then the Reals, then the Integers."""
        if self.fmi_version == 2:
            return {"Real": 0, "Integer": 0}
        return {"Real": 1, "Integer": 1 + len(self.of_type("Real"))}

    def value_references(self) -> dict[str, int]:
        """Variable name -> value reference in this FMI version (:meth:`type_base` + :meth:`type_index`)."""
        base = self.type_base()
        return {v.name: base[v.type] + i for v, i in zip(self.variables, self.type_index().values())}

    def of_type(self, type_: str) -> list[Variable]:
        return [v for v in self.variables if v.type == type_]


def finite_or_none(v: float) -> float | None:
    """``v`` if finite, else None (for min/max)."""
    return v if math.isfinite(v) else None


def c_double(v: float) -> str:
    """A double as C99 source: shortest round-trip digits, ``INFINITY``/``NAN`` from <math.h>."""
    v = float(v)
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "-INFINITY"
    return repr(v)


def xml_double(v: float) -> str:
    """A double as an XML Schema xs:double (``INF``, ``-INF``, ``NaN``), round-trip exact."""
    v = float(v)
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "INF" if v > 0 else "-INF"
    return repr(v)
