"""Quadruple-tank process, minimum-phase operating point P− (Johansson 2000).

K. H. Johansson, "The quadruple-tank process: a multivariable laboratory
process with an adjustable zero", IEEE Trans. Control Systems Technology
8(3):456-465, 2000 (doi:10.1109/87.845876).

Four tanks: pump 1 (voltage v1) feeds tank 1 (fraction γ1) and tank 4
(fraction 1 − γ1); pump 2 feeds tank 2 (γ2) and tank 3 (1 − γ2). The upper
tanks 3 and 4 drain into the lower tanks 1 and 2, the lower tanks into the
sump. Mass balances and Bernoulli's law give the paper's eq. (1)::

    dh1/dt = −a1/A1·√(2g h1) + a3/A1·√(2g h3) + γ1 k1/A1·v1
    dh2/dt = −a2/A2·√(2g h2) + a4/A2·√(2g h4) + γ2 k2/A2·v2
    dh3/dt = −a3/A3·√(2g h3) + (1 − γ2) k2/A3·v2
    dh4/dt = −a4/A4·√(2g h4) + (1 − γ1) k1/A4·v1

The measured level signals are kc·h1 and kc·h2 [V] (paper section II).

Where every number comes from
-----------------------------
- Table I of the paper: A1 = A3 = 28 cm², A2 = A4 = 32 cm², a1 = a3 = 0.071 cm²,
  a2 = a4 = 0.057 cm², kc = 0.50 V/cm, g = 981 cm/s².
- Table II, operating point P− (minimum phase, γ1 + γ2 = 1.30 > 1):
  (h1, h2) = (12.4, 12.7) cm, (h3, h4) = (1.8, 1.4) cm, (v1, v2) = (3.00, 3.00) V,
  (k1, k2) = (3.33, 3.35) cm³/(V s), (γ1, γ2) = (0.70, 0.60); time constants
  T = (62, 90, 23, 30) s. The values were checked against two independent
  transcriptions (Seborg et al., *Process Dynamics and Control*, App. 14.1, which
  also gives the 20 cm tank height, and the open-source CPSEC
  ``probabilistic-recovery`` simulator); we could not consult the original PDF.
- The published levels of P− are measurements on the rig. With the Table I/II
  parameters the exact steady state at v = (3, 3) V is
  h = (12.26, 12.78, 1.63, 1.41) cm (computed below by :func:`steady_state`),
  within 0.2 cm of the table; we start the scenario at the exact one so that
  t = 0 is an equilibrium of the simulated plant.

Project choices (assumptions, documented here and in docs/plants.md)
--------------------------------------------------------------------
- Units: levels in cm, pump voltages in V, outputs and measurements in V
  (kc·h, as the rig delivers them), time in s. kc is a fixed sensor gain
  (module constant ``KC``): output maps cannot read parameters.
- Controlled outputs y1 = kc·h1, y2 = kc·h2 [V]. Measured: the same two lower
  levels only (as on Johansson's rig), so the upper levels h3, h4 are never
  measured and the EKF must reconstruct them: H = kc·[I2 0] ≠ I, nm < nx. (The
  three-tank plant exercises the other case, more measurements than outputs.)
- Inputs: v1, v2 ∈ [0, 10] V (the rig's pump drive range; not in the tables).
- Levels: [0, 20] cm (tank height); the simulator clips to it.
- θ = a1 (outflow area of tank 1), bounds [0.01, 0.2] cm²; any subset of the
  parameters may be chosen at generation time (``--theta``).
- Smoothing of the controller model: ε = 0.1 cm, the same physical width as
  the three-tank system's 1e-3 m. The smoothed root differs from √h by
  (1 + ε²/h²)^(-1/4) − 1: −0.09 % at h3 = 1.63 cm, −0.002 % at h1 = 12.3 cm,
  −1 % at 0.5 cm (the lowest upper level in the transients of QT-A). Measured at P−, one
  controller-model step differs from the exact plant by ≈ 1.2e-4 cm, almost all
  of it smoothing: with ε = 0 the single RK4 step of 1 s is within 4e-8 cm of
  the simulator (40 sub-steps).
- Ts = 1 s: the fastest time constant at P− is T3 = 23 s (Table II), so one
  sample is < 1/20 of it and |λ|·Ts ≈ 0.04 is deep inside RK4's stability
  region (see the 4e-8 cm above); it also keeps the project's time convention
  (docs/assumptions.md). The one-sample NARMA-L2 gain G is then nearly diagonal,
  G_ii ≈ kc·γi·ki·Ts/Ai ≈ 0.04 V/V, and well conditioned.
"""

from __future__ import annotations

import math

from casadi import sqrt

from rkctl.plant import Parameter, Plant, Signal

KC = 0.50  # level sensor gain [V/cm] (Table I)
VMAX = 10.0  # pump voltage limit [V] (project assumption)
HMAX = 20.0  # tank height [cm] (Seborg et al., App. 14.1)
V0 = (3.00, 3.00)  # pump voltages at P- [V] (Table II)


def ode(x, u, p, sm):
    """Paper eq. (1): level derivatives [cm/s]."""
    r2g = sqrt(2 * p.g)
    q1 = p.a1 * r2g * sm.sqrt_abs(x.h1)  # outflows [cm^3/s]
    q2 = p.a2 * r2g * sm.sqrt_abs(x.h2)
    q3 = p.a3 * r2g * sm.sqrt_abs(x.h3)
    q4 = p.a4 * r2g * sm.sqrt_abs(x.h4)
    f1, f2 = p.k1 * u.v1, p.k2 * u.v2  # pump flows [cm^3/s]
    return [
        (q3 - q1 + p.gamma1 * f1) / p.A1,
        (q4 - q2 + p.gamma2 * f2) / p.A2,
        ((1 - p.gamma2) * f2 - q3) / p.A3,
        ((1 - p.gamma1) * f1 - q4) / p.A4,
    ]


def output(x, u):
    """Controlled outputs: lower-tank level signals kc·h1, kc·h2 [V]."""
    return [KC * x.h1, KC * x.h2]


def measure(x, u):
    """Measured: the same two lower-tank level signals [V]; h3, h4 are not measured."""
    return [KC * x.h1, KC * x.h2]


PARAMETERS = [
    Parameter("A1", 28.0, "cm^2", 1.0, 1000.0, "cross section of tank 1 (Table I)"),
    Parameter("A2", 32.0, "cm^2", 1.0, 1000.0, "cross section of tank 2 (Table I)"),
    Parameter("A3", 28.0, "cm^2", 1.0, 1000.0, "cross section of tank 3 (Table I)"),
    Parameter("A4", 32.0, "cm^2", 1.0, 1000.0, "cross section of tank 4 (Table I)"),
    Parameter("a1", 0.071, "cm^2", 0.01, 0.2, "outlet area of tank 1 (Table I)"),
    Parameter("a2", 0.057, "cm^2", 0.01, 0.2, "outlet area of tank 2 (Table I)"),
    Parameter("a3", 0.071, "cm^2", 0.01, 0.2, "outlet area of tank 3 (Table I)"),
    Parameter("a4", 0.057, "cm^2", 0.01, 0.2, "outlet area of tank 4 (Table I)"),
    Parameter("k1", 3.33, "cm^3/(V s)", 0.5, 10.0, "gain of pump 1 at P- (Table II)"),
    Parameter("k2", 3.35, "cm^3/(V s)", 0.5, 10.0, "gain of pump 2 at P- (Table II)"),
    Parameter("gamma1", 0.70, "-", 0.0, 1.0, "valve 1: share of pump 1 into tank 1 at P- (Table II)"),
    Parameter("gamma2", 0.60, "-", 0.0, 1.0, "valve 2: share of pump 2 into tank 2 at P- (Table II)"),
    Parameter("g", 981.0, "cm/s^2", 970.0, 990.0, "gravitational acceleration (Table I)"),
]
_P = {q.name: q.value for q in PARAMETERS}


def steady_state(v1: float, v2: float, **params: float) -> list[float]:
    """Exact equilibrium levels [cm] for constant pump voltages v1, v2 [V] (eq. 1 = 0).

    ``params`` override the nominal parameters (e.g. ``a1=0.06``).
    """
    p = {**_P, **params}
    r2g = math.sqrt(2 * p["g"])
    q4 = (1 - p["gamma1"]) * p["k1"] * v1  # tank 4 passes its inflow on
    q3 = (1 - p["gamma2"]) * p["k2"] * v2
    q1 = q3 + p["gamma1"] * p["k1"] * v1
    q2 = q4 + p["gamma2"] * p["k2"] * v2
    return [(q / (a * r2g)) ** 2 for q, a in ((q1, p["a1"]), (q2, p["a2"]), (q3, p["a3"]), (q4, p["a4"]))]


def steady_input(h1: float, h2: float, **params: float) -> list[float]:
    """Pump voltages [V] that hold the lower levels h1, h2 [cm] in steady state.

    Summing eq. (1) per pump: a1√(2g h1) = γ1 k1 v1 + (1 − γ2) k2 v2 and
    a2√(2g h2) = (1 − γ1) k1 v1 + γ2 k2 v2, a 2x2 linear system in (k1 v1, k2 v2)
    with determinant γ1 + γ2 − 1 (0.30 at P−).
    """
    p = {**_P, **params}
    r2g = math.sqrt(2 * p["g"])
    q1, q2 = p["a1"] * r2g * math.sqrt(h1), p["a2"] * r2g * math.sqrt(h2)
    g1, g2 = p["gamma1"], p["gamma2"]
    det = g1 + g2 - 1
    w1 = (g2 * q1 - (1 - g2) * q2) / det  # k1 v1
    w2 = (g1 * q2 - (1 - g1) * q1) / det  # k2 v2
    return [w1 / p["k1"], w2 / p["k2"]]


_X0 = steady_state(*V0)
_R0 = [KC * _X0[0], KC * _X0[1]]  # initial reference: the P- output signals [V]

#: Default tuning, chosen by a grid search on QT-A (NARMA-L2, sum of J over the
#: three cases; docs/plants.md): lam in {0.3..50}·G², Q in {1e-7..1e-3} cm²,
#: P0 in {1e-4, 1e-2, 1} cm², mu in {0.1, 0.5, 1}, R in {1e-6, 1e-4} V². The
#: move penalty follows the three-tank rule lam = 10·G² with G the one-sample
#: gain kc·gamma·k·Ts/A of each pump onto its lower tank [V/V].
_G = [KC * _P["gamma1"] * _P["k1"] / _P["A1"], KC * _P["gamma2"] * _P["k2"] / _P["A2"]]
SETTINGS = {
    "lam": [10 * g * g for g in _G],  # move penalty [(V/V)^2]
    "Q": 1e-6,  # EKF process noise [cm^2]
    "R": 1e-6,  # EKF measurement noise [V^2] (0.05^2 in the noise case)
    "P0": 1e-4,  # initial covariance [cm^2]
    "theta0": [_P["a1"]],  # initial a1 estimate [cm^2]
    "mu": 0.5,  # estimator step size [-]
    "delta": 1e-6,  # estimator regularisation [(cm/cm^2)^2]; J0'J0 is ~30 at P-
    "horizon": 1,
    "iterations": 1,
}

#: Benchmark scenario QT-A: level steps of 1-2 cm around P-, one output at a time.
SCENARIOS = {
    "QT-A": {
        "description": "steps of the lower-tank levels around P- (x0: exact steady state at v = (3, 3) V)",
        "index": "eq45",  # relative to r and u_max (both > 0 here), as for the paper's plant
        "steps": 1600,
        "settle_s": 60.0,  # settling window after each set-point change [s]
        "x0": _X0,
        "u_init": list(V0),
        "reference": {
            "initial": _R0,
            "changes": [
                [200, "y1", KC * 14.0], [400, "y2", KC * 14.0], [600, "y1", KC * 11.0],
                [800, "y2", KC * 11.5], [1000, "y1", KC * 13.0], [1200, "y2", KC * 12.0],
                [1400, "y1", _R0[0]],
            ],
        },
        "cases": {
            "nominal": {"description": "nominal plant, exact measurements"},
            "noise": {
                "description": "N(0, 0.05^2) V noise (0.1 cm) on both level signals",
                "noise_std": {"m1": 0.05, "m2": 0.05},
                "settings": {"R": [0.05**2, 0.05**2]},
            },
            "param": {
                "description": "tank 1 outlet partly clogged: a1 steps from 0.071 to 0.060 cm^2 at t = 300 s (true plant)",
                "true_params": {"a1": {"step": {"before": _P["a1"], "after": 0.060, "time": 300.0}}},
            },
        },
    },
}

_LEVEL = dict(unit="cm", lo=0.0, hi=HMAX)
_SIGNAL = dict(unit="V", lo=0.0, hi=KC * HMAX)

#: What a rig client (rkctl connect) does when it cannot control the plant: any sample it cannot
#: control in time, and the end of a run, switch the pumps off.
SAFETY = {
    "fallback": "safe",
    "u_safe": [0.0, 0.0],
    "description": "pumps off (0 V): the tanks drain and cannot overflow",
}

PLANT = Plant(
    name="quadruple_tank",
    description="Quadruple-tank process (Johansson 2000), minimum-phase operating point P-",
    states=[
        Signal("h1", description="level of tank 1 (lower left)", **_LEVEL),
        Signal("h2", description="level of tank 2 (lower right)", **_LEVEL),
        Signal("h3", description="level of tank 3 (upper left, drains into tank 1)", **_LEVEL),
        Signal("h4", description="level of tank 4 (upper right, drains into tank 2)", **_LEVEL),
    ],
    inputs=[
        Signal("v1", "V", 0.0, VMAX, "voltage of pump 1 (tanks 1 and 4)"),
        Signal("v2", "V", 0.0, VMAX, "voltage of pump 2 (tanks 2 and 3)"),
    ],
    parameters=PARAMETERS,
    ode=ode,
    outputs=[
        Signal("y1", description="level signal of tank 1, kc*h1", **_SIGNAL),
        Signal("y2", description="level signal of tank 2, kc*h2", **_SIGNAL),
    ],
    output=output,
    measurements=[
        Signal("m1", description="measured level signal of tank 1", **_SIGNAL),
        Signal("m2", description="measured level signal of tank 2", **_SIGNAL),
    ],
    measure=measure,
    theta=["a1"],
    Ts=1.0,
    eps=0.1,
    x_nominal=_X0,
    u_nominal=list(V0),
    settings=SETTINGS,
    scenarios=SCENARIOS,
    safety=SAFETY,
)
