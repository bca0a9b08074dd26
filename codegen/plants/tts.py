"""Three-tank system (amira DTS200), paper Table 1 and eq. (43)-(44).

Three cylindrical tanks in series: pump 1 fills tank 1, pump 2 fills tank 2,
tank 3 sits between them. Controlled outputs are the levels of tanks 1 and 2;
all three levels are measured (the DTS200 has a level sensor on every tank).

Assumptions (docs/assumptions.md):

- Level range [0, 0.6] m; the true-plant simulator clips levels to it.
- The controller model replaces every sgn(d)·√(2g|d|) and √(2g|h|) by
  √(2g)·d/(d² + ε²)^(1/4), ε = 1e-3 m; ε = 0 is the exact eq. (44).
- θ = az13 by default.
- Three fault parameters with neutral nominal values: a leak hole in
  tank 1 of area ``S_leak`` (0 m²), and pump efficiencies ``k_p1``, ``k_p2`` (1).
"""

from __future__ import annotations

import math

from casadi import sqrt

from rkctl.plant import Parameter, Plant, Signal

UMAX = 1e-4  # pump limit [m^3/s] (section 4)


def ode(x, u, p, sm):
    """Eq. (43)-(44): level derivatives [m/s]."""
    c = p.Sn * sqrt(2 * p.g)
    q13 = p.az13 * c * sm.ssqrt(x.h1 - x.h3)
    q32 = p.az32 * c * sm.ssqrt(x.h3 - x.h2)
    q10 = p.az10 * c * sm.sqrt_abs(x.h1)
    q20 = p.az20 * c * sm.sqrt_abs(x.h2)
    q30 = p.az30 * c * sm.sqrt_abs(x.h3)
    q_leak = p.S_leak * sqrt(2 * p.g) * sm.sqrt_abs(x.h1)
    inv_a = 1 / p.A  # a constant unless A is in theta: one multiply instead of a divide
    return [
        (p.k_p1 * u.u1 - q13 - q10 - q_leak) * inv_a,
        (p.k_p2 * u.u2 + q32 - q20) * inv_a,
        (q13 - q32 - q30) * inv_a,
    ]


def output(x, u):
    """Controlled outputs y1 = h1, y2 = h2 [m]."""
    return [x.h1, x.h2]


def measure(x, u):
    """Measured levels of all three tanks [m]."""
    return [x.h1, x.h2, x.h3]


_LEVEL = dict(unit="m", lo=0.0, hi=0.6)
PARAMETERS = [
    Parameter("az13", 0.52, "-", 0.05, 1.5, "outflow coefficient, tank 1 -> tank 3"),
    Parameter("az32", 0.55, "-", 0.05, 1.5, "outflow coefficient, tank 3 -> tank 2"),
    Parameter("az10", 0.26, "-", 0.05, 1.5, "outflow coefficient, tank 1 -> reservoir"),
    Parameter("az20", 0.28, "-", 0.05, 1.5, "outflow coefficient, tank 2 -> reservoir"),
    Parameter("az30", 0.45, "-", 0.05, 1.5, "outflow coefficient, tank 3 -> reservoir"),
    Parameter("A", 0.0154, "m^2", 1e-3, 1.0, "tank cross section"),
    Parameter("Sn", 5e-5, "m^2", 1e-6, 1e-3, "cross section of the connecting pipes"),
    Parameter("g", 9.81, "m/s^2", 9.0, 10.0, "gravitational acceleration"),
    Parameter("S_leak", 0.0, "m^2", 0.0, 1e-4, "fault: area of a leak hole in tank 1"),
    Parameter("k_p1", 1.0, "-", 0.0, 1.5, "fault: efficiency of pump 1"),
    Parameter("k_p2", 1.0, "-", 0.0, 1.5, "fault: efficiency of pump 2"),
]
_P = {q.name: q.value for q in PARAMETERS}


def steady_state(h1: float, h2: float) -> tuple[list[float], list[float]]:
    """Exact steady state (eq. 43-44, nominal Table 1) holding h1, h2 [m].

    Tank 3 settles where Q13 = Q32 + Q30 (bisection on h3 in (h2, h1));
    then u1 = Q13 + Q10 and u2 = Q20 - Q32 [m^3/s].
    """
    c = _P["Sn"] * math.sqrt(2 * _P["g"])

    def balance(h3: float) -> float:
        return _P["az13"] * math.sqrt(h1 - h3) - _P["az32"] * math.sqrt(h3 - h2) - _P["az30"] * math.sqrt(h3)

    lo, hi = h2, h1
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if balance(mid) > 0 else (lo, mid)
    h3 = 0.5 * (lo + hi)
    q13 = _P["az13"] * c * math.sqrt(h1 - h3)
    q32 = _P["az32"] * c * math.sqrt(h3 - h2)
    u = [q13 + _P["az10"] * c * math.sqrt(h1), _P["az20"] * c * math.sqrt(h2) - q32]
    return [h1, h2, h3], u


_X0, _U0 = steady_state(0.29, 0.14)
_TS_OVER_A = 1.0 / _P["A"]

#: docs/assumptions.md defaults, found by a grid search in an independent prototype on TTS-A.
SETTINGS = {
    "lam": [10 * _TS_OVER_A**2] * 2,  # move penalty lambda_r = 10 (Ts/A)^2 [(m/(m^3/s))^2]
    "Q": (1e-4) ** 2,  # EKF process noise [m^2]
    "R": (1e-4) ** 2,  # EKF measurement noise [m^2] (0.03^2 in the noise case)
    "P0": (1e-3) ** 2,  # initial covariance [m^2]
    "theta0": [0.52],  # initial az13 estimate [-]
    "mu": 0.5,  # estimator step size [-]
    "delta": 1e-7,  # estimator regularisation
    "horizon": 1,
    "iterations": 1,
}

#: Benchmark scenario TTS-A (docs/assumptions.md): x0 is the exact steady state of r(0).
SCENARIOS = {
    "TTS-A": {
        "description": "The benchmark of docs/assumptions.md: alternating level steps inside the feasible wedge",
        "paper": True,  # the paper's benchmark: rkctl reproduce numbers figures and tables as the paper does
        "steps": 1200,
        "settle_s": 60.0,  # settling window after each set-point change [s] (docs/assumptions.md)
        "recovery_bands": {"y1": 5e-3, "y2": 5e-3},  # a fault study's "back within" band: 5 mm [m]
        "x0": _X0,
        "u_init": _U0,
        "reference": {
            "initial": [0.29, 0.14],
            "changes": [
                [100, "y1", 0.32], [200, "y2", 0.155], [300, "y1", 0.35], [400, "y2", 0.17],
                [500, "y1", 0.33], [600, "y2", 0.15], [700, "y1", 0.30], [800, "y2", 0.135],
                [900, "y1", 0.27], [1000, "y2", 0.125],
            ],
        },
        "cases": {
            "nominal": {"description": "nominal plant, exact measurements"},
            "noise": {
                "description": "N(0, 0.03^2) m noise on y1 and y2",
                "noise_std": {"m1": 0.03, "m2": 0.03},
                # sensor FDI: CUSUM reference k = 0.25 sigma, for a shift of ~0.5 sigma (a 2 cm offset
                # under 3 cm noise); h stays 40 sigma: no false alarm over the 10^6-sample soak (docs/faults.md)
                "settings": {"R": [0.03**2, 0.03**2, 0.03**2], "fdi_k": 0.25},
            },
            "param": {
                "description": "az13(t) = 0.52 + 0.28 sin(0.0133 pi t) in the true plant",
                "true_params": {"az13": {"sine": {"offset": 0.52, "amplitude": 0.28, "omega": 0.0133 * math.pi}}},
            },
        },
    },
}

#: Named faults for ``rkctl run --fault NAME``; the kinds are in rkctl/sim/faults.py.
#: Onset 150 s: 50 s before the next set-point change of TTS-A, after the first one has settled.
LEAK_DIAMETER = 2e-3  # [m]: a round 2 mm hole in the bottom of tank 1
FAULT_TIME = 150.0  # [s]
FAULTS = {
    "leak1": {
        "kind": "parameter", "parameter": "S_leak", "value": math.pi * (LEAK_DIAMETER / 2) ** 2, "time": FAULT_TIME,
        "description": "leak in tank 1: a 2 mm hole, S_leak = pi (1 mm)^2 = 3.14e-6 m^2, extra outflow "
        "Q_leak = S_leak sqrt(2 g h1) (7.5e-6 m^3/s = 10 % of u1 at h1 = 0.29 m)",
    },
    "clog13": {
        "kind": "parameter", "parameter": "az13", "fraction": 0.4, "time": FAULT_TIME,
        "description": "pipe 1-3 partly clogged: az13 steps to 40 % of nominal (0.52 -> 0.208), Q13 falls by 60 %",
    },
    "pump1": {
        "kind": "actuator", "parameter": "k_p1", "value": 0.7, "time": FAULT_TIME,
        "description": "pump 1 delivers 70 % of its command: inflow k_p1 u1 with k_p1 = 0.7",
    },
    "bias_h2": {
        "kind": "sensor_bias", "channel": "m2", "bias": 0.02, "time": FAULT_TIME,
        "description": "level sensor of tank 2 reads 2 cm too high (offset fault)",
    },
    "dropout_h1": {
        "kind": "sensor_dropout", "channel": "m1", "duration": 30.0, "time": FAULT_TIME,
        "description": "level sensor of tank 1 delivers no value (NaN) for 30 s",
    },
    "stuck_h2": {
        "kind": "sensor_stuck", "channel": "m2", "time": FAULT_TIME,
        "description": "level sensor of tank 2 freezes at its last reading",
    },
}

#: What a rig client (rkctl connect) does when it cannot control the plant. A sample that misses its
#: deadline holds the last good command: one late sample of a plant with minutes of time constants is
#: harmless, and switching the pumps off and on again for it costs more than it saves (measured in
#: docs/rig.md). A lost connection may last: the pumps go off, and so they do at the end of a run.
SAFETY = {
    "fallback": "hold",
    "lost_connection": "safe",
    "u_safe": [0.0, 0.0],
    "description": "pumps off: the tanks drain through their outlets and cannot overflow",
}

PLANT = Plant(
    name="tts",
    description="Three-tank system DTS200 (Table 1, eq. 43-44)",
    states=[
        Signal("h1", description="level of tank 1", **_LEVEL),
        Signal("h2", description="level of tank 2", **_LEVEL),
        Signal("h3", description="level of tank 3", **_LEVEL),
    ],
    inputs=[
        Signal("u1", "m^3/s", 0.0, UMAX, "flow of pump 1 into tank 1"),
        Signal("u2", "m^3/s", 0.0, UMAX, "flow of pump 2 into tank 2"),
    ],
    parameters=PARAMETERS,
    ode=ode,
    outputs=[Signal("y1", description="level of tank 1", **_LEVEL), Signal("y2", description="level of tank 2", **_LEVEL)],
    output=output,
    measurements=[
        Signal("m1", description="measured level of tank 1", **_LEVEL),
        Signal("m2", description="measured level of tank 2", **_LEVEL),
        Signal("m3", description="measured level of tank 3", **_LEVEL),
    ],
    measure=measure,
    theta=["az13"],
    Ts=1.0,
    eps=1e-3,
    x_nominal=_X0,
    u_nominal=_U0,
    settings=SETTINGS,
    scenarios=SCENARIOS,
    faults=FAULTS,
    safety=SAFETY,
)
