"""Experiments on top of the library: the paper's reproduction, comparisons, studies, reports, plots.

Nothing in the real-time core imports these; they import matplotlib (plots)
and run many closed loops.

- :mod:`~rkctl.studies.reproduce`: ``rkctl reproduce`` — Tables 2-3 and Figures 4-14.
- :mod:`~rkctl.studies.compare`: ``rkctl compare`` — with the PI and NMPC baselines.
- :mod:`~rkctl.studies.report`: ``rkctl report`` — docs/reproduction.md from its template.
- :mod:`~rkctl.studies.grid`: the K / λ / iteration grid and the Gauss-Newton mechanism study.
- :mod:`~rkctl.studies.fault_report`, :mod:`~rkctl.studies.fault_plots`: ``rkctl faults``.
- :mod:`~rkctl.studies.sweep` (``sweep_grid``, ``sweep_table``, ``sweep_plots``), :mod:`~rkctl.studies.tune`: ``rkctl sweep``,
  ``rkctl tune`` — grids and Monte-Carlo studies on Dask distributed, and a suggested tuning.
- :mod:`~rkctl.studies.soak`, :mod:`~rkctl.studies.soak_report`: 10⁶-sample soak runs.
- :mod:`~rkctl.studies.plots`, :mod:`~rkctl.studies.results`: figures and CSV/JSON of a run.
"""
