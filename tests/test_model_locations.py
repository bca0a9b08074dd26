"""Where models and rkctl's files live: checkout, installed package, user folder; packaging metadata."""

from __future__ import annotations

import re
import shutil

import pytest

import rkctl
from rkctl.model import store
from tests.conftest import GENERATED, REPO

# -- where models live ------------------------------------------------------------------------
def test_model_locations_in_a_checkout(tmp_path, monkeypatch):
    monkeypatch.delenv("RKCTL_GENERATED_DIR", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    assert store.default_codegen_root() == REPO / "generated"
    assert store.user_models_dir() == tmp_path / "data" / "rkctl" / "models"
    assert store.model_search_path() == [REPO / "generated", tmp_path / "data" / "rkctl" / "models"]
    user = store.user_models_dir() / "mine"
    shutil.copytree(GENERATED / "tts", user)
    assert store.find_model("mine") == user and "mine" in store.available_models()
    assert store.find_model("tts") == REPO / "generated" / "tts"
    monkeypatch.setenv("RKCTL_GENERATED_DIR", str(tmp_path / "env"))
    assert store.default_codegen_root() == tmp_path / "env"
    assert store.model_search_path() == [tmp_path / "env", REPO / "generated"]  # replaces the user folder, not the shipped models
    with pytest.raises(ValueError, match="unknown model 'mine'"):
        store.find_model("mine")


def test_model_locations_when_installed(tmp_path, monkeypatch):
    """As in a wheel: no checkout, the shipped models in rkctl/_data; codegen goes to the user folder."""
    site = tmp_path / "site-packages" / "rkctl" / "_data"
    shutil.copytree(GENERATED / "tts", site / "generated" / "tts")
    monkeypatch.setattr(store, "checkout_root", lambda: None)
    monkeypatch.setattr(store, "package_data_dir", lambda: site)
    monkeypatch.delenv("RKCTL_GENERATED_DIR", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    user = tmp_path / "data" / "rkctl" / "models"
    assert store.shipped_models_dir() == site / "generated"
    assert store.default_codegen_root() == user and "site-packages" not in str(store.default_codegen_root())
    assert store.model_search_path() == [user, site / "generated"]
    assert store.find_model("tts") == site / "generated" / "tts" and store.available_models() == ["tts"]
    shutil.copytree(GENERATED / "tts", user / "tts")  # the user regenerated tts: theirs wins
    assert store.find_model("tts") == user / "tts"


def test_user_data_dir_per_platform(monkeypatch, tmp_path):
    from rkctl import resources

    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv("XDG_DATA_HOME", raising=False)
    monkeypatch.setattr(resources.sys, "platform", "linux")
    assert resources.user_data_dir() == tmp_path / ".local" / "share" / "rkctl"
    monkeypatch.setattr(resources.sys, "platform", "darwin")
    assert resources.user_data_dir() == tmp_path / "Library" / "Application Support" / "rkctl"
    monkeypatch.setattr(resources.sys, "platform", "win32")
    monkeypatch.setenv("LOCALAPPDATA", str(tmp_path / "AppData" / "Local"))
    assert resources.user_data_dir() == tmp_path / "AppData" / "Local" / "rkctl"


# -- packaging metadata -------------------------------------------------------------------------
def test_every_subpackage_is_listed_in_pyproject():
    text = (REPO / "pyproject.toml").read_text()
    listed = set(re.findall(r'"(rkctl(?:\.\w+)*)"', re.search(r"^packages = \[(.*?)\]", text, re.S | re.M).group(1)))
    found = {"rkctl." + ".".join(p.parent.relative_to(REPO / "rkctl").parts) if p.parent != REPO / "rkctl" else "rkctl"
             for p in (REPO / "rkctl").rglob("__init__.py")}
    found |= {"rkctl.codegen" + "".join("." + x for x in p.parent.relative_to(REPO / "codegen").parts) for p in (REPO / "codegen").rglob("__init__.py")}
    found.add("rkctl.deploy.templates")  # data-only package (export-c's templates)
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"


def test_version_is_single_sourced():
    text = (REPO / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in text and 'version = {attr = "rkctl.__version__"}' in text
    assert re.fullmatch(r"\d+\.\d+\.\d+(\S*)", rkctl.__version__)
