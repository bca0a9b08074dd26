"""What a configuration resolves to: :class:`ResolvedRun` (scenario, settings, fault, true-plant parameters, sensors)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from rkctl.model.kernels import Kernels
from rkctl.runner.config import RunConfig
from rkctl.settings import Settings
from rkctl.sim.faults import Fault, fault_from_manifest
from rkctl.sim.plant_io import SensedPlant, SimulatedPlant, TruePlant
from rkctl.sim.scenario import Scenario, reference_from_csv, scenario_from_manifest
from rkctl.sim.sensors import SensorFault, Sensors
from rkctl.sim.simulator import PlantSimulator

__all__ = ["ResolvedRun"]


@dataclass(frozen=True)
class ResolvedRun:
    """A run's configuration resolved against its model: everything a loop needs before the first sample.

    Make it with :meth:`resolve`.

    Attributes
    ----------
    config : RunConfig
        What was asked for.
    kernels : Kernels
        The model.
    scenario : Scenario
        The scenario as run (reference, steps, x0 [state units], u_init [input units]).
    settings : Settings
        The resolved settings: runtime defaults, the plant's, the case's, the config's.
    fault : Fault or None
        The injected declared fault (with its onset).
    params : dict
        The true plant's parameter overrides, the fault's included (constants or functions of t [s]).
    sensor_faults : tuple
        Extra sensor faults given by the caller (:mod:`rkctl.sim.sensors`), then the fault's.
    """

    config: RunConfig
    kernels: Kernels
    scenario: Scenario
    settings: Settings
    fault: Fault | None
    params: Mapping[str, Any]
    sensor_faults: tuple[SensorFault, ...]

    @classmethod
    def resolve(cls, config: RunConfig, kernels: Kernels, *, sensor_faults: Sequence[SensorFault] = (),
                plant_params: Mapping[str, Any] | None = None) -> "ResolvedRun":
        """Scenario, settings, fault and the true plant's conditions of ``config`` on ``kernels``' model.

        Parameters
        ----------
        config : RunConfig
            What to run.
        kernels : Kernels
            The model's kernels.
        sensor_faults : sequence, optional
            Extra sensor faults.
        plant_params : mapping, optional
            Extra true-plant parameter overrides (constants or functions of t [s]).
        """
        man = kernels.manifest
        sc = scenario_from_manifest(man, config.scenario)
        case = sc.case(config.case)
        if config.reference_file is not None:
            ref, changes = reference_from_csv(config.reference_file, man, config.steps, index=sc.index, default_steps=sc.steps)
            sc = sc.with_reference(ref, changes, f"{sc.name}:{Path(config.reference_file).name}")
        elif config.steps is not None:
            sc = sc.with_steps(config.steps)
        st = Settings.resolve(man, config.settings, names=("settings",), case=case)
        fault = fault_from_manifest(man, config.fault, time=config.fault_time) if config.fault is not None else None
        params = {**case.param_functions(), **(plant_params or {})}
        extra = tuple(sensor_faults)
        if fault is not None:  # a true-plant parameter change or a sensor fault (rkctl.sim.faults)
            params = fault.plant_params(params, {p.name: p.value for p in man.parameters})
            extra = (*extra, *fault.sensor_faults(man.signals("measurements")))
        return cls(config, kernels, sc, st, fault, params, extra)

    def sensors(self) -> Sensors:
        """Fresh sensors of the case: its noise with the config's seed, and the sensor faults."""
        case = self.scenario.case(self.config.case)
        return Sensors(self.kernels.measurements, case.noise_std, seed=self.config.seed, faults=self.sensor_faults)

    def simulated_plant(self, cache_dir: str | Path | None = None) -> SimulatedPlant:
        """The built-in true plant at x0 with the case's parameters and the fault, its sensors in front.

        Parameters
        ----------
        cache_dir : path, optional
            Library cache root.
        """
        sim = PlantSimulator(self.kernels.manifest, self.scenario.x0, params=dict(self.params), cache_dir=cache_dir)
        return SimulatedPlant(sim, self.sensors(), self.scenario.u_init, self.kernels.theta_names)

    def sensed(self, plant: TruePlant) -> SensedPlant:
        """``plant`` (e.g. an FMU) with the case's parameters set, reset to x0, and the case's sensors in front.

        Parameters
        ----------
        plant : TruePlant
            A true-plant model.
        """
        for name, value in self.params.items():
            plant.set_parameter(name, value)
        plant.reset(self.scenario.x0)
        return SensedPlant(plant, self.sensors(), self.kernels.theta_names)
