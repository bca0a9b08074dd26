"""rkctl code generation: symbolic plants and RK4 in CasADi -> standalone C kernels.

Typical use::

    from rkctl.codegen import load_plant, generate
    generate(load_plant("tts"), "generated")      # what `make codegen` does
"""

from .emit import DEFAULT_KMAX, DEFAULT_NSUB, GENERATOR, generate
from .loader import load_plant, shipped_plants
from rkctl.plant import Parameter, Plant, PlantError, Signal, Smoothing
from .validate import validate

__all__ = [
    "DEFAULT_KMAX",
    "DEFAULT_NSUB",
    "GENERATOR",
    "Parameter",
    "Plant",
    "PlantError",
    "Signal",
    "Smoothing",
    "generate",
    "load_plant",
    "shipped_plants",
    "validate",
]
