"""Each object's sample step defined once: its ports by name and its composition of the algebra.

One :class:`Step` per runtime object (``RKEKF.predict``, ``SensorMonitor.step``,
``RKEKF.update``, ``RKEstimator.update``, ``NarmaL2Controller.make_step``,
``GPCController.make_step``) and :func:`fused_body`, the whole sample of the
fused C step, composed of the same bodies. The generator
(:mod:`rkctl.codegen.object_trace`, :mod:`rkctl.codegen.fused_trace`) runs a
body on CasADi SX and names the generated function's ports after the
step's; the runtime classes bind that function by those names, or trace the
same body into straight-line Python where there is no compiled twin.

A step's inputs are its per-call values first, then its settings: blocks
of the fused step's settings vector ``p`` (:data:`rkctl.settings.P_BLOCKS`),
written once by the object that owns the step. Sizes are expressions in
the model's dimensions (:class:`Dims`); a port marked ``h_var`` exists only
where the measurement Jacobian H is not constant.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable, Mapping, Sequence

from rkctl.algebra.correction import corrected_input, safe_command
from rkctl.algebra.fdi import GLOBAL as FDI_GLOBAL, MEMORY as FDI_MEMORY, SETTINGS as FDI_SETTINGS, memory_size, monitor_step
from rkctl.algebra.kalman import predict_covariance, update_sequential
from rkctl.algebra.narma import narma_candidate
from rkctl.algebra.ops import Ops
from rkctl.algebra.parameter import estimator_update

__all__ = ["Dims", "Port", "Step", "StepContext", "STEPS", "OBJECT_KEYS", "CONTROLLER_KEYS", "fused_body", "FUSED_INPUTS",
           "FUSED_OUTPUTS", "FUSED_ROLES", "COMMAND", "port_roles", "status_names", "controller_supported", "narma_start", "gpc_start",
           "controller_body"]

Scalar = Any
Values = dict[str, list]


@dataclass(frozen=True)
class Dims:
    """The sizes a step is laid out for, and what is fixed in a generated controller step.

    Attributes
    ----------
    nx, nu, ny, nm, nth : int
        Numbers of states, inputs, controlled outputs, measurements and parameters θ.
    K : int
        Prediction horizon [samples].
    iterations : int
        Gauss-Newton iterations per sample.
    expand_about : {"zero", "previous"}
        NARMA-L2 Taylor point.
    h_const : bool
        The measurement Jacobian H is constant (its port is left out).
    np : int
        Length of the fused step's settings vector ``p``.
    """

    nx: int
    nu: int
    ny: int
    nm: int
    nth: int
    K: int = 1
    iterations: int = 1
    expand_about: str = "zero"
    h_const: bool = False
    np: int = 0

    def value(self, expr: str) -> int:
        """A size expression: a product of integers and names (``nx``, ``K*ny``, ``fdi_mem``, ``fdi``, ``status``)."""
        out = 1
        for f in expr.split("*"):
            f = f.strip()
            out *= int(f) if f.isdigit() else self.names()[f]
        return out

    def names(self) -> dict[str, int]:
        """The names of size expressions."""
        return {"nx": self.nx, "nu": self.nu, "ny": self.ny, "nm": self.nm, "nth": self.nth, "K": self.K,
                "fdi_mem": memory_size(self.nm), "fdi": len(FDI_SETTINGS), "status": 2 + 3 * self.nm + self.nth, "np": self.np}


@dataclass(frozen=True)
class Port:
    """One input or output of a step.

    Attributes
    ----------
    name : str
        The port's name: the generated function's, and the key of the step's values.
    rows, cols : str
        Size expressions (:meth:`Dims.value`); matrices are column-major.
    unit : str
        Unit template (``{x}``, ``({x})^2``, ``{m/x}``; :meth:`rkctl.settings.ModelSignals.format_unit`).
    doc : str
        One line.
    setting : bool
        A settings input: a block of ``p`` of the same name, written once by the object.
    h_var : bool
        Only where H is not constant.
    role : str
        For an input of the fused step, what feeds it each sample (:data:`FUSED_ROLES`).
    source : str
        For a ``feedback`` input, the output of the previous sample it is fed from.
    """

    name: str
    rows: str
    cols: str = "1"
    unit: str = "-"
    doc: str = ""
    setting: bool = False
    h_var: bool = False
    role: str = ""
    source: str = ""

    def size(self, dims: Dims) -> int:
        """Number of values."""
        return dims.value(self.rows) * dims.value(self.cols)

    def present(self, dims: Dims) -> bool:
        """False for an H port where H is constant."""
        return not (self.h_var and dims.h_const)


@dataclass(frozen=True)
class StepContext:
    """What a step's body runs with besides its port values.

    Attributes
    ----------
    ops : Ops
        The scalar back end (floats, the tracer, CasADi SX).
    dims : Dims
        Sizes and the fixed controller settings.
    kernel : callable
        ``kernel(key) -> f(*flat_inputs) -> flat outputs``: a controller-model kernel (``ekf_predict``, ``predict_1``, ...).
    meas_lo, meas_hi : sequence of float
        The measurements' declared bounds [measurement units] (constants of the plant).
    h_fixed : sequence of float or None
        H where it is constant (column-major), else None.
    setting : callable
        Wraps a scalar setting the algebra compares with a Python value (the gate): identity on floats.
    """

    ops: Ops
    dims: Dims
    kernel: Callable[[str], Callable[..., Sequence[Scalar]]]
    meas_lo: Sequence[float]
    meas_hi: Sequence[float]
    h_fixed: Sequence[float] | None = None
    setting: Callable[[Scalar], Scalar] = lambda v: v


@dataclass(frozen=True)
class Step:
    """One object's sample step.

    Attributes
    ----------
    key : str
        Its key (``manifest.objects.functions``; the generated function is ``<model>_obj_<key>``).
    owner : str
        The runtime method it is (``RKEKF.predict``).
    doc : str
        What it computes, with the paper's equations.
    inputs, outputs : tuple of Port
        Per-call inputs first, then the settings inputs; the outputs.
    body : callable
        ``body(ctx, values) -> values``: port name -> list of scalars, in and out.
    """

    key: str
    owner: str
    doc: str
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]
    body: Callable[[StepContext, Values], Values]

    def ins(self, dims: Dims, *, settings: bool | None = None) -> list[Port]:
        """The input ports present for ``dims`` (only the per-call ones, or only the settings, if asked)."""
        return [p for p in self.inputs if p.present(dims) and (settings is None or p.setting == settings)]

    def outs(self, dims: Dims) -> list[Port]:
        """The output ports present for ``dims``."""
        return [p for p in self.outputs if p.present(dims)]

    def slices(self, dims: Dims) -> dict[str, slice]:
        """Where each output is in the flat result (outputs concatenated in order)."""
        out, off = {}, 0
        for p in self.outs(dims):
            n = p.size(dims)
            out[p.name] = slice(off, off + n)
            off += n
        return out

    def run(self, ctx: StepContext, values: Values) -> list[Scalar]:
        """The body on ``values`` (every present input by name), outputs concatenated in order."""
        res = self.body(ctx, values)
        return [v for p in self.outs(ctx.dims) for v in res[p.name]]


def _h(ctx: StepContext, values: Values) -> Sequence[Scalar]:
    return ctx.h_fixed if ctx.dims.h_const else values["H"]


# --------------------------------------------------------------------------- the bodies
def _ekf_predict(ctx: StepContext, v: Values) -> Values:
    d = ctx.dims
    nx, nth, nm = d.nx, d.nth, d.nm
    o1, o2 = nx + nx * nx, nx + nx * nx + nx * nth
    o3 = o2 + nm
    pred = ctx.kernel("ekf_predict")(*v["x"], *v["u"], *v["theta"])
    P_pred = predict_covariance(pred[nx:o1], v["P"], v["Q"], nx)
    out = {"x_pred": pred[:nx], "dtheta": pred[o1:o2], "m_pred": pred[o2:o3], "P_pred": P_pred}
    if not d.h_const:
        out["H"] = pred[o3:]
    return out


def _sensor_monitor(ctx: StepContext, v: Values) -> Values:
    d = ctx.dims
    m_used, mask, mem = monitor_step(ctx.ops, v["memory"], v["m"], v["m_pred"], _h(ctx, v), v["P"], v["R"], ctx.meas_lo, ctx.meas_hi,
                                     v["fdi"], d.nx, d.nm)
    return {"m_used": m_used, "mask": mask, "memory_next": mem}


def _ekf_update(ctx: StepContext, v: Values) -> Values:
    d = ctx.dims
    x, P, flags = update_sequential(ctx.ops, v["x"], v["P"], v["m_pred"], _h(ctx, v), v["m"], v["mask"], v["R"], v["meas_lo"],
                                    v["meas_hi"], ctx.setting(v["gate2"][0]), d.nx, d.nm)
    return {"x_hat": x, "P_upd": P, "flags": [f for fl in flags for f in fl]}


def _estimator(ctx: StepContext, v: Values) -> Values:
    d = ctx.dims
    new, held = estimator_update(ctx.ops, v["theta"], v["x_hat"], v["x_pred"], v["dtheta"], v["mu"][0], v["delta"][0], v["hold_tol"][0],
                                 v["theta_lo"], v["theta_hi"], d.nx, d.nth, v["w_x"], v["theta_scale"])
    return {"theta_next": new, "held": held}


def narma_start(ctx: StepContext, v: Values) -> tuple[list[Scalar], Scalar]:
    """RK-NARMA-L2's candidate u* (eq. 5-10, clipped) and its ill-conditioned flag."""
    d = ctx.dims
    u0 = [0.0] * d.nu if d.expand_about == "zero" else list(v["u_prev"])
    ustar, ok = narma_candidate(ctx.ops, ctx.kernel("predict_1"), v["x_hat"], v["theta"], u0, v["r"][:d.ny], v["u_lo"], v["u_hi"],
                                d.ny, d.nu)
    return ustar, 1 - ok


def gpc_start(ctx: StepContext, v: Values) -> tuple[list[Scalar], Scalar]:
    """RK-GPC starts the correction at u[n−1]; never ill-conditioned."""
    return list(v["u_prev"]), False


def controller_body(start: Callable[[StepContext, Values], tuple[list[Scalar], Scalar]]) -> Callable[[StepContext, Values], Values]:
    """A controller step: ``start`` (u*, ill flag), the Gauss-Newton correction (eq. 37-42), clipping, the fallback."""
    def body(ctx: StepContext, v: Values) -> Values:
        d = ctx.dims
        ustar, ill = start(ctx, v)
        u, du = corrected_input(ctx.ops, ctx.kernel(f"predict_{d.K}"), v["x_hat"], v["theta"], ustar, v["u_prev"], v["r"], v["lam"], d.K,
                                d.iterations, v["u_lo"], v["u_hi"], d.ny, d.nu, v["w_y"], v["du_max"])
        u, finite = safe_command(ctx.ops, u, v["u_prev"], v["u_lo"], v["u_hi"])
        return {"u": u, "ustar": ustar, "du": du, "status": [ill, finite]}
    return body


# --------------------------------------------------------------------------- the ports
_X, _XX, _M, _TH = "{x}", "({x})^2", "{m}", "{th}"
_H = Port("H", "nm", "nx", "{m/x}", "dh/dx at x_pred", h_var=True)
_MEM = "sensor FDI memory; per channel " + ", ".join(FDI_MEMORY) + "; then " + ", ".join(FDI_GLOBAL)

_CONTROLLER_INPUTS = (
    Port("x_hat", "nx", unit=_X, doc="x_hat[n]"), Port("theta", "nth", unit=_TH, doc="theta_hat[n]"),
    Port("u_prev", "nu", unit="{u}", doc="u[n-1]"), Port("r", "K*ny", unit="{y}", doc="reference preview r[n+1..n+K], k-major"),
    Port("lam", "nu", unit="({y/u})^2", doc="setting: move penalties", setting=True),
    Port("u_lo", "nu", unit="{u}", doc="setting: input lower bounds", setting=True),
    Port("u_hi", "nu", unit="{u}", doc="setting: input upper bounds", setting=True),
    Port("w_y", "ny", unit="1/({y})^2", doc="setting: output weights (1: the paper's)", setting=True),
    Port("du_max", "nu", unit="{u} per sample", doc="setting: rate limits (inf: none)", setting=True),
)
_CONTROLLER_OUTPUTS = (
    Port("u", "nu", unit="{u}", doc="u[n]"), Port("ustar", "nu", unit="{u}", doc="where the correction started"),
    Port("du", "nu", unit="{u}", doc="total correction"), Port("status", "2", doc="ill_conditioned, all_finite"),
)

_STEPS = (
    Step("ekf_predict", "RKEKF.predict", "x_pred = F(x, u, theta) and P_pred = A P A' + Q (eq. 20, 22-28).", (
        Port("x", "nx", unit=_X, doc="x_hat[n-1]"), Port("u", "nu", unit="{u}", doc="u[n-1]"), Port("theta", "nth", unit=_TH, doc="theta_hat"),
        Port("P", "nx", "nx", _XX, "P[n-1]"), Port("Q", "nx", "nx", _XX, "setting: process noise covariance", setting=True),
    ), (
        Port("x_pred", "nx", unit=_X, doc="F(x, u, theta)"), Port("dtheta", "nx", "nth", "{x/th}", "dF/dtheta"),
        Port("m_pred", "nm", unit=_M, doc="h(x_pred)"), _H, Port("P_pred", "nx", "nx", _XX, "A P A' + Q"),
    ), _ekf_predict),
    Step("sensor_monitor", "SensorMonitor.step", "sensor FDI on the prior innovations (CUSUM, stuck, dropout; offset correction).", (
        Port("memory", "fdi_mem", unit="mixed", doc=_MEM), Port("m", "nm", unit=_M, doc="measurements m[n] (NaN: missing)"),
        Port("m_pred", "nm", unit=_M, doc="h(x_pred)"), _H, Port("P", "nx", "nx", _XX, "prior covariance P_pred"),
        Port("R", "nm", unit="({m})^2", doc="setting: measurement noise variances", setting=True),
        Port("fdi", "fdi", unit="mixed", doc="setting: " + ", ".join(FDI_SETTINGS), setting=True),
    ), (
        Port("m_used", "nm", unit=_M, doc="measurements for the update (offsets corrected)"),
        Port("mask", "nm", doc="1: use the channel"), Port("memory_next", "fdi_mem", unit="mixed", doc="new monitor memory"),
    ), _sensor_monitor),
    Step("ekf_update", "RKEKF.update", "sequential Joseph-form measurement update with range and gate checks (eq. 21).", (
        Port("x", "nx", unit=_X, doc="x_pred"), Port("P", "nx", "nx", _XX, "P_pred"), Port("m_pred", "nm", unit=_M, doc="h(x_pred)"), _H,
        Port("m", "nm", unit=_M, doc="measurements (non-finite: skipped)"), Port("mask", "nm", doc="1: use the channel"),
        Port("R", "nm", unit="({m})^2", doc="setting: measurement noise variances", setting=True),
        Port("meas_lo", "nm", unit=_M, doc="setting: plausible range, low", setting=True),
        Port("meas_hi", "nm", unit=_M, doc="setting: plausible range, high", setting=True),
        Port("gate2", "1", doc="setting: squared innovation gate (inf: off)", setting=True),
    ), (
        Port("x_hat", "nx", unit=_X, doc="x_hat[n]"), Port("P_upd", "nx", "nx", _XX, "P[n]"),
        Port("flags", "3*nm", doc="per channel: finite, in range, in gate"),
    ), _ekf_update),
    Step("estimator", "RKEstimator.update", "regularised Gauss-Newton step on theta (eq. 29-33).", (
        Port("theta", "nth", unit=_TH, doc="theta_hat[n-1]"), Port("x_hat", "nx", unit=_X, doc="x_hat[n]"),
        Port("x_pred", "nx", unit=_X, doc="F(x_hat[n-1], u[n-1], theta)"), Port("dtheta", "nx", "nth", "{x/th}", "dF/dtheta"),
        Port("mu", "1", doc="setting: step size", setting=True),
        Port("delta", "1", unit="({x/th})^2", doc="setting: regularisation", setting=True),
        Port("hold_tol", "1", unit="({x/th})^2", doc="setting: hold threshold", setting=True),
        Port("theta_lo", "nth", unit=_TH, doc="setting: lower bounds", setting=True),
        Port("theta_hi", "nth", unit=_TH, doc="setting: upper bounds", setting=True),
        Port("w_x", "nx", unit="1/({x})^2", doc="setting: state weights 1/x_scale^2 (1: the paper's)", setting=True),
        Port("theta_scale", "nth", unit=_TH, doc="setting: parameter scales (1: the paper's)", setting=True),
    ), (Port("theta_next", "nth", unit=_TH, doc="theta_hat[n]"), Port("held", "nth", doc="1: parameter held")), _estimator),
    Step("narma_l2", "NarmaL2Controller.make_step",
         "start at the NARMA-L2 candidate u* (eq. 5-10), Gauss-Newton correction, clipping, fallback (eq. 37-42).",
         _CONTROLLER_INPUTS, _CONTROLLER_OUTPUTS, controller_body(narma_start)),
    Step("gpc", "GPCController.make_step", "start at u[n-1], Gauss-Newton correction, clipping, fallback (eq. 37-42).",
         _CONTROLLER_INPUTS, _CONTROLLER_OUTPUTS, controller_body(gpc_start)),
)

#: key -> step, in the generated file's order.
STEPS: Mapping[str, Step] = MappingProxyType({s.key: s for s in _STEPS})
#: The object steps, in order.
OBJECT_KEYS: tuple[str, ...] = tuple(STEPS)
#: The controller steps (NARMA-L2 needs ny == nu, GPC ny >= nu).
CONTROLLER_KEYS: tuple[str, ...] = ("narma_l2", "gpc")


def controller_supported(key: str, dims: Dims) -> bool:
    """NARMA-L2 needs a square G (ny == nu); GPC a least-squares one (ny >= nu)."""
    return dims.ny == dims.nu if key == "narma_l2" else dims.ny >= dims.nu


# --------------------------------------------------------------------------- the fused step
#: The fused step's inputs (its state fed back from its outputs, the sample's values, the settings vector).
FUSED_INPUTS: tuple[Port, ...] = (
    Port("x_prev", "nx", unit=_X, doc="x_hat[n-1] (at the first sample: the fallback initial estimate)", role="feedback", source="x_hat"),
    Port("P_prev", "nx", "nx", _XX, "EKF covariance P[n-1] (at the first sample: P0)", role="feedback", source="P"),
    Port("theta_prev", "nth", unit=_TH, doc="parameter estimate theta_hat[n-1]", role="feedback", source="theta"),
    Port("u_prev", "nu", unit="{u}", doc="u[n-1], the command applied over the last sample", role="feedback", source="u"),
    Port("m", "nm", unit=_M, doc="measurements m[n]; NaN or inf marks a missing value", role="measurement"),
    Port("mask", "nm", doc="1 to use a measurement channel, 0 to skip it", role="constant"),
    Port("r", "K*ny", unit="{y}", doc="reference preview r[n+1..n+K], k-major", role="stream"),
    Port("p", "np", unit="mixed", doc="settings vector (layout: manifest controller.params)", role="constant"),
    Port("first", "1", doc="1 at the first sample (initial estimate, no EKF/estimator step), else 0", role="stream"),
    Port("fdi_prev", "fdi_mem", unit="mixed", doc="sensor FDI memory after the last sample (zeros at the start); " + _MEM.split("; ", 1)[1],
         role="feedback", source="fdi_mem"),
)
#: What feeds each input of the fused step, by name: ``feedback`` (an output of the previous sample),
#: ``measurement`` (the sensors' m[n]), ``constant`` (the channel mask, the settings vector) or
#: ``stream`` (one row per sample: the reference preview, the first-sample flag).
FUSED_ROLES: Mapping[str, tuple[str, str]] = MappingProxyType({p.name: (p.role, p.source) for p in FUSED_INPUTS})
#: The output holding the command u[n].
COMMAND = "u"
#: The fused step's outputs.
FUSED_OUTPUTS: tuple[Port, ...] = (
    Port("x_hat", "nx", unit=_X, doc="x_hat[n] after the EKF update"), Port("P", "nx", "nx", _XX, "EKF covariance P[n]"),
    Port("theta", "nth", unit=_TH, doc="parameter estimate theta_hat[n]"),
    Port("u", "nu", unit="{u}", doc="command u[n]: finite and within [u_lo, u_hi]"),
    Port("ustar", "nu", unit="{u}", doc="where the correction started: NARMA-L2 u* (clipped) or u[n-1] (GPC)"),
    Port("du", "nu", unit="{u}", doc="total Gauss-Newton correction (eq. 41)"),
    Port("status", "status", doc="0/1 flags (status_names)"),
    Port("fdi_mem", "fdi_mem", unit="mixed", doc="sensor FDI memory; per channel its state code first"),
)


def port_roles(names_in: Sequence[str], names_out: Sequence[str], function: str) -> list[tuple[str, int | None]]:
    """(role, index of the output it is fed from, or None) per input of a generated fused step, by its port names.

    Parameters
    ----------
    names_in, names_out : sequence of str
        The function's input and output names, in port order.
    function : str
        Its name (for the error message).

    Raises
    ------
    ValueError
        An input :data:`FUSED_ROLES` does not name (a model generated by another rkctl), or a feedback
        source the function does not have.
    """
    out: list[tuple[str, int | None]] = []
    for name in names_in:
        if name not in FUSED_ROLES:
            raise ValueError(f"{function}: input {name!r} is not an input of rkctl's fused step; regenerate the model ('make codegen')")
        role, src = FUSED_ROLES[name]
        if role == "feedback" and src not in names_out:
            raise ValueError(f"{function}: input {name!r} is fed from output {src!r}, which it does not have (outputs: {', '.join(names_out)})")
        out.append((role, list(names_out).index(src) if role == "feedback" else None))
    if COMMAND not in names_out:
        raise ValueError(f"{function}: no output {COMMAND!r}")
    return out


def status_names(meas: Sequence[str], theta: Sequence[str]) -> list[str]:
    """Names of the fused step's ``status`` entries, in order (each 0 or 1)."""
    names = ["ill_conditioned", "all_finite"]
    for s in meas:
        names += [f"{s}_finite", f"{s}_in_range", f"{s}_in_gate"]
    return names + [f"{n}_held" for n in theta]


def fused_body(ctx: StepContext, controller: str, v: Values, p: Mapping[str, list], x_init: Callable[[list, list], list]) -> Values:
    """One whole sample: EKF predict, sensor FDI, update, estimator (eq. 19-33), then the controller (eq. 5-10, 37-42).

    Parameters
    ----------
    ctx : StepContext
        The back end and sizes.
    controller : {"narma_l2", "gpc"}
        The controller step.
    v : dict
        The :data:`FUSED_INPUTS` by name, except ``p``.
    p : mapping
        The blocks of the settings vector ``p`` by name.
    x_init : callable
        ``x_init(m, x_prev) -> x̂[0]``: the first sample's estimate (``rkctl.loop.initial_estimate``).
    """
    ops, d = ctx.ops, ctx.dims
    nx, nth = d.nx, d.nth
    pred = STEPS["ekf_predict"].body(ctx, {"x": v["x_prev"], "u": v["u_prev"], "theta": v["theta_prev"], "P": v["P_prev"], "Q": p["Q"]})
    H = {} if d.h_const else {"H": pred["H"]}
    mon = STEPS["sensor_monitor"].body(ctx, {"memory": v["fdi_prev"], "m": v["m"], "m_pred": pred["m_pred"], **H, "P": pred["P_pred"],
                                             "R": p["R"], "fdi": p["fdi"]})
    use = [v["mask"][i] * mon["mask"][i] for i in range(d.nm)]
    upd = STEPS["ekf_update"].body(ctx, {"x": pred["x_pred"], "P": pred["P_pred"], "m_pred": pred["m_pred"], **H, "m": mon["m_used"],
                                         "mask": use, "R": p["R"], "meas_lo": p["meas_lo"], "meas_hi": p["meas_hi"], "gate2": p["gate2"]})
    est = STEPS["estimator"].body(ctx, {"theta": v["theta_prev"], "x_hat": upd["x_hat"], "x_pred": pred["x_pred"], "dtheta": pred["dtheta"],
                                        **{k: p[k] for k in ("mu", "delta", "hold_tol", "theta_lo", "theta_hi", "w_x", "theta_scale")}})
    # the first sample: the initial estimate, no EKF or estimator step
    first = v["first"][0]
    x0 = x_init(v["m"], v["x_prev"])
    x_hat = [ops.if_else(first, x0[i], upd["x_hat"][i]) for i in range(nx)]
    P = [ops.if_else(first, v["P_prev"][i], upd["P_upd"][i]) for i in range(nx * nx)]
    th = [ops.if_else(first, v["theta_prev"][j], est["theta_next"][j]) for j in range(nth)]
    flags = [ops.if_else(first, 1.0, f) for f in upd["flags"]]
    held = [ops.if_else(first, 0.0, h) for h in est["held"]]
    mem = [ops.if_else(first, v["fdi_prev"][i], mon["memory_next"][i]) for i in range(len(mon["memory_next"]))]
    ctl = STEPS[controller].body(ctx, {"x_hat": x_hat, "theta": th, "u_prev": v["u_prev"], "r": v["r"],
                                       **{k: p[k] for k in ("lam", "u_lo", "u_hi", "w_y", "du_max")}})
    return {"x_hat": x_hat, "P": P, "theta": th, "u": ctl["u"], "ustar": ctl["ustar"], "du": ctl["du"],
            "status": [*ctl["status"], *flags, *held], "fdi_mem": mem}
