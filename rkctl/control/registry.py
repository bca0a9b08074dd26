"""Every controller rkctl can run, in one table: name, label, class, fused step.

The names here are the only spelling of a controller anywhere (``--controller``
on the command line, ``RunConfig.controller``, summaries, tables and plots).
The paper's two (RK-NARMA-L2, RK-GPC) have a fused C step; the baselines
(PI, NMPC) and the study's ablations are built by their own factories, from
the same resolved :class:`~rkctl.settings.Settings`.

Every controller built here has ``K`` (the reference preview it needs),
``make_step(x_hat, theta, r_preview) -> u`` and ``last`` (a
:class:`rkctl.control.ControlStep`).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

if TYPE_CHECKING:  # annotations only: the CLI reads this table at start-up without loading numpy or CasADi
    from rkctl.model.kernels import Kernels
    from rkctl.settings import Settings

__all__ = ["ControllerSpec", "CONTROLLERS", "PAPER_CONTROLLERS", "FUSED", "spec", "label"]

Factory = Callable[..., Any]


@dataclass(frozen=True)
class ControllerSpec:
    """One controller rkctl can run.

    Attributes
    ----------
    name : str
        Its one spelling (``narma-l2``).
    label : str
        For tables and plots (``RK-NARMA-L2``).
    factory : str
        ``"module:function"`` of ``function(kernels, settings, x0, u_init) ->
        controller``; ``x0`` [state units] is the operating point a baseline
        may linearise at, ``u_init`` is u[−1] [input units]. Named, not
        imported: the baselines (:mod:`rkctl.baselines`) build on
        :mod:`rkctl.control`, so this table must not import them.
    fused_key : str or None
        Key of its fused C step in ``manifest.controller.functions``
        (``narma_l2``), None when it has none.
    """

    name: str
    label: str
    factory: str
    fused_key: str | None = None

    def build(self, kernels: Kernels, settings: Settings, x0: Sequence[float], u_init: Sequence[float], **options: Any) -> Any:
        """The controller, built by its factory from the resolved settings.

        ``options`` go to the factory: ``compiled`` (None, True, False) for the
        controllers with a compiled object step (:data:`FUSED`;
        :class:`rkctl.control.PredictiveController`).
        """
        module, _, func = self.factory.partition(":")
        fn: Factory = getattr(importlib.import_module(module), func)
        return fn(kernels, settings, x0, u_init, **options)


#: name -> spec; read-only. NMPC's horizon may exceed the generated kernels' kmax.
CONTROLLERS: Mapping[str, ControllerSpec] = MappingProxyType({s.name: s for s in (
    ControllerSpec("narma-l2", "RK-NARMA-L2", "rkctl.control.narma_l2:build", "narma_l2"),
    ControllerSpec("gpc", "RK-GPC", "rkctl.control.gpc:build", "gpc"),
    ControllerSpec("pi", "PI (SIMC, decentralised)", "rkctl.baselines.pi:build"),
    ControllerSpec("nmpc", "NMPC (IPOPT, exact min of eq. 37)", "rkctl.baselines.nmpc:build"),
    ControllerSpec("narma-l2-uncorrected", "RK-NARMA-L2 without the correction", "rkctl.baselines.ablations:build_uncorrected"),
    ControllerSpec("narma-l2-unclipped", "RK-NARMA-L2 without the clip of u*", "rkctl.baselines.ablations:build_unclipped"),
    ControllerSpec("open-loop", "Open loop (an input schedule)", "rkctl.identify.open_loop:build"),
)})

#: The paper's two controllers, in its order.
PAPER_CONTROLLERS: tuple[str, ...] = ("narma-l2", "gpc")

#: name -> fused key, for the controllers with a fused C step.
FUSED: Mapping[str, str] = MappingProxyType({s.name: s.fused_key for s in CONTROLLERS.values() if s.fused_key})


def spec(name: str) -> ControllerSpec:
    """The controller called ``name``; ``ValueError`` listing the known ones otherwise."""
    try:
        return CONTROLLERS[name]
    except (KeyError, TypeError):
        raise ValueError(f"controller: expected one of {', '.join(CONTROLLERS)}, got {name!r}") from None


def label(name: str) -> str:
    """The table/plot label of ``name`` (the name itself when unknown)."""
    s = CONTROLLERS.get(name)
    return s.label if s is not None else name
