"""Build generated C into a shared library, cached by content hash (acados-style).

Step two of generate / build / load. A library is looked up, in order:

1. **prebuilt**, next to the sources: a wheel carries the compiled libraries of
   the shipped plants and a ``prebuilt.json`` naming the content hash, flags and
   platform they were built for (written by :func:`prebuild_model` at
   wheel-build time). Used when all three match; no compiler is involved.
2. **the cache** (:func:`cache_root`): ``<model>-<group>-<key>/<compiler>/``,
   where ``key`` hashes the manifest's content hash (recomputed from the
   sources, see :meth:`Manifest.verify`), the group and the flags, and
   ``<compiler>`` hashes the compiler's identity (the first line of
   ``cc --version``; never its path). A warm entry is used without looking for
   a compiler at all; if several compilers have built the same sources, the
   newest build is used (``rkctl cache clear`` to start over).
3. **a build**: only now is the compiler looked up (``$CC``, which may be a
   command with arguments such as ``ccache gcc``, else cc, gcc, clang on PATH)
   and run.

A library is rebuilt exactly when something that goes into it changes, and a
stale library is never loaded. The compiler runs in the source folder on the
bare file name, so no absolute path ends up in the library.

Flags: ``-O3 -fno-math-errno -fno-semantic-interposition``. Never
``-ffast-math``: linked into a shared library it sets flush-to-zero for the
whole Python process. ``-fno-semantic-interposition`` lets the compiler inline
CasADi's exported helpers (``casadi_sign``, ``casadi_fabs``, ...) instead of
calling each through the PLT: the true plant's 40 RK4 sub-steps make 320 such
calls per sample; the same operations, so the same bits, about 30 % faster.

This module imports nothing but the standard library at module level: the
wheel build (``setup.py``) loads it by file path, before rkctl's dependencies
are installed.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

if TYPE_CHECKING:
    from rkctl.model.manifest import Manifest

__all__ = [
    "CFLAGS",
    "STRICT_CFLAGS",
    "CompilerNotFoundError",
    "BuildError",
    "compiler_command",
    "compiler_identity",
    "find_compiler",
    "cache_root",
    "cache_key",
    "build_library",
    "build_libraries",
    "missing_groups",
    "build_source",
    "compile_library",
    "prebuilt_library",
    "prebuild_model",
    "prebuild_source",
    "PREBUILT_NAME",
    "BUILD_INFO_NAME",
    "LIB_SUFFIX",
    "compiler_dir",
]

CFLAGS: tuple[str, ...] = ("-std=c99", "-O3", "-fno-math-errno", "-fno-semantic-interposition", "-fPIC", "-shared")
#: rkctl's own C (the closed loop, rkctl/engine/engine.c): the same, warnings as errors, no a*b+c contracted into an FMA.
STRICT_CFLAGS: tuple[str, ...] = (*CFLAGS, "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off")
LIB_SUFFIX = ".dylib" if sys.platform == "darwin" else ".so"
#: Written next to the sources of a model whose libraries were compiled at wheel-build time.
PREBUILT_NAME = "prebuilt.json"
#: Written next to each cached library: model, group, content hash, compiler identity, command.
BUILD_INFO_NAME = "build.json"
PREBUILT_FORMAT = 1
_DEFAULT_COMPILERS = ("cc", "gcc", "clang")


class CompilerNotFoundError(RuntimeError):
    """No C compiler was found; rkctl needs one to build the generated kernels."""


class BuildError(RuntimeError):
    """The C compiler failed on the generated sources."""


def compiler_command(environ: Mapping[str, str] | None = None) -> list[str]:
    """The C compiler as an argument list: ``$CC`` if set, else the first of cc, gcc, clang on PATH.

    ``$CC`` may hold a command with arguments (``ccache gcc``, ``gcc -m32``); it
    is split like a shell would, and its first word is resolved on PATH.

    Raises
    ------
    CompilerNotFoundError
        ``$CC`` names no program, or none of cc, gcc, clang is on PATH.
    """
    env = os.environ if environ is None else environ
    cc = env.get("CC", "").strip()
    path = env.get("PATH")
    if cc:
        try:
            words = shlex.split(cc)
        except ValueError as exc:
            raise CompilerNotFoundError(f"CC={cc!r} is not a valid command ({exc})") from None
        prog = shutil.which(words[0], path=path)
        if prog:
            return [prog, *words[1:]]
        raise CompilerNotFoundError(
            f"no C compiler found: $CC={cc!r} but {words[0]!r} is not an executable on PATH; "
            "install one (e.g. 'apt install gcc') or set CC to build the generated kernels"
        )
    for cand in _DEFAULT_COMPILERS:
        prog = shutil.which(cand, path=path)
        if prog:
            return [prog]
    raise CompilerNotFoundError(
        "no C compiler found (looked for cc, gcc, clang on PATH); "
        "install one (e.g. 'apt install gcc') or set CC to build the generated kernels"
    )


def find_compiler() -> str:
    """The compiler program (first word of :func:`compiler_command`); kept for callers that want one path."""
    return compiler_command()[0]


def compiler_identity(cmd: Sequence[str]) -> str:
    """The first line ``cmd --version`` prints, e.g. ``gcc (Debian 12.2.0-14) 12.2.0``.

    This, not the compiler's path, goes into the cache key: ``/usr/bin/gcc``,
    ``gcc`` and ``ccache gcc`` are one compiler; gcc 12 and gcc 14 are two.
    """
    try:
        proc = subprocess.run([*cmd, "--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError) as exc:
        raise CompilerNotFoundError(f"C compiler {shlex.join(cmd)!r} does not run: {exc}") from None
    lines = [ln.strip() for ln in (proc.stdout or proc.stderr).splitlines() if ln.strip()]
    if proc.returncode != 0 or not lines:
        raise CompilerNotFoundError(
            f"C compiler {shlex.join(cmd)!r} is not working ('--version' exited with {proc.returncode}: "
            f"{(proc.stderr or proc.stdout).strip()[:200]})"
        )
    return lines[0]


def cache_root() -> Path:
    """Library cache: ``$RKCTL_CACHE_DIR``, else ``$XDG_CACHE_HOME/rkctl``, else ``~/.cache/rkctl``."""
    if os.environ.get("RKCTL_CACHE_DIR"):
        return Path(os.environ["RKCTL_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "rkctl"


def cache_key(content_hash: str, group: str, cflags: Sequence[str] = CFLAGS) -> str:
    """Hash of what goes into a library besides the compiler: the sources (content hash), group and flags."""
    return hashlib.sha256("\0".join([content_hash, group, *cflags]).encode()).hexdigest()[:20]


def compiler_dir(identity: str, cmd: Sequence[str] = ()) -> str:
    """Cache sub-folder of one compiler: its identity and any options in ``$CC`` (``gcc -m32`` is not ``gcc``).

    Words of ``$CC`` that are not options (the ``gcc`` of ``ccache gcc``) are
    not part of it: the identity already names the compiler that runs.
    """
    options = [w for w in list(cmd)[1:] if w.startswith("-")]
    return hashlib.sha256("\0".join([identity, *options]).encode()).hexdigest()[:12]


def _library_name(manifest: "Manifest", group: str) -> str:
    return f"lib{Path(manifest.sources[group]['c']).stem}{LIB_SUFFIX}"


def _platform() -> str:
    return sysconfig.get_platform()


def compile_library(cmd: Sequence[str], directory: Path, c_file: str, out: Path, cflags: Sequence[str] = CFLAGS) -> Path:
    """Compile ``directory/c_file`` into the shared library ``out`` (atomically: temp file, then rename).

    The compiler runs in ``directory`` on the bare file name, so the library
    does not depend on where the sources lie. Concurrent builds (pytest -n,
    two notebooks) never see a half-written library.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".build-", suffix=LIB_SUFFIX, dir=out.parent)
    os.close(fd)
    full = [*cmd, *cflags, "-I.", c_file, "-o", tmp, "-lm"]
    try:
        try:
            proc = subprocess.run(full, cwd=directory, capture_output=True, text=True)
        except OSError as exc:
            raise CompilerNotFoundError(f"C compiler {shlex.join(cmd)!r} does not run: {exc}") from None
        if proc.returncode != 0:
            raise BuildError(f"compiling {Path(directory) / c_file} failed ({shlex.join(full)}):\n{proc.stderr.strip()}")
        os.chmod(tmp, 0o755)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


def prebuilt_library(manifest: "Manifest", group: str, content_hash: str) -> Path | None:
    """The library compiled at wheel-build time for exactly these sources, flags and platform, if any."""
    info_path = manifest.directory / PREBUILT_NAME
    if not info_path.is_file():
        return None
    try:
        info = json.loads(info_path.read_text())
    except (OSError, ValueError):
        return None
    if (
        info.get("format") != PREBUILT_FORMAT
        or info.get("content_hash") != content_hash
        or info.get("cflags") != list(CFLAGS)
        or info.get("platform") != _platform()
    ):
        return None
    name = (info.get("libraries") or {}).get(group)
    lib = manifest.directory / name if name else None
    return lib if lib is not None and lib.is_file() else None


def _cached_library(entry: Path, lib_name: str) -> Path | None:
    """The newest library of a cache entry (any compiler), without looking for a compiler."""
    try:
        libs = [p / lib_name for p in entry.iterdir() if (p / lib_name).is_file()]
    except FileNotFoundError:
        return None
    if not libs:
        return None
    return max(libs, key=lambda p: (p.stat().st_mtime_ns, str(p)))


def build_library(manifest: "Manifest", group: str = "kernels", cache_dir: Path | None = None) -> Path:
    """Compile one source group of a generated model, or reuse the prebuilt or cached library.

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    group : str
        ``"kernels"`` (controller model), ``"plant"`` (true-plant simulator) or
        ``"controller"`` (fused step).
    cache_dir : Path, optional
        Cache root (default :func:`cache_root`).

    Returns
    -------
    Path
        The shared library.

    Raises
    ------
    CompilerNotFoundError
        The library must be built and no C compiler was found (never raised
        for a prebuilt or cached library).
    BuildError
        The compiler failed.
    """
    sources = manifest.sources
    if group not in sources:
        raise ValueError(f"group: model '{manifest.model}' has no source group {group!r} (has {', '.join(sources)})")
    digest = manifest.verify()
    pre = prebuilt_library(manifest, group, digest)
    if pre is not None:
        return pre
    root = Path(cache_dir) if cache_dir is not None else cache_root()
    return _cached_or_built(root, manifest.model, group, digest, manifest.directory, sources[group]["c"], _library_name(manifest, group), CFLAGS)


def missing_groups(manifest: "Manifest", cache_dir: Path | None = None) -> list[str]:
    """The source groups of ``manifest`` that are neither prebuilt nor cached: what a first use must compile."""
    digest = manifest.verify()
    root = Path(cache_dir) if cache_dir is not None else cache_root()
    return [g for g in manifest.sources if prebuilt_library(manifest, g, digest) is None
            and _cached_library(root / f"{manifest.model}-{g}-{cache_key(digest, g)}", _library_name(manifest, g)) is None]


def build_libraries(manifest: "Manifest", groups: Sequence[str], cache_dir: Path | None = None, *,
                    progress: Callable[[str], None] | None = None) -> dict[str, Path]:
    """:func:`build_library` of each of ``groups``, the compilers running in parallel (one per core, largest source first).

    The same compiler, flags and sources as one at a time, so the same libraries bit for bit; the
    wall time of a first use is that of the largest group or of the total over the cores, not the sum.

    Parameters
    ----------
    manifest : Manifest
        The generated model.
    groups : sequence of str
        Its source groups to build (e.g. :func:`missing_groups`).
    cache_dir : Path, optional
        Cache root (default :func:`cache_root`).
    progress : callable, optional
        ``progress(line)`` when the builds start and as each finishes.
    """
    from concurrent.futures import ThreadPoolExecutor, as_completed

    order = sorted(groups, key=lambda g: -(manifest.directory / manifest.sources[g]["c"]).stat().st_size)
    workers = max(1, min(len(order), os.cpu_count() or 1))
    say = progress or (lambda line: None)
    t0 = time.perf_counter()
    (Path(cache_dir) if cache_dir is not None else cache_root()).mkdir(parents=True, exist_ok=True)  # an unusable cache fails before the progress line
    say(f"compiling {manifest.model}: {len(order)} source groups ({', '.join(order)}) on {workers} cores, once (then cached) ...")
    out: dict[str, Path] = {}
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(build_library, manifest, g, cache_dir): g for g in order}
        for fut in as_completed(futures):
            out[futures[fut]] = fut.result()
            say(f"compiled {manifest.model} {futures[fut]} ({len(out)}/{len(order)}, {time.perf_counter() - t0:.1f} s)")
    return out


def build_source(source: Path, group: str, cache_dir: Path | None = None, cflags: Sequence[str] = CFLAGS) -> Path:
    """Compile one self-contained C file of rkctl's own (not a generated model), or reuse the cached library.

    A library compiled at wheel-build time next to the file
    (:func:`prebuild_source`) for exactly these bytes, flags and platform is
    used first. Else the same cache as :func:`build_library`: the entry
    ``<stem>-<group>-<key>/<compiler>/lib<stem>.so``, where ``key`` hashes the
    file's bytes, the group and the flags, so a changed file or flag is a new
    entry and a stale library is never loaded.

    Parameters
    ----------
    source : Path
        The C file (compiled in its folder, on its bare name).
    group : str
        Its cache group (e.g. ``"engine"``).
    cache_dir : Path, optional
        Cache root (default :func:`cache_root`).
    cflags : sequence of str
        Compiler flags (default :data:`CFLAGS`).

    Returns
    -------
    Path
        The shared library.
    """
    source = Path(source)
    digest = hashlib.sha256(source.read_bytes()).hexdigest()
    pre = _prebuilt_source(source, digest, cflags)
    if pre is not None:
        return pre
    root = Path(cache_dir) if cache_dir is not None else cache_root()
    return _cached_or_built(root, source.stem, group, digest, source.parent, source.name, f"lib{source.stem}{LIB_SUFFIX}", tuple(cflags))


def _cached_or_built(root: Path, name: str, group: str, digest: str, directory: Path, c_file: str, lib_name: str, cflags: Sequence[str]) -> Path:
    """The cache entry's library, compiled first if no compiler has built it yet."""
    entry = root / f"{name}-{group}-{cache_key(digest, group, cflags)}"
    hit = _cached_library(entry, lib_name)
    if hit is not None:
        return hit
    # A miss: only now is a compiler needed.
    cmd = compiler_command()
    identity = compiler_identity(cmd)
    out_dir = entry / compiler_dir(identity, cmd)
    lib = out_dir / lib_name
    if lib.is_file():  # built meanwhile by another process
        return lib
    compile_library(cmd, directory, c_file, lib, cflags)
    info = {
        "model": name, "group": group, "content_hash": digest, "cflags": list(cflags),
        "compiler": identity, "command": shlex.join(cmd), "source": str(Path(directory) / c_file),
        "built": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    _write_atomic(out_dir / BUILD_INFO_NAME, json.dumps(info, indent=2, sort_keys=True) + "\n")
    return lib


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=".info-", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def prebuild_model(manifest: "Manifest", cmd: Sequence[str] | None = None) -> dict:
    """Compile every source group of a model next to its sources and write ``prebuilt.json``.

    Used at wheel-build time (``setup.py``) on the copy of a shipped model in
    the build tree; :func:`build_library` then finds these libraries without a
    compiler. The output depends only on the sources, the flags and the
    compiler (no paths, no time stamps), so a rebuild gives the same bytes.

    Returns
    -------
    dict
        The ``prebuilt.json`` content.
    """
    digest = manifest.verify()
    cmd = list(cmd) if cmd is not None else compiler_command()
    identity = compiler_identity(cmd)
    libs: dict[str, str] = {}
    for group in sorted(manifest.sources):
        name = _library_name(manifest, group)
        compile_library(cmd, manifest.directory, manifest.sources[group]["c"], manifest.directory / name)
        libs[group] = name
    info = {
        "format": PREBUILT_FORMAT, "model": manifest.model, "content_hash": digest, "cflags": list(CFLAGS),
        "platform": _platform(), "compiler": identity, "libraries": libs,
    }
    (manifest.directory / PREBUILT_NAME).write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    return info


def _prebuilt_info_path(source: Path) -> Path:
    return source.with_name(f"{source.stem}.{PREBUILT_NAME}")


def _prebuilt_source(source: Path, digest: str, cflags: Sequence[str]) -> Path | None:
    """The library :func:`prebuild_source` left next to ``source`` for exactly these bytes, flags and platform, if any."""
    try:
        info = json.loads(_prebuilt_info_path(source).read_text())
    except (OSError, ValueError):
        return None
    if (info.get("format") != PREBUILT_FORMAT or info.get("content_hash") != digest
            or info.get("cflags") != list(cflags) or info.get("platform") != _platform()):
        return None
    lib = source.with_name(str(info.get("library", "")))
    return lib if info.get("library") and lib.is_file() else None


def prebuild_source(source: Path, cflags: Sequence[str] = CFLAGS, cmd: Sequence[str] | None = None) -> dict:
    """Compile one of rkctl's own C files next to itself, with ``<stem>.prebuilt.json`` (wheel-build time).

    :func:`build_source` then uses it without a compiler while the file, the
    flags and the platform are those it was built for.

    Parameters
    ----------
    source : Path
        The C file (e.g. the build tree's ``rkctl/engine/engine.c``).
    cflags : sequence of str
        Compiler flags (those :func:`build_source` will be called with).
    cmd : sequence of str, optional
        The compiler command (default :func:`compiler_command`).

    Returns
    -------
    dict
        The ``prebuilt.json`` content.
    """
    source = Path(source)
    cmd = list(cmd) if cmd is not None else compiler_command()
    name = f"lib{source.stem}{LIB_SUFFIX}"
    compile_library(cmd, source.parent, source.name, source.parent / name, cflags)
    info = {"format": PREBUILT_FORMAT, "content_hash": hashlib.sha256(source.read_bytes()).hexdigest(), "cflags": list(cflags),
            "platform": _platform(), "compiler": compiler_identity(cmd), "library": name}
    _prebuilt_info_path(source).write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    return info
