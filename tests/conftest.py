"""Shared fixtures: the loaded TTS kernels (built once per session into a private cache)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

import rkctl

REPO = Path(__file__).resolve().parent.parent
GENERATED = REPO / "generated"


def _use_this_checkouts_codegen() -> None:
    """Import ``rkctl.codegen`` from this checkout's codegen/ folder.

    pyproject maps the package ``rkctl.codegen`` to the folder codegen/. With
    an editable install of *another* checkout (a git worktree run with
    PYTHONPATH=<worktree> and the main checkout's venv) ``rkctl`` comes from
    this checkout but ``rkctl.codegen`` from the other one; this loads ours
    instead. A no-op when the install is of this checkout. (Subprocesses that
    run the ``rkctl`` command still get the installed generator.)
    """
    import importlib.util
    import sys

    here = REPO / "codegen"
    if not Path(rkctl.__file__).resolve().is_relative_to(REPO / "rkctl") or "rkctl.codegen" in sys.modules:
        return
    spec = importlib.util.find_spec("rkctl.codegen")
    if spec is not None and spec.origin and Path(spec.origin).resolve().is_relative_to(here):
        return
    spec = importlib.util.spec_from_file_location("rkctl.codegen", here / "__init__.py", submodule_search_locations=[str(here)])
    module = importlib.util.module_from_spec(spec)
    sys.modules["rkctl.codegen"] = module
    spec.loader.exec_module(module)
    rkctl.codegen = module


_use_this_checkouts_codegen()


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory) -> Path:
    """A fresh library cache, so the tests exercise a real build.

    ``$RKCTL_TEST_CACHE_DIR`` names a kept cache instead: the unbiased mutation run
    (tools/mutmut_run.py) runs a test session per mutant of pure-Python modules, which
    do not change the C sources the cache is keyed by, so its sessions share one build.
    """
    kept = os.environ.get("RKCTL_TEST_CACHE_DIR")
    return Path(kept) if kept else tmp_path_factory.mktemp("rkctl-cache")


@pytest.fixture(scope="session")
def kernels(cache_dir) -> rkctl.Kernels:
    return rkctl.load("tts", cache_dir=cache_dir)


@pytest.fixture(scope="session")
def cc() -> str:
    path = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if not path:
        pytest.fail("no C compiler on PATH: rkctl needs one")
    return path
