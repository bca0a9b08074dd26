"""One tank, one pump: the smallest plant rkctl can control (docs/plants.md)."""

from casadi import sqrt

from rkctl.plant import Parameter, Plant, Signal


def ode(x, u, p, sm):
    """Level rate dh/dt [m/s]: pump inflow minus the outflow through the bottom hole."""
    q_out = p.a * sqrt(2 * p.g) * sm.sqrt_abs(x.h)  # Torricelli [m^3/s]
    return [(u.q / 1000 - q_out) / p.A]  # u.q is in L/s


def output(x, u):
    """Controlled output: the level [m]."""
    return [x.h]


def measure(x, u):
    """Measured: the level sensor [m]."""
    return [x.h]


SETTINGS = {
    "lam": [4e-3],  # move penalty: 10 G^2 with G = Ts/A = 0.02 m per L/s
    "Q": 1e-8,  # EKF process noise [m^2]
    "R": 1e-8,  # EKF measurement noise [m^2]
    "P0": 1e-6,  # EKF initial covariance [m^2]
    "theta0": [1e-4],  # first guess of the hole area [m^2]
    "mu": 0.5,  # estimator step size
    "delta": 1e-12,  # estimator regularisation
}

SCENARIOS = {
    "steps": {
        "steps": 600,
        "x0": [0.5],  # start at rest: 0.313 L/s holds 0.5 m
        "u_init": [0.31321],
        "reference": {"initial": [0.5], "changes": [[100, "y", 0.6], [350, "y", 0.4]]},
        "cases": {
            "nominal": {},
            "clogged": {"true_params": {"a": {"step": {"before": 1e-4, "after": 0.8e-4, "time": 200}}}},
        },
    },
}

PLANT = Plant(
    name="tank",
    description="One tank filled by a pump, draining through a hole in its bottom",
    states=[Signal("h", "m", 0.0, 1.0, "water level")],
    inputs=[Signal("q", "L/s", 0.0, 0.5, "pump flow")],
    parameters=[
        Parameter("A", 0.05, "m^2", 0.01, 1.0, "tank cross section"),
        Parameter("a", 1e-4, "m^2", 1e-5, 1e-3, "area of the outlet hole"),
        Parameter("g", 9.81, "m/s^2", 9.0, 10.0, "gravitational acceleration"),
    ],
    ode=ode,
    outputs=[Signal("y", "m", 0.0, 1.0, "water level")],
    output=output,
    measurements=[Signal("m", "m", 0.0, 1.0, "level sensor")],
    measure=measure,
    theta=["a"],
    Ts=1.0,
    eps=1e-3,
    x_nominal=[0.5],
    u_nominal=[0.31321],
    settings=SETTINGS,
    scenarios=SCENARIOS,
)
