"""Loaded kernels: the compiled C called from Python with near-zero overhead.

Step three of generate / build / load. Each kernel is loaded with
``casadi.external`` and bound once to preallocated, contiguous buffers through
``Function.buffer()``. A call packs all inputs with one ``struct.pack_into``,
triggers the C, and reads all outputs with one ``tolist()``: this is the path
the controllers use every sample (:meth:`KernelCall.__call__`).

The array methods of :class:`Kernels` (:meth:`~Kernels.step`,
:meth:`~Kernels.step_jacobians`, :meth:`~Kernels.predict`, ...) validate shapes
and finiteness and return NumPy arrays; use them for design and testing.
Float64 arrays of the right shapes take a fast path (one finiteness test on
the packed values, the C writing into the bound buffer, one copy per returned
array; ``make bench`` gives the cost beside the raw call); anything else is
checked entry by entry by :func:`~rkctl.model.checks.as_vector`, which names
the argument and its units.

:meth:`Kernels.object_step` loads the object-mode steps of the ``objects``
source group (``<model>_objects.c``), which :class:`rkctl.model.steps.BoundStep`
binds for :class:`~rkctl.estimation.RKEKF`, :class:`~rkctl.estimation.SensorMonitor`,
:class:`~rkctl.estimation.RKEstimator` and the RK controllers.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, NamedTuple, Sequence

import casadi as ca
import numpy as np

from rkctl.model.build import CompilerNotFoundError, build_library
from rkctl.model.manifest import Manifest, SignalInfo
from rkctl.model.checks import as_vector, check_horizon

if TYPE_CHECKING:
    from rkctl.algebra.trace import Tracer

__all__ = ["KernelCall", "Kernels", "StepJacobians", "EkfPrediction"]


def _fast_call(pack, inbytes, evaluate, tolist, owner):
    """A closure over the bound buffers: the cheapest call Python can make.

    ``owner`` (the KernelCall) is captured so the FunctionBuffer, the Function
    and the numpy buffers live as long as the closure does.
    """

    def fast(*values: float, _owner: object = owner) -> Any:
        pack(inbytes, 0, *values)
        evaluate()
        return tolist()

    return fast


class KernelCall:
    """One compiled kernel bound to preallocated buffers.

    Parameters
    ----------
    function : casadi.Function
        An external (compiled) function with dense inputs and outputs.

    Notes
    -----
    ``call(*floats)`` (or the slightly cheaper ``call.fast(*floats)``) takes the concatenation of all inputs (each dense,
    column-major) as Python floats and returns the concatenation of all
    outputs as a list of floats. It does not validate: callers on the hot
    path pass values they have already checked.
    """

    def __init__(self, function: ca.Function):
        self.function = function
        self.name = function.name()
        self.in_sizes = tuple(int(function.nnz_in(i)) for i in range(function.n_in()))
        self.out_sizes = tuple(int(function.nnz_out(i)) for i in range(function.n_out()))
        for i in range(function.n_in()):
            if function.sparsity_in(i).nnz() != function.sparsity_in(i).numel():
                raise ValueError(f"{self.name}: input {i} is sparse; kernels must be dense")
        self.n_in = sum(self.in_sizes)
        self.n_out = sum(self.out_sizes)
        self.out_cuts = tuple(int(v) for v in np.cumsum([0, *self.out_sizes]))  #: offsets of the outputs in the flat result
        self._in = np.zeros(max(self.n_in, 1))
        self._out = np.zeros(max(self.n_out, 1))
        self._buf, self._eval = function.buffer()
        off = 0
        for i, n in enumerate(self.in_sizes):
            self._buf.set_arg(i, memoryview(self._in[off:off + n]))
            off += n
        off = 0
        for i, n in enumerate(self.out_sizes):
            self._buf.set_res(i, memoryview(self._out[off:off + n]))
            off += n
        self._inbytes = memoryview(self._in).cast("B")
        self._pack = struct.Struct(f"={self.n_in}d").pack_into
        self.fast = _fast_call(self._pack, self._inbytes, self._eval, self._out.tolist, self)
        self.fast_array = _fast_call(self._pack, self._inbytes, self._eval, self._out.copy, self)
        """As :attr:`fast`, but the outputs as a fresh 1-D float array (for the array API)."""

    def __call__(self, *values: float) -> list[float]:
        """Pack inputs, run the C, return all outputs as one flat list."""
        return self.fast(*values)

    def with_settings(self, settings: Sequence[float]) -> Callable[..., list[float]]:
        """Write ``settings`` into the last inputs once; the returned call packs only the others.

        For the object steps (:meth:`Kernels.object_step`), whose trailing
        inputs are the object's settings. ``fast(*values)`` then takes the
        first ``n_in - len(settings)`` input values and returns all outputs.

        Parameters
        ----------
        settings : sequence of float
            Values of the trailing inputs, concatenated (each dense, column-major).
        """
        n = len(settings)
        if n > self.n_in:
            raise ValueError(f"{self.name}: {n} settings for {self.n_in} inputs")
        if n:
            self._in[self.n_in - n:self.n_in] = settings
        pack = struct.Struct(f"={self.n_in - n}d").pack_into
        return _fast_call(pack, self._inbytes, self._eval, self._out.tolist, self)

    def output_views(self, matrix: Sequence[bool]) -> list[np.ndarray]:
        """Each output as a view of the bound output buffer: 1-D, or (rows, cols) where ``matrix[i]``.

        Overwritten by the next call of this kernel; copy what you keep.

        Parameters
        ----------
        matrix : sequence of bool
            Per output: a (rows, cols) matrix (column-major in the buffer, as CasADi writes it) or a flat vector.
        """
        f = self.function
        out = []
        for i, n in enumerate(self.out_sizes):
            rows, cols = int(f.size1_out(i)), int(f.size2_out(i))
            v = self._out[self.out_cuts[i]:self.out_cuts[i] + n]
            out.append(v.reshape(cols, rows).T if matrix[i] else v)
        return out

    def binding(self) -> tuple[Callable[..., None], memoryview, Callable[[], None]]:
        """(pack_into, input bytes, trigger): ``pack_into(buf, 0, *values)`` then ``trigger()`` is one call (hot paths)."""
        return self._pack, self._inbytes, self._eval

    def write_inputs(self, *values: float) -> None:
        """Pack input values into the bound buffer and run the C (the outputs are then in :meth:`output_views`)."""
        self._pack(self._inbytes, 0, *values)
        self._eval()

    def trigger(self) -> None:
        """Run the C on whatever is in the input buffer (benchmarks only)."""
        self._eval()

    def split(self, flat: Sequence[float]) -> list[list[float]]:
        """Split a flat output list into one list per output."""
        out, off = [], 0
        for n in self.out_sizes:
            out.append(list(flat[off:off + n]))
            off += n
        return out


class StepJacobians(NamedTuple):
    """Result of :meth:`Kernels.step_jacobians`."""

    x_next: np.ndarray  #: x[n+1], shape (nx,), state units
    A: np.ndarray  #: ∂x[n+1]/∂x[n], shape (nx, nx)
    B: np.ndarray  #: ∂x[n+1]/∂u[n], shape (nx, nu)
    dtheta: np.ndarray  #: ∂x[n+1]/∂θ, shape (nx, nθ)


class EkfPrediction(NamedTuple):
    """Result of :meth:`Kernels.ekf_predict`."""

    x_next: np.ndarray  #: F(x, u, θ), shape (nx,)
    A: np.ndarray  #: ∂F/∂x, shape (nx, nx)
    dtheta: np.ndarray  #: ∂F/∂θ, shape (nx, nθ)
    m_next: np.ndarray  #: h(F(x, u, θ), u), shape (nm,)
    H_next: np.ndarray  #: ∂h/∂x at F(x, u, θ), shape (nm, nx)


_new_tuple = tuple.__new__
_F64 = np.dtype(np.float64)  # a NamedTuple from a tuple, without the Python-level __new__


class Kernels:
    """The compiled kernels of one generated model.

    Obtain with :func:`rkctl.load`. Sizes and metadata come from the manifest:
    ``nx``, ``nu``, ``ny``, ``nm``, ``ntheta``, ``kmax``, ``Ts`` [s], and the
    ``states``/``inputs``/``outputs``/``measurements`` signal descriptions.

    Parameters
    ----------
    manifest : Manifest
        The model's parsed manifest.
    library : path
        The compiled shared library of its kernels (:func:`rkctl.model.build.build_library`).
    cache_dir : path, optional
        Library cache root the other source groups (the object steps) are built into (default: the default cache).

    Attributes
    ----------
    cache_dir : Path or None
        As given.
    """

    def __init__(self, manifest: Manifest, library: Path, *, cache_dir: str | Path | None = None):
        self.manifest = manifest
        self.library = Path(library)
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self._objects_lib: Path | None = None
        self.model = manifest.model
        self.states: tuple[SignalInfo, ...] = manifest.signals("states")
        self.inputs: tuple[SignalInfo, ...] = manifest.signals("inputs")
        self.outputs: tuple[SignalInfo, ...] = manifest.signals("outputs")
        self.measurements: tuple[SignalInfo, ...] = manifest.signals("measurements")
        self.theta_info = manifest.theta_info
        self.theta_names = manifest.theta
        self.nx, self.nu = len(self.states), len(self.inputs)
        self.ny, self.nm = len(self.outputs), len(self.measurements)
        self.ntheta = len(self.theta_names)
        self.kmax = manifest.kmax
        self.Ts = manifest.Ts
        self.eps = manifest.eps
        self.u_lo = tuple(s.lo for s in self.inputs)
        self.u_hi = tuple(s.hi for s in self.inputs)
        self._calls: dict[str, KernelCall] = {}
        for key, info in manifest.kernels.items():
            self._calls[key] = KernelCall(ca.external(info["symbol"], str(self.library)))
        self._shape_x, self._shape_u, self._shape_t = (self.nx,), (self.nu,), (self.ntheta,)
        shapes = {"step": (False, False), "step_jac": (False, True, True, True), "ekf_predict": (False, True, True, False, True),
                  "measure": (False, True)}
        self._views = {key: self._calls[key].output_views(m) for key, m in shapes.items() if key in self._calls}
        self._step_jac_fast = self._array_call("step_jac", StepJacobians)
        self._step_fast = self._array_call("step", tuple)
        self._ekf_predict_fast = self._array_call("ekf_predict", EkfPrediction)
        self._predict_fast: dict[int, Callable[[object, object, object], tuple[np.ndarray, np.ndarray]]] = {}  #: K -> array call, made on first use

    def _array_call(self, key: str, result: type, views: Sequence[np.ndarray] | None = None) -> Callable[[object, object, object], Any]:
        """``f(x, u, theta)`` -> ``result`` of fresh arrays, for kernel ``key`` of inputs (x, u, θ): the array API's hot path.

        One closure over the bound buffers and their views (``views``, default
        the kernel's :meth:`KernelCall.output_views`): float64 arrays of the
        right shapes are packed after one finiteness test of their sum;
        anything else goes through :meth:`_xut` (the full checks).
        """
        c = self._calls[key]
        pack, inbytes, run = c.binding()
        views = tuple(self._views[key] if views is None else views)
        nd, f64, sx, su, st, xut = np.ndarray, _F64, self._shape_x, self._shape_u, self._shape_t, self._xut
        isfinite, new, copy = math.isfinite, _new_tuple, np.ndarray.copy

        def call(x: object, u: object, theta: object) -> Any:
            if type(x) is nd and type(u) is nd and type(theta) is nd and x.dtype is f64 and u.dtype is f64 and theta.dtype is f64 \
                    and x.shape == sx and u.shape == su and theta.shape == st:
                v = x.tolist() + u.tolist() + theta.tolist()
                if not isfinite(sum(v)):
                    v = xut(x, u, theta)
            else:
                v = xut(x, u, theta)
            pack(inbytes, 0, *v)
            run()
            return new(result, map(copy, views))  # fresh arrays (numpy's ~0.3 us per array is most of the cost)

        return call

    def __repr__(self) -> str:
        return (
            f"Kernels(model={self.model!r}, nx={self.nx}, nu={self.nu}, ny={self.ny}, nm={self.nm}, "
            f"theta={list(self.theta_names)}, kmax={self.kmax}, Ts={self.Ts})"
        )

    # -- raw access ---------------------------------------------------------
    def call(self, key: str) -> KernelCall:
        """The :class:`KernelCall` for ``key`` (``"step"``, ``"ekf_predict"``, ``"predict_3"``, ...)."""
        try:
            return self._calls[key]
        except KeyError:
            raise ValueError(f"kernel: model '{self.model}' has no kernel {key!r} (has {', '.join(self._calls)})") from None

    def constants(self, key: str) -> dict[int, float]:
        """Flat output indices of kernel ``key`` whose value is fixed (from the manifest), e.g. H = I."""
        info = self.manifest.kernels[key]
        const = info.get("constant_outputs", {})
        out: dict[int, float] = {}
        off = 0
        for port in info["outputs"]:
            size = port["shape"][0] * port["shape"][1]
            if port["name"] in const:
                for i, v in enumerate(const[port["name"]]):
                    out[off + i] = float(v)
            off += size
        return out

    def traced(self, tracer: "Tracer", key: str) -> Callable[..., list]:
        """Kernel ``key`` wrapped for :func:`rkctl.algebra.trace.compile_traced` (constants folded)."""
        c = self.call(key)
        return tracer.kernel(c.fast, c.n_out, self.constants(key))

    def object_step(self, key: str) -> KernelCall | None:
        """A fresh binding of the compiled object step ``key``, or None where there is none.

        The steps of the ``objects`` source group (``<model>_objects.c``,
        :mod:`rkctl.codegen.object_trace`): ``ekf_predict``, ``sensor_monitor``,
        ``ekf_update``, ``estimator``, ``narma_l2``, ``gpc``. Each call returns
        its own buffers, so each object binds its own settings
        (:meth:`KernelCall.with_settings`). The library is built into
        :attr:`cache_dir` on first use (cached by content hash). None when
        the model was generated without the group or without this step, or
        when the library is neither prebuilt nor cached and there is no C
        compiler: the objects then run their traced Python.

        Parameters
        ----------
        key : str
            The step's key in ``manifest.objects.functions``.
        """
        info = self.manifest.objects
        if info is None or key not in info.functions:
            return None
        if self._objects_lib is None:
            try:
                self._objects_lib = build_library(self.manifest, "objects", self.cache_dir)
            except CompilerNotFoundError:
                return None
        return KernelCall(ca.external(str(info.functions[key]["symbol"]), str(self._objects_lib)))

    def predict_call(self, K: int) -> KernelCall:
        """The K-step prediction kernel; ``ValueError`` if K is not in 1..kmax."""
        self.check_horizon(K)
        return self._calls[f"predict_{K}"]

    def check_horizon(self, K: object, name: str = "K") -> int:
        """Return K if it is an integer in 1..kmax [samples], else raise ``ValueError`` naming ``name``."""
        return check_horizon(K, self.kmax, self.model, name)

    # -- validated array API --------------------------------------------------
    def _xut(self, x: object, u: object, theta: object) -> list[float]:
        """x, u, θ checked and flattened. Float arrays of the right shapes take a fast path (one
        concatenation, one finiteness test); anything else, or a value the fast path refuses,
        goes through :func:`~rkctl.model.checks.as_vector`, which names the argument and its units."""
        nd = np.ndarray
        if type(x) is nd and type(u) is nd and x.dtype is _F64 and u.dtype is _F64 and x.shape == self._shape_x \
                and u.shape == self._shape_u:
            if type(theta) is nd:
                v = x.tolist() + u.tolist() + theta.tolist() if theta.dtype is _F64 and theta.shape == self._shape_t else None
            elif type(theta) is float and self.ntheta == 1:
                v = x.tolist() + u.tolist() + [theta]
            else:
                v = None
            if v is not None and math.isfinite(sum(v)):  # an overflow to inf falls to the exact checks below
                return v
        xs = as_vector(x, self.nx, "x", self.states)
        us = as_vector(u, self.nu, "u", self.inputs)
        ts = as_vector(theta, self.ntheta, "theta", self.theta_info)
        return [*xs, *us, *ts]

    def _outputs(self, key: str, values: list[float]) -> list[np.ndarray]:
        """One call of kernel ``key``; each output a fresh array, matrices (rows, cols)."""
        self._calls[key].write_inputs(*values)
        return [v.copy() for v in self._views[key]]

    def step(self, x: object, u: object, theta: object) -> tuple[np.ndarray, np.ndarray]:
        """One RK4 step of the controller model (eq. 14-17).

        Parameters
        ----------
        x : array_like, shape (nx,)
            State x[n] in state units (TTS: levels h1, h2, h3 [m]).
        u : array_like, shape (nu,)
            Input u[n], held over the sample (TTS: pump flows [m³/s]).
        theta : array_like, shape (nθ,) or float
            Uncertain parameters (TTS default: az13 [-]).

        Returns
        -------
        x_next : ndarray, shape (nx,)
            x[n+1].
        y_next : ndarray, shape (ny,)
            Controlled outputs g(x[n+1], u[n]).
        """
        return self._step_fast(x, u, theta)

    def step_jacobians(self, x: object, u: object, theta: object) -> StepJacobians:
        """RK4 step with exact Jacobians A = ∂x⁺/∂x, B = ∂x⁺/∂u, ∂x⁺/∂θ (eq. 22-28, 30-33).

        Same arguments as :meth:`step`; returns a :class:`StepJacobians` of fresh arrays.
        """
        return self._step_jac_fast(x, u, theta)

    def measure(self, x: object, u: object) -> tuple[np.ndarray, np.ndarray]:
        """Measurement map m = h(x, u) and H = ∂h/∂x, shapes (nm,) and (nm, nx)."""
        xs = as_vector(x, self.nx, "x", self.states)
        us = as_vector(u, self.nu, "u", self.inputs)
        m, H = self._outputs("measure", [*xs, *us])
        return m, H

    def ekf_predict(self, x: object, u: object, theta: object) -> EkfPrediction:
        """EKF prediction phase in one call (eq. 20, 22, 30); see :class:`EkfPrediction`."""
        return self._ekf_predict_fast(x, u, theta)

    def predict(self, x: object, u: object, theta: object, K: int) -> tuple[np.ndarray, np.ndarray]:
        """K-step output prediction with u held (eq. 18) and ∂ŷ/∂u[n] (eq. 34-36).

        Parameters
        ----------
        x, u, theta
            As in :meth:`step`.
        K : int
            Horizon, 1..kmax [samples].

        Returns
        -------
        Y : ndarray, shape (K, ny)
            ``Y[k-1]`` = ŷ[n+k] in output units.
        dY_du : ndarray, shape (K, ny, nu)
            ``dY_du[k-1, q, r]`` = ∂ŷ_q[n+k]/∂u_r[n].
        """
        fast = self._predict_fast.get(K) if type(K) is int else None  # a checked int K of an earlier call
        if fast is None:
            n = self.check_horizon(K)
            fast = self._predict_fast.get(n) or self._predict_fast.setdefault(n, self._predict_array_call(n))
        return fast(x, u, theta)

    def _predict_array_call(self, K: int) -> Callable[[object, object, object], tuple[np.ndarray, np.ndarray]]:
        """The array call of ``predict_K``: views (K, ny) of ŷ and (K, ny, nu) of ∂ŷ/∂u on the bound output buffer."""
        c = self._calls[f"predict_{K}"]
        y_flat, dy_flat = c.output_views((False, False))
        # dY is (K·ny, nu) column-major: element [k, q, r] sits at r·K·ny + k·ny + q
        return self._array_call(f"predict_{K}", tuple, (y_flat.reshape(K, self.ny), dy_flat.reshape(self.nu, K, self.ny).transpose(1, 2, 0)))
