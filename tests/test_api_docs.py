"""The API reference (make docs): built by Sphinx with warnings as errors, and rendered by headless Chromium.

One module-scoped build (``sphinx -W``, as ``make docs``) into a temporary
folder; the pages must hold every public name of every face of the package
(the ``__all__`` of the modules tests/test_architecture.py checks for
documented units). Chromium comes from ``make docs-deps`` (Debian's
``chromium``; ``.ci/run`` runs it); without it the rendering test skips and says so.
"""

from __future__ import annotations

import importlib
import inspect
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import REPO
from tests.test_architecture import _FACES

pytest.importorskip("sphinx", reason="the docs extra (sphinx, numpydoc, myst-parser) is in the test extra")
pytest.importorskip("numpydoc")
pytest.importorskip("myst_parser")

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run",
                  "--virtual-time-budget=10000"]  # dump the page once its scripts and timers have run (a loaded machine)


@pytest.fixture(scope="module")
def html(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("docs")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "-d", str(out / ".doctrees"),
                           str(REPO / "docs"), str(out / "html")], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, f"sphinx -W failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    print(f"\ndocs built in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return out / "html"


def _public(face: str) -> list[tuple[str, object]]:
    mod = importlib.import_module(face)
    return [(name, getattr(mod, name)) for name in getattr(mod, "__all__", [])
            if inspect.isclass(getattr(mod, name)) or inspect.isfunction(getattr(mod, name))]


@pytest.mark.parametrize("face", [f for f in _FACES if f != "rkctl"])
def test_every_public_name_of_a_face_is_in_the_reference(html, face):
    page = (html / "api" / f"{face}.html").read_text()
    missing = [name for name, obj in _public(face) if f'id="{face}.{name}"' not in page]
    assert not missing, f"{face}: not documented in api/{face}.html: {missing}"


def test_the_guides_are_in_the_reference(html):
    for page in ("metrics", "analysis", "embedding", "assumptions", "sweep"):
        assert (html / f"{page}.html").stat().st_size > 5_000, page
    text = (html / "analysis.html").read_text()
    assert "rkctl.linearize" in text and "<table" in (html / "metrics.html").read_text()


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def test_headless_chromium_renders_the_index_and_the_api_pages(html, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("Chromium is not installed (make docs-deps installs Debian's chromium)")
    doms = {}
    for page in ("index.html", "api/index.html", "api/rkctl.analysis.html"):
        # ?highlight=: Sphinx's own script marks the word on the page, a change only a browser that ran the page makes
        url = (html / page).as_uri() + "?highlight=linearisation"
        proc = subprocess.run([browser, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", "--dump-dom", url],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        doms[page] = proc.stdout
    headings = lambda dom: [re.sub(r"<[^>]+>|¶", "", h).strip() for h in re.findall(r"<h[12][^>]*>(.*?)</h[12]>", dom, re.S)]  # noqa: E731
    assert "rkctl" in headings(doms["index.html"])
    assert "API reference" in headings(doms["api/index.html"])
    assert "rkctl.analysis: Step metrics, trim, linearisation" in headings(doms["api/rkctl.analysis.html"])
    assert 'id="rkctl.analysis.linearize"' in doms["api/rkctl.analysis.html"]
    assert '<span class="highlighted">linearisation</span>' in doms["api/rkctl.analysis.html"]  # the page's scripts ran
    assert all(f"{face}" in doms["api/index.html"] for face in _FACES)
