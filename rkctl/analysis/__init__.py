"""Classical analysis of a generated model and of a run: step metrics, trim, linearisation.

- :func:`step_info`, :func:`step_metrics` (:mod:`rkctl.analysis.step_response`): rise
  time, peak, overshoot [%], settling and steady state of each reference step,
  as python-control's ``step_info`` defines them (in every run's ``summary.json``).
- :func:`trim` (:mod:`rkctl.analysis.trim`): the steady state for given inputs
  or given outputs.
- :func:`linearize` (:mod:`rkctl.analysis.linearize`): python-control
  ``StateSpace`` models at an operating point, continuous (from the ODE) and
  discrete (from the exact RK4 step Jacobians), for poles, Bode plots, margins, LQR.

::

    import control, rkctl
    lin = rkctl.linearize("tts", y=[0.29, 0.14])      # at the steady state holding h1, h2 [m]
    control.poles(lin.continuous), control.dcgain(lin.discrete)
"""

from rkctl.analysis.linearize import Linearization, linearize
from rkctl.analysis.step_response import step_info, step_metrics, step_windows
from rkctl.analysis.trim import OperatingPoint, trim

__all__ = ["Linearization", "OperatingPoint", "linearize", "step_info", "step_metrics", "step_windows", "trim"]
