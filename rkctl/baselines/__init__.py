"""Controllers the paper's are compared with, and the study's ablations.

- :class:`PIController` (:mod:`~rkctl.baselines.pi`): decentralised SIMC PI on the linearised RK model.
- :class:`NMPCController` (:mod:`~rkctl.baselines.nmpc`): IPOPT on objective (37) with the same RK4 model.
- :mod:`~rkctl.baselines.ablations`: RK-NARMA-L2 without the correction, or correcting from the unclipped u*.
- :mod:`~rkctl.baselines.symbolic`: the RK model as CasADi functions, for the two above.

They are built by name through :mod:`rkctl.control.registry`.
"""

from rkctl.baselines.nmpc import NMPCController
from rkctl.baselines.pi import PIController

__all__ = ["NMPCController", "PIController"]
