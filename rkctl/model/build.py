"""Build generated C into a shared library, cached by content hash (acados-style).

Step two of generate / build / load. The cache key is the manifest's content
hash (recomputed from the sources, see :meth:`Manifest.verify`) together with
the compiler and flags, so a library is rebuilt exactly when something that
goes into it changes, and a stale library is never loaded.

Flags: ``-O3 -fno-math-errno``. Never ``-ffast-math``: linked into a shared
library it sets flush-to-zero for the whole Python process.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from rkctl.model.manifest import Manifest

__all__ = ["CFLAGS", "CompilerNotFoundError", "BuildError", "find_compiler", "cache_root", "build_library"]

CFLAGS: tuple[str, ...] = ("-std=c99", "-O3", "-fno-math-errno", "-fPIC", "-shared")
_SUFFIX = ".dylib" if sys.platform == "darwin" else ".so"


class CompilerNotFoundError(RuntimeError):
    """No C compiler was found; rkctl needs one to build the generated kernels."""


class BuildError(RuntimeError):
    """The C compiler failed on the generated sources."""


def find_compiler() -> str:
    """The C compiler to use: ``$CC`` if set, else the first of cc, gcc, clang on PATH."""
    env = os.environ.get("CC")
    candidates = [env] if env else ["cc", "gcc", "clang"]
    for cand in candidates:
        path = shutil.which(cand)
        if path:
            return path
    raise CompilerNotFoundError(
        "no C compiler found (looked for " + (f"$CC={env}" if env else "cc, gcc, clang") + " on PATH); "
        "install one (e.g. 'apt install gcc') or set CC to build the generated kernels"
    )


def cache_root() -> Path:
    """Library cache: ``$RKCTL_CACHE_DIR``, else ``$XDG_CACHE_HOME/rkctl``, else ``~/.cache/rkctl``."""
    if os.environ.get("RKCTL_CACHE_DIR"):
        return Path(os.environ["RKCTL_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "rkctl"


def build_library(manifest: Manifest, group: str = "kernels", cache_dir: Path | None = None) -> Path:
    """Compile one source group of a generated model, or reuse the cached library.

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    group : str
        ``"kernels"`` (controller model) or ``"plant"`` (true-plant simulator).
    cache_dir : Path, optional
        Cache root (default :func:`cache_root`).

    Returns
    -------
    Path
        The shared library.
    """
    sources = manifest.sources
    if group not in sources:
        raise ValueError(f"group: model '{manifest.model}' has no source group {group!r} (has {', '.join(sources)})")
    digest = manifest.verify()
    cc = find_compiler()
    key = hashlib.sha256("\0".join([digest, group, cc, *CFLAGS]).encode()).hexdigest()[:20]
    root = Path(cache_dir) if cache_dir is not None else cache_root()
    out_dir = root / f"{manifest.model}-{key}"
    lib = out_dir / f"lib{Path(sources[group]['c']).stem}{_SUFFIX}"
    if lib.is_file():
        return lib
    out_dir.mkdir(parents=True, exist_ok=True)
    src = manifest.directory / sources[group]["c"]
    # Compile to a private temporary name, then rename: concurrent builds
    # (pytest -n, two notebooks) never see a half-written library.
    fd, tmp = tempfile.mkstemp(prefix=".build-", suffix=_SUFFIX, dir=out_dir)
    os.close(fd)
    cmd = [cc, *CFLAGS, f"-I{manifest.directory}", str(src), "-o", tmp, "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"compiling {src} failed ({' '.join(cmd)}):\n{proc.stderr.strip()}")
        os.replace(tmp, lib)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib
