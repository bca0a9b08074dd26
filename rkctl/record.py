"""One record of a closed-loop run: every recorded signal declared once (do-mpc's ``Data``).

:data:`SIGNALS` gives each signal's name, what it has one value per (a
signal group of the model), its unit, its meaning and where it comes from.
The Python loop (:mod:`rkctl.runner`) and the C loop (:mod:`rkctl.engine`)
write into one :class:`Trajectory` allocated from these rows; the CSV and its
units file (:mod:`rkctl.studies.results`), the summary (:mod:`rkctl.metrics`),
the soak runs and the studies read it by these names.

Three kinds of signal:

- **recorded** each sample: by the loop (``t``, the plant's ``y``, ``m``, ...) or,
  in the C loop, from the fused step's output named by ``port``;
- **raw**: the fused step's ``status`` and the sensor FDI's memory, recorded each
  sample and decoded once at the end (:func:`decode`: the rules of
  :mod:`rkctl.algebra.decode`, which the C library states once in C);
- **decoded** from the raw ones: why each measurement was used or not, the
  saturation of each input, the controller's flags, the FDI's states and offsets.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from rkctl.algebra.decode import MEAS_OK, measurement_reasons, saturated, sensor_health, status_fields, task_share
from rkctl.algebra.fdi import memory_size

__all__ = ["Signal", "SIGNALS", "Trajectory", "decode", "csv_columns"]

#: What a signal has one value per: a group of the model's signals, or a fixed size.
GROUPS = ("scalar", "states", "inputs", "outputs", "meas", "theta", "status", "fdi_mem", "P")


@dataclass(frozen=True)
class Signal:
    """One recorded signal.

    Attributes
    ----------
    name : str
        Its key in :class:`Trajectory` and the stem of its CSV columns (``<name>.<signal>``).
    group : str
        One value per entry of this group (:data:`GROUPS`).
    unit : str
        Its unit; empty: each entry's signal's own unit.
    doc : str
        One line.
    kind : {"recorded", "raw", "decoded"}
        Who writes it (module docstring).
    dtype : {"f", "b", "i"}
        float, bool or int.
    port : str
        The fused step's output the C loop records it from ("" where the loop itself writes it).
    csv : bool
        Written to the trajectory CSV.
    """

    name: str
    group: str
    unit: str
    doc: str
    kind: str = "recorded"
    dtype: str = "f"
    port: str = ""
    csv: bool = True

    def width(self, kernels: Any) -> int | None:
        """Values per sample (None: one scalar per sample)."""
        n = {"scalar": None, "states": kernels.nx, "inputs": kernels.nu, "outputs": kernels.ny, "meas": kernels.nm,
             "theta": kernels.ntheta, "status": 2 + 3 * kernels.nm + kernels.ntheta, "fdi_mem": memory_size(kernels.nm),
             "P": kernels.nx * kernels.nx}
        return n[self.group]

    def entries(self, kernels: Any) -> Sequence[Any]:
        """The model's signals of this group (for column names and units)."""
        return {"states": kernels.states, "inputs": kernels.inputs, "outputs": kernels.outputs, "meas": kernels.measurements,
                "theta": kernels.theta_info}.get(self.group, ())


_MEAS_CODES = "0 ok, 1 missing, 2 range, 3 gate, 4 excluded by the sensor FDI"
#: Every signal of a run, in CSV order.
SIGNALS: tuple[Signal, ...] = (
    Signal("t", "scalar", "s", "time of the sample"),
    Signal("r", "outputs", "", "reference of"),
    Signal("y", "outputs", "", "true controlled output"),
    Signal("m", "meas", "", "measurement (NaN: missing)"),
    Signal("m_true", "meas", "", "noise-free measurement"),
    Signal("u", "inputs", "", "applied input", port="u"),
    Signal("ustar", "inputs", "", "start of the correction (u* or u[n-1]) for", port="ustar"),
    Signal("du", "inputs", "", "Gauss-Newton correction of", port="du"),
    Signal("x", "states", "", "true state"),
    Signal("x_hat", "states", "", "EKF estimate of", port="x_hat"),
    Signal("x_std", "states", "", "EKF standard deviation √P_ii of", "decoded"),
    Signal("theta_true", "theta", "", "true value of"),
    Signal("theta_hat", "theta", "", "estimate of", port="theta"),
    Signal("share", "inputs", "%", "task share of u* in", "decoded"),
    Signal("meas_reason", "meas", "-", f"why the update used the measurement or not ({_MEAS_CODES}):", "decoded", "i"),
    Signal("sensor_state", "meas", "-", "sensor FDI state (0 healthy, 1 bias, 2 stuck, 3 dropout) of", "decoded", "i"),
    Signal("sensor_bias", "meas", "", "offset corrected by the sensor FDI on", "decoded"),
    Signal("t_ctrl_us", "scalar", "us", "controller step time"),
    Signal("clipped", "states", "-", "simulation sub-steps over the sample at which the simulator clipped to its bounds:",
           csv=False),
    Signal("accepted", "meas", "-", "the update used the measurement", "decoded", "b", csv=False),
    Signal("saturated", "inputs", "-", "input at a bound", "decoded", "b", csv=False),
    Signal("held", "theta", "-", "estimate held (unobservable)", "decoded", "b", csv=False),
    Signal("ill_conditioned", "scalar", "-", "NARMA-L2's G near singular", "decoded", "b", csv=False),
    Signal("fallback", "scalar", "-", "a non-finite command replaced by the previous one", "decoded", "b", csv=False),
    Signal("truth", "scalar", "-", "the plant reported its true outputs and parameters", "decoded", "b", csv=False),
    Signal("status", "status", "-", "the fused step's status flags", "raw", port="status", csv=False),
    Signal("fdi_mem", "fdi_mem", "mixed", "the sensor FDI's memory", "raw", port="fdi_mem", csv=False),
    Signal("P", "P", "mixed", "the EKF covariance P[n], row-major", "raw", port="P", csv=False),
)
_BY_NAME = {s.name: s for s in SIGNALS}
_DTYPES = {"f": float, "b": bool, "i": np.int64}


class Trajectory(Mapping[str, np.ndarray]):
    """The signals of one run, one row per sample, by name (a read-only mapping of arrays).

    Built with :meth:`allocate`; the loops write rows into :meth:`array`
    (``traj.array("u")[n] = u``) and count them in :attr:`done`; :func:`decode`
    turns the raw rows into the decoded signals.

    Parameters
    ----------
    arrays : dict of ndarray
        Signal name -> its rows (first axis: sample), each in its signal's unit (:data:`SIGNALS`).
    steps : int
        Samples allocated.
    done : int
        Samples recorded so far.

    Attributes
    ----------
    steps : int
        Samples allocated.
    done : int
        Samples recorded.
    stopped : str
        Why the plant stopped the run early (its :class:`rkctl.sim.PlantStopped` message; empty otherwise).
    """

    def __init__(self, arrays: dict[str, np.ndarray], steps: int, done: int = 0, stopped: str = ""):
        self._arrays = arrays
        self.steps = steps
        self.done = done
        self.stopped = stopped

    @classmethod
    def allocate(cls, kernels: Any, steps: int, kinds: Sequence[str] = ("recorded", "raw")) -> "Trajectory":
        """Arrays for ``steps`` samples of every signal of ``kinds`` (NaN where a float is not recorded).

        Parameters
        ----------
        kernels : Kernels
            The model (the groups' sizes).
        steps : int
            Samples N.
        kinds : sequence of str
            Which signals (default: those the loops write).
        """
        out = {}
        for s in SIGNALS:
            if s.kind in kinds:
                w = s.width(kernels)
                shape = (steps,) if w is None else (steps, w)
                out[s.name] = np.full(shape, np.nan) if s.dtype == "f" else np.zeros(shape, _DTYPES[s.dtype])
        return cls(out, steps)

    def array(self, name: str) -> np.ndarray:
        """The full array of ``name`` (all allocated rows; writable)."""
        return self._arrays[name]

    def __getitem__(self, name: str) -> np.ndarray:
        return self._arrays[name][: self.done]

    def __iter__(self) -> Iterator[str]:
        return iter(self._arrays)

    def __len__(self) -> int:
        return len(self._arrays)

    def with_arrays(self, arrays: Mapping[str, np.ndarray]) -> "Trajectory":
        """A trajectory of the first :attr:`done` rows, with ``arrays`` (each :attr:`done` rows) added or replaced."""
        out = {k: v[: self.done] for k, v in self._arrays.items()}
        out.update(arrays)
        return Trajectory(out, self.done, self.done, self.stopped)


def decode(traj: Trajectory, kernels: Any, *, bias_samples: float, mask: Sequence[float] | None = None) -> Trajectory:
    """The run's decoded signals from its raw ones (the first :attr:`Trajectory.done` samples).

    Parameters
    ----------
    traj : Trajectory
        A recorded run (``status``, ``fdi_mem``, ``u``, ``y``, ``theta_true`` recorded).
    kernels : Kernels
        The model.
    bias_samples : float
        ``fdi_bias_samples`` [samples] (when a biased channel is corrected and used again).
    mask : sequence (nm,), optional
        The application's channel mask (default: all used).

    Returns
    -------
    Trajectory
        Without the raw signals, with the decoded ones.
    """
    nm, nth, n = kernels.nm, kernels.ntheta, traj.done
    st = status_fields(traj["status"], nm, nth)
    codes, offset, used = sensor_health(traj["fdi_mem"], bias_samples, nm)
    first = np.zeros(n, bool)
    first[:1] = True
    reasons = measurement_reasons(st["meas_flags"], np.ones(nm) if mask is None else mask, used, first)
    y, th = traj["y"], traj["theta_true"]
    decoded = {
        "meas_reason": reasons, "accepted": reasons == MEAS_OK, "sensor_state": codes, "sensor_bias": offset,
        "saturated": saturated(traj["u"], kernels.u_lo, kernels.u_hi), "share": task_share(traj["ustar"], traj["du"]), "held": st["held"] & ~first[:, None],
        "ill_conditioned": st["ill_conditioned"], "fallback": ~st["all_finite"],
        "truth": ~(np.isnan(y).any(axis=1) | np.isnan(th).any(axis=1)),
        "x_std": np.sqrt(np.diagonal(traj["P"].reshape(-1, kernels.nx, kernels.nx), axis1=1, axis2=2)),
    }
    out = traj.with_arrays(decoded)
    return Trajectory({k: v for k, v in out.items() if _BY_NAME[k].kind != "raw"}, n, n, out.stopped)


def csv_columns(traj: Mapping[str, np.ndarray], kernels: Any) -> dict[str, tuple[np.ndarray, str, str]]:
    """The CSV's columns in order: ``name`` or ``<name>.<signal>`` -> (values, unit, description).

    Parameters
    ----------
    traj : mapping
        A decoded run.
    kernels : Kernels
        The model (column names and units).
    """
    cols: dict[str, tuple[np.ndarray, str, str]] = {}
    for s in SIGNALS:
        if not s.csv or s.name not in traj:
            continue
        arr = np.asarray(traj[s.name])
        if s.group == "scalar":
            cols[s.name] = (arr, s.unit, s.doc)
            continue
        for j, sig in enumerate(s.entries(kernels)):
            cols[f"{s.name}.{sig.name}"] = (arr[:, j], s.unit or sig.unit, f"{s.doc} {sig.name}")
    return cols
