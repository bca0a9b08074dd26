"""Shared fixtures: the loaded TTS kernels (built once per session into a private cache)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

import rkctl

REPO = Path(__file__).resolve().parent.parent
GENERATED = REPO / "generated"


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory) -> Path:
    """A fresh library cache, so the tests exercise a real build."""
    return tmp_path_factory.mktemp("rkctl-cache")


@pytest.fixture(scope="session")
def kernels(cache_dir) -> rkctl.Kernels:
    return rkctl.load("tts", cache_dir=cache_dir)


@pytest.fixture(scope="session")
def cc() -> str:
    path = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if not path:
        pytest.fail("no C compiler on PATH: rkctl needs one")
    return path
