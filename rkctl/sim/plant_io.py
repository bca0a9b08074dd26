"""The plant side of a loop as two interfaces: a plant with sensors (:class:`PlantIO`) and a true plant (:class:`TruePlant`).

Anything that follows :class:`PlantIO` can be the plant of a closed loop
(:func:`rkctl.runner.run_closed_loop` with ``plant=``): the built-in
simulator with its sensors (:class:`SimulatedPlant`) or a real rig behind
OPC UA (:mod:`rkctl.rig`). A :class:`TruePlant` (a model of the true plant
without sensors, e.g. a co-simulation FMU, :class:`rkctl.fmi.FmuPlant`) is
one too once the case's sensors are put in front of it (:class:`SensedPlant`).

Per sample n (t_n = n·Ts): ``read()`` gives the measurements m[n] taken at
t_n, the controller computes u[n], ``write(u)`` applies it over
[t_n, t_n+1) and advances the clock by one sample. A plant that had to apply
another command (a deadline missed, a connection lost) returns it from
``write``; otherwise ``write`` returns None.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, Sequence, runtime_checkable

from rkctl.sim.sensors import Sensors
from rkctl.sim.simulator import PlantSimulator

__all__ = ["Reading", "PlantIO", "TruePlant", "PlantStopped", "SimulatedPlant", "SensedPlant"]


@dataclass(frozen=True)
class Reading:
    """One sample read from a plant.

    Attributes
    ----------
    t : float
        Time of the sample [s].
    m : list of float
        Measurements m[n] [measurement units]; NaN marks a missing or bad value.
    y : list of float or None
        True controlled outputs [output units], when the plant knows them (a simulation); else None.
    m_true : list of float or None
        Noise-free measurements [measurement units], when known.
    x : list of float or None
        True state [state units], when known.
    theta : list of float or None
        True values of the uncertain parameters [parameter units], when known.
    restart : bool
        The first consistent reading after a gap (a lost connection, a restarted or reset plant,
        a long dropout): the loop starts its estimate again from it (:meth:`rkctl.loop.ClosedLoop.restart`).
    """

    t: float
    m: list[float]
    y: list[float] | None = None
    m_true: list[float] | None = None
    x: list[float] | None = None
    theta: list[float] | None = None
    restart: bool = False


class PlantStopped(Exception):
    """Raised by a plant that cannot go on (a rig whose connection is gone for good).

    :func:`rkctl.runner.run_closed_loop` ends the run there, like Ctrl-C: what
    was recorded, marked ``"complete": false``.
    """


@runtime_checkable
class PlantIO(Protocol):
    """What a closed loop needs of a plant.

    Attributes
    ----------
    Ts : float
        Sample time [s].
    t : float
        Time of the current sample [s].
    """

    Ts: float

    @property
    def t(self) -> float: ...

    def read(self) -> Reading:
        """The measurements of the current sample."""
        ...

    def write(self, u: Sequence[float]) -> Sequence[float] | None:
        """Apply ``u`` [input units] over the current sample and advance to the next.

        Returns None when the plant applied ``u``, or the command it applied
        instead [input units] (a rig's watchdog fallback, :mod:`rkctl.rig`):
        the run records that one and the loop predicts with it.
        """
        ...

    def close(self) -> None:
        """Release the plant (files, connections, instances)."""
        ...


@runtime_checkable
class TruePlant(Protocol):
    """What a true-plant model needs for a closed loop: the case's parameters and initial state, outputs, a held input.

    Optionally also ``x`` (the true state [state units], or None),
    ``parameter(name, t)`` (a parameter's value at t [s]) and ``clipped`` (per
    state, the simulation sub-steps of the last write at which a state was held
    at a bound), which the run records.

    Attributes
    ----------
    Ts : float
        Sample time [s].
    t : float
        Time of the current sample [s].
    """

    Ts: float

    @property
    def t(self) -> float: ...

    def set_parameter(self, name: str, value: Any) -> None:
        """Set parameter ``name`` to a constant or a function of t [s], before :meth:`reset`."""
        ...

    def reset(self, x0: Sequence[float] | None = None) -> None:
        """Start at x0 [state units] (None: the plant's own initial state), at t = 0."""
        ...

    def read(self) -> tuple[Sequence[float], Sequence[float]]:
        """(y, m_true): the controlled outputs [output units] and noise-free measurements [measurement units] now."""
        ...

    def write(self, u: Sequence[float]) -> Any:
        """Apply ``u`` [input units] over one sample and advance."""
        ...

    def close(self) -> None:
        """Release the plant."""
        ...


class SensedPlant:
    """Any true-plant model with the case's sensors in front of it, as a :class:`PlantIO`.

    Parameters
    ----------
    plant : TruePlant
        A true plant (e.g. :class:`rkctl.fmi.FmuPlant`), at its initial state.
    sensors : Sensors
        Noise and sensor faults on its noise-free measurements.
    theta_names : sequence of str
        Parameters reported as the true θ in each reading (when ``plant`` has ``parameter``).
    """

    def __init__(self, plant: TruePlant, sensors: Sensors, theta_names: Sequence[str] = ()):
        self.plant, self.sensors = plant, sensors
        self.Ts = float(plant.Ts)
        self._theta_names = list(theta_names)
        self._parameter = getattr(plant, "parameter", None)

    @property
    def t(self) -> float:
        """Time of the current sample [s]."""
        return float(self.plant.t)

    def read(self) -> Reading:
        """The plant's outputs, its measurements through the sensors, its state and θ where it has them."""
        t = self.t
        y, m_true = self.plant.read()
        x = getattr(self.plant, "x", None)
        theta = [self._parameter(name, t) for name in self._theta_names] if self._parameter is not None else None
        return Reading(t, self.sensors.measure(t, m_true), list(y), list(m_true), x, theta)  # measure copies m_true

    def write(self, u: Sequence[float]) -> Any:
        """Apply ``u`` [input units] and advance one sample; returns what the plant's ``write`` returns."""
        return self.plant.write(u)

    @property
    def clipped(self) -> Sequence[float] | None:
        """Per state, how often the true plant's simulator clipped it in the last write (None: the plant does not say)."""
        return getattr(self.plant, "clipped", None)

    def close(self) -> None:
        """Close the plant."""
        self.plant.close()


class _SimulatorTruth:
    """:class:`PlantSimulator` as a true plant for :class:`SensedPlant`: it reads with the command held over the last sample."""

    def __init__(self, simulator: PlantSimulator, u_init: Sequence[float]):
        self.simulator, self.Ts = simulator, simulator.Ts
        self._u = list(u_init)
        self._n = 0

    @property
    def t(self) -> float:
        """Time of the current sample, n·Ts [s]."""
        return self._n * self.Ts

    @property
    def x(self) -> list[float]:
        """True state [state units]."""
        return self.simulator.state

    @property
    def clipped(self) -> list[float]:
        """Per state, the RK4 sub-steps of the last write at which the simulator clipped it to its bounds."""
        return self.simulator.clipped

    def read(self) -> tuple[list[float], list[float]]:
        """(y, m_true) at the current state with the held command (direct feedthrough included)."""
        return self.simulator.outputs(self._u)

    def parameter(self, name: str, t: float) -> float:
        """Value of plant parameter ``name`` at t [s]."""
        return self.simulator.param(name, t)

    def write(self, u: Sequence[float]) -> None:
        """One sample of the true plant with ``u`` held (RK4 sub-steps)."""
        self.simulator.make_step(u)
        self._u = list(u)
        self._n += 1

    def close(self) -> None:
        """Nothing to release."""


class SimulatedPlant(SensedPlant):
    """The built-in true plant (:class:`PlantSimulator`) with its sensors (:class:`Sensors`), as a :class:`PlantIO`.

    Parameters
    ----------
    simulator : PlantSimulator
        The true plant, at its initial state.
    sensors : Sensors
        Noise and sensor faults on its measurements.
    u_init : sequence (nu,)
        The command held before the first sample [input units] (the first reading is taken with it).
    theta_names : sequence of str
        Parameters reported as the true θ in each reading.
    """

    def __init__(self, simulator: PlantSimulator, sensors: Sensors, u_init: Sequence[float], theta_names: Sequence[str] = ()):
        super().__init__(_SimulatorTruth(simulator, u_init), sensors, theta_names)
        self.simulator = simulator
