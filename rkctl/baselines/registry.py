"""Controllers beyond the paper, as factories the closed-loop runner can call.

:data:`BASELINE_FACTORIES` maps a controller name to
``factory(kernels, scenario, settings) -> controller``, where ``settings``
are the resolved run settings (:func:`rkctl.runner.resolve_tuning`). Every
controller returned has ``K`` (the reference preview it needs),
``make_step(x_hat, theta, r_preview) -> u`` and ``last`` (a
:class:`rkctl.control.base.ControlStep`), like the RK controllers.

- ``pi``: decentralised SIMC PI (:mod:`rkctl.baselines.pi`); setting ``pi_tau_c``.
- ``nmpc``: IPOPT on objective (37) with the same RK4 model (:mod:`rkctl.baselines.nmpc`);
  its horizon may exceed the generated kernels' ``kmax``.
- ``narma-l2-uncorrected`` / ``narma-l2-unclipped``: ablations of RK-NARMA-L2
  used by the study (:mod:`rkctl.baselines.ablations`).
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any, Callable, Mapping

from rkctl.model.kernels import Kernels
from rkctl.sim.scenario import Scenario

__all__ = ["BASELINE_FACTORIES", "BASELINE_TUNING_KEYS"]

#: Extra run settings the baselines understand (merged into the runner's TUNING_KEYS).
BASELINE_TUNING_KEYS = {
    "pi_tau_c": "PI closed-loop time constant tau_c [s] (scalar or one per loop; default tau/10 of the fitted model)",
    "nmpc_tol": "NMPC IPOPT convergence tolerance on the scaled problem",
}


def _pi(kernels: Kernels, scenario: Scenario, st: Mapping[str, Any]) -> Any:
    from rkctl.baselines.pi import PIController, simc_tuning

    tuning = simc_tuning(kernels, scenario.x0, scenario.u_init, st["theta0"], tau_c=st.get("pi_tau_c"))
    return PIController(kernels, u_init=scenario.u_init, tuning=tuning)


def _nmpc(kernels: Kernels, scenario: Scenario, st: Mapping[str, Any]) -> Any:
    from rkctl.baselines.nmpc import NMPCController

    extra = {"tol": st["nmpc_tol"]} if st.get("nmpc_tol") is not None else {}
    return NMPCController(kernels, u_init=scenario.u_init, lam=st["lam"], horizon=st["horizon"], **extra)


def _uncorrected(kernels: Kernels, scenario: Scenario, st: Mapping[str, Any]) -> Any:
    from rkctl.baselines.ablations import UncorrectedNarmaL2

    return UncorrectedNarmaL2(kernels, u_init=scenario.u_init, lam=st["lam"], horizon=st["horizon"], iterations=st["iterations"], expand_about=st["expand_about"])


def _unclipped(kernels: Kernels, scenario: Scenario, st: Mapping[str, Any]) -> Any:
    from rkctl.baselines.ablations import UnclippedNarmaL2

    return UnclippedNarmaL2(kernels, u_init=scenario.u_init, lam=st["lam"], horizon=st["horizon"], iterations=st["iterations"], expand_about=st["expand_about"])


Factory = Callable[[Kernels, Scenario, Mapping[str, Any]], Any]

#: name -> factory(kernels, scenario, settings); read-only.
BASELINE_FACTORIES: Mapping[str, Factory] = MappingProxyType(
    {"pi": _pi, "nmpc": _nmpc, "narma-l2-uncorrected": _uncorrected, "narma-l2-unclipped": _unclipped}
)
