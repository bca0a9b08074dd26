"""Sphinx configuration: the API reference from the NumPy docstrings, with the docs/*.md pages (make docs).

Built with warnings as errors (``sphinx -W``, tests/test_api_docs.py). The
Markdown pages are read by MyST; the reference by autodoc and numpydoc from
the package's faces (the modules whose ``__all__`` is the public API).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the checkout's rkctl, as the tests use it

import rkctl  # noqa: E402

project = "rkctl"
author = "rkctl authors"
release = version = rkctl.__version__
copyright = "rkctl authors, MIT licence"

extensions = ["sphinx.ext.autodoc", "numpydoc", "myst_parser"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# reproduction.template.md is the template rkctl report fills into reproduction.md; faults/ and figures/ hold images
exclude_patterns = ["reproduction.template.md", "faults/*.json", "faults/fdi_rates_*.md", "faults/fdi_soak_*.md", "_build"]

# optional parts whose libraries the docs extra does not bring: their modules import without them here
autodoc_mock_imports = ["asyncua", "fmpy", "distributed", "control"]
autodoc_default_options = {"members": True, "member-order": "bysource", "show-inheritance": False}
autodoc_typehints = "none"  # the NumPy docstrings give every type and unit; the signature stays readable
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

html_theme = "alabaster"
html_title = f"rkctl {release}"
html_theme_options = {"description": "Runge-Kutta model-based adaptive control on generated C kernels", "fixed_sidebar": True}
html_static_path: list[str] = []

_LITERAL = re.compile(r"(``.+?``|`[^`]+`)")


def _escape_bars(app, what, name, obj, options, lines) -> None:
    """|x| in a docstring is an absolute value or a norm, never a reST substitution: escape the bars outside literals."""
    for i, line in enumerate(lines):
        if "|" in line:
            parts = _LITERAL.split(line)
            lines[i] = "".join(p if _LITERAL.fullmatch(p) else p.replace("|", r"\|") for p in parts)


def setup(app) -> None:
    app.connect("autodoc-process-docstring", _escape_bars, priority=400)  # before numpydoc (500) parses the sections
