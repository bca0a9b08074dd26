"""A row of rooms heated at both ends: a toy plant of any size (tests/test_any_plant.py).

N_ROOMS rooms in a row exchange heat with their neighbours (conductance k) and
lose it to the outside (h·ΔT + s·ΔT², ΔT = T − Ta); a heater warms the first
room and, with two or more rooms, a second one the last room. Controlled: the
temperatures of the end rooms (with N_OUT = 3 also their mean, so that
least-squares GPC has more outputs than inputs). Measured: the first room and
the middle one, so the last room is controlled without being measured (the
EKF reconstructs it from the model). θ = h. Nothing here is a tank: no square
roots, ε = 0.

Change N_ROOMS (1, 5, 12, ...) or N_OUT and run ``rkctl codegen`` again.
"""

from rkctl.plant import Parameter, Plant, Signal

N_ROOMS = 5  # number of states
N_OUT = 2  # controlled outputs: 1 for one room; 2 (square) or 3 (more outputs than inputs) otherwise

NU = 1 if N_ROOMS == 1 else 2
ENDS = [1] if N_ROOMS == 1 else [1, N_ROOMS]  # rooms with a heater and a controlled temperature
SENSED = [1] if N_ROOMS == 1 else [1, N_ROOMS // 2 + 1]  # rooms with a thermometer


def ode(x, u, p, sm):
    """Temperature rates [degC/s]: heaters, conduction to neighbours, losses, over the heat capacity."""
    T = [getattr(x, f"T{i + 1}") for i in range(N_ROOMS)]
    heat = [0.0] * N_ROOMS  # [kW]
    for j, room in enumerate(ENDS):
        heat[room - 1] = heat[room - 1] + getattr(u, f"P{j + 1}")
    for i in range(N_ROOMS - 1):
        q = p.k * (T[i] - T[i + 1])
        heat[i], heat[i + 1] = heat[i] - q, heat[i + 1] + q
    return [(heat[i] - p.h * (T[i] - p.Ta) - p.s * (T[i] - p.Ta) ** 2) / p.C for i in range(N_ROOMS)]


def output(x, u):
    """Controlled: the end rooms' temperatures (and their mean when N_OUT = 3) [degC]."""
    ys = [getattr(x, f"T{room}") for room in ENDS]
    return ys + [(ys[0] + ys[-1]) / 2] * (N_OUT - len(ys))


def measure(x, u):
    """Measured: the first and the middle room [degC]."""
    return [getattr(x, f"T{room}") for room in SENSED]


_T = dict(unit="degC", lo=-20.0, hi=80.0)
REF = [20.0, 18.0][:NU]  # set points of the end rooms [degC]
REF_STEP = [REF[0] + 2.0, *REF[1:]]  # room 1 two degrees warmer at t = 400 s
SETTINGS = {"lam": [0.1] * NU, "Q": 1e-6, "R": 1e-6, "P0": 1e-4, "theta0": [0.1], "mu": 0.5, "delta": 1e-9}
SCENARIOS = {
    "warmup": {
        "steps": 800,
        "x0": [15.0] * N_ROOMS,  # starts cold, away from any equilibrium
        "u_init": [0.5] * NU,
        "reference": {
            "initial": REF + [(REF[0] + REF[-1]) / 2] * (N_OUT - NU),
            "changes": [[400, "y1", REF_STEP[0]]] + [[400, "y3", (REF_STEP[0] + REF_STEP[-1]) / 2]] * (N_OUT - NU),
        },
        "cases": {
            "nominal": {},
            "window": {"true_params": {"h": {"step": {"before": 0.1, "after": 0.12, "time": 600}}}},
        },
    }
}

PLANT = Plant(
    name="thermal_row",
    description=f"{N_ROOMS} rooms in a row, heated at the ends",
    states=[Signal(f"T{i + 1}", description=f"temperature of room {i + 1}", **_T) for i in range(N_ROOMS)],
    inputs=[Signal(f"P{j + 1}", "kW", 0.0, 5.0, f"heater in room {room}") for j, room in enumerate(ENDS)],
    parameters=[
        Parameter("C", 10.0, "kJ/K", 1.0, 100.0, "heat capacity of a room"),
        Parameter("k", 0.5, "kW/K", 0.0, 5.0, "conductance between neighbours"),
        Parameter("h", 0.1, "kW/K", 0.01, 1.0, "linear loss to the outside"),
        Parameter("s", 0.002, "kW/K^2", 0.0, 0.1, "quadratic loss to the outside"),
        Parameter("Ta", 10.0, "degC", -20.0, 40.0, "outside temperature"),
    ],
    ode=ode,
    outputs=[Signal(f"y{i + 1}", **_T) for i in range(N_OUT)],
    output=output,
    measurements=[Signal(f"m{i + 1}", description=f"thermometer in room {room}", **_T) for i, room in enumerate(SENSED)],
    measure=measure,
    theta=["h"],
    Ts=1.0,
    eps=0.0,
    x_nominal=[15.0] * N_ROOMS,
    u_nominal=[0.5] * NU,
    settings=SETTINGS,
    scenarios=SCENARIOS,
)
