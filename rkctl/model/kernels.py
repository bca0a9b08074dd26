"""Loaded kernels: the compiled C called from Python with near-zero overhead.

Step three of generate / build / load. Each kernel is loaded with
``casadi.external`` and bound once to preallocated, contiguous buffers through
``Function.buffer()``. A call packs all inputs with one ``struct.pack_into``,
triggers the C, and reads all outputs with one ``tolist()``: this is the path
the controllers use every sample (:meth:`KernelCall.__call__`).

The array methods of :class:`Kernels` (:meth:`~Kernels.step`,
:meth:`~Kernels.step_jacobians`, :meth:`~Kernels.predict`, ...) validate shapes
and finiteness and return NumPy arrays; use them for design and testing.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, NamedTuple, Sequence

import casadi as ca
import numpy as np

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


def _mat(flat: Sequence[float], rows: int, cols: int) -> np.ndarray:
    """Column-major flat list -> (rows, cols) array."""
    return np.array(flat, dtype=float).reshape(cols, rows).T.copy()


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
    """

    def __init__(self, manifest: Manifest, library: Path):
        self.manifest = manifest
        self.library = Path(library)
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

    def predict_call(self, K: int) -> KernelCall:
        """The K-step prediction kernel; ``ValueError`` if K is not in 1..kmax."""
        self.check_horizon(K)
        return self._calls[f"predict_{K}"]

    def check_horizon(self, K: object) -> int:
        """Return K if it is an integer in 1..kmax [samples], else raise ``ValueError``."""
        return check_horizon(K, self.kmax, self.model)

    # -- validated array API --------------------------------------------------
    def _xut(self, x: object, u: object, theta: object) -> list[float]:
        """x, u, θ checked and flattened. Float arrays of the right shapes take a fast path (one
        concatenation, one finiteness test); anything else, or a value the fast path refuses,
        goes through :func:`~rkctl.model.checks.as_vector`, which names the argument and its units."""
        if type(x) is np.ndarray and type(u) is np.ndarray and x.shape == (self.nx,) and u.shape == (self.nu,) \
                and x.dtype == np.float64 and u.dtype == np.float64:
            if type(theta) is np.ndarray and theta.dtype == np.float64 and theta.shape == (self.ntheta,):
                v = x.tolist() + u.tolist() + theta.tolist()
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

    def _outputs(self, c: KernelCall, values: list[float]) -> list[np.ndarray]:
        """One call of ``c``, its outputs as arrays (flat views of one fresh array per call)."""
        out = c.fast_array(*values)
        cuts = c.out_cuts
        return [out[cuts[i]:cuts[i + 1]] for i in range(len(cuts) - 1)]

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
        xn, yn = self._outputs(self._calls["step"], self._xut(x, u, theta))
        return xn, yn

    def step_jacobians(self, x: object, u: object, theta: object) -> StepJacobians:
        """RK4 step with exact Jacobians A = ∂x⁺/∂x, B = ∂x⁺/∂u, ∂x⁺/∂θ (eq. 22-28, 30-33).

        Same arguments as :meth:`step`; returns a :class:`StepJacobians`.
        """
        xn, A, B, P = self._outputs(self._calls["step_jac"], self._xut(x, u, theta))
        nx = self.nx
        return StepJacobians(xn, A.reshape(nx, nx).T, B.reshape(self.nu, nx).T, P.reshape(self.ntheta, nx).T)

    def measure(self, x: object, u: object) -> tuple[np.ndarray, np.ndarray]:
        """Measurement map m = h(x, u) and H = ∂h/∂x, shapes (nm,) and (nm, nx)."""
        xs = as_vector(x, self.nx, "x", self.states)
        us = as_vector(u, self.nu, "u", self.inputs)
        c = self._calls["measure"]
        m, H = c.split(c(*xs, *us))
        return np.array(m), _mat(H, self.nm, self.nx)

    def ekf_predict(self, x: object, u: object, theta: object) -> EkfPrediction:
        """EKF prediction phase in one call (eq. 20, 22, 30); see :class:`EkfPrediction`."""
        c = self._calls["ekf_predict"]
        xn, A, P, m, H = c.split(c(*self._xut(x, u, theta)))
        return EkfPrediction(np.array(xn), _mat(A, self.nx, self.nx), _mat(P, self.nx, self.ntheta), np.array(m), _mat(H, self.nm, self.nx))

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
        c = self.predict_call(K)
        Y, dY = c.split(c(*self._xut(x, u, theta)))
        return np.array(Y).reshape(K, self.ny), _mat(dY, K * self.ny, self.nu).reshape(K, self.ny, self.nu)
