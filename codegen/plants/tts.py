"""Three-tank system (amira DTS200), paper Table 1 and eq. (43)-(44).

Three cylindrical tanks in series: pump 1 fills tank 1, pump 2 fills tank 2,
tank 3 sits between them. Controlled outputs are the levels of tanks 1 and 2;
all three levels are measured (the DTS200 has a level sensor on every tank).

Assumptions (SPEC.md):

- Level range [0, 0.6] m; the true-plant simulator clips levels to it.
- The controller model replaces every sgn(d)·√(2g|d|) and √(2g|h|) by
  √(2g)·d/(d² + ε²)^(1/4), ε = 1e-3 m; ε = 0 is the exact eq. (44).
- θ = az13 by default.
- Three fault parameters (issue 8) with neutral nominal values: a leak hole in
  tank 1 of area ``S_leak`` (0 m²), and pump efficiencies ``k_p1``, ``k_p2`` (1).
"""

from __future__ import annotations

from casadi import sqrt

from codegen.plant import Parameter, Plant, Signal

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
    parameters=[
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
    ],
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
    x_nominal=[0.29, 0.14, 0.1429],
    u_nominal=[0.752 * UMAX, 0.167 * UMAX],
)
