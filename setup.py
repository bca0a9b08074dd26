"""Build step of the rkctl wheel (all metadata is in pyproject.toml).

``build_py`` also puts into the package, under ``rkctl/_data/``:

- ``generated/<model>/``: the generated C and manifest of every shipped model
  (one per plant in ``codegen/plants/``), and
  their shared libraries compiled here with the flags the runtime uses, plus a
  ``prebuilt.json`` naming content hash, flags and platform
  (:func:`rkctl.model.build.prebuild_model`); ``rkctl.load("tts")``, ``rkctl run``
  and the fused mode then need no C compiler on the installed machine;
- ``embedded/``: the static-memory C controller library (rkctl_ctrl.h/.c);
- next to ``rkctl/engine/engine.c``: the closed loop in C compiled, with
  ``engine.prebuilt.json`` (:func:`rkctl.model.build.prebuild_source`), so
  fused runs go through it without a compiler;
- ``examples/plants/``: the example plant declarations.

The compiled libraries make this a platform wheel, tagged ``py3-none-<platform>``:
they are plain C (libc/libm only), not Python extensions, so one wheel serves
every Python 3 version on a platform.

Environment: ``CC`` as for the runtime (a command with arguments is fine);
``RKCTL_PREBUILD=0`` skips the compilation (a pure wheel whose kernels compile
on first load, for a build machine without a C compiler). Editable installs
(``pip install -e .``) copy and compile nothing: the runtime uses the checkout.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

try:
    from setuptools.command.bdist_wheel import bdist_wheel
except ImportError:  # setuptools < 70.1
    from wheel.bdist_wheel import bdist_wheel

HERE = Path(__file__).resolve().parent
DATA = "_data"  # rkctl/_data, see rkctl/resources.py
EMBEDDED_FILES = ("rkctl_ctrl.h", "rkctl_ctrl.c")


def _prebuild_enabled() -> bool:
    return os.environ.get("RKCTL_PREBUILD", "1").strip().lower() not in ("0", "no", "false", "off")


def _load_module(name: str, path: Path):
    """Load one stdlib-only module of rkctl by path (rkctl's own dependencies are not installed yet)."""
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


class BuildPy(build_py):
    """build_py + the shipped data and the compiled kernels of the shipped models."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        self._add_data(Path(self.build_lib) / "rkctl" / DATA)

    def _add_data(self, data: Path) -> None:
        manifest_mod = _load_module("_rkctl_build_manifest", HERE / "rkctl" / "model" / "manifest.py")
        build_mod = _load_module("_rkctl_build_build", HERE / "rkctl" / "model" / "build.py")
        if data.exists():
            shutil.rmtree(data)
        # The shipped models are those of the shipped plants (codegen/plants/*.py), not whatever
        # else a developer may have generated into generated/.
        plants = sorted(p.stem for p in (HERE / "codegen" / "plants").glob("*.py") if not p.name.startswith("_"))
        models = [HERE / "generated" / name for name in plants]
        missing = [m.name for m in models if not (m / "manifest.json").is_file()]
        if not plants or missing:
            raise SystemExit(f"setup.py: no generated/<model>/manifest.json for the shipped plants {missing or plants} (run 'make codegen')")
        cmd = None
        if _prebuild_enabled():
            try:
                cmd = build_mod.compiler_command()
                ident = build_mod.compiler_identity(cmd)
            except build_mod.CompilerNotFoundError as exc:
                raise SystemExit(
                    f"setup.py: {exc}\nThe wheel carries the compiled kernels of the shipped models and needs a C "
                    "compiler to build them; set RKCTL_PREBUILD=0 for a wheel that compiles them on first load."
                ) from None
            print(f"rkctl: compiling the shipped models with {' '.join(cmd)} ({ident})")
        for src in models:
            dest = data / "generated" / src.name
            dest.mkdir(parents=True)
            files = {"manifest.json", *manifest_mod.read_manifest(src).source_bytes()}  # every file the content hash covers
            for name in sorted(files):
                shutil.copyfile(src / name, dest / name)
            man = manifest_mod.read_manifest(dest)
            man.verify()  # a hand-edited or partly regenerated model is not shipped
            if cmd is not None:
                info = build_mod.prebuild_model(man, cmd)
                print(f"rkctl: {src.name}: {', '.join(info['libraries'].values())}")
        if cmd is not None:  # the closed loop in C (rkctl/engine), next to its source in the build tree
            engine = Path(self.build_lib) / "rkctl" / "engine" / "engine.c"
            info = build_mod.prebuild_source(engine, build_mod.STRICT_CFLAGS, cmd)
            print(f"rkctl: engine: {info['library']}")
        (data / "embedded").mkdir(parents=True)
        for name in EMBEDDED_FILES:
            shutil.copyfile(HERE / "embedded" / name, data / "embedded" / name)
        plants = data / "examples" / "plants"
        plants.mkdir(parents=True)
        for f in sorted((HERE / "examples" / "plants").glob("*.py")):
            shutil.copyfile(f, plants / f.name)


class PlatformDistribution(Distribution):
    """Installs into platlib and makes a platform wheel when it carries compiled kernels."""

    def has_ext_modules(self) -> bool:
        return _prebuild_enabled()


class BdistWheel(bdist_wheel):
    """Platform wheel tagged py3-none-<platform> (no Python ABI in C that Python never links), else pure."""

    def get_tag(self):
        python, abi, plat = super().get_tag()
        if self.root_is_pure:
            return python, abi, plat
        return "py3", "none", plat


class Sdist(sdist):
    """sdist; with SOURCE_DATE_EPOCH set, the .tar.gz is rewritten byte-reproducibly (sorted, fixed times and owners)."""

    def make_distribution(self) -> None:
        super().make_distribution()
        epoch = os.environ.get("SOURCE_DATE_EPOCH")
        if not epoch:
            return
        import gzip
        import io
        import tarfile

        for name in self.archive_files:
            if not name.endswith(".tar.gz"):
                continue
            with tarfile.open(name, "r:gz") as src:
                members = sorted(((m, src.extractfile(m).read() if m.isfile() else None) for m in src.getmembers()), key=lambda t: t[0].name)
            buf = io.BytesIO()
            with tarfile.open(fileobj=buf, mode="w", format=tarfile.PAX_FORMAT) as dst:
                for m, data in members:
                    m.mtime, m.uid, m.gid, m.uname, m.gname = int(epoch), 0, 0, "", ""
                    m.pax_headers = {}
                    dst.addfile(m, io.BytesIO(data) if data is not None else None)
            with open(name, "wb") as f, gzip.GzipFile(filename="", mode="wb", fileobj=f, mtime=int(epoch)) as gz:
                gz.write(buf.getvalue())


setup(distclass=PlatformDistribution, cmdclass={"build_py": BuildPy, "bdist_wheel": BdistWheel, "sdist": Sdist})
