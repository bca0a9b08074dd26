"""The RK controllers: RK-NARMA-L2, RK-GPC, their fused C step, and the table of every controller.

- :class:`NarmaL2Controller` (:mod:`~rkctl.control.narma_l2`): u* (eq. 7-10) then the correction (eq. 37-42).
- :class:`GPCController` (:mod:`~rkctl.control.gpc`): the correction from u[n−1].
- :class:`FusedController` (:mod:`~rkctl.control.fused`): EKF + estimator + controller in one generated C call.
- :mod:`~rkctl.control.registry`: every controller's name, label and factory, baselines included.
- :mod:`~rkctl.control.base`: what the two share (:class:`ControlStep`, settings, safety).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rkctl.control.base import ControlStep, PredictiveController
    from rkctl.control.fused import FusedController
    from rkctl.control.gpc import GPCController
    from rkctl.control.narma_l2 import NarmaL2Controller
    from rkctl.control.registry import CONTROLLERS, FUSED, ControllerSpec

__all__ = ["ControlStep", "PredictiveController", "FusedController", "GPCController", "NarmaL2Controller",
           "CONTROLLERS", "FUSED", "ControllerSpec"]

#: name -> the module that defines it; imported on first use, so ``rkctl.control.registry`` alone stays light (the CLI's start-up).
_FACE = {"ControlStep": "rkctl.control.base", "PredictiveController": "rkctl.control.base", "FusedController": "rkctl.control.fused",
         "GPCController": "rkctl.control.gpc", "NarmaL2Controller": "rkctl.control.narma_l2", "CONTROLLERS": "rkctl.control.registry",
         "FUSED": "rkctl.control.registry", "ControllerSpec": "rkctl.control.registry"}


def __getattr__(name: str) -> Any:
    """A name of the face, imported from its module on first use (PEP 562)."""
    if name not in _FACE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = globals()[name] = getattr(importlib.import_module(_FACE[name]), name)
    return value


def __dir__() -> list[str]:
    """The module's names and the face's lazy ones (PEP 562): what ``dir()``, autodoc and completion see."""
    return sorted({*globals(), *__all__})
