"""rkctl: Runge-Kutta model-based adaptive control on generated C kernels.

::

    import rkctl
    kernels = rkctl.load("tts")
    x_next, y_next = kernels.step(x, u, theta)
    x_next, A, B, dtheta = kernels.step_jacobians(x, u, theta)
    Y, dY_du = kernels.predict(x, u, theta, K)
"""

from rkctl.model.build import BuildError, CompilerNotFoundError
from rkctl.model.kernels import Kernels, StepJacobians
from rkctl.model.store import available_models, load, load_manifest

__version__ = "0.1.0"

__all__ = [
    "BuildError",
    "CompilerNotFoundError",
    "Kernels",
    "StepJacobians",
    "__version__",
    "available_models",
    "load",
    "load_manifest",
]
