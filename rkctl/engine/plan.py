"""One closed loop laid out for the C loop: every input precomputed, every record preallocated.

What does not depend on the loop is computed here, in NumPy, exactly as the
Python loop computes it per sample:

- the true plant's parameters at mid-sample (:func:`rkctl.sim.simulator.parameter_table`)
  and the true θ at each reading;
- the measurement noise, drawn ahead from the sensors' seeded generator
  (:meth:`rkctl.sim.sensors.Sensors.noise`);
- the reference preview r[n+1..n+K] and the first-sample flag.

The sensor faults of :mod:`rkctl.sim.faults` (bias, dropout, stuck) become a
table the C loop applies in order; a stuck sensor's held value is the loop's.
"""

from __future__ import annotations

import ctypes
import math
from typing import Any, Mapping, Sequence

import numpy as np

from rkctl.algebra.steps import FUSED_ROLES
from rkctl.control.fused import FusedController
from rkctl.engine.binding import CompiledModel
from rkctl.engine.native import ERRORS, FAULT_KINDS, RkRun
from rkctl.record import SIGNALS, Trajectory, decode
from rkctl.sim.faults import SensorBias, SensorDropout, SensorStuck
from rkctl.sim.scenario import Scenario
from rkctl.sim.sensors import Sensors
from rkctl.sim.simulator import ParamValue, initial_state, parameter_table, plant_parameters

__all__ = ["LoopRun", "fault_table"]



def fault_table(faults: Sequence[Any]) -> dict[str, np.ndarray] | None:
    """The sensor faults as the C loop's table, or None if one of them is not a bias, dropout or stuck fault.

    Parameters
    ----------
    faults : sequence
        Sensor faults in the order they apply (:attr:`rkctl.sim.sensors.Sensors.faults`).

    Returns
    -------
    dict of ndarray or None
        ``kind``, ``channel`` (int64), ``start``, ``end`` [s], ``bias`` [channel unit],
        ``held`` and ``has_held`` (a stuck fault's state).
    """
    rows = []
    for f in faults:
        if type(f) is SensorBias:
            rows.append((FAULT_KINDS["bias"], f.index, f.start, f.end, f.bias, math.nan, 0))
        elif type(f) is SensorDropout:
            rows.append((FAULT_KINDS["dropout"], f.index, f.start, f.end, 0.0, math.nan, 0))
        elif type(f) is SensorStuck:
            held = f.held
            rows.append((FAULT_KINDS["stuck"], f.index, f.start, f.end, 0.0, math.nan if held is None else float(held), int(held is not None)))
        else:
            return None
    cols = list(zip(*rows)) if rows else [()] * 7
    i64, f64 = np.int64, np.float64
    return {"kind": np.array(cols[0], i64), "channel": np.array(cols[1], i64), "start": np.array(cols[2], f64),
            "end": np.array(cols[3], f64), "bias": np.array(cols[4], f64), "held": np.array(cols[5], f64),
            "has_held": np.array(cols[6], i64)}


def _ptr(a: np.ndarray | None) -> int | None:
    """The address of an array's data (None: a NULL pointer)."""
    return None if a is None else a.__array_interface__["data"][0]


class LoopRun:
    """One closed loop's arrays and its ``rk_run`` (the loop's state between calls included).

    Parameters
    ----------
    model : CompiledModel
        The bound functions of the model and controller.
    fused : FusedController
        The fused controller as the Python loop would start it (its initial
        x̂, P, θ̂, u[−1] and mask are read from it; it is not stepped).
    scenario : Scenario
        The scenario as run (x0 [state units], u_init [input units], reference, steps).
    params : mapping
        True-plant parameter overrides, faults included (constants or functions of t [s]).
    sensors : Sensors
        The sensors (σ, seed, faults; only bias, dropout and stuck faults: :func:`fault_table`).
    timed : bool
        Time each controller call (``t_ctrl_us``); else NaN.

    Attributes
    ----------
    steps : int
        Samples N.
    done : int
        Samples recorded so far.
    """

    def __init__(self, model: CompiledModel, fused: FusedController, scenario: Scenario, params: Mapping[str, ParamValue],
                 sensors: Sensors, *, timed: bool = True):
        k = model.kernels
        man = k.manifest
        faults = fault_table(sensors.faults)
        if faults is None:
            raise ValueError("sensors: a sensor fault the C loop cannot apply (only rkctl.sim.faults' SensorBias, SensorDropout, SensorStuck)")
        N, Ts = scenario.steps, k.Ts
        self.steps, self.model, self.sensors, self._faults = N, model, sensors, faults
        x0 = initial_state(man, scenario.x0)
        resolved = plant_parameters(man, params)
        self._params = np.ascontiguousarray(parameter_table(man, resolved, N))
        if self._params.shape[1] != model.n_params:
            raise RuntimeError(f"{k.model}: the plant step takes {model.n_params} parameters, the manifest declares {self._params.shape[1]}")
        theta = np.empty((N, k.ntheta))
        for j, name in enumerate(k.theta_names):
            v = resolved[name]
            theta[:, j] = [float(v(n * Ts)) for n in range(N)] if callable(v) else v
        self._t = np.arange(N) * Ts
        self._noise = np.ascontiguousarray(sensors.noise(N))
        self._noisy = (np.array(sensors.sigma) > 0).astype(np.int64)
        # the controller's inputs: constants, streams; the feedback's values before the first sample
        last = len(scenario.reference) - 1
        K = fused.K
        idx = np.minimum(np.arange(N)[:, None] + np.arange(1, K + 1)[None, :], last)
        self.fdi_bias_samples = fused.settings.fdi_bias_samples
        values = {"mask": np.array(fused.mask, dtype=float),
                  "p": np.array(fused.constant_input("p"), dtype=float),
                  "r": np.ascontiguousarray(np.asarray(scenario.reference, dtype=float)[idx].reshape(N, -1)),
                  "first": np.zeros((N, 1))}
        values["first"][0] = 1.0
        self._data = []
        for name, (role, _), nnz in zip(model.names_in, model.roles, model.nnz_in):
            arr = values.get(name) if role in ("constant", "stream") else None
            if arr is None and role in ("constant", "stream"):
                raise ValueError(f"{name}: a {role} input of the fused step that rkctl.engine.plan has no values for")
            if arr is not None and arr.size != (nnz if role == "constant" else N * nnz):
                raise ValueError(f"{name}: the fused step takes {nnz} values per sample, got {arr.size // (1 if role == 'constant' else N)}")
            self._data.append(arr)
        self._out = np.zeros(2 * model.total_out)
        off = model.offsets
        feedback = fused.feedback_state()
        for name, (role, src) in zip(model.names_in, model.roles):
            if role == "feedback":
                out = FUSED_ROLES[name][1]
                init = np.ravel(np.asarray(feedback[out], dtype=float))
                if init.size != off[src + 1] - off[src]:
                    raise ValueError(f"{name}: FusedController's {out} has {init.size} values, the fused step's output has {off[src + 1] - off[src]}")
                self._out[off[src]: off[src + 1]] = init
        self._x = np.array(x0, dtype=float)
        self._u_held = np.array(list(scenario.u_init), dtype=float)
        # records: the trajectory's arrays, the fused step's outputs by the signals' ports
        self.trajectory = tr = Trajectory.allocate(k, N)
        by_port = {sig.port: sig.name for sig in SIGNALS if sig.port}
        self._rec_out = [tr.array(by_port[name]) if name in by_port else None for name in model.names_out]
        self._reference = np.asarray(scenario.reference, dtype=float)
        self.theta_true = theta
        self._data_ptrs = (ctypes.c_void_p * len(self._data))(*[_ptr(a) for a in self._data])
        self._rec_ptrs = (ctypes.c_void_p * len(self._rec_out))(*[_ptr(a) for a in self._rec_out])
        f = self._faults
        self.struct = RkRun(0, 0, N, _ptr(self._params), _ptr(self._noise), _ptr(self._noisy), _ptr(self._t),
                            len(f["kind"]), _ptr(f["kind"]), _ptr(f["channel"]), _ptr(f["start"]), _ptr(f["end"]), _ptr(f["bias"]),
                            ctypes.addressof(self._data_ptrs), _ptr(self._x), _ptr(self._u_held), _ptr(f["held"]), _ptr(f["has_held"]), _ptr(self._out), 0,
                            _ptr(tr.array("x")), _ptr(tr.array("y")), _ptr(tr.array("m_true")), _ptr(tr.array("m")), _ptr(tr.array("clipped")),
                            ctypes.addressof(self._rec_ptrs), _ptr(tr.array("t_ctrl_us")) if timed else None, 0, 0, 0)

    @property
    def done(self) -> int:
        """Samples recorded so far."""
        return int(self.struct.done)

    def check(self) -> None:
        """Raise what the Python loop would have raised where the C loop stopped (nothing if it did not)."""
        err, n = int(self.struct.error), int(self.struct.error_sample)
        if err == 0:
            return
        if err == 1:
            u = self.trajectory.array("u")[n]
            inputs = self.model.kernels.inputs
            i = next(j for j, v in enumerate(u) if not math.isfinite(v))
            raise ValueError(f"u: non-finite actuator command {float(u[i])} for {inputs[i].name} [{inputs[i].unit}]")
        raise RuntimeError(f"C loop stopped at sample {n}: {ERRORS.get(err, f'error {err}')}")

    def result(self) -> Trajectory:
        """The recorded samples (the first :attr:`done`), decoded (:func:`rkctl.record.decode`).

        Also writes a stuck sensor's held value back to its fault object, as the Python loop leaves it.
        """
        n = self.done
        tr, k = self.trajectory, self.model.kernels
        f = self._faults
        for i, fault in enumerate(self.sensors.faults):
            if type(fault) is SensorStuck and f["has_held"][i]:
                fault.held = float(f["held"][i])
        tr.array("t")[:] = self._t
        tr.array("r")[:] = self._reference[: self.steps]
        tr.array("theta_true")[:] = self.theta_true
        tr.done = n
        return decode(tr, k, bias_samples=self.fdi_bias_samples, mask=self.mask)

    @property
    def mask(self) -> np.ndarray:
        """The channel mask the run uses (1 use, 0 skip)."""
        i = self.model.names_in.index("mask")
        return self._data[i]
