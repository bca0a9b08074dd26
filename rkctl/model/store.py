"""Find a generated model folder by name or path, build it and load its kernels."""

from __future__ import annotations

import os
from pathlib import Path

from rkctl.model.build import build_library
from rkctl.model.kernels import Kernels
from rkctl.model.manifest import MANIFEST_NAME, Manifest, read_manifest

__all__ = ["generated_root", "available_models", "find_model", "load", "load_manifest"]

_REPO_GENERATED = Path(__file__).resolve().parents[2] / "generated"


def generated_root() -> Path:
    """Where named models live: ``$RKCTL_GENERATED_DIR``, else the repository's ``generated/``."""
    env = os.environ.get("RKCTL_GENERATED_DIR")
    return Path(env) if env else _REPO_GENERATED


def available_models() -> list[str]:
    """Names of the generated models found under :func:`generated_root`."""
    root = generated_root()
    if not root.is_dir():
        return []
    return sorted(p.parent.name for p in root.glob(f"*/{MANIFEST_NAME}"))


def find_model(model: str | os.PathLike) -> Path:
    """The folder of a generated model.

    Parameters
    ----------
    model : str or path
        A model name (``"tts"``), a generated folder, or its ``manifest.json``.
    """
    if not isinstance(model, (str, os.PathLike)) or not os.fspath(model):
        raise ValueError(f"model: expected a model name or a generated folder, got {model!r}")
    path = Path(model)
    if path.name == MANIFEST_NAME and path.is_file():
        return path.parent
    if (path / MANIFEST_NAME).is_file():
        return path
    if path.suffix == ".py":
        raise ValueError(
            f"model: {os.fspath(model)!r} is a plant declaration, not a generated model; generate it first with "
            f"'rkctl codegen {os.fspath(model)} --out DIR' and load DIR/<name> (or its name, without --out)"
        )
    named = generated_root() / os.fspath(model)
    if os.sep not in os.fspath(model) and (named / MANIFEST_NAME).is_file():
        return named
    have = ", ".join(available_models()) or "none"
    raise ValueError(
        f"model: unknown model {os.fspath(model)!r} (no {MANIFEST_NAME} there or under {generated_root()}; "
        f"available: {have}). Generate it with 'rkctl codegen PLANT.py' or 'make codegen'."
    )


def load_manifest(model: str | os.PathLike) -> Manifest:
    """The parsed manifest of a generated model (no build).

    Parameters
    ----------
    model : str or path
        A model name (shipped or generated) or a folder holding ``manifest.json``.
    """
    return read_manifest(find_model(model))


def load(model: str | os.PathLike, *, cache_dir: str | os.PathLike | None = None) -> Kernels:
    """Build (if needed) and load the compiled kernels of a generated model.

    Parameters
    ----------
    model : str or path
        Model name (``"tts"``) or generated folder.
    cache_dir : path, optional
        Library cache root (default: ``$RKCTL_CACHE_DIR`` or ``~/.cache/rkctl``).

    Returns
    -------
    Kernels
        The loaded kernels; see :class:`rkctl.model.kernels.Kernels`.

    Raises
    ------
    ValueError
        Unknown model.
    rkctl.model.build.CompilerNotFoundError
        No C compiler on PATH.
    """
    manifest = load_manifest(model)
    lib = build_library(manifest, "kernels", Path(cache_dir) if cache_dir is not None else None)
    return Kernels(manifest, lib)
