"""Every value a closed loop is configured with, declared once: one row each.

A :class:`Row` gives a value's name, default, unit, check and one-line doc,
and where it goes:

- **Python**: the object classes that read it (``uses``): the RK-EKF, the
  sensor monitor, the estimator, the controllers, the baselines.
  :class:`rkctl.settings.Settings` has one checked attribute per setting row;
  a class built by hand takes the same names as keyword arguments.
- **C**: a field of the embedded library's ``<model>_ctrl_params`` struct
  (``c``: its check and error code). The generator writes the struct, its
  defaults, its checks and the packing of the fused step's settings vector
  ``p`` from these rows (:mod:`rkctl.codegen.params_c`); :data:`P_BLOCKS` says
  how each block of ``p`` is computed from the struct's fields, once for
  Python (:func:`rkctl.settings.targets.pack_p`) and once for C.
- **FMU**: a parameter of the controller FMU (``fmu``: tunable or fixed).
- **CLI**: ``rkctl run --set NAME=VALUE`` (every setting row).
- **docs**: the table of ``docs/settings.md`` (:func:`rkctl.settings.targets.markdown_table`).

Most rows are settings (``kind="setting"``). Four other kinds of value reach
the C struct and the FMU too, and are rows here for that reason only: the
initial conditions ``x0`` and ``u_init`` (``initial``: given when a loop
starts), the actuator limits ``u_lo``, ``u_hi`` (``plant``: the declared
input bounds) and the plausible measurement range ``meas_lo``, ``meas_hi``
(``derived`` from ``range_margin`` and the declared bounds).

Units are templates: ``{x}``, ``{u}``, ``{y}``, ``{m}``, ``{th}`` stand for
the model's state, input, output, measurement and parameter units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable, Mapping, NamedTuple

import rkctl.settings.checks as ck
from rkctl.algebra.fdi import SETTINGS as FDI_SETTINGS
from rkctl.settings.signals import SHAPES, ModelSignals

#: The estimator presets (:mod:`rkctl.settings.presets`).
ESTIMATORS = ("derived", "paper")

__all__ = ["ESTIMATORS", "REQUIRED", "Row", "CCheck", "CheckContext", "ROWS", "SETTINGS", "C_FIELDS", "PBlock", "P_BLOCKS", "row",
           "FDI_ROWS", "KINDS", "CONSUMERS", "C_CHECKS", "P_PACKS"]


class _Required:
    """A row without a runtime default: the plant file or the caller must give it."""

    def __repr__(self) -> str:
        return "REQUIRED"


#: The default of a row that has none.
REQUIRED: Any = _Required()

#: What a row is (see the module docstring).
KINDS = ("setting", "initial", "plant", "derived")
#: Who reads a setting in Python.
CONSUMERS = ("ekf", "monitor", "estimator", "controller", "step", "pi", "nmpc")
#: The C checks a struct field can have (:mod:`rkctl.codegen.params_c` writes each):
#: ``cov`` finite, symmetric, positive definite; ``pos`` finite and > 0; ``nonneg`` finite and >= 0;
#: ``unit`` in (0, 1]; ``gate`` 0 (off) or finite and > 0; ``rate`` > 0 (inf allowed); ``finite``;
#: ``count0`` / ``count1`` whole numbers in [0 or 1, 1e9]; ``ge:F`` >= field F (NaN fails);
#: ``finite_ge:F`` finite and >= F; ``within:F:G`` finite and in [F, G]; ``none`` no check of its own.
C_CHECKS = ("cov", "pos", "nonneg", "unit", "gate", "rate", "finite", "count0", "count1", "ge", "finite_ge", "within", "none")


class CheckContext(NamedTuple):
    """What a row's check sees: the model and the values set so far (by name)."""

    signals: ModelSignals
    values: Mapping[str, Any]


@dataclass(frozen=True)
class CCheck:
    """A row's field in the C ``<model>_ctrl_params`` struct: how the library checks it.

    Attributes
    ----------
    kind : str
        One of :data:`C_CHECKS`, with its argument fields (``ge:theta_lo``).
    code : int
        Its ``RKCTL_ERR_<NAME>`` error code (< 0), returned by ``<model>_ctrl_init``.
    text : str
        What a valid value is, for messages (the FMU logs it).
    error : str
        The error's name where it is not the field's (a pair of bounds shares one: ``THETA_BOUNDS``).
    """

    kind: str
    code: int
    text: str
    error: str = ""


@dataclass(frozen=True)
class Row:
    """One value of a loop's configuration (see the module docstring).

    Attributes
    ----------
    name : str
        Its one spelling: Python attribute, keyword, C field, FMU parameter stem, CLI key.
    kind : str
        One of :data:`KINDS`.
    shape : str
        One of :data:`rkctl.settings.signals.SHAPES`.
    unit : str
        Unit template (``({x})^2``).
    doc : str
        One line: what it is and its valid values.
    default : object or callable
        The runtime default, ``signals -> value`` where it depends on the model, or :data:`REQUIRED`.
    check : callable or None
        ``check(value, CheckContext) -> value`` (normalised), raising ``ValueError`` naming the row and its unit.
    uses : tuple of str
        Python consumers (:data:`CONSUMERS`).
    c : CCheck or None
        Its field of the C struct, or None (Python only).
    fmu : {"tunable", "fixed"} or None
        Its controller-FMU parameters (None: not exposed).
    none_is_value : bool
        ``None`` is a value of the setting (``gate_sigma``: off), not "not set".
    """

    name: str
    kind: str
    shape: str
    unit: str
    doc: str
    default: Any = REQUIRED
    check: Callable[[Any, CheckContext], Any] | None = None
    uses: tuple[str, ...] = ()
    c: CCheck | None = None
    fmu: str | None = None
    none_is_value: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS or self.shape not in SHAPES or not set(self.uses) <= set(CONSUMERS):
            raise ValueError(f"settings row {self.name!r}: kind, shape or uses not known")
        if self.c is not None and self.c.kind.split(":")[0] not in C_CHECKS:
            raise ValueError(f"settings row {self.name!r}: C check {self.c.kind!r} not known")
        if self.fmu not in (None, "tunable", "fixed") or (self.fmu and self.c is None):
            raise ValueError(f"settings row {self.name!r}: an FMU parameter needs a C field")

    @property
    def c_error(self) -> str:
        """The C macro of the row's error code: ``RKCTL_ERR_<NAME>``."""
        return "RKCTL_ERR_" + ((self.c.error if self.c is not None else "") or self.name.upper())

    def default_for(self, signals: ModelSignals) -> Any:
        """The row's default for a model (:data:`REQUIRED` if it has none)."""
        return self.default(signals) if callable(self.default) else self.default

    def unit_for(self, signals: ModelSignals) -> str:
        """The unit, in the model's units."""
        return signals.format_unit(self.unit)


# --------------------------------------------------------------------------- the checks, by row
def _cov(name: str) -> Callable[[Any, CheckContext], list[float]]:
    def check(value: Any, cx: CheckContext) -> list[float]:
        s = cx.signals
        unit = f"{s.units()['x']}^2"
        flat = ck.as_covariance(value, len(s.states), name, unit)
        ck.check_covariance_scale(flat, s.states, name, unit)
        return flat
    return check


def _meas_var(value: Any, cx: CheckContext) -> list[float]:
    s = cx.signals
    R = ck.as_diagonal(value, len(s.measurements), "R", f"{s.units()['m']}^2")
    ck.check_variance_scale(R, s.measurements)
    return R


def _bound(j: int) -> Callable[[Any, CheckContext], list[float]]:
    def check(value: Any, cx: CheckContext) -> list[float]:
        info = cx.signals.theta_info
        pair = [cx.values.get("theta_lo", [p.lo for p in info]), cx.values.get("theta_hi", [p.hi for p in info])]
        pair[j] = value
        return ck.check_theta_bounds(pair[0], pair[1], info, ("theta_lo", "theta_hi")[j])[j]
    return check


def _theta0(value: Any, cx: CheckContext) -> list[float]:
    info = cx.signals.theta_info
    return ck.check_theta0(value, info, cx.values.get("theta_lo", [p.lo for p in info]), cx.values.get("theta_hi", [p.hi for p in info]))


def _plain(fn: Callable[..., Any], *args: Any, **kw: Any) -> Callable[[Any, CheckContext], Any]:
    return lambda value, cx: fn(value, *args, **kw)


def _fdi_sigma(name: str, allow_inf: bool) -> Callable[[Any, CheckContext], float]:
    return _plain(ck.check_fdi_sigma, name, allow_inf=allow_inf)


def _fdi_samples(name: str, minimum: int) -> Callable[[Any, CheckContext], int]:
    return _plain(ck.check_fdi_samples, name, minimum=minimum)


_SAMPLES = "a whole number of samples"
#: ROWS, in order: the order of the C struct, of the FMU parameters and of the docs table.
ROWS: tuple[Row, ...] = (
    # -- RK-EKF (eq. 19-28)
    Row("Q", "setting", "states2", "({x})^2", "EKF process noise covariance, symmetric positive definite",
        check=_cov("Q"), uses=("ekf",), c=CCheck("cov", -10, "Q must be finite, symmetric and positive definite"), fmu="tunable"),
    Row("R", "setting", "meas", "({m})^2", "EKF measurement noise variances, one per channel (R is diagonal), > 0",
        check=_meas_var, uses=("ekf", "monitor"), c=CCheck("pos", -11, "every R must be finite and > 0"), fmu="tunable"),
    Row("P0", "setting", "states2", "({x})^2", "EKF initial covariance, symmetric positive definite",
        check=_cov("P0"), uses=("ekf",), c=CCheck("cov", -12, "P0 must be finite, symmetric and positive definite"), fmu="fixed"),
    Row("gate_sigma", "setting", "scalar", "innovation standard deviations",
        "EKF innovation gate: a channel whose innovation exceeds it is not used (None: no gate; the C struct's 0)",
        default=None, check=_plain(ck.check_gate_sigma), uses=("ekf",), none_is_value=True,
        c=CCheck("gate", -19, "gate_sigma must be 0 (no gate) or finite and > 0", "GATE"), fmu="tunable"),
    Row("range_margin", "setting", "scalar", "fraction of the range",
        "plausible range of a measurement or state: its declared bounds widened by this fraction of their span on each side",
        default=0.25, check=_plain(ck.check_range_margin), uses=("ekf",)),
    Row("meas_lo", "derived", "meas", "{m}", "plausible measurement range, lower end (a value below is not used)",
        c=CCheck("none", -18, "meas_lo must be <= meas_hi (and not NaN)", "MEAS_RANGE"), fmu="tunable"),
    Row("meas_hi", "derived", "meas", "{m}", "plausible measurement range, upper end",
        c=CCheck("ge:meas_lo", -18, "meas_lo must be <= meas_hi (and not NaN)", "MEAS_RANGE"), fmu="tunable"),
    # -- RK parameter estimator (eq. 29-33)
    Row("theta_lo", "setting", "theta", "{th}", "lower bounds of the parameter estimates (default: the declared ranges)",
        default=lambda s: [p.lo for p in s.theta_info], check=_bound(0), uses=("estimator",),
        c=CCheck("none", -14, "theta_lo must be <= theta_hi (and not NaN)", "THETA_BOUNDS"), fmu="tunable"),
    Row("theta_hi", "setting", "theta", "{th}", "upper bounds of the parameter estimates (default: the declared ranges)",
        default=lambda s: [p.hi for p in s.theta_info], check=_bound(1), uses=("estimator",),
        c=CCheck("ge:theta_lo", -14, "theta_lo must be <= theta_hi (and not NaN)", "THETA_BOUNDS"), fmu="tunable"),
    Row("theta0", "setting", "theta", "{th}", "initial parameter estimate, within [theta_lo, theta_hi]",
        check=_theta0, uses=("estimator", "pi"), c=CCheck("within:theta_lo:theta_hi", -15, "theta0 must be finite and within [theta_lo, theta_hi]"),
        fmu="fixed"),
    Row("estimator", "setting", "scalar", "-",
        "estimator preset: 'derived' (scale-free; R, P0 and delta from the declared noise and ranges) or 'paper' "
        "(the paper's eq. 29 on raw units with the plant's values: the reproduction)", default="derived",
        check=_plain(ck.check_choice, "estimator", ESTIMATORS), uses=("ekf", "estimator")),
    Row("mu", "setting", "scalar", "-", "estimator step size, in (0, 1]", default=0.5, check=_plain(ck.check_step_size),
        uses=("estimator",), c=CCheck("unit", -20, "mu must be in (0, 1]"), fmu="tunable"),
    Row("delta", "setting", "scalar", "-", "estimator regularisation of the scaled J0'J0, >= 0 (raw (x/th)^2 when the scales are 1)",
        default=5e-7, check=_plain(ck.check_nonnegative, "delta", "-", "regularisation"), uses=("estimator",),
        c=CCheck("nonneg", -21, "delta must be finite and >= 0"), fmu="tunable"),
    Row("hold_tol", "setting", "scalar", "-", "hold a parameter while the scaled (J0'J0)_jj is below this (unobservable), >= 0",
        default=1e-9, check=_plain(ck.check_nonnegative, "hold_tol", "-", ""), uses=("estimator",),
        c=CCheck("nonneg", -22, "hold_tol must be finite and >= 0"), fmu="tunable"),
    Row("x_scale", "setting", "states", "{x}", "estimator state scales: the error is taken in units of these (default: the declared ranges; 1: raw)",
        default=lambda s: ck.spans(s.states), check=lambda v, cx: ck.check_scales(v, cx.signals.states, "x_scale"), uses=("estimator",),
        c=CCheck("pos", -38, "every x_scale must be finite and > 0"), fmu="tunable"),
    Row("theta_scale", "setting", "theta", "{th}", "estimator parameter scales: the step is taken in units of these (default: the declared ranges; 1: raw)",
        default=lambda s: ck.spans(s.theta_info), check=lambda v, cx: ck.check_scales(v, cx.signals.theta_info, "theta_scale"),
        uses=("estimator",), c=CCheck("pos", -39, "every theta_scale must be finite and > 0"), fmu="tunable"),
    # -- RK-NARMA-L2 / RK-GPC (eq. 5-10, 37-42)
    Row("horizon", "setting", "scalar", "samples", "prediction horizon K, >= 1 (fixed in the generated steps)", default=1,
        check=_plain(ck.check_horizon_any), uses=("controller", "step", "nmpc")),
    Row("iterations", "setting", "scalar", "-", f"Gauss-Newton iterations per sample, 1..{ck.MAX_ITERATIONS} (fixed in the generated steps)",
        default=1, check=_plain(ck.check_iterations), uses=("controller", "step")),
    Row("expand_about", "setting", "scalar", "-", "NARMA-L2 Taylor point: 'zero' (eq. 5) or 'previous' (u[n-1]) (fixed in the generated steps)",
        default="zero", check=_plain(ck.check_expand_about), uses=("controller", "step")),
    Row("lam", "setting", "inputs", "({y/u})^2", "move penalties lambda_r of objective (37), one per input, > 0",
        check=lambda v, cx: ck.as_penalty(v, len(cx.signals.inputs), cx.signals.inputs), uses=("controller", "nmpc"),
        c=CCheck("pos", -23, "every lam must be finite and > 0"), fmu="tunable"),
    Row("y_scale", "setting", "outputs", "{y}",
        "output scales s_q of objective (37), weights 1/s_q^2 (default: 1 when the outputs share a unit, else their declared ranges)",
        default=lambda s: ck.default_output_scales(s.outputs), check=lambda v, cx: ck.check_output_scales(v, cx.signals.outputs),
        uses=("controller", "nmpc"), c=CCheck("pos", -24, "every y_scale must be finite and > 0"), fmu="tunable"),
    Row("du_max", "setting", "inputs", "{u} per sample", "input rate limits |u[n] - u[n-1]|, > 0 (inf: none)",
        default=lambda s: [math.inf] * len(s.inputs), check=lambda v, cx: ck.check_rate_limits(v, cx.signals.inputs),
        uses=("controller", "pi", "nmpc"), c=CCheck("rate", -25, "every du_max must be > 0 (inf: no limit)")),
    Row("u_lo", "plant", "inputs", "{u}", "actuator lower limits: every command is clipped (the declared input bounds)",
        c=CCheck("finite", -16, "u_lo and u_hi must be finite with u_lo <= u_hi", "U_BOUNDS"), fmu="tunable"),
    Row("u_hi", "plant", "inputs", "{u}", "actuator upper limits",
        c=CCheck("finite_ge:u_lo", -16, "u_lo and u_hi must be finite with u_lo <= u_hi", "U_BOUNDS"), fmu="tunable"),
    # -- initial conditions of a loop
    Row("x0", "initial", "states", "{x}", "initial estimate where the first measurement gives none",
        c=CCheck("finite", -13, "x0 must be finite"), fmu="fixed"),
    Row("u_init", "initial", "inputs", "{u}", "u[-1], the command before the first sample, within [u_lo, u_hi]",
        c=CCheck("within:u_lo:u_hi", -17, "u_init must be finite and within [u_lo, u_hi]"), fmu="fixed"),
    # -- sensor fault detection, isolation and accommodation (rkctl.algebra.fdi)
    Row("fdi_k", "setting", "scalar", "innovation standard deviations",
        "sensor FDI: CUSUM reference value k, half the smallest shift to detect, finite >= 0", default=1.0,
        check=_fdi_sigma("fdi_k", False), uses=("monitor",), c=CCheck("nonneg", -26, "fdi_k must be finite and >= 0"), fmu="tunable"),
    Row("fdi_h", "setting", "scalar", "innovation standard deviations",
        "sensor FDI: CUSUM alarm threshold h, > 0 (inf: no CUSUM)", default=40.0,
        check=_fdi_sigma("fdi_h", True), uses=("monitor",), c=CCheck("rate", -27, "fdi_h must be > 0 (inf: no CUSUM)"), fmu="tunable"),
    Row("fdi_flat", "setting", "scalar", "samples", "sensor FDI: unchanged readings in a row that mark a channel stuck (0: off)",
        default=10, check=_fdi_samples("fdi_flat", 0), uses=("monitor",), c=CCheck("count0", -28, f"fdi_flat must be {_SAMPLES} >= 0"),
        fmu="tunable"),
    Row("fdi_dropout", "setting", "scalar", "samples", "sensor FDI: missing values in a row that mark a dropout, >= 1",
        default=3, check=_fdi_samples("fdi_dropout", 1), uses=("monitor",), c=CCheck("count1", -29, f"fdi_dropout must be {_SAMPLES} >= 1"),
        fmu="tunable"),
    Row("fdi_bias_samples", "setting", "scalar", "samples", "sensor FDI: samples over which an offset is estimated before it is corrected, >= 1",
        default=30, check=_fdi_samples("fdi_bias_samples", 1), uses=("monitor",),
        c=CCheck("count1", -30, f"fdi_bias_samples must be {_SAMPLES} >= 1"), fmu="tunable"),
    Row("fdi_recover", "setting", "scalar", "samples", "sensor FDI: good samples in a row that clear a stuck channel (a dropped-out one: fdi_dropout), >= 1",
        default=30, check=_fdi_samples("fdi_recover", 1), uses=("monitor",), c=CCheck("count1", -31, f"fdi_recover must be {_SAMPLES} >= 1"),
        fmu="tunable"),
    Row("fdi_quiet", "setting", "scalar", "samples", "sensor FDI: quiet samples (no alarm anywhere) that clear the model-mismatch flag, >= 1",
        default=300, check=_fdi_samples("fdi_quiet", 1), uses=("monitor",), c=CCheck("count1", -32, f"fdi_quiet must be {_SAMPLES} >= 1"),
        fmu="tunable"),
    Row("fdi_startup", "setting", "scalar", "innovation standard deviations",
        "sensor FDI: start-up: on a channel noisier than the filter's prior (R > hᵀP⁻h), no CUSUM alarm and no model-based "
        "stuck verdict until the filter has worked off the error of x̂[0] down to this many innovation standard deviations "
        "(the error decays by 1 − hᵀP⁻h/s per sample), > 0 (inf: no start-up)",
        default=0.15, check=_fdi_sigma("fdi_startup", True), uses=("monitor",), c=CCheck("rate", -33, "fdi_startup must be > 0 (inf: no start-up)"),
        fmu="tunable"),
    Row("fdi_tau", "setting", "scalar", "samples",
        "sensor FDI: start-up: the time constant over which the plant itself removes an error of x̂ (the slowest stable mode "
        "of the linearisation at the default scenario's start, in samples; inf: none, an integrating plant), > 0",
        default=lambda signals: signals.slowest, check=_fdi_sigma("fdi_tau", True), uses=("monitor",),
        c=CCheck("rate", -37, "fdi_tau must be > 0 (inf: none)"), fmu="tunable"),
    Row("fdi_k_large", "setting", "scalar", "innovation standard deviations",
        "sensor FDI: reference value of the second CUSUM of the bank, for large shifts (about half of them), finite >= 0",
        default=2.0, check=_fdi_sigma("fdi_k_large", False), uses=("monitor",), c=CCheck("nonneg", -34, "fdi_k_large must be finite and >= 0"),
        fmu="tunable"),
    Row("fdi_h_large", "setting", "scalar", "innovation standard deviations",
        "sensor FDI: threshold of the large-shift CUSUM, > 0 (inf: off); 3.56 with k = 2 is 10^7 samples per channel between false "
        "alarms (docs/faults.md)",
        default=3.56, check=_fdi_sigma("fdi_h_large", True), uses=("monitor",), c=CCheck("rate", -35, "fdi_h_large must be > 0 (inf: off)"),
        fmu="tunable"),
    Row("fdi_gate", "setting", "scalar", "innovation standard deviations",
        "sensor FDI: outlier gate: a reading beyond it is not used for that sample and enters the CUSUMs clipped to it, > 0 (inf: off)",
        default=5.0, check=_fdi_sigma("fdi_gate", True), uses=("monitor",), c=CCheck("rate", -36, "fdi_gate must be > 0 (inf: off)"),
        fmu="tunable"),
    # -- baselines (rkctl.baselines)
    Row("pi_tau_c", "setting", "scalar", "s", "PI closed-loop time constant tau_c, scalar or one per loop (None: tau/10 of the fitted model)",
        default=None, check=_plain(ck.check_pi_tau_c), uses=("pi",)),
    Row("nmpc_tol", "setting", "scalar", "-", "NMPC IPOPT convergence tolerance on the scaled problem (None: its default)",
        default=None, check=_plain(ck.check_nmpc_tol), uses=("nmpc",)),
)

#: name -> row.
_BY_NAME: Mapping[str, Row] = MappingProxyType({r.name: r for r in ROWS})
#: The settings (rows of kind ``setting``), by name: the attributes of :class:`rkctl.settings.Settings`.
SETTINGS: Mapping[str, Row] = MappingProxyType({r.name: r for r in ROWS if r.kind == "setting"})
#: The fields of the C ``<model>_ctrl_params`` struct, in order.
C_FIELDS: tuple[Row, ...] = tuple(r for r in ROWS if r.c is not None)
#: The sensor-FDI settings, in the order of the ``fdi`` block of ``p``: the settings the algebra reads
#: (:data:`rkctl.algebra.fdi.SETTINGS`), ``fdi_`` + name, but the working precision's ε (set by the runtime).
FDI_ROWS: tuple[str, ...] = tuple(f"fdi_{n}" for n in FDI_SETTINGS if n != "eps")
if any(n not in SETTINGS for n in FDI_ROWS):
    raise RuntimeError(f"rkctl.algebra.fdi.SETTINGS names settings without a row: {[n for n in FDI_ROWS if n not in SETTINGS]}")


def row(name: str) -> Row:
    """The row called ``name``; ``ValueError`` listing the settings otherwise.

    Parameters
    ----------
    name : str
        A row's name (:data:`ROWS`).
    """
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown setting {name!r} (known: {', '.join(SETTINGS)})") from None


# --------------------------------------------------------------------------- the fused step's settings vector p
#: How a block of ``p`` is made from struct fields (:func:`rkctl.settings.targets.pack_p` and the C library):
#: ``copy``; ``symmetrize`` 0.5 (A + A'); ``gate2`` g^2, inf where g = 0 (no gate); ``inv_square`` 1/s^2;
#: ``fdi`` the FDI fields, then the working precision's machine epsilon.
P_PACKS = ("copy", "symmetrize", "gate2", "inv_square", "fdi")


@dataclass(frozen=True)
class PBlock:
    """One block of the fused step's settings vector ``p``.

    Attributes
    ----------
    name : str
        The block's name (``manifest.controller.params``, ``RKCTL_P_<NAME>`` in C).
    fields : tuple of str
        The struct fields it is made from.
    pack : str
        How (:data:`P_PACKS`).
    unit, doc : str
        Unit template and meaning.
    """

    name: str
    fields: tuple[str, ...]
    pack: str
    unit: str
    doc: str

    def size(self, signals: ModelSignals) -> int:
        """Its length in ``p``."""
        n = sum(signals.size(row(f).shape) for f in self.fields)
        return n + 1 if self.pack == "fdi" else n


def _copy(name: str, unit: str, doc: str) -> PBlock:
    return PBlock(name, (name,), "copy", unit, doc)


#: The blocks of ``p``, in order (the generated fused step reads them at these offsets).
P_BLOCKS: tuple[PBlock, ...] = (
    PBlock("Q", ("Q",), "symmetrize", "({x})^2", "EKF process noise covariance (symmetric)"),
    _copy("R", "({m})^2", "EKF measurement noise variances (> 0)"),
    _copy("meas_lo", "{m}", "plausible measurement range, lower end (a value below is rejected)"),
    _copy("meas_hi", "{m}", "plausible measurement range, upper end"),
    PBlock("gate2", ("gate_sigma",), "gate2", "-", "squared innovation gate [standard deviations^2]; inf = no gate"),
    _copy("mu", "-", "estimator step size in (0, 1]"),
    _copy("delta", "-", "estimator regularisation of the scaled J0'J0 (>= 0)"),
    _copy("hold_tol", "-", "hold a parameter while the scaled (J0'J0)_jj is below this"),
    _copy("theta_lo", "{th}", "parameter estimate lower bounds"),
    _copy("theta_hi", "{th}", "parameter estimate upper bounds"),
    PBlock("w_x", ("x_scale",), "inv_square", "1/({x})^2", "estimator state weights 1/x_scale^2 (1: the paper's raw units)"),
    _copy("theta_scale", "{th}", "estimator parameter scales (1: the paper's raw units)"),
    _copy("lam", "({y/u})^2", "move penalties lambda_r (> 0, eq. 37)"),
    _copy("u_lo", "{u}", "input lower bounds (commands are clipped)"),
    _copy("u_hi", "{u}", "input upper bounds"),
    PBlock("w_y", ("y_scale",), "inv_square", "1/({y})^2", "output weights 1/y_scale^2 of objective (37) (1: the paper's)"),
    _copy("du_max", "{u} per sample", "input rate limits |u[n] - u[n-1]| (inf: none), applied with the bounds"),
    PBlock("fdi", FDI_ROWS, "fdi", "mixed",
           f"sensor FDI: {', '.join(f'{n} [{_BY_NAME[n].unit}]' for n in FDI_ROWS)}, then the machine epsilon of casadi_real (set by the library)"),
)
