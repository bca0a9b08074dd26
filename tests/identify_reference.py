"""An independent reference for the identification tests: tests/data/peltier_tank.py in plain numpy.

Written from the plant's equations, not from rkctl: its own RK4, its own
smoothed square root, and a single-shooting Gauss-Newton fit whose Jacobian
is taken by central finite differences. No CasADi, nothing of rkctl.identify.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

PLANT_FILE = Path(__file__).resolve().parent / "data" / "peltier_tank.py"
NOMINAL = {"A": 0.05, "a": 1e-4, "eta": 0.8, "gain": 1.0, "k": 2.0, "C": 400.0, "T_amb": 20.0}
X0 = np.array([0.5, 20.0])
U0 = np.array([0.31321, 0.0])
G = 9.81


def ode(x: np.ndarray, u: np.ndarray, p: dict, eps: float) -> np.ndarray:
    """dh/dt [m/s], dT/dt [degC/s]; the level's root smoothed as h/(h²+ε²)^¼ (exact for ε = 0)."""
    h, T = x
    root = h / np.sqrt(np.sqrt(h * h + eps * eps)) if eps > 0 else np.sign(h) * np.sqrt(abs(h))
    return np.array([(u[0] / 1000 - p["a"] * np.sqrt(2 * G) * root) / p["A"],
                     (p["eta"] * p["gain"] * u[1] - p["k"] * (T - p["T_amb"])) / p["C"]])


def step(x: np.ndarray, u: np.ndarray, p: dict, eps: float, Ts: float = 1.0, n_sub: int = 1) -> np.ndarray:
    """``n_sub`` classical RK4 steps over one sample, u held."""
    h = Ts / n_sub
    for _ in range(n_sub):
        k1 = ode(x, u, p, eps)
        k2 = ode(x + 0.5 * h * k1, u, p, eps)
        k3 = ode(x + 0.5 * h * k2, u, p, eps)
        k4 = ode(x + h * k3, u, p, eps)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def simulate(x0: np.ndarray, U: np.ndarray, p: dict, eps: float, n_sub: int = 1) -> np.ndarray:
    """States x[0..N−1] (x[n+1] = step(x[n], u[n]))."""
    X = np.empty((len(U), 2))
    x = np.asarray(x0, float)
    for n in range(len(U)):
        X[n] = x
        x = step(x, U[n], p, eps, n_sub=n_sub)
    return X


def binary_input(N: int, rng: np.random.Generator, hold: int = 40, P: float = 30.0) -> np.ndarray:
    """Random binary pump flow 0.31 ± 0.09 L/s and heat flow ±P W, each level held ``hold`` samples."""
    k = -(-N // hold)
    q = np.repeat(U0[0] + 0.09 * rng.choice([-1.0, 1.0], k), hold)[:N]
    w = np.repeat(P * rng.choice([-1.0, 1.0], k), hold)[:N]
    return np.column_stack([q, w])


def data(seed: int, N: int, true: dict, sigma: np.ndarray, n_sub: int = 5, P: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """(U, M): inputs and noisy measurements of the exact plant (ε = 0, ``n_sub`` RK4 sub-steps per sample)."""
    rng = np.random.default_rng(seed)
    U = binary_input(N, rng, P=P)
    X = simulate(X0, U, {**NOMINAL, **true}, 0.0, n_sub=n_sub)
    return U, X + sigma * rng.standard_normal(X.shape)


def gauss_newton(M: np.ndarray, U: np.ndarray, sigma: np.ndarray, names: list[str], theta0: np.ndarray, x0: np.ndarray,
                 eps: float, iterations: int = 30) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Single-shooting Gauss-Newton with a central-difference Jacobian over (x0, θ): (θ, x0, covariance of θ)."""

    def residual(v: np.ndarray) -> np.ndarray:
        p = {**NOMINAL, **dict(zip(names, v[2:]))}
        return ((M - simulate(v[:2], U, p, eps)) / sigma).ravel()

    v = np.concatenate([x0, theta0])
    scale = np.abs(v) + 1e-3
    for _ in range(iterations):
        r = residual(v)
        J = np.empty((len(r), len(v)))
        for i in range(len(v)):
            d = np.zeros_like(v)
            d[i] = 1e-6 * scale[i]
            J[:, i] = -(residual(v + d) - residual(v - d)) / (2 * d[i])
        dv = np.linalg.lstsq(J, r, rcond=None)[0]
        alpha = 1.0
        while alpha > 1e-4 and np.sum(residual(v + alpha * dv) ** 2) > np.sum(r**2):
            alpha *= 0.5
        v = v + alpha * dv
        if np.all(np.abs(alpha * dv) < 1e-10 * scale):
            break
    r = residual(v)
    s2 = float(r @ r) / (len(r) - len(v))
    cov = s2 * np.linalg.inv(J.T @ J)
    return v[2:], v[:2], cov[2:, 2:]
