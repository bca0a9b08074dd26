"""A jacketed exothermic reactor (CSTR, A -> B): outputs in two units, inputs of very different size, one bounded above by 0.

States: the concentrations of A and B [mol/L] (B is not measured), the reactor
and jacket temperatures [degC]. Controlled: the concentration of A and the
reactor temperature. Inputs: the feed flow [L/s] and the cooling duty on the
jacket [W], in [-8500, 0] (heat taken out). The uncertain parameter is the
heat-transfer coefficient UA [W/K] (jacket fouling). Used by the tests as the
plant of another kind (issue 13): nothing in rkctl is specific to it.
"""

from casadi import exp

from rkctl.plant import Parameter, Plant, Signal

R_GAS = 8.314  # [J/(mol K)]


def ode(x, u, p, sm):
    """Mass balances [mol/(L s)] and energy balances [degC/s] of reactor and jacket."""
    k = p.k0 * exp(-p.Ea / (R_GAS * (x.T + 273.15)))  # Arrhenius rate constant [1/s]
    r = k * x.CA  # reaction rate [mol/(L s)]
    dil = u.F / p.V  # dilution rate [1/s]
    return [
        dil * (p.CAin - x.CA) - r,
        -dil * x.CB + r,
        dil * (p.Tin - x.T) + p.dH * r / p.rcp - p.UA / (p.rcp * p.V) * (x.T - x.Tj),
        p.UA / (p.rcp * p.Vj) * (x.T - x.Tj) + u.Qc / (p.rcp * p.Vj),
    ]


def output(x, u):
    """Controlled: concentration of A [mol/L] and reactor temperature [degC]."""
    return [x.CA, x.T]


def measure(x, u):
    """Measured: the A analyser [mol/L], reactor and jacket thermometers [degC]."""
    return [x.CA, x.T, x.Tj]


X0 = [0.6879682796, 0.3120317204, 38.94774787, 30.94774787]  # steady state at F = 0.2 L/s, Qc = -4000 W
U0 = [0.2, -4000.0]

SETTINGS = {
    # objective (37) in scaled outputs (default y_scale: the outputs' ranges, 1 mol/L and 50 degC);
    # lam in (1/input unit)^2: a full-range move of either input weighs like a 1 % output error
    "lam": [1e-2, 1e-10],
    "horizon": 8,  # the thermal time constant is ~15 samples: a one-step horizon sees too little
    "iterations": 2,
    "Q": [1e-8, 1e-8, 1e-6, 1e-6],  # EKF process noise [(mol/L)^2, (mol/L)^2, degC^2, degC^2]
    "R": [0.002**2, 0.05**2, 0.05**2],  # analyser and thermometer variances
    "P0": [1e-4, 1e-2, 1e-2, 1e-2],
    "theta0": [500.0],  # UA [W/K]
    "mu": 0.3,
    "delta": 1e-9,
}

SCENARIOS = {
    "steps": {
        "description": "steps of the A concentration and the reactor temperature, one at a time",
        "steps": 500,
        "x0": X0,
        "u_init": U0,
        "reference": {
            "initial": [X0[0], X0[2]],
            "changes": [[500, "CA_out", 0.66], [1500, "T_out", 40.5], [2500, "CA_out", 0.70], [3500, "T_out", 38.0]],
        },
        "settle_s": 800.0,
        "bands": {"CA_out": 0.005, "T_out": 0.25},
        "cases": {
            "nominal": {},
            "noise": {"noise_std": {"CA_m": 0.002, "T_m": 0.05, "Tj_m": 0.05}},
            "fouling": {"true_params": {"UA": {"ramp": {"from": 500.0, "to": 400.0, "start": 1000.0, "end": 3000.0}}}},
        },
    },
}

PLANT = Plant(
    name="cstr",
    description="Jacketed exothermic CSTR (A -> B): concentration and temperature, feed flow and cooling duty",
    states=[
        Signal("CA", "mol/L", 0.0, 1.0, "concentration of A"),
        Signal("CB", "mol/L", 0.0, 1.0, "concentration of B (not measured)"),
        Signal("T", "degC", 0.0, 100.0, "reactor temperature"),
        Signal("Tj", "degC", -20.0, 100.0, "jacket temperature"),
    ],
    inputs=[
        Signal("F", "L/s", 0.05, 0.5, "feed flow", display=("L/min", 60.0)),  # figures in L/min (display unit)
        Signal("Qc", "W", -8500.0, 0.0, "cooling duty on the jacket (heat taken out: <= 0)"),
    ],
    parameters=[
        Parameter("V", 50.0, "L", 10.0, 100.0, "reactor volume"),
        Parameter("Vj", 10.0, "L", 1.0, 50.0, "jacket volume"),
        Parameter("rcp", 4180.0, "J/(L K)", 3000.0, 5000.0, "volumetric heat capacity"),
        Parameter("UA", 500.0, "W/K", 100.0, 1000.0, "jacket heat-transfer coefficient"),
        Parameter("CAin", 1.0, "mol/L", 0.5, 2.0, "feed concentration of A"),
        Parameter("Tin", 40.0, "degC", 10.0, 60.0, "feed temperature"),
        Parameter("k0", 2.0e7, "1/s", 1e6, 1e8, "Arrhenius pre-exponential factor"),
        Parameter("Ea", 6.0e4, "J/mol", 4e4, 8e4, "activation energy"),
        Parameter("dH", 5.0e4, "J/mol", 1e4, 1e5, "heat of reaction (released)"),
    ],
    ode=ode,
    outputs=[Signal("CA_out", "mol/L", 0.0, 1.0, "concentration of A"), Signal("T_out", "degC", 10.0, 60.0, "reactor temperature")],
    output=output,
    measurements=[
        Signal("CA_m", "mol/L", 0.0, 1.0, "A analyser"),
        Signal("T_m", "degC", 0.0, 100.0, "reactor thermometer"),
        Signal("Tj_m", "degC", -20.0, 100.0, "jacket thermometer"),
    ],
    measure=measure,
    theta=["UA"],
    Ts=10.0,
    eps=0.0,
    x_nominal=X0,
    u_nominal=U0,
    settings=SETTINGS,
    scenarios=SCENARIOS,
    kmax=10,
)
