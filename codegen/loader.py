"""Find a plant declaration by shipped name (``tts``) or by file path."""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from pathlib import Path

from .plant import Plant, PlantError

__all__ = ["load_plant", "shipped_plants"]

_PLANTS_DIR = Path(__file__).resolve().parent / "plants"


def shipped_plants() -> list[str]:
    """Names of the plants shipped in ``codegen/plants/``."""
    return sorted(p.stem for p in _PLANTS_DIR.glob("*.py") if not p.stem.startswith("_"))


def _source_label(path: Path) -> str:
    repo = _PLANTS_DIR.parent.parent
    try:
        return path.resolve().relative_to(repo).as_posix()
    except ValueError:
        return path.name


def load_plant(name_or_path: str | os.PathLike) -> Plant:
    """Import a plant file and return its module-level ``PLANT``.

    Parameters
    ----------
    name_or_path : str or path
        A shipped plant name (``"tts"``) or the path of a Python file that
        defines ``PLANT = codegen.Plant(...)``.
    """
    text = os.fspath(name_or_path)
    path = Path(text)
    if path.suffix == ".py" or os.sep in text:
        if not path.is_file():
            raise PlantError(f"plant: file {text!r} does not exist")
        spec = importlib.util.spec_from_file_location(f"_rkctl_plant_{path.stem}", path)
        if spec is None or spec.loader is None:
            raise PlantError(f"plant: cannot import {text!r}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
    elif text in shipped_plants():
        module = importlib.import_module(f"codegen.plants.{text}")
        path = _PLANTS_DIR / f"{text}.py"
    else:
        raise PlantError(f"plant: unknown plant {text!r}; shipped plants: {', '.join(shipped_plants())}, or give a .py file")
    plant = getattr(module, "PLANT", None)
    if not isinstance(plant, Plant):
        raise PlantError(f"plant: {path} must define PLANT = codegen.Plant(...)")
    if not plant.source:
        object.__setattr__(plant, "source", _source_label(path))
    return plant
