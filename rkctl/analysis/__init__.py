"""Classical analysis of a generated model and of a run: step metrics, linearisation, trim.

- :func:`step_info`, :func:`step_metrics` (:mod:`rkctl.analysis.step_response`): rise
  time, peak, overshoot [%], settling and steady state of each reference step,
  as python-control's ``step_info`` defines them (in every run's ``summary.json``).
"""

from rkctl.analysis.step_response import step_info, step_metrics, step_windows

__all__ = ["step_info", "step_metrics", "step_windows"]
