"""Closed-loop runs, in four named steps: resolve → plant → drive (C or Python) → summarise.

::

    run = ResolvedRun.resolve(config, kernels)          scenario, settings, fault, true-plant conditions
    plant = run.simulated_plant() | run.sensed(fmu) | a rig (any PlantIO)
    traj = drive_c(compile_run(run)) | drive_python(run, plant)     one Trajectory, decoded
    summary = rkctl.metrics.summarize(traj, ...)

:func:`run_closed_loop` is those steps for one run (do-mpc style: each
object owns its state and they meet only through the values passed between
them; the sample itself is :class:`rkctl.loop.ClosedLoop`'s).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rkctl.metrics.summary import run_index_scales
    from rkctl.runner.config import RUN_MODES, RunConfig
    from rkctl.runner.drive import CompiledRun, compile_run, drive_c, drive_python
    from rkctl.runner.resolve import ResolvedRun
    from rkctl.runner.run import RunResult, result_of, run_closed_loop

__all__ = ["RunConfig", "RUN_MODES", "RunResult", "ResolvedRun", "CompiledRun", "run_closed_loop", "result_of", "compile_run", "drive_c",
           "drive_python", "run_index_scales"]

#: name -> the module that defines it; imported on first use, so ``rkctl.runner.config`` alone stays light (the CLI's start-up).
_FACE = {"RunConfig": "rkctl.runner.config", "RUN_MODES": "rkctl.runner.config", "RunResult": "rkctl.runner.run",
         "ResolvedRun": "rkctl.runner.resolve", "CompiledRun": "rkctl.runner.drive", "run_closed_loop": "rkctl.runner.run",
         "result_of": "rkctl.runner.run", "compile_run": "rkctl.runner.drive", "drive_c": "rkctl.runner.drive",
         "drive_python": "rkctl.runner.drive", "run_index_scales": "rkctl.metrics.summary"}


def __getattr__(name: str) -> Any:
    """A name of the face, imported from its module on first use (PEP 562)."""
    if name not in _FACE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = globals()[name] = getattr(importlib.import_module(_FACE[name]), name)
    return value


def __dir__() -> list[str]:
    """The module's names and the face's lazy ones (PEP 562): what ``dir()``, autodoc and completion see."""
    return sorted({*globals(), *__all__})
