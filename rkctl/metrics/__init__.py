"""Performance measures of a run: index J (eq. 45), task share (Fig. 5/7/9), timing, settling, and the run's summary.

- :mod:`~rkctl.metrics.index`: J and its parts, for any plant (:class:`IndexScales`).
- :mod:`~rkctl.metrics.tracking`: timing statistics, worst error after settling, per-output step measures.
- :mod:`~rkctl.metrics.summary`: ``summary.json`` of a recorded run.
"""

from rkctl.algebra.decode import task_share
from rkctl.metrics.index import IndexScales, index_scales, performance_index
from rkctl.metrics.summary import run_index_scales, summarize
from rkctl.metrics.tracking import output_metrics, timing_stats, tracking_after_steps

__all__ = ["IndexScales", "index_scales", "performance_index", "task_share", "timing_stats", "tracking_after_steps", "output_metrics",
           "run_index_scales", "summarize"]
