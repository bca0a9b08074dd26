"""rkctl code generation: symbolic plants and RK4 in CasADi -> standalone C kernels.

Lives in the repository's ``codegen/`` folder and is installed as
``rkctl.codegen``. It builds on the runtime's core (the plant declaration
:mod:`rkctl.plant`, the manifest :mod:`rkctl.model.manifest`, the settings
:mod:`rkctl.settings` and the scalar algebra :mod:`rkctl.algebra`, which it
traces into the fused C step); the core never imports it.

Typical use::

    from rkctl.codegen import load_plant, generate
    generate(load_plant("tts"), "generated")      # what `make codegen` does
"""

from .emit import DEFAULT_KMAX, DEFAULT_NSUB, GENERATOR, generate
from .loader import load_plant, shipped_plants
from .validate import validate

__all__ = [
    "DEFAULT_KMAX",
    "DEFAULT_NSUB",
    "GENERATOR",
    "generate",
    "load_plant",
    "shipped_plants",
    "validate",
]
