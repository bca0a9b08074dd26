"""The RK controllers: RK-NARMA-L2, RK-GPC, their fused C step, and the table of every controller.

- :class:`NarmaL2Controller` (:mod:`~rkctl.control.narma_l2`): u* (eq. 7-10) then the correction (eq. 37-42).
- :class:`GPCController` (:mod:`~rkctl.control.gpc`): the correction from u[n−1].
- :class:`FusedController` (:mod:`~rkctl.control.fused`): EKF + estimator + controller in one generated C call.
- :mod:`~rkctl.control.registry`: every controller's name, label and factory, baselines included.
- :mod:`~rkctl.control.base`: what the two share (:class:`ControlStep`, settings, safety).
"""

from rkctl.control.base import ControlStep, PredictiveController
from rkctl.control.fused import FusedController
from rkctl.control.gpc import GPCController
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.control.registry import CONTROLLERS, FUSED, ControllerSpec

__all__ = ["ControlStep", "PredictiveController", "FusedController", "GPCController", "NarmaL2Controller",
           "CONTROLLERS", "FUSED", "ControllerSpec"]
