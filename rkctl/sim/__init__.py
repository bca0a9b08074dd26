"""The plant side of a simulated loop: the true plant, its sensors, faults and the scenario.

- :class:`PlantSimulator` (:mod:`~rkctl.sim.simulator`): the exact ODE, RK4 sub-steps, from ``<model>_plant.c``.
- :class:`Sensors` (:mod:`~rkctl.sim.sensors`): measurement noise and sensor faults.
- :mod:`~rkctl.sim.faults`: fault kinds and the faults a plant declares.
- :class:`Scenario` (:mod:`~rkctl.sim.scenario`): reference, initial state, cases (nominal, noise, param).
- :class:`PlantIO` (:mod:`~rkctl.sim.plant_io`): what a loop needs of any plant (read, write, clock, close);
  :class:`SimulatedPlant` is the simulator with its sensors behind it.
"""

from rkctl.sim.plant_io import PlantIO, PlantStopped, Reading, SimulatedPlant
from rkctl.sim.faults import Fault, declared_faults, fault_from_manifest
from rkctl.sim.scenario import Case, Scenario, reference_from_csv, scenario_from_manifest
from rkctl.sim.sensors import SensorFault, Sensors
from rkctl.sim.simulator import PlantSimulator

__all__ = ["Fault", "declared_faults", "fault_from_manifest", "Case", "Scenario", "reference_from_csv", "scenario_from_manifest",
           "SensorFault", "Sensors", "PlantSimulator", "PlantIO", "PlantStopped", "Reading", "SimulatedPlant"]
