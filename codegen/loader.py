"""Find a plant declaration by shipped name (``tts``) or by file path.

A plant file is any Python file that defines ``PLANT = rkctl.plant.Plant(...)``;
it may live anywhere (``rkctl codegen ~/my_plant.py``). Mistakes while
importing it become one-line :class:`~rkctl.plant.PlantError` messages
that name the file, the line and, for ``Plant(...)`` itself, the missing or
misspelt field.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import os
import re
import sys
import traceback
from pathlib import Path
from types import ModuleType

from rkctl.plant import Plant, PlantError

__all__ = ["load_plant", "shipped_plants"]

_PLANTS_DIR = Path(__file__).resolve().parent / "plants"
_MISSING = re.compile(r"missing \d+ required (?:positional|keyword-only) arguments?: (.+)$")
_UNEXPECTED = re.compile(r"got an unexpected keyword argument '(\w+)'")


def shipped_plants() -> list[str]:
    """Names of the plants shipped in ``codegen/plants/``."""
    return sorted(p.stem for p in _PLANTS_DIR.glob("*.py") if not p.stem.startswith("_"))


def _source_label(path: Path) -> str:
    repo = _PLANTS_DIR.parent.parent
    try:
        return path.resolve().relative_to(repo).as_posix()
    except ValueError:
        return path.name


def _where(exc: BaseException, path: Path) -> str:
    """``file.py:LINE`` of the deepest frame inside the plant file, if any."""
    line = None
    for frame in traceback.extract_tb(exc.__traceback__):
        if Path(frame.filename).resolve() == path.resolve():
            line = frame.lineno
    return f"{path.name}:{line}" if line else path.name


def _plant_call_error(exc: TypeError) -> str | None:
    """A clear message for ``Plant(...)`` called with missing or unknown fields."""
    msg = str(exc)
    if "Plant.__init__" not in msg and "__init__()" not in msg:
        return None
    m = _MISSING.search(msg)
    if m:
        names = re.findall(r"'(\w+)'", m.group(1))
        return f"Plant(...) is missing required field{'s' if len(names) > 1 else ''} {', '.join(names)}"
    m = _UNEXPECTED.search(msg)
    if m:
        known = ", ".join(f.name for f in dataclasses.fields(Plant) if f.name != "source")
        return f"Plant(...) has no field '{m.group(1)}' (fields: {known})"
    return None


def _import_file(path: Path, text: str) -> ModuleType:
    if not path.is_file():
        raise PlantError(f"plant: file {text!r} does not exist")
    name = "_rkctl_plant_" + re.sub(r"\W", "_", path.stem)
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise PlantError(f"plant: cannot import {text!r}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    folder = str(path.resolve().parent)
    sys.path.insert(0, folder)  # a plant file may import helpers that sit next to it
    try:
        spec.loader.exec_module(module)
    except PlantError as exc:
        raise PlantError(f"plant {_where(exc, path)}: {exc}") from None
    except TypeError as exc:
        what = _plant_call_error(exc)
        if what is None:
            raise PlantError(f"plant {_where(exc, path)}: TypeError: {exc}") from None
        raise PlantError(f"plant {_where(exc, path)}: {what}") from None
    except SyntaxError as exc:
        raise PlantError(f"plant {path.name}:{exc.lineno}: syntax error: {exc.msg}") from None
    except Exception as exc:  # ImportError, NameError, ...: one line naming file and line
        raise PlantError(f"plant {_where(exc, path)}: {type(exc).__name__}: {exc}") from None
    finally:
        sys.path.remove(folder)
    return module


def load_plant(name_or_path: str | os.PathLike) -> Plant:
    """Import a plant file and return its module-level ``PLANT``.

    Parameters
    ----------
    name_or_path : str or path
        A shipped plant name (``"tts"``, ``"quadruple_tank"``) or the path of a
        Python file that defines ``PLANT = rkctl.plant.Plant(...)``.

    Raises
    ------
    PlantError
        Unknown name, missing file, an error while importing the file (message
        with file and line), or no ``PLANT`` in it.
    """
    text = os.fspath(name_or_path)
    path = Path(text)
    if path.suffix == ".py" or os.sep in text:
        module = _import_file(path, text)
    elif text in shipped_plants():
        module = importlib.import_module(f"rkctl.codegen.plants.{text}")
        path = _PLANTS_DIR / f"{text}.py"
    else:
        raise PlantError(f"plant: unknown plant {text!r}; shipped plants: {', '.join(shipped_plants())}, or give a .py file")
    plant = getattr(module, "PLANT", None)
    if not isinstance(plant, Plant):
        got = "nothing" if plant is None else f"a {type(plant).__name__}"
        raise PlantError(f"PLANT: {path.name} must define PLANT = rkctl.plant.Plant(...) (found {got})")
    if not plant.source:
        object.__setattr__(plant, "source", _source_label(path))
    return plant
