"""Test plant of the any-plant tests: a fast mechanical drive with signed inputs, outputs in m and rad.

A cart (mass M, viscous friction b) pulled by a force F [N] is tied by an
elastic belt (stiffness kb, damping cb) to a pulley of radius rp on a flywheel
(inertia Jf, bearing friction bf) driven by a torque T [N·m]. The belt force
kb·s + cb·ṡ acts on the stretch s = x − rp·φ. Every position with x = rp·φ is
an equilibrium at F = T = 0 (the plant integrates: no restoring force), and its
two modes are lightly damped. Ts = 0.01 s. Not a shipped plant: the tests
generate it into a temporary folder.
"""

from rkctl.plant import Parameter, Plant, Signal

X0 = [0.0, 0.0, 0.0, 0.0]
U0 = [0.0, 0.0]


def ode(x, u, p, sm):
    """Velocity [m/s], acceleration [m/s^2], angular velocity [rad/s], angular acceleration [rad/s^2]."""
    belt = p.kb * (x.x - p.rp * x.phi) + p.cb * (x.v - p.rp * x.w)  # [N]
    return [x.v, (u.F - belt - p.b * x.v) / p.M, x.w, (u.T + p.rp * belt - p.bf * x.w) / p.Jf]


def output(x, u):
    """Controlled: cart position [m] and flywheel angle [rad]."""
    return [x.x, x.phi]


def measure(x, u):
    """Measured: cart encoder [m] and flywheel encoder [rad]."""
    return [x.x, x.phi]


PLANT = Plant(
    name="belt_drive",
    description="Cart and flywheel on an elastic belt: signed force and torque, outputs in m and rad, Ts = 0.01 s",
    states=[
        Signal("x", "m", -1.0, 1.0, "cart position"),
        Signal("v", "m/s", -5.0, 5.0, "cart velocity"),
        Signal("phi", "rad", -20.0, 20.0, "flywheel angle"),
        Signal("w", "rad/s", -100.0, 100.0, "flywheel angular velocity"),
    ],
    inputs=[Signal("F", "N", -20.0, 20.0, "force on the cart"), Signal("T", "N*m", -2.0, 2.0, "torque on the flywheel")],
    parameters=[
        Parameter("M", 1.0, "kg", 0.1, 10.0, "cart mass"),
        Parameter("b", 2.0, "N*s/m", 0.2, 10.0, "cart friction"),
        Parameter("kb", 200.0, "N/m", 10.0, 2000.0, "belt stiffness"),
        Parameter("cb", 0.5, "N*s/m", 0.0, 10.0, "belt damping"),
        Parameter("rp", 0.05, "m", 0.01, 0.2, "pulley radius"),
        Parameter("Jf", 0.01, "kg*m^2", 1e-3, 0.1, "flywheel inertia"),
        Parameter("bf", 0.005, "N*m*s/rad", 1e-4, 0.1, "bearing friction"),
    ],
    ode=ode,
    outputs=[Signal("y_x", "m", -1.0, 1.0, "cart position"), Signal("y_phi", "rad", -20.0, 20.0, "flywheel angle")],
    output=output,
    measurements=[Signal("m_x", "m", -1.0, 1.0, "cart encoder"), Signal("m_phi", "rad", -20.0, 20.0, "flywheel encoder")],
    measure=measure,
    theta=["b"],
    Ts=0.01,
    eps=1e-4,
    x_nominal=X0,
    u_nominal=U0,
    settings={"lam": [1e-8, 1e-6], "horizon": 5, "Q": [1e-10, 1e-8, 1e-8, 1e-6], "R": [1e-8, 1e-6], "P0": [1e-8, 1e-6, 1e-6, 1e-4],
              "theta0": [2.0]},  # mu, delta: the scale-free defaults (no hand tuning)
    scenarios={
        "moves": {
            "description": "position moves 2 s apart, one output at a time, signed",
            "steps": 800, "x0": X0, "u_init": U0, "index": "scaled",
            "bands": {"y_x": 1e-3, "y_phi": 0.02},
            "reference": {"initial": [0.0, 0.0], "changes": [[2.0, "y_x", 0.05], [4.0, "y_phi", -1.0], [6.0, "y_x", -0.05]]},
            "cases": {"nominal": {}, "noise": {"noise_std": {"m_x": 1e-4, "m_phi": 1e-3}}},
        },
    },
    faults={
        "friction": {"kind": "parameter", "parameter": "b", "fraction": 2.0, "time": 3.0, "description": "cart friction doubles"},
        "bias_phi": {"kind": "sensor_bias", "channel": "m_phi", "bias": 0.2, "time": 3.0, "description": "flywheel encoder offset 0.2 rad"},
    },
    safety={"fallback": "safe", "u_safe": [0.0, 0.0], "description": "force and torque off"},
)
