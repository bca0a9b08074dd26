"""Export a generated model as two co-simulation FMUs (FMI 2.0 or 3.0): the true plant and a controller.

``export_fmus("tts", "out")`` writes ``out/tts_plant.fmu`` and
``out/tts_narma_l2.fmu`` (``fmi_version=3``: the same FMUs in FMI 3.0). Each FMU
holds ``modelDescription.xml``, ``binaries/<platform>/<modelIdentifier>.so``
(built here; the platform is ``linux64`` in FMI 2.0, ``x86_64-linux`` in FMI 3.0)
and ``sources/``: every C file it was built from, with the FMI headers. The
binary is compiled from exactly those ``sources/`` by one command (the files
listed in ``SourceFiles``, FMI 2.0, or ``sources/buildDescription.xml``, FMI 3.0)::

    cc -std=c99 -O2 -fPIC -shared -I sources sources/fmu_common.c ... -o tts_plant.so -lm

Flags: ``-std=c99 -O2 -fPIC -shared -fvisibility=hidden`` with ``-Wall -Wextra
-Werror -pedantic``, never ``-ffast-math``. Binaries are cached by a hash of
the sources, compiler and flags (under the rkctl cache, ``fmi/``).
"""

from __future__ import annotations

import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from rkctl import __version__
from rkctl.model.build import BuildError
from rkctl.model.build import CompilerNotFoundError
from rkctl.model.build import cache_root
from rkctl.model.manifest import Manifest
from rkctl.model.store import load_manifest
from rkctl.fmi.model_description import build_description
from rkctl.fmi.model_description import config_header
from rkctl.fmi.model_description import fmu_guid
from rkctl.fmi.model_description import model_description
from rkctl.fmi.specs import CONTROLLER_KEYS
from rkctl.fmi.specs import FMI_VERSIONS
from rkctl.fmi.specs import controller_spec
from rkctl.fmi.specs import plant_spec
from rkctl.fmi.variables import FmuSpec

__all__ = ["export_fmus", "build_fmu", "compiler_command", "fmi_platform", "CFLAGS", "WARNINGS"]

CFLAGS: tuple[str, ...] = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden")
WARNINGS: tuple[str, ...] = ("-Wall", "-Wextra", "-Werror", "-pedantic")
GENERATION_TOOL = f"rkctl {__version__}"


def fmi_platform(fmi_version: int = 2) -> tuple[str, str]:
    """(binaries folder of FMI ``fmi_version``, shared library suffix) of this machine.

    Parameters
    ----------
    fmi_version : {2, 3}
    """
    machine = platform.machine().lower()
    if sys.platform.startswith("linux") and machine in ("x86_64", "amd64"):
        return ("x86_64-linux" if fmi_version == 3 else "linux64"), ".so"
    if sys.platform == "darwin":
        arch = "aarch64" if machine in ("arm64", "aarch64") else "x86_64"
        return (f"{arch}-darwin" if fmi_version == 3 else "darwin64"), ".dylib"
    raise RuntimeError(
        f"FMU export builds binaries for linux64 and darwin64 only (this is {sys.platform}/{machine}); "
        "export on one of those and rebuild the binary from the FMU's sources/ (docs/fmi.md)"
    )


def compiler_command(cc: str | None = None) -> list[str]:
    """The C compiler as an argument list: ``cc``, else ``$CC`` (may carry arguments, e.g. ``ccache gcc``), else cc/gcc/clang."""
    spec = cc if cc is not None else os.environ.get("CC")
    if spec:
        argv = shlex.split(spec)
        if argv and shutil.which(argv[0]):
            return argv
        raise CompilerNotFoundError(f"C compiler {spec!r} (from {'cc=' if cc is not None else '$CC'}) not found on PATH")
    for cand in ("cc", "gcc", "clang"):
        if shutil.which(cand):
            return [cand]
    raise CompilerNotFoundError("no C compiler found (cc, gcc, clang) on PATH; install one or set CC to export FMUs")


def _compiler_id(argv: list[str]) -> str:
    """Resolved path and first --version line of the compiler (for the cache key)."""
    try:
        out = subprocess.run([*argv, "--version"], capture_output=True, text=True, timeout=60).stdout.splitlines()
    except (OSError, subprocess.SubprocessError):
        out = []
    return f"{shutil.which(argv[0])} {' '.join(argv[1:])} {out[0] if out else ''}"


def _zip(root: Path, target: Path) -> None:
    """Zip ``root`` into ``target`` deterministically (sorted entries, fixed timestamps)."""
    fd, tmp = tempfile.mkstemp(prefix=".fmu-", suffix=".zip", dir=target.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(p for p in root.rglob("*") if p.is_file()):
                info = zipfile.ZipInfo(path.relative_to(root).as_posix(), date_time=(1980, 1, 1, 0, 0, 0))
                info.external_attr = (0o755 if path.suffix in (".so", ".dylib") else 0o644) << 16
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, path.read_bytes())
        os.chmod(tmp, 0o644)  # mkstemp made it private
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def build_fmu(spec: FmuSpec, out_dir: Path, *, cc: list[str], cache: Path | None) -> Path:
    """Stage, compile and zip one FMU; returns ``out_dir/<identifier>.fmu``.

    Parameters
    ----------
    spec : FmuSpec
    out_dir : Path
    cc : list of str
        Compiler command (:func:`compiler_command`).
    cache : Path, optional
        Binary cache folder (None: always compile).
    """
    folder, suffix = fmi_platform(spec.fmi_version)
    sources = {name: Path(path).read_bytes() for name, path in spec.sources.items()}
    guid = fmu_guid(spec, sources, GENERATION_TOOL)
    sources["fmu_config.h"] = config_header(spec, guid).encode()
    if spec.fmi_version == 3:
        sources["buildDescription.xml"] = build_description(spec).encode()
    stage = Path(tempfile.mkdtemp(prefix=f".{spec.identifier}-", dir=out_dir))
    try:
        (stage / "modelDescription.xml").write_text(model_description(spec, guid, GENERATION_TOOL))
        src_dir, bin_dir = stage / "sources", stage / "binaries" / folder
        src_dir.mkdir()
        bin_dir.mkdir(parents=True)
        for name, data in sources.items():
            (src_dir / name).write_bytes(data)
        lib = bin_dir / f"{spec.identifier}{suffix}"
        flags = [*CFLAGS, *WARNINGS, *(["-Wl,--no-undefined"] if folder.startswith("linux") else [])]
        cmd = [*cc, *flags, "-I", str(src_dir), *(str(src_dir / f) for f in spec.compile), "-o", str(lib), "-lm"]
        key = hashlib.sha256("\0".join([_compiler_id(cc), *flags, *(f"{n}:{hashlib.sha256(sources[n]).hexdigest()}" for n in sorted(sources))]).encode()).hexdigest()[:20]
        cached = cache / f"{spec.identifier}-{key}{suffix}" if cache is not None else None
        if cached is not None and cached.is_file():
            shutil.copyfile(cached, lib)
        else:
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise BuildError(f"building the FMU {spec.identifier} failed ({shlex.join(cmd)}):\n{proc.stderr.strip()}")
            if cached is not None:
                cache.mkdir(parents=True, exist_ok=True)
                fd, tmp = tempfile.mkstemp(prefix=".build-", suffix=suffix, dir=cache)
                os.close(fd)
                shutil.copyfile(lib, tmp)
                os.replace(tmp, cached)  # atomic: a concurrent export never sees half a library
        target = out_dir / f"{spec.identifier}.fmu"
        _zip(stage, target)
        return target
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def export_fmus(
    model: str | os.PathLike | Manifest,
    out_dir: str | os.PathLike,
    *,
    controller: str = "narma-l2",
    fmi_version: int = 2,
    cc: str | None = None,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
) -> list[Path]:
    """Write ``<model>_plant.fmu`` and ``<model>_<controller>.fmu`` (FMI 2.0 or 3.0 co-simulation).

    Parameters
    ----------
    model : str, path or Manifest
        Generated model name (``"tts"``) or folder.
    out_dir : path
        Where the FMUs go (created if missing).
    controller : {"narma-l2", "gpc"}
    fmi_version : {2, 3}
        FMI 2.0 or FMI 3.0 (the same variables, units, parameters and C kernels; docs/fmi.md).
    cc : str, optional
        C compiler command, may carry arguments (default ``$CC``, else cc/gcc/clang).
    cache_dir : path, optional
        rkctl cache root (default :func:`rkctl.model.build.cache_root`): compiled FMU
        binaries go to its ``fmi/``, the plant library used for the
        controller's start values to its model folders.
    use_cache : bool
        False: always compile.

    Returns
    -------
    list of Path
        [plant FMU, controller FMU].

    Raises
    ------
    ValueError
        Unknown model, controller or FMI version.
    rkctl.model.build.CompilerNotFoundError, rkctl.model.build.BuildError
    """
    if fmi_version not in FMI_VERSIONS or isinstance(fmi_version, bool):
        raise ValueError(f"fmi_version: expected {' or '.join(map(str, FMI_VERSIONS))}, got {fmi_version!r}")
    if controller not in CONTROLLER_KEYS:
        raise ValueError(f"controller: expected one of {', '.join(CONTROLLER_KEYS)}, got {controller!r}")
    man = model if isinstance(model, Manifest) else load_manifest(model)
    man.verify()  # stale or hand-edited generated C is never exported
    fmi_platform(fmi_version)
    argv = compiler_command(cc)
    root = Path(cache_dir) if cache_dir is not None else cache_root()
    specs = [plant_spec(man, fmi_version), controller_spec(man, controller, cache_dir=root, fmi_version=fmi_version)]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cache = root / "fmi" if use_cache else None
    with ThreadPoolExecutor(max_workers=len(specs)) as pool:  # the compilers run in parallel
        return list(pool.map(lambda s: build_fmu(s, out, cc=argv, cache=cache), specs))
