"""A generated model: its manifest, its compiled C kernels, and where models live.

Generate → build → load (acados): ``codegen`` writes C and ``manifest.json``
under ``generated/<model>/``; :mod:`~rkctl.model.build` compiles them into a
cache keyed by the content hash; :mod:`~rkctl.model.store` finds a model and
:class:`Kernels` calls its functions.

- :mod:`~rkctl.model.manifest`: the typed manifest (:class:`Manifest`); no other module reads its JSON.
- :mod:`~rkctl.model.build`: the library cache.
- :mod:`~rkctl.model.kernels`: :class:`Kernels`, the step map and its Jacobians as callables.
- :mod:`~rkctl.model.store`: :func:`load`, :func:`load_manifest`, :func:`available_models`.
- :mod:`~rkctl.model.checks`: argument checks with units in their messages.
"""

from rkctl.model.build import BuildError, CompilerNotFoundError
from rkctl.model.kernels import Kernels, StepJacobians
from rkctl.model.manifest import FusedInfo, Manifest, ParameterInfo, SafetyInfo, SignalInfo
from rkctl.model.store import available_models, find_model, load, load_manifest

__all__ = ["BuildError", "CompilerNotFoundError", "Kernels", "StepJacobians", "FusedInfo", "Manifest", "ParameterInfo",
           "SafetyInfo", "SignalInfo", "available_models", "find_model", "load", "load_manifest"]
