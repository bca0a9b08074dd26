"""The library cache (``rkctl cache list`` / ``rkctl cache clear``).

:func:`rkctl.model.build.build_library` compiles into
``<root>/<model>-<group>-<key>/<compiler>/lib<name>.so`` with a ``build.json``
beside it (root: :func:`rkctl.model.build.cache_root`). Nothing else ever
removes an entry, so the cache grows with every regenerated model or new
compiler; these functions list and delete entries. They only touch what
looks like a cache entry: pointing ``$RKCTL_CACHE_DIR`` at a folder with other
files does not put those files at risk. Libraries prebuilt into an installed
wheel are not cache entries and are never deleted.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

from rkctl.model.build import BUILD_INFO_NAME, LIB_SUFFIX, cache_root

__all__ = ["CacheEntry", "cache_entries", "clear_cache"]

# <model>-<group>-<20 hex>: this layout; <model>-<20 hex>: libraries of rkctl before it (no compiler level).
_ENTRY = re.compile(r"^(?P<model>.+?)-(?:(?P<group>kernels|plant|controller|objects|engine)-)?(?P<key>[0-9a-f]{20})$")


@dataclass(frozen=True)
class CacheEntry:
    """One compiled library in the cache.

    Attributes
    ----------
    path : Path
        The shared library.
    model, group : str
        Model name and source group (``kernels``, ``plant``, ``controller``, ``objects``, ``engine`` (rkctl's C closed loop);
        ``"?"`` for an entry of an older rkctl).
    compiler : str
        The compiler's identity (first line of ``--version``), or ``"?"``.
    size : int
        Bytes on disk of the entry's folder.
    mtime : float
        When the library was built (seconds since the epoch).
    """

    path: Path
    model: str
    group: str
    compiler: str
    size: int
    mtime: float


def _dir_size(d: Path) -> int:
    return sum(f.stat().st_size for f in d.rglob("*") if f.is_file())


def _libs(d: Path) -> list[Path]:
    return sorted(p for p in d.iterdir() if p.is_file() and p.name.startswith("lib") and p.name.endswith(LIB_SUFFIX))


def _entry_dirs(root: Path) -> list[tuple[Path, re.Match]]:
    if not root.is_dir():
        return []
    out = []
    for d in sorted(root.iterdir()):
        m = _ENTRY.match(d.name)
        if m and d.is_dir() and not d.is_symlink():
            out.append((d, m))
    return out


def cache_entries(cache_dir: str | os.PathLike | None = None) -> list[CacheEntry]:
    """Every library in the cache, sorted by model, group, then age (oldest first).

    Parameters
    ----------
    cache_dir : path, optional
        Cache root (default: ``$RKCTL_CACHE_DIR``, else ``~/.cache/rkctl``).
    """
    root = Path(cache_dir) if cache_dir is not None else cache_root()
    found: list[CacheEntry] = []
    for d, m in _entry_dirs(root):
        group = m.group("group") or "?"
        # this layout: one sub-folder per compiler; older layout: the library right in d
        for sub in [d, *sorted(p for p in d.iterdir() if p.is_dir() and not p.is_symlink())]:
            for lib in _libs(sub):
                compiler = "?"
                info = sub / BUILD_INFO_NAME
                if info.is_file():
                    try:
                        compiler = json.loads(info.read_text()).get("compiler", "?")
                    except (OSError, ValueError):
                        pass
                found.append(CacheEntry(lib, m.group("model"), group, compiler, _dir_size(sub) if sub != d else lib.stat().st_size, lib.stat().st_mtime))
    return sorted(found, key=lambda e: (e.model, e.group, e.mtime, str(e.path)))


def clear_cache(cache_dir: str | os.PathLike | None = None, *, model: str | None = None) -> list[CacheEntry]:
    """Delete cached libraries (all, or one model's); returns what was deleted.

    Only folders named like cache entries are removed (and the cache root
    itself if it is left empty). A library already loaded by a running
    process stays usable there: the system keeps a deleted file open.

    Parameters
    ----------
    cache_dir : path, optional
        Cache root (default: ``$RKCTL_CACHE_DIR``, else ``~/.cache/rkctl``).
    model : str, optional
        Only this model's entries.
    """
    root = Path(cache_dir) if cache_dir is not None else cache_root()
    entries = [e for e in cache_entries(root) if model is None or e.model == model]
    for d, m in _entry_dirs(root):
        if model is None or m.group("model") == model:
            shutil.rmtree(d, ignore_errors=True)
    try:
        root.rmdir()  # only if empty
    except OSError:
        pass
    return entries
