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

__all__: list[str] = []  # the functions live in the modules above; their callers import them from there
