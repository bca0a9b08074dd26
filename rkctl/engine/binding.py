"""A model's three generated functions bound for the C loop: entry points, port sizes and roles.

Everything ``engine.c`` needs to know about the functions is read here, at
run time, from the functions themselves (CasADi's ``n_in``, ``nnz_in``,
``sz_w``, ... and port names) and from the port table
(:data:`rkctl.algebra.steps.FUSED_ROLES`); nothing is fixed in the C.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from rkctl.control.registry import FUSED
from rkctl.engine.native import EVAL, ROLES, RkFunction, RkModel, engine_library
from rkctl.algebra.steps import COMMAND, port_roles
from rkctl.model.build import build_library
from rkctl.model.kernels import Kernels

__all__ = ["CompiledModel"]


class _Bound:
    """One CasADi function of a loaded library: its ``rk_function`` and what keeps it alive."""

    def __init__(self, lib: ctypes.CDLL, lib_path: Path, symbol: str):
        meta = ca.external(symbol, str(lib_path))
        self.names_in = [meta.name_in(i) for i in range(meta.n_in())]
        self.names_out = [meta.name_out(i) for i in range(meta.n_out())]
        self.nnz_in = np.array([meta.nnz_in(i) for i in range(meta.n_in())], dtype=np.int64)
        self.nnz_out = np.array([meta.nnz_out(i) for i in range(meta.n_out())], dtype=np.int64)
        self.eval = EVAL(ctypes.cast(getattr(lib, symbol), ctypes.c_void_p).value)
        self.struct = RkFunction(self.eval, meta.n_in(), meta.n_out(), _ptr(self.nnz_in), _ptr(self.nnz_out),
                                 meta.sz_arg(), meta.sz_res(), meta.sz_iw(), meta.sz_w())


def _ptr(a: np.ndarray) -> Any:
    """A ctypes pointer to the data of a C-contiguous array (int64 or float64)."""
    ct = ctypes.c_longlong if a.dtype == np.int64 else ctypes.c_double
    return a.ctypes.data_as(ctypes.POINTER(ct))


class CompiledModel:
    """The true plant's step and output and one fused controller step of a model, ready for the C loop.

    Parameters
    ----------
    kernels : Kernels
        Loaded kernels of the model (its manifest names the libraries and symbols).
    controller : {"narma-l2", "gpc"}
        A controller with a fused step (:data:`rkctl.control.registry.FUSED`).
    cache_dir : path, optional
        Library cache root.

    Attributes
    ----------
    roles : list of (str, int or None)
        Role of each controller input (:func:`rkctl.algebra.steps.port_roles`).
    names_in, names_out : list of str
        The controller's port names.
    nnz_in, nnz_out : ndarray of int64
        The controller's port sizes.
    offsets : ndarray of int64
        Start of each output in one sample's output block (length n_out + 1).
    """

    def __init__(self, kernels: Kernels, controller: str, *, cache_dir: str | Path | None = None):
        man = kernels.manifest
        if controller not in FUSED:
            raise ValueError(f"controller: expected one of {', '.join(FUSED)} (the controllers with a fused step), got {controller!r}")
        info = man.controller
        if info is None or FUSED[controller] not in info.functions:
            raise ValueError(f"controller: model '{kernels.model}' has no fused {controller} step; regenerate it ('make codegen')")
        root = Path(cache_dir) if cache_dir is not None else None
        self.engine = engine_library(cache_dir)
        plant_path, ctrl_path = build_library(man, "plant", root), build_library(man, "controller", root)
        self._libs = (ctypes.CDLL(str(plant_path)), ctypes.CDLL(str(ctrl_path)))
        kinfo = man.plant_kernels
        self._step = _Bound(self._libs[0], plant_path, kinfo["plant_step"]["symbol"])
        self._output = _Bound(self._libs[0], plant_path, kinfo["plant_output"]["symbol"])
        ctrl = _Bound(self._libs[1], ctrl_path, info.functions[FUSED[controller]])
        self._ctrl = ctrl
        self.names_in, self.names_out, self.nnz_in, self.nnz_out = ctrl.names_in, ctrl.names_out, ctrl.nnz_in, ctrl.nnz_out
        self.roles = port_roles(ctrl.names_in, ctrl.names_out, info.functions[FUSED[controller]])
        self.offsets = np.concatenate([[0], np.cumsum(ctrl.nnz_out)]).astype(np.int64)
        nx, nu = kernels.nx, kernels.nu
        ports = (self._step.names_in, self._step.names_out, self._output.names_in, self._output.names_out)
        if ports != (["x", "u", "p"], ["x_next", "clipped"], ["x", "u"], ["y", "m"]):  # the order engine.c calls them in
            raise RuntimeError(f"{kernels.model}: unexpected plant function ports {ports}; regenerate the model")
        if list(self._step.nnz_in[:2]) != [nx, nu] or list(self._output.nnz_out) != [kernels.ny, kernels.nm]:
            raise RuntimeError(f"{kernels.model}: plant functions do not match the manifest's signals; regenerate the model")
        self.n_params = int(self._step.nnz_in[2])
        self._role = np.array([ROLES[r] for r, _ in self.roles], dtype=np.int64)
        self._source = np.array([s if s is not None else -1 for _, s in self.roles], dtype=np.int64)
        self._u_lo = np.array(kernels.u_lo, dtype=float)
        self._u_hi = np.array(kernels.u_hi, dtype=float)
        self.struct = RkModel(self._step.struct, self._output.struct, ctrl.struct, _ptr(self._role), _ptr(self._source),
                              ctrl.names_out.index(COMMAND), _ptr(self._u_lo), _ptr(self._u_hi))
        self.kernels, self.controller = kernels, controller

    @property
    def total_out(self) -> int:
        """Doubles in one sample's output block (all outputs of the controller)."""
        return int(self.offsets[-1])
