"""The identification study's cases and data: perturbed true plants, PRBS experiments, far starts.

Shared by the seed study (bench/identify_study.py, ``make identify-study``)
and the benchmark against the peers (bench/identify.py, ``make bench``). Every
seed draws its own true parameters (each uniformly within ±30 % of nominal),
its PRBS (``rkctl excite``'s, seeded), its measurement noise and a start
drawn log-uniformly in [0.2x, 5x] nominal (clipped into the declared
bounds). The data come from the true-plant simulator (the exact ODE, 40 RK4
sub-steps per sample, states clipped to their bounds), not from the model
that is fitted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rkctl.codegen import load_plant
from rkctl.identify.excite import Schedule, prbs
from rkctl.identify.experiment import Experiment
from rkctl.identify.schedule import make_design
from rkctl.sim.simulator import PlantSimulator

__all__ = ["Case", "CASES", "Trial", "trial", "simulate"]


@dataclass(frozen=True)
class Case:
    """One study case: plant, parameters, operating point, amplitude, noise, experiments."""

    name: str
    plant: str
    estimate: tuple[str, ...]
    u0: tuple[float, ...]
    amplitude: tuple[float, ...]
    sigma: float
    x0: tuple[float, ...]
    duration: float = 1200.0
    experiments: int = 1
    spread: float = 0.3
    band: tuple[float, float] | None = None

    def load(self):
        """The plant declaration."""
        return load_plant(self.plant)

    def design(self, seed: int):
        """The PRBS design of a seed (rkctl excite's defaults for the band)."""
        p = self.load()
        return make_design(p, duration=self.duration, u0=list(self.u0), amplitude=list(self.amplitude), band=self.band, seed=seed)


def _qt_x0() -> tuple[float, ...]:
    from rkctl.codegen.plants.quadruple_tank import steady_state

    return tuple(steady_state(2.0, 2.0))


_TTS = dict(plant="tts", estimate=("az13", "az32", "az10", "az20", "az30"), u0=(5e-5, 2.5e-5), amplitude=(3e-5, 2e-5),
            x0=(0.29, 0.14, 0.14285482378199055), band=(1e-3, 0.022))  # PRBS clock 20 s
#: The study's cases: the three-tank system at 3 mm (the issue's data) and at its noise case's 3 cm,
#: with one and two experiments, and the quadruple tank at its noise case's 0.05 V.
CASES = {
    "tts-3mm": Case("tts-3mm", sigma=0.003, **_TTS),
    "tts-3mm-2exp": Case("tts-3mm-2exp", sigma=0.003, experiments=2, **_TTS),
    "tts-3cm": Case("tts-3cm", sigma=0.03, **_TTS),
    "qt": Case("qt", "quadruple_tank", ("a1", "a2", "a3", "a4", "k1", "k2"), (2.0, 2.0), (1.0, 1.0), 0.05, _qt_x0()),
}


@dataclass(frozen=True)
class Trial:
    """One seed's data and start."""

    seed: int
    true: np.ndarray
    start: np.ndarray
    experiments: tuple[Experiment, ...]
    schedules: tuple[Schedule, ...]


def simulate(model: str, x0, u: np.ndarray, true: dict, sigma: float, seed: int, nm_seed: int = 0) -> Experiment:
    """One experiment on the true-plant simulator: m[n] = h(x[n]) + N(0, σ²), read with u[n−1] held."""
    sim = PlantSimulator(model, list(x0), params=true)
    N = len(u)
    M = np.empty((N, len(sim.manifest.signals("measurements"))))
    for n in range(N):
        M[n] = sim.outputs(u[n - 1] if n else u[0])[1]
        sim.make_step(u[n])
    rng = np.random.default_rng(10_000 * seed + nm_seed)
    return Experiment(f"seed{seed}-{nm_seed}", np.arange(N) * sim.Ts, u, M + sigma * rng.standard_normal(M.shape))


def trial(case: Case, seed: int, inputs: list[np.ndarray] | None = None) -> Trial:
    """The seed's true parameters, start and experiments (PRBS unless ``inputs`` are given)."""
    p = case.load()
    nom = np.array([p.parameter(n).value for n in case.estimate])
    lo = np.array([p.parameter(n).lo for n in case.estimate])
    hi = np.array([p.parameter(n).hi for n in case.estimate])
    rng = np.random.default_rng(seed)
    true = nom * rng.uniform(1 - case.spread, 1 + case.spread, len(nom))
    start = np.clip(nom * np.exp(rng.uniform(np.log(0.2), np.log(5.0), len(nom))), lo, hi)
    schedules = tuple(prbs(case.design(1000 * seed + k)) for k in range(case.experiments)) if inputs is None else ()
    us = [s.u for s in schedules] if inputs is None else inputs
    exps = tuple(simulate(case.plant, case.x0, u, dict(zip(case.estimate, true)), case.sigma, seed, k) for k, u in enumerate(us))
    return Trial(seed, true, start, exps, schedules)
