"""The plant declaration behind ``--plant``: a plant file, a shipped plant, or a generated model's own file.

Identification needs the symbolic plant (the ODE with every parameter free),
not only the compiled kernels. ``--plant`` may name a plant file (``.py``), a
shipped plant (``tts``), or a generated model (a name or folder): then the
plant file its manifest records (``plant_source``) is loaded, looked up as
written, relative to the repository, the current folder, the model's folder
and the two above it (``rkctl codegen plant.py --out gen`` next to the plant
file), and the parameter values are the manifest's (a model
regenerated with ``rkctl codegen --parameters`` carries the identified ones).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from rkctl.identify.problem import with_values
from rkctl.model.manifest import Manifest
from rkctl.plant import Plant, PlantError

__all__ = ["PlantSource", "resolve_plant"]


@dataclass(frozen=True)
class PlantSource:
    """A resolved ``--plant``.

    Attributes
    ----------
    plant : Plant
        The declaration, with the parameter values of the model when it came from one.
    manifest : Manifest or None
        The generated model, when ``--plant`` named one.
    label : str
        What to call it in reports (the model folder or the plant file).
    """

    plant: Plant
    manifest: Manifest | None
    label: str


def _plant_file(manifest: Manifest) -> Path | None:
    src = manifest.plant_source
    if not src:
        return None
    from rkctl.resources import checkout_root

    path = Path(src)
    roots = [Path.cwd(), manifest.directory, manifest.directory.parent, manifest.directory.parent.parent]
    root = checkout_root()
    if root is not None:
        roots.insert(0, root)
    candidates = [path] if path.is_absolute() else [r / path for r in roots]
    return next((c for c in candidates if c.is_file()), None)


def resolve_plant(spec: str | os.PathLike) -> PlantSource:
    """The plant declaration ``spec`` names (see the module docstring).

    Parameters
    ----------
    spec : str or path
        A plant file, a shipped plant name, or a generated model name or folder.

    Raises
    ------
    PlantError
        Nothing of that name, or a model whose plant file cannot be found (the message says how to give it).
    """
    from rkctl.codegen import load_plant, shipped_plants
    from rkctl.model.store import load_manifest

    text = os.fspath(spec)
    if text.endswith(".py"):
        plant = load_plant(text)
        return PlantSource(plant, None, text)
    try:
        man = load_manifest(text)
    except (FileNotFoundError, ValueError, RuntimeError) as exc:
        if text in shipped_plants():
            return PlantSource(load_plant(text), None, text)
        raise PlantError(f"--plant: {exc}") from None
    path = _plant_file(man)
    if path is not None:
        plant = load_plant(str(path))
    elif man.model in shipped_plants():
        plant = load_plant(man.model)
    else:
        raise PlantError(f"--plant: model {text!r} was generated from {man.plant_source or 'an unrecorded file'}, "
                         "which is not found here; give the plant file itself (--plant path/to/plant.py)")
    if plant.name != man.model:
        raise PlantError(f"--plant: the plant file {path} declares '{plant.name}', the model is '{man.model}'")
    return PlantSource(with_values(plant, {p.name: p.value for p in man.parameters}), man, str(man.directory))
