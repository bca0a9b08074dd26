"""rkctl: Runge-Kutta model-based adaptive control on generated C kernels.

One sample of the loop, from the plant to the actuator (:class:`rkctl.loop.ClosedLoop`)::

    plant ──► sensors ──► m[n]                                      rkctl.sim (or a real rig)
                           │
                           ▼
              RKEKF.predict(u[n−1], θ̂)                              rkctl.estimation  (eq. 19-28)
              SensorMonitor.step: sensor FDI → m_used, mask         rkctl.estimation
              RKEKF.update(m_used, mask) ─► x̂[n], P[n]
                           │
              RKEstimator.update(x̂[n], prediction) ─► θ̂[n]          rkctl.estimation  (eq. 29-33)
                           │
              NarmaL2Controller / GPCController.make_step           rkctl.control     (eq. 7-10, 37-42)
                (x̂[n], θ̂[n], r[n+1..n+K]) ─► u[n]
                           │
    plant ◄── actuator ◄── u[n]  (finite, within its bounds)

All three share one loaded :class:`Kernels` (the generated RK4 step map and
its Jacobians, :mod:`rkctl.model`) and one resolved :class:`Settings`
(:mod:`rkctl.settings`); the algebra they run is written once
(:mod:`rkctl.algebra`) and also generated as one fused C function
(:class:`rkctl.control.FusedController`, ``mode="fused"``).

Where things are:

- ``rkctl.plant``: ``Plant``, ``Signal``, ``Parameter`` — what a plant file declares.
- ``rkctl.codegen``: the generator (repository folder ``codegen/``): plant → C + manifest.
- ``rkctl.model``: manifest, build cache, :class:`Kernels`, :func:`load`.
- ``rkctl.algebra``, ``rkctl.estimation``, ``rkctl.control``, ``rkctl.loop``: the real-time core.
- ``rkctl.sim``: the simulated plant, sensors, faults, scenarios; ``rkctl.runner``: a recorded run.
- ``rkctl.analysis``: step metrics, ``trim`` and ``linearize`` (python-control ``StateSpace``).
- ``rkctl.baselines``: PI and NMPC; ``rkctl.studies``: reproduction, reports, plots; ``rkctl.cli``.

::

    import rkctl
    kernels = rkctl.load("tts")
    x_next, y_next = kernels.step(x, u, theta)
    x_next, A, B, dtheta = kernels.step_jacobians(x, u, theta)
    Y, dY_du = kernels.predict(x, u, theta, K)
    lin = rkctl.linearize("tts", y=[0.29, 0.14])        # python-control StateSpace, continuous and dt = Ts
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rkctl.analysis import Linearization, OperatingPoint, linearize, trim
    from rkctl.model import BuildError, CompilerNotFoundError, Kernels, StepJacobians, available_models, load, load_manifest
    from rkctl.settings import Settings

__version__ = "0.1.0"

__all__ = [
    "BuildError",
    "CompilerNotFoundError",
    "Kernels",
    "Linearization",
    "OperatingPoint",
    "StepJacobians",
    "Settings",
    "__version__",
    "available_models",
    "linearize",
    "load",
    "load_manifest",
    "trim",
]

#: name -> the subpackage that provides it; imported on first use, so ``import rkctl`` (and ``rkctl --version``) loads neither
#: numpy nor CasADi nor python-control.
_FACE = {**dict.fromkeys(["Linearization", "OperatingPoint", "linearize", "trim"], "rkctl.analysis"),
         **dict.fromkeys(["BuildError", "CompilerNotFoundError", "Kernels", "StepJacobians", "available_models", "load", "load_manifest"],
                         "rkctl.model"),
         "Settings": "rkctl.settings"}


def __getattr__(name: str) -> Any:
    """A name of the face, imported from its subpackage on first use (PEP 562)."""
    if name not in _FACE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = globals()[name] = getattr(importlib.import_module(_FACE[name]), name)
    return value


def __dir__() -> list[str]:
    """The module's names and the face's lazy ones (PEP 562): what ``dir()``, autodoc and completion see."""
    return sorted({*globals(), *__all__})
