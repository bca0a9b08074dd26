"""The whole controller sample step as one generated C function per controller.

The EKF, estimator and controller algebra of the runtime is written once on
scalars with a back end (:mod:`rkctl.algebra.ops`): :mod:`rkctl.estimation.ekf`
(``predict_covariance``, ``update_sequential``), :mod:`rkctl.estimation.estimator`
(``estimator_update``), :mod:`rkctl.control.narma_l2` (``narma_candidate``) and
:mod:`rkctl.control.base` (``corrected_input``, ``safe_command``). The Python
runtime traces those functions into straight-line Python; here the *same
functions* run on CasADi SX scalars, with the controller-model kernels of
:mod:`rkctl.codegen.kernel_specs` called symbolically (their expressions are inlined),
and CasADi writes one C function per controller that does a whole sample, in
the order of :func:`rkctl.runner.run_closed_loop`:

1. EKF prediction from x̂[n−1], u[n−1], θ̂ (eq. 20, 22-28; ``ekf_predict``);
2. EKF update with y[n], channel by channel, skipping non-finite, masked,
   implausible or gated values (eq. 21);
3. estimator step on θ̂ (eq. 29-33);
4. NARMA-L2 candidate u* (eq. 5-10) — or u[n−1] for GPC;
5. Gauss-Newton correction and clipping (eq. 37-42);
6. non-finite fallback to the previous command.

On the first sample (``first`` = 1) steps 1-3 are replaced by the runner's
initial estimate (``rkctl.loop.initial_estimate``): x̂[0] = y[0] where the
states are measured directly and y[0] lies within the state's declared
bounds, else the given x̂; θ̂ and P pass through.

Settings are inputs (the vector ``p``, layout :func:`param_layout`), so
retuning needs no regeneration. Fixed per generated function: the horizon
K, the number of Gauss-Newton iterations and NARMA-L2's Taylor point, taken
from the plant's declared tuning (default K = 1, one iteration, about 0).

The scalars are :class:`rkctl.codegen.sxops.SXScalar`: they fold exactly what the
runtime's tracer folds and build everything else with CasADi's algebraic
simplification off, so the generated C performs the runtime's operations in
the runtime's order and gives the same bits (``tests/test_fused.py``);
``min``/``max`` keep Python's NaN semantics, so a non-finite command reaches
the same fallback as in Python.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import casadi as ca

from rkctl.algebra.correction import corrected_input, safe_command
from rkctl.control.registry import FUSED
from rkctl.model.checks import check_horizon
from rkctl.model.setting_checks import check_expand_about, check_iterations
from rkctl.settings import TUNING_DEFAULTS
from rkctl.algebra.linalg import is_identity
from rkctl.algebra.kalman import predict_covariance, update_sequential
from rkctl.algebra.parameter import estimator_update
from rkctl.algebra.narma import narma_candidate
from rkctl.algebra.fdi import GLOBAL as FDI_GLOBAL, MEMORY as FDI_MEMORY, SETTINGS as FDI_SETTINGS, STATES as FDI_STATES, memory_size as fdi_memory_size, monitor_step

from .kernel_specs import Kernel, ModelSymbols, Port, _ratio, _unit
from rkctl.plant import Plant
from .sxops import SX_EXACT, SXScalar, SymbolicSetting, column, exact_sx, sx_kernel

__all__ = ["FusedSettings", "fused_settings", "param_layout", "status_layout", "fused_step", "fused_kernels"]




@dataclass(frozen=True)
class FusedSettings:
    """What is fixed in a generated fused step (everything else is in ``p``).

    Attributes
    ----------
    horizon : int
        Prediction horizon K [samples].
    iterations : int
        Gauss-Newton iterations per sample.
    expand_about : {"zero", "previous"}
        NARMA-L2 Taylor point.
    kmax : int
        Largest horizon of the model's prediction kernels [samples] (not in the manifest entry).
    """

    horizon: int
    iterations: int
    expand_about: str
    kmax: int = 1

    def as_dict(self) -> dict[str, Any]:
        return {"horizon": self.horizon, "iterations": self.iterations, "expand_about": self.expand_about}


def fused_settings(plant: Plant, kmax: int) -> FusedSettings:
    """K, iterations and Taylor point from the plant's tuning (runtime defaults otherwise), checked as the runtime checks them."""
    t = {**TUNING_DEFAULTS, **dict(plant.tuning)}
    checks = {"horizon": lambda v: check_horizon(v, kmax, plant.name), "iterations": check_iterations, "expand_about": check_expand_about}
    vals = {}
    for name, check in checks.items():
        try:
            vals[name] = check(t[name])
        except ValueError as exc:
            hint = f" (kmax = {kmax}: declare kmax in the plant file or pass --kmax to codegen)" if name == "horizon" else ""
            raise ValueError(f"tuning.{name}: the fused step needs it valid: {exc}{hint}") from None
    return FusedSettings(vals["horizon"], vals["iterations"], vals["expand_about"], kmax)


def param_layout(plant: Plant, theta: Sequence[str]) -> list[Port]:
    """Blocks of the settings vector ``p``, in order (each dense, column-major)."""
    nx, nu, ny, nm, nth = plant.nx, plant.nu, plant.ny, plant.nm, len(theta)
    ux, uu, um = _unit(plant.states), _unit(plant.inputs), _unit(plant.measurements)
    uth = ", ".join(plant.parameter(n).unit for n in theta)
    uy = _unit(plant.outputs)
    return [
        Port("Q", nx, nx, f"({ux})^2", "EKF process noise covariance (symmetric)"),
        Port("R", nm, 1, f"({um})^2", "EKF measurement noise variances (> 0)"),
        Port("meas_lo", nm, 1, um, "plausible measurement range, lower end (a value below is rejected)"),
        Port("meas_hi", nm, 1, um, "plausible measurement range, upper end"),
        Port("gate2", 1, 1, "-", "squared innovation gate [standard deviations^2]; inf = no gate"),
        Port("mu", 1, 1, "-", "estimator step size in (0, 1]"),
        Port("delta", 1, 1, f"({_ratio(ux, uth)})^2", "estimator regularisation of J0'J0 (>= 0)"),
        Port("hold_tol", 1, 1, f"({_ratio(ux, uth)})^2", "hold a parameter while (J0'J0)_jj is below this"),
        Port("theta_lo", nth, 1, uth, "parameter estimate lower bounds"),
        Port("theta_hi", nth, 1, uth, "parameter estimate upper bounds"),
        Port("lam", nu, 1, f"({_ratio(uy, uu)})^2", "move penalties lambda_r (> 0, eq. 37)"),
        Port("u_lo", nu, 1, uu, "input lower bounds (commands are clipped)"),
        Port("u_hi", nu, 1, uu, "input upper bounds"),
        Port("w_y", ny, 1, f"1/({uy})^2", "output weights 1/y_scale^2 of objective (37) (1: the paper's)"),
        Port("du_max", nu, 1, f"{uu} per sample", "input rate limits |u[n] - u[n-1]| (inf: none), applied with the bounds"),
        Port("fdi", len(FDI_SETTINGS), 1, "mixed",
             "sensor FDI: CUSUM k, h [innovation standard deviations] (h = inf: no CUSUM), stuck run (0: off), "
             "dropout run, offset samples, recovery samples [samples], machine epsilon of casadi_real (set by the library)"),
    ]


def status_layout(plant: Plant, theta: Sequence[str]) -> list[str]:
    """Names of the entries of the ``status`` output, in order (each 0 or 1)."""
    names = ["ill_conditioned", "all_finite"]
    for s in plant.measurements:
        names += [f"{s.name}_finite", f"{s.name}_in_range", f"{s.name}_in_gate"]
    names += [f"{n}_held" for n in theta]
    return names


def _inputs(port: Port) -> tuple[ca.SX, list[SXScalar]]:
    sym = ca.SX.sym(port.name, port.size)
    return sym, [SXScalar(sym[i]) for i in range(port.size)]


def _identity_measurement(plant: Plant, kernels: Mapping[str, Kernel]) -> bool:
    """True when m = x (H = I, constant): then x̂[0] = y[0] (rkctl.loop.initial_estimate)."""
    if plant.nm != plant.nx:
        return False
    H = kernels["measure"].constant_outputs().get("H")
    return H is not None and is_identity(H, plant.nx)


def fused_step(plant: Plant, theta: Sequence[str], kernels: Sequence[Kernel], controller: str, settings: FusedSettings) -> Kernel:
    """The fused sample step of ``controller`` ("narma_l2" or "gpc") as a :class:`Kernel`."""
    if controller not in FUSED.values():
        raise ValueError(f"controller: expected one of {', '.join(FUSED.values())}, got {controller!r}")
    ks = {k.key: k for k in kernels}
    nx, nu, ny, nm, nth = plant.nx, plant.nu, plant.ny, plant.nm, len(theta)
    K, iters = settings.horizon, settings.iterations
    ops = SX_EXACT
    layout = param_layout(plant, theta)
    ux, uu, um, uy = _unit(plant.states), _unit(plant.inputs), _unit(plant.measurements), _unit(plant.outputs)
    uth = ", ".join(plant.parameter(n).unit for n in theta)
    ins = [
        Port("x_prev", nx, 1, ux, "x_hat[n-1] (at the first sample: the fallback initial estimate)"),
        Port("P_prev", nx, nx, f"({ux})^2", "EKF covariance P[n-1] (at the first sample: P0)"),
        Port("theta_prev", nth, 1, uth, "parameter estimate theta_hat[n-1] (" + ", ".join(theta) + ")"),
        Port("u_prev", nu, 1, uu, "u[n-1], the command applied over the last sample"),
        Port("m", nm, 1, um, "measurements y[n]; NaN or inf marks a missing value"),
        Port("mask", nm, 1, "-", "1 to use a measurement channel, 0 to skip it"),
        Port("r", K * ny, 1, uy, f"reference preview r[n+1..n+K] (K = {K}), k-major"),
        Port("p", sum(b.size for b in layout), 1, "mixed", "settings vector (layout: manifest controller.params)"),
        Port("first", 1, 1, "-", "1 at the first sample (initial estimate, no EKF/estimator step), else 0"),
        Port("fdi_prev", fdi_memory_size(nm), 1, "mixed",
             "sensor FDI memory after the last sample (zeros at the start); per channel: " + ", ".join(FDI_MEMORY)
             + "; then " + ", ".join(FDI_GLOBAL)),
    ]
    outs = [
        Port("x_hat", nx, 1, ux, "x_hat[n] after the EKF update"),
        Port("P", nx, nx, f"({ux})^2", "EKF covariance P[n]"),
        Port("theta", nth, 1, uth, "parameter estimate theta_hat[n]"),
        Port("u", nu, 1, uu, "command u[n]: finite and within [u_lo, u_hi]"),
        Port("ustar", nu, 1, uu, "where the correction started: NARMA-L2 u* (clipped) or u[n-1] (GPC)"),
        Port("du", nu, 1, uu, "total Gauss-Newton correction (eq. 41)"),
        Port("status", 2 + 3 * nm + nth, 1, "-", "0/1 flags: " + ", ".join(status_layout(plant, theta))),
        Port("fdi_mem", fdi_memory_size(nm), 1, "mixed",
             "sensor FDI memory; per channel its state code first (" + ", ".join(f"{i} {n}" for i, n in enumerate(FDI_STATES)) + ")"),
    ]
    with exact_sx():
        syms, (x_prev, P_prev, th_prev, u_prev, m, mask, r, pv, (first,), fdi_prev) = zip(*[_inputs(p) for p in ins])
        pb, off = {}, 0
        for b in layout:
            pb[b.name] = pv[off:off + b.size]
            off += b.size
        gate2 = SymbolicSetting(pb["gate2"][0].sx)

        # 1-3: EKF predict (eq. 20) + update (eq. 21) + estimator (eq. 29), as RKEKF / RKEstimator.
        o1, o2 = nx + nx * nx, nx + nx * nx + nx * nth
        o3 = o2 + nm
        pred = sx_kernel(ks["ekf_predict"])(*x_prev, *u_prev, *th_prev)
        x_pred, A, dth, m_pred, H = pred[:nx], pred[nx:o1], pred[o1:o2], pred[o2:o3], pred[o3:]
        P_pred = predict_covariance(A, P_prev, pb["Q"], nx)
        # sensor FDI on the prior innovations (SensorMonitor): what the update uses, and which channels
        z_used, fdi_mask, fdi_mem = monitor_step(ops, fdi_prev, m, m_pred, H, P_pred, pb["R"],
                                                [c.lo for c in plant.measurements], [c.hi for c in plant.measurements], pb["fdi"], nx, nm)
        use = [mask[i] * fdi_mask[i] for i in range(nm)]
        x_upd, P_upd, flags = update_sequential(
            ops, x_pred, P_pred, m_pred, H, z_used, use, pb["R"], pb["meas_lo"], pb["meas_hi"], gate2, nx, nm
        )
        th_upd, held = estimator_update(
            ops, th_prev, x_upd, x_pred, dth, pb["mu"][0], pb["delta"][0], pb["hold_tol"][0],
            pb["theta_lo"], pb["theta_hi"], nx, nth,
        )

        # first sample: the runner's initial estimate, no EKF or estimator step
        if _identity_measurement(plant, ks):  # y[0] where it lies within the state's declared bounds (NaN does not)
            x_init = [ops.if_else((m[i] >= s.lo) * (m[i] <= s.hi), m[i], x_prev[i]) for i, s in enumerate(plant.states)]
        else:
            x_init = list(x_prev)
        x_hat = [ops.if_else(first, x_init[i], x_upd[i]) for i in range(nx)]
        P = [ops.if_else(first, P_prev[i], P_upd[i]) for i in range(nx * nx)]
        th = [ops.if_else(first, th_prev[j], th_upd[j]) for j in range(nth)]
        flag_out = [ops.if_else(first, 1.0, f) for fl in flags for f in fl]
        held_out = [ops.if_else(first, 0.0, h) for h in held]
        fdi_out = [ops.if_else(first, fdi_prev[i], fdi_mem[i]) for i in range(len(fdi_mem))]

        # 4-6: controller (NarmaL2Controller / GPCController._start, PredictiveController._compile)
        lo, hi = pb["u_lo"], pb["u_hi"]
        if controller == "narma_l2":
            u0 = [0.0] * nu if settings.expand_about == "zero" else list(u_prev)
            ustar, ok = narma_candidate(ops, sx_kernel(ks["predict_1"]), x_hat, th, u0, r[:ny], lo, hi, ny, nu)
            ill: Any = 1 - ok
        else:
            ustar, ill = list(u_prev), False
        u, du = corrected_input(ops, sx_kernel(ks[f"predict_{K}"]), x_hat, th, ustar, u_prev, r, pb["lam"], K, iters, lo, hi, ny, nu,
                                pb["w_y"], pb["du_max"])
        u, finite = safe_command(ops, u, u_prev, lo, hi)
        status = [ill, finite, *flag_out, *held_out]
        out_ex = [column(v) for v in (x_hat, P, th, u, ustar, du, status, fdi_out)]
        name = f"{plant.name}_ctrl_{controller}"
        fn = ca.Function(name, list(syms), out_ex, [p.name for p in ins], [p.name for p in outs], {"cse": True})
    title = "RK-NARMA-L2" if controller == "narma_l2" else "RK-GPC"
    start = "the NARMA-L2 candidate u* (eq. 5-10)" if controller == "narma_l2" else "u[n-1]"
    doc = (
        f"{title}, one whole sample step: EKF predict + update (eq. 20-28), estimator (eq. 29-33), "
        f"Gauss-Newton correction from {start} (eq. 37-42; K = {K}, {iters} iteration(s)), clipping, "
        "non-finite fallback to u[n-1]."
    )
    return Kernel(controller, fn, tuple(ins), tuple(outs), doc)


def fused_kernels(ms: ModelSymbols, kernels: Sequence[Kernel], settings: FusedSettings) -> list[Kernel]:
    """The fused steps this plant supports: NARMA-L2 (needs ny == nu) and GPC (ny >= nu)."""
    plant, theta = ms.plant, ms.theta_names
    out = []
    if plant.ny == plant.nu:
        out.append(fused_step(plant, theta, kernels, FUSED["narma-l2"], settings))
    if plant.ny >= plant.nu:
        out.append(fused_step(plant, theta, kernels, FUSED["gpc"], settings))
    return out
