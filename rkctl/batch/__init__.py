"""Batches of closed loops in C: ``rkctl.batch.run(model, configs)``.

::

    configs ─► resolve each (rkctl.runner.compile_run) ─► chunks ─► one C call per chunk ─► summaries
                 noise drawn ahead, parameters per sample      (rkctl.engine, GIL released;   (NumPy, rkctl.runner.summarize)
                                                                threads chunks at once)

Each run is bit-identical to ``rkctl run`` (:func:`rkctl.runner.run_closed_loop`)
with the same settings; a Monte-Carlo study is a list of
:class:`rkctl.runner.RunConfig` differing in seed, case, fault or tuning
(``docs/batch.md``).
"""

from rkctl.batch.runs import BatchRun, run

__all__ = ["BatchRun", "run"]
