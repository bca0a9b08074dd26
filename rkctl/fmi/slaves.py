"""FMPy's FMI 2.0 and FMI 3.0 co-simulation slaves behind one small interface: the plumbing of :class:`rkctl.fmi.FmuPlant`.

:func:`open_slave` picks ``FMU2Slave`` or ``FMU3Slave`` by the model
description's ``fmiVersion``. Both adapters have the same methods (instantiate,
start time, initialization, Float64 get/set by value reference, a
communication step, reset, terminate, free) and name the FMI function each
method calls (:attr:`Slave.names`), so that errors quote the standard's name
(``fmi2SetReal``, ``fmi3SetFloat64``, ...). Warnings and errors the FMU logs
are appended to the list given, for the exception messages.
"""

from __future__ import annotations

from ctypes import byref
from typing import Any, Sequence

__all__ = ["Slave", "open_slave"]

#: What each adapter method calls, per FMI version.
_NAMES = {
    2: {"instantiate": "fmi2Instantiate", "start": "fmi2SetupExperiment", "enter_init": "fmi2EnterInitializationMode",
        "exit_init": "fmi2ExitInitializationMode", "set": "fmi2SetReal", "get": "fmi2GetReal", "step": "fmi2DoStep",
        "reset": "fmi2Reset"},
    3: {"instantiate": "fmi3InstantiateCoSimulation", "start": "fmi3EnterInitializationMode", "enter_init": "fmi3EnterInitializationMode",
        "exit_init": "fmi3ExitInitializationMode", "set": "fmi3SetFloat64", "get": "fmi3GetFloat64", "step": "fmi3DoStep",
        "reset": "fmi3Reset"},
}


class Slave:
    """One co-simulation instance of an unzipped FMU (FMI 2.0 or 3.0), through FMPy.

    Parameters
    ----------
    md : fmpy ModelDescription
    unzipdir : str
        The unzipped FMU.
    instance_name : str
    log : list of str
        Receives the FMU's warning and error messages.
    """

    def __init__(self, md: Any, unzipdir: str, instance_name: str, log: list[str]):
        self.version = 3 if str(md.fmiVersion).startswith("3") else 2
        self.names = _NAMES[self.version]
        self._log = log
        self._start = 0.0
        kwargs = dict(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        if self.version == 3:
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(**kwargs)
        else:
            from fmpy.fmi2 import FMU2Slave

            self.fmu = FMU2Slave(**kwargs)

    def instantiate(self) -> None:
        """Create the instance, its logger appending warnings and errors to the log."""
        log = self._log  # not self: no reference cycle through the callback
        if self.version == 3:
            def message(env: Any, status: int, category: bytes, text: bytes) -> None:
                if status >= 1:
                    log.append(text.decode("utf-8", "replace"))

            self.fmu.instantiate(logMessage=message)
            return
        import fmpy
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy

        def logger(env: Any, instance: bytes, status: int, category: bytes, text: bytes) -> None:
            if status >= 1:
                log.append(text.decode("utf-8", "replace"))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        addLoggerProxy(byref(cb))
        self._callbacks = cb  # kept alive as long as the instance
        self.fmu.instantiate(callbacks=cb)

    def start(self, start_time: float) -> None:
        """The start time [s] (FMI 2.0: fmi2SetupExperiment; FMI 3.0: given to fmi3EnterInitializationMode)."""
        if self.version == 3:
            self._start = start_time
        else:
            self.fmu.setupExperiment(startTime=start_time)

    def enter_init(self) -> None:
        if self.version == 3:
            self.fmu.enterInitializationMode(startTime=self._start)
        else:
            self.fmu.enterInitializationMode()

    def exit_init(self) -> None:
        self.fmu.exitInitializationMode()

    def set(self, vr: Any, values: Any, n: int) -> None:
        """Set n Float64 (Real) values: ctypes arrays of value references and values."""
        if self.version == 3:
            self.fmu.fmi3SetFloat64(self.fmu.component, vr, n, values, n)
        else:
            self.fmu.fmi2SetReal(self.fmu.component, vr, n, values)

    def get(self, vr: Any, values: Any, n: int) -> None:
        """Get n Float64 (Real) values into the ctypes array ``values``."""
        if self.version == 3:
            self.fmu.fmi3GetFloat64(self.fmu.component, vr, n, values, n)
        else:
            self.fmu.fmi2GetReal(self.fmu.component, vr, n, values)

    def set_list(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        """Set Float64 (Real) values from lists."""
        (self.fmu.setFloat64 if self.version == 3 else self.fmu.setReal)(list(vrs), list(values))

    def step(self, t: float, h: float) -> str | None:
        """One communication step from t [s] over h [s]; the reason when an FMI 3.0 FMU ends the simulation or returns early."""
        if self.version == 2:
            self.fmu.fmi2DoStep(self.fmu.component, t, h, 1)
            return None
        _event, terminate, early, last = self.fmu.doStep(t, h)
        if terminate:
            return f"the FMU asked to terminate the simulation (at t = {last} s)"
        if early:
            return f"the FMU returned early at t = {last} s (rkctl needs whole communication steps)"
        return None

    def reset(self) -> None:
        self.fmu.reset()

    def terminate(self) -> None:
        self.fmu.terminate()

    def free(self) -> None:
        """Free the instance and unload the library (just unload it where there is no instance)."""
        if getattr(self.fmu, "component", None) is not None:
            self.fmu.freeInstance()
        else:
            self.fmu.freeLibrary()


def open_slave(md: Any, unzipdir: str, instance_name: str, log: list[str]) -> Slave:
    """The :class:`Slave` of ``md``'s FMI version (not yet instantiated)."""
    return Slave(md, unzipdir, instance_name, log)
