"""The C closed loop (``engine.c``): built into the library cache once, loaded with ctypes.

``engine.c`` ships with the package and is compiled by
:func:`rkctl.model.build.build_source` (a wheel carries it prebuilt), cached
like the generated kernels by a hash of its bytes and the flags (:data:`ENGINE_CFLAGS`: the kernels' flags,
warnings as errors, no floating-point contraction; never ``-ffast-math``).
The structures below mirror ``rk_function``, ``rk_model`` and ``rk_run`` of
``engine.c`` field for field. ctypes releases the GIL for the call, so loops on
several threads run on several cores.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

from rkctl.model.build import STRICT_CFLAGS, build_source

__all__ = ["ENGINE_SOURCE", "ENGINE_CFLAGS", "EVAL", "RkFunction", "RkModel", "RkRun", "engine_library", "ROLES", "FAULT_KINDS", "ERRORS"]

ENGINE_SOURCE = Path(__file__).with_name("engine.c")
#: The kernels' flags, plus warnings as errors and no contraction of a*b+c into an FMA (results as Python's).
ENGINE_CFLAGS: tuple[str, ...] = STRICT_CFLAGS

_int = ctypes.c_longlong
_dp = ctypes.POINTER(ctypes.c_double)
_ip = ctypes.POINTER(_int)
_vp = ctypes.c_void_p
#: ``int f(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)``
EVAL = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(_dp), ctypes.POINTER(_dp), _ip, _dp, ctypes.c_int)

#: Roles of the controller's inputs (``RK_FEEDBACK`` ... in engine.c).
ROLES = {"feedback": 0, "measurement": 1, "constant": 2, "stream": 3}
#: Sensor-fault kinds the C loop applies (``RK_BIAS`` ... in engine.c).
FAULT_KINDS = {"bias": 0, "dropout": 1, "stuck": 2}
#: Error codes of a run (``RK_OK`` ... in engine.c).
ERRORS = {1: "non-finite actuator command", 2: "a generated function returned an error", 3: "out of memory", 4: "bad sample range"}


class RkFunction(ctypes.Structure):
    """``rk_function``: a CasADi function's entry point, port sizes (nnz) and work sizes."""

    _fields_ = [("eval", EVAL), ("n_in", _int), ("n_out", _int), ("nnz_in", _ip), ("nnz_out", _ip),
                ("sz_arg", _int), ("sz_res", _int), ("sz_iw", _int), ("sz_w", _int)]


class RkModel(ctypes.Structure):
    """``rk_model``: plant step, plant output, controller step, the controller's port roles, input bounds."""

    _fields_ = [("plant_step", RkFunction), ("plant_output", RkFunction), ("control", RkFunction),
                ("role", _ip), ("source", _ip), ("command", _int), ("u_lo", _dp), ("u_hi", _dp)]


class RkRun(ctypes.Structure):
    """``rk_run``: one loop's inputs, the state carried between calls and its records.

    Its pointers are set as plain addresses (``c_void_p``; the C side types
    them), the cheapest for the many arrays of a batch.
    """

    _fields_ = [("begin", _int), ("end", _int), ("steps", _int),
                ("params", _vp), ("noise", _vp), ("noisy", _vp), ("t", _vp),
                ("n_faults", _int), ("fault_kind", _vp), ("fault_channel", _vp),
                ("fault_start", _vp), ("fault_end", _vp), ("fault_bias", _vp),
                ("data", _vp),
                ("x", _vp), ("u_held", _vp), ("held", _vp), ("has_held", _vp), ("out", _vp), ("current", _int),
                ("rec_x", _vp), ("rec_y", _vp), ("rec_m_true", _vp), ("rec_m", _vp), ("rec_clip", _vp),
                ("rec_out", _vp), ("rec_t_ctrl", _vp),
                ("done", _int), ("error", _int), ("error_sample", _int)]


def engine_library(cache_dir: str | Path | None = None) -> ctypes.CDLL:
    """The compiled C loop, built on first use (``rk_run_loops(model, runs, count)``).

    Parameters
    ----------
    cache_dir : path, optional
        Library cache root (default: the user cache, :func:`rkctl.model.build.cache_root`).

    Raises
    ------
    rkctl.model.build.CompilerNotFoundError
        Not built yet and no C compiler.
    """
    lib = ctypes.CDLL(str(build_source(ENGINE_SOURCE, "engine", Path(cache_dir) if cache_dir is not None else None, ENGINE_CFLAGS)))
    lib.rk_run_loops.argtypes = [ctypes.POINTER(RkModel), ctypes.POINTER(RkRun), _int]
    lib.rk_run_loops.restype = ctypes.c_int
    return lib
