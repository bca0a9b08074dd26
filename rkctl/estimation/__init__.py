"""State and parameter estimation on the RK model: the RK-EKF and the RK parameter estimator.

- :class:`RKEKF` (:mod:`~rkctl.estimation.ekf`): x̂[n] and P[n] from the measurements (eq. 19-28).
- :class:`RKEstimator` (:mod:`~rkctl.estimation.estimator`): θ̂[n] from the EKF's one-step error (eq. 29-33).
- :class:`SensorMonitor` (:mod:`~rkctl.estimation.fdi`): sensor fault detection, isolation and
  accommodation on the EKF's prior innovations, between its prediction and update.

Each keeps its state public (``RKEKF.x``, ``RKEKF.P``, ``RKEstimator.theta``,
``SensorMonitor.memory``) and is built from a :class:`rkctl.settings.Settings`
(``settings=``) or setting keywords.
"""

from rkctl.estimation.ekf import RKEKF, EkfUpdate, Prediction
from rkctl.estimation.estimator import EstimatorUpdate, RKEstimator
from rkctl.estimation.fdi import ChannelHealth, SensorMonitor

__all__ = ["RKEKF", "EkfUpdate", "Prediction", "RKEstimator", "EstimatorUpdate", "SensorMonitor", "ChannelHealth"]
