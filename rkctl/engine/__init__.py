"""The closed loop in C: true plant, sensors, fused controller and recording, N samples per call.

::

    per sample n, in engine.c:
      (y, m_true) = <model>_plant_output(x, u_held)          the true plant, read with the held command
      m = m_true + σ·v[n] (noisy channels), sensor faults       noise drawn ahead (Sensors.noise), faults as a table
      outputs = <model>_ctrl_<controller>(inputs)               the fused step; its state fed back from its outputs
      u = clip(outputs[u]); x = <model>_plant_step(x, u, p[n])  40 RK4 sub-steps, parameters at mid-sample
      record row n

The same samples as :func:`rkctl.runner.run_closed_loop`'s Python loop, to
the last bit (its mode ``fused-python``); only ``t_ctrl_us`` is measured
differently (``clock_gettime`` around the C call of the fused step, without
Python's packing). :func:`rkctl.runner.run_closed_loop` uses it in fused mode
with the built-in simulator; :func:`rkctl.batch.run` runs many loops per call.

- :class:`CompiledModel`: the model's three generated functions bound for the C loop
- :class:`LoopRun`: one loop's inputs precomputed and records preallocated
- :func:`run_loops`: run loops (one C call, the GIL released)
- the role of each port of the fused step: :data:`rkctl.algebra.steps.FUSED_ROLES`, by the port's name
"""

from rkctl.engine.binding import CompiledModel
from rkctl.engine.loops import run_loops
from rkctl.engine.plan import LoopRun, fault_table

__all__ = ["CompiledModel", "LoopRun", "run_loops", "fault_table"]
