"""The object-mode steps as generated C: one function per object, from the same scalar algebra.

The object mode (:class:`rkctl.loop.ClosedLoop` with ``mode="object"``) keeps
its separate objects: :class:`~rkctl.estimation.RKEKF` (predict, update),
:class:`~rkctl.estimation.SensorMonitor`, :class:`~rkctl.estimation.RKEstimator`
and the controllers. Each used to run straight-line Python traced from
:mod:`rkctl.algebra` around the kernel calls; here the *same functions* run on
:class:`~rkctl.codegen.sxops.SXScalar` (as :mod:`rkctl.codegen.fused_trace`
does for the whole sample), and CasADi writes one C function per object step
into ``<model>_objects.c``:

==================  ==========================================================================
key                 what (the traced Python it replaces)
==================  ==========================================================================
``ekf_predict``     ``ekf_predict`` kernel + ``predict_covariance`` (``RKEKF.predict``, eq. 20, 22)
``sensor_monitor``  ``monitor_step`` (``SensorMonitor.step``)
``ekf_update``      ``update_sequential`` (``RKEKF.update``, eq. 21)
``estimator``       ``estimator_update`` (``RKEstimator.update``, eq. 29-33)
``narma_l2``        ``narma_candidate`` + ``corrected_input`` + ``safe_command`` (eq. 5-10, 37-42)
``gpc``             ``corrected_input`` + ``safe_command`` from u[n−1]
==================  ==========================================================================

Each function's inputs are the object's per-call values followed by its
settings (the object writes those once, at construction), its outputs exactly
the flat list its traced Python twin returns, so the two are interchangeable
and give the same bits (``tests/test_objects.py``). Settings are inputs, as in
the fused step, so any tuning runs compiled; fixed per generated controller
function: the horizon K, the Gauss-Newton iterations and NARMA-L2's Taylor
point (the plant's declared tuning; other values run the traced Python).
"""

from __future__ import annotations

from typing import Any, Sequence

import casadi as ca

from rkctl.algebra.correction import corrected_input, safe_command
from rkctl.algebra.fdi import MEMORY as FDI_MEMORY, GLOBAL as FDI_GLOBAL, SETTINGS as FDI_SETTINGS, memory_size as fdi_memory_size, monitor_step
from rkctl.algebra.kalman import predict_covariance, update_sequential
from rkctl.algebra.narma import narma_candidate
from rkctl.algebra.parameter import estimator_update
from rkctl.control.registry import FUSED

from .fused_trace import FusedSettings
from .kernel_specs import Kernel, ModelSymbols, Port, _ratio, _unit
from .sxops import SX_EXACT, SXScalar, SymbolicSetting, column, exact_sx, sx_kernel

__all__ = ["OBJECT_KEYS", "object_kernels", "manifest_section"]

#: The generated object steps, in file order.
OBJECT_KEYS = ("ekf_predict", "sensor_monitor", "ekf_update", "estimator", "narma_l2", "gpc")


def _inputs(port: Port) -> tuple[ca.SX, list[SXScalar]]:
    sym = ca.SX.sym(port.name, port.size)
    return sym, [SXScalar(sym[i]) for i in range(port.size)]


def _function(name: str, ins: Sequence[Port], outs: Sequence[Port], body: Any) -> ca.Function:
    """``body(*scalar_lists) -> list of output scalar lists`` as an SX Function with the exact rules."""
    with exact_sx():
        syms, vals = zip(*[_inputs(p) for p in ins]) if ins else ((), ())
        res = body(*vals)
        return ca.Function(name, list(syms), [column(v) for v in res], [p.name for p in ins], [p.name for p in outs], {"cse": True})


def object_kernels(ms: ModelSymbols, kernels: Sequence[Kernel], settings: FusedSettings) -> list[Kernel]:
    """The object steps of this plant (controllers as :func:`rkctl.codegen.fused_trace.fused_kernels`: NARMA-L2 needs ny == nu)."""
    plant, theta = ms.plant, list(ms.theta_names)
    ks = {k.key: k for k in kernels}
    nx, nu, ny, nm, nth = plant.nx, plant.nu, plant.ny, plant.nm, len(theta)
    K, iters = settings.horizon, settings.iterations
    ops = SX_EXACT
    ux, uu, um, uy = _unit(plant.states), _unit(plant.inputs), _unit(plant.measurements), _unit(plant.outputs)
    uth = ", ".join(plant.parameter(n).unit for n in theta)
    H_port = ks["ekf_predict"].outputs[-1].name  # H at the predicted state, the last output (rkctl.model.kernels.EkfPrediction)
    H_const = H_port in ks["ekf_predict"].constant_outputs()
    name = plant.name
    out: list[Kernel] = []

    def add(key: str, doc: str, ins: list[Port], outs: list[Port], body: Any) -> None:
        out.append(Kernel(key, _function(f"{name}_obj_{key}", ins, outs, body), tuple(ins), tuple(outs), doc))

    # RKEKF.predict: the kernel call and P⁻ = A P Aᵀ + Q
    o1, o2 = nx + nx * nx, nx + nx * nx + nx * nth
    o3 = o2 + nm
    H_out = [] if H_const else [Port("H", nm, nx, _ratio(um, ux), "dh/dx at x_pred")]

    def predict(x: list, u: list, th: list, P: list, Q: list) -> list:
        pred = sx_kernel(ks["ekf_predict"])(*x, *u, *th)
        Pn = predict_covariance(pred[nx:o1], P, Q, nx)
        return [pred[:nx], pred[o1:o2], pred[o2:o3], *([] if H_const else [pred[o3:]]), Pn]

    add("ekf_predict", "RKEKF.predict: x_pred = F(x, u, theta) and P_pred = A P A' + Q (eq. 20, 22-28).", [
        Port("x", nx, 1, ux, "x_hat[n-1]"), Port("u", nu, 1, uu, "u[n-1]"), Port("theta", nth, 1, uth, "theta_hat"),
        Port("P", nx, nx, f"({ux})^2", "P[n-1]"), Port("Q", nx, nx, f"({ux})^2", "setting: process noise covariance"),
    ], [
        Port("x_pred", nx, 1, ux, "F(x, u, theta)"), Port("dtheta", nx, nth, _ratio(ux, uth), "dF/dtheta"),
        Port("m_pred", nm, 1, um, "h(x_pred)"), *H_out, Port("P_pred", nx, nx, f"({ux})^2", "A P A' + Q"),
    ], predict)

    H_in = [] if H_const else [Port("H", nm, nx, _ratio(um, ux), "dh/dx at x_pred")]
    H_fixed = [float(v) for v in ks["ekf_predict"].constant_outputs().get(H_port, [])]

    # SensorMonitor.step
    def monitor(mem: list, z: list, m_pred: list, *rest: list) -> list:
        H, P, R, fdi = (H_fixed, *rest) if H_const else rest
        zu, mask, mem1 = monitor_step(ops, mem, z, m_pred, H, P, R, [c.lo for c in plant.measurements],
                                      [c.hi for c in plant.measurements], fdi, nx, nm)
        return [zu, mask, mem1]

    nmem = fdi_memory_size(nm)
    add("sensor_monitor", "SensorMonitor.step: sensor FDI on the prior innovations (CUSUM, stuck, dropout; offset correction).", [
        Port("memory", nmem, 1, "mixed", "monitor memory; per channel " + ", ".join(FDI_MEMORY) + "; then " + ", ".join(FDI_GLOBAL)),
        Port("z", nm, 1, um, "measurements y[n] (NaN: missing)"), Port("m_pred", nm, 1, um, "h(x_pred)"), *H_in,
        Port("P", nx, nx, f"({ux})^2", "prior covariance P_pred"),
        Port("R", nm, 1, f"({um})^2", "setting: measurement noise variances"),
        Port("fdi", len(FDI_SETTINGS), 1, "mixed", "setting: " + ", ".join(FDI_SETTINGS)),
    ], [
        Port("z_used", nm, 1, um, "measurements for the update (offsets corrected)"),
        Port("mask", nm, 1, "-", "1: use the channel"), Port("memory_next", nmem, 1, "mixed", "new monitor memory"),
    ], monitor)

    # RKEKF.update
    def update(x: list, P: list, m_pred: list, *rest: list) -> list:
        H, z, mask, R, lo, hi, g2 = (H_fixed, *rest) if H_const else rest
        xn, Pn, flags = update_sequential(ops, x, P, m_pred, H, z, mask, R, lo, hi, SymbolicSetting(g2[0].sx), nx, nm)
        return [xn, Pn, [f for fl in flags for f in fl]]

    add("ekf_update", "RKEKF.update: sequential Joseph-form measurement update with range and gate checks (eq. 21).", [
        Port("x", nx, 1, ux, "x_pred"), Port("P", nx, nx, f"({ux})^2", "P_pred"), Port("m_pred", nm, 1, um, "h(x_pred)"), *H_in,
        Port("z", nm, 1, um, "measurements (non-finite: skipped)"), Port("mask", nm, 1, "-", "1: use the channel"),
        Port("R", nm, 1, f"({um})^2", "setting: measurement noise variances"),
        Port("meas_lo", nm, 1, um, "setting: plausible range, low"), Port("meas_hi", nm, 1, um, "setting: plausible range, high"),
        Port("gate2", 1, 1, "-", "setting: squared innovation gate (inf: off)"),
    ], [
        Port("x_hat", nx, 1, ux, "x_hat[n]"), Port("P_upd", nx, nx, f"({ux})^2", "P[n]"),
        Port("flags", 3 * nm, 1, "-", "per channel: finite, in range, in gate"),
    ], update)

    # RKEstimator.update
    def estimator(th: list, x_hat: list, x_pred: list, dth: list, mu: list, delta: list, hold: list, lo: list, hi: list) -> list:
        new, held = estimator_update(ops, th, x_hat, x_pred, dth, mu[0], delta[0], hold[0], lo, hi, nx, nth)
        return [new, held]

    ur = f"({_ratio(ux, uth)})^2"
    add("estimator", "RKEstimator.update: regularised Gauss-Newton step on theta (eq. 29-33).", [
        Port("theta", nth, 1, uth, "theta_hat[n-1]"), Port("x_hat", nx, 1, ux, "x_hat[n]"), Port("x_pred", nx, 1, ux, "F(x_hat[n-1], u[n-1], theta)"),
        Port("dtheta", nx, nth, _ratio(ux, uth), "dF/dtheta"), Port("mu", 1, 1, "-", "setting: step size"),
        Port("delta", 1, 1, ur, "setting: regularisation"), Port("hold_tol", 1, 1, ur, "setting: hold threshold"),
        Port("theta_lo", nth, 1, uth, "setting: lower bounds"), Port("theta_hi", nth, 1, uth, "setting: upper bounds"),
    ], [Port("theta_next", nth, 1, uth, "theta_hat[n]"), Port("held", nth, 1, "-", "1: parameter held")], estimator)

    # controllers (PredictiveController._compile with NarmaL2Controller / GPCController._start)
    for ctrl in (FUSED["narma-l2"], FUSED["gpc"]):
        if (ctrl == FUSED["narma-l2"] and ny != nu) or ny < nu:
            continue

        def step(x: list, th: list, up: list, r: list, lam: list, lo: list, hi: list, w_y: list, du_max: list, _c: str = ctrl) -> list:
            if _c == FUSED["narma-l2"]:
                u0 = [0.0] * nu if settings.expand_about == "zero" else list(up)
                ustar, ok = narma_candidate(ops, sx_kernel(ks["predict_1"]), x, th, u0, r[:ny], lo, hi, ny, nu)
                ill: Any = 1 - ok
            else:
                ustar, ill = list(up), False
            u, du = corrected_input(ops, sx_kernel(ks[f"predict_{K}"]), x, th, ustar, up, r, lam, K, iters, lo, hi, ny, nu, w_y, du_max)
            u, ok2 = safe_command(ops, u, up, lo, hi)
            return [u, ustar, du, [ill, ok2]]

        title = "NarmaL2Controller" if ctrl == FUSED["narma-l2"] else "GPCController"
        add(ctrl, f"{title}.make_step: start, Gauss-Newton correction (K = {K}, {iters} iteration(s)), clipping, fallback (eq. 37-42).", [
            Port("x_hat", nx, 1, ux, "x_hat[n]"), Port("theta", nth, 1, uth, "theta_hat[n]"), Port("u_prev", nu, 1, uu, "u[n-1]"),
            Port("r", K * ny, 1, uy, f"reference preview r[n+1..n+K] (K = {K}), k-major"),
            Port("lam", nu, 1, f"({_ratio(uy, uu)})^2", "setting: move penalties"),
            Port("u_lo", nu, 1, uu, "setting: input lower bounds"), Port("u_hi", nu, 1, uu, "setting: input upper bounds"),
            Port("w_y", ny, 1, f"1/({uy})^2", "setting: output weights (1: the paper's)"),
            Port("du_max", nu, 1, f"{uu} per sample", "setting: rate limits (inf: none)"),
        ], [
            Port("u", nu, 1, uu, "u[n]"), Port("ustar", nu, 1, uu, "where the correction started"),
            Port("du", nu, 1, uu, "total correction"), Port("status", 2, 1, "-", "ill_conditioned, all_finite"),
        ], step)
    return out


def manifest_section(settings: FusedSettings, objects: Sequence[Kernel]) -> dict[str, Any]:
    """The manifest's ``objects`` entry: what the controller functions were generated for, and the functions."""
    return {**settings.as_dict(), "functions": {k.key: k.as_dict() for k in objects}}
