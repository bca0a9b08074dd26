"""Test plant of the identification tests: signed inputs and outputs in two units.

A tank filled by a pump (level h [m], Torricelli outflow through a hole of area
a) beside a block whose temperature T [degC] a Peltier element moves up or
down: its heat flow P [W] is signed (cooling < 0), and the block loses heat
k·(T − T_amb) to the room. Not a shipped plant: tests/test_identify_workflow.py
generates it into a temporary folder.
"""

from casadi import sqrt

from rkctl.plant import Parameter, Plant, Signal

X0 = [0.5, 20.0]
U0 = [0.31321, 0.0]  # 0.313 L/s holds 0.5 m; no heat flow holds the room temperature


def ode(x, u, p, sm):
    """Level rate [m/s] and temperature rate [degC/s]."""
    q_out = p.a * sqrt(2 * 9.81) * sm.sqrt_abs(x.h)
    return [(u.q / 1000 - q_out) / p.A, (p.eta * p.gain * u.P - p.k * (x.T - p.T_amb)) / p.C]


def output(x, u):
    """Controlled: the level [m] and the block temperature [degC]."""
    return [x.h, x.T]


def measure(x, u):
    """Measured: level sensor [m] and thermometer [degC]."""
    return [x.h, x.T]


PLANT = Plant(
    name="peltier_tank",
    description="Tank level and a Peltier-cooled block: signed heat flow, outputs in m and degC",
    states=[Signal("h", "m", 0.0, 1.0, "water level"), Signal("T", "degC", -20.0, 80.0, "block temperature")],
    inputs=[Signal("q", "L/s", 0.0, 0.5, "pump flow"), Signal("P", "W", -60.0, 60.0, "Peltier heat flow into the block (cooling < 0)")],
    parameters=[
        Parameter("A", 0.05, "m^2", 0.01, 1.0, "tank cross section"),
        Parameter("a", 1e-4, "m^2", 1e-5, 1e-3, "area of the outlet hole"),
        Parameter("eta", 0.8, "-", 0.1, 1.5, "share of the Peltier power that reaches the block"),
        Parameter("gain", 1.0, "-", 0.1, 10.0, "driver gain: P is the commanded heat flow (enters only as eta*gain)"),
        Parameter("k", 2.0, "W/K", 0.1, 20.0, "heat loss coefficient to the room"),
        Parameter("C", 400.0, "J/K", 10.0, 1e4, "heat capacity of the block"),
        Parameter("T_amb", 20.0, "degC", 0.0, 40.0, "room temperature"),
    ],
    ode=ode,
    outputs=[Signal("y_h", "m", 0.0, 1.0, "level"), Signal("y_T", "degC", -20.0, 80.0, "block temperature")],
    output=output,
    measurements=[Signal("m_h", "m", 0.0, 1.0, "level sensor"), Signal("m_T", "degC", -20.0, 80.0, "thermometer")],
    measure=measure,
    theta=["a"],
    Ts=1.0,
    eps=1e-3,
    x_nominal=X0,
    u_nominal=U0,
    settings={"lam": [4e-3, 1e-4], "Q": [1e-8, 1e-6], "R": [4e-6, 2.5e-3], "P0": [1e-6, 1e-2], "theta0": [1e-4],
            "mu": 0.5, "delta": 1e-12},
    scenarios={
        "steps": {
            "steps": 400, "x0": X0, "u_init": U0, "index": "scaled",
            "reference": {"initial": X0, "changes": [[100, "y_h", 0.55], [250, "y_T", 15.0]]},
            "cases": {"nominal": {}, "noise": {"noise_std": {"m_h": 0.002, "m_T": 0.05}}},
        },
    },
    safety={"fallback": "safe", "u_safe": [0.0, 0.0], "description": "pump and Peltier off"},
)
