"""The tank of tank.py in a closed loop written out in Python, with a plot (docs/plants.md)."""

import matplotlib

matplotlib.use("Agg")  # write a file, no window
import matplotlib.pyplot as plt

import rkctl
from rkctl.estimation.ekf import RKEKF
from rkctl.estimation.estimator import RKEstimator
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.sim.simulator import PlantSimulator

kernels = rkctl.load("generated/tank")  # compiles the generated C once, then loads it
x0, u = [0.5], [0.31321]  # at rest: 0.313 L/s holds the level at 0.5 m
plant = PlantSimulator("generated/tank", x0, params={"a": 0.9e-4})  # the real hole is 10 % smaller
ekf = RKEKF(kernels, Q=1e-8, R=1e-8, P0=1e-6, x0=x0)  # covariances [m^2]
estimator = RKEstimator(kernels, theta0=1e-4, mu=0.5, delta=1e-12)  # starts from the nominal hole
controller = NarmaL2Controller(kernels, u_init=u, lam=4e-3)  # move penalty [(m/(L/s))^2]

t, level, ref, flow, hole = [], [], [], [], []
for n in range(400):
    _, m = plant.outputs()  # measured level [m]
    if n > 0:
        pred = ekf.predict(u, estimator.theta)
        x_hat = ekf.update(m)
        theta = estimator.update(x_hat, pred.x_pred, pred.dtheta)
    else:
        x_hat, theta = m, estimator.theta
    r_next = [0.6] if n >= 99 else [0.5]  # reference r[n+1] [m]
    u = controller.make_step(x_hat, theta, r_next)
    plant.make_step(u)
    t.append(n * kernels.Ts), level.append(m[0]), ref.append(r_next[0]), flow.append(u[0]), hole.append(theta[0])

fig, ax = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
ax[0].plot(t, ref, "k--", label="reference"), ax[0].plot(t, level, label="level"), ax[0].set_ylabel("h [m]")
ax[1].plot(t, flow), ax[1].set_ylabel("q [L/s]")
ax[2].plot(t, hole), ax[2].axhline(0.9e-4, color="k", ls="--"), ax[2].set_ylabel("estimated a [m^2]")
ax[0].legend(), ax[2].set_xlabel("time [s]")
fig.tight_layout()
fig.savefig("tank_closed_loop.png", dpi=100)
print(f"level {level[-1]:.4f} m (reference 0.6 m), estimated hole {hole[-1]:.3e} m^2 (true 9.0e-05)")
