"""The algebra every sample runs, written once on scalars and traced to Python and to C.

Each function takes an :class:`~rkctl.algebra.ops.Ops` back end and lists of
scalars: on Python floats the object classes trace it into straight-line
Python (:mod:`~rkctl.algebra.trace`); on CasADi SX the generator traces it
into the fused C step (``codegen/fused_trace.py``). One source, two targets.

- :mod:`~rkctl.algebra.kalman`: EKF covariance prediction and the sequential Joseph update (eq. 20-21).
- :mod:`~rkctl.algebra.parameter`: the RK parameter estimator step (eq. 29-33).
- :mod:`~rkctl.algebra.narma`: RK-NARMA-L2's candidate u* (eq. 5-10).
- :mod:`~rkctl.algebra.correction`: the Gauss-Newton correction δu (eq. 37-42), clipping, the safe command.
- :mod:`~rkctl.algebra.linalg`: small dense solves on scalars.
- :mod:`~rkctl.algebra.ops`, :mod:`~rkctl.algebra.trace`: the scalar back ends and the tracer.
"""

from rkctl.algebra.correction import clip, corrected_input, gauss_newton_step, objective, safe_command
from rkctl.algebra.kalman import predict_covariance, update_sequential
from rkctl.algebra.linalg import at_b, is_identity, normal_equations, spd_solve
from rkctl.algebra.narma import narma_candidate
from rkctl.algebra.parameter import estimator_update

__all__ = ["clip", "corrected_input", "gauss_newton_step", "objective", "safe_command", "predict_covariance", "update_sequential",
           "at_b", "is_identity", "normal_equations", "spd_solve", "narma_candidate", "estimator_update"]
