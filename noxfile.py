"""The test matrix (``make matrix``): the manylinux wheel installed on every supported Python, and a smoke set.

``make matrix`` builds the wheel (``make wheel``: dist/) and runs
``nox -s smoke``: per Python a fresh virtualenv, ``pip install
dist/rkctl-*-manylinux*.whl[fmi,sweep]`` with its dependencies from the
package index, then ``tools/smoke.py`` in an empty folder (load, run fused and
object, export-c built with make, FMUs validated by FMPy, a 2-worker sweep).
Each session writes ``build/matrix/<python>.json``; ``tools/matrix_table.py``
turns them into docs/matrix.md. ``make test`` stays on one interpreter.

Interpreters: ``python3.X`` on PATH; pyenv's versions (``~/.pyenv/versions``)
are put in front of its shims, which refuse versions that are not selected.
"""

from __future__ import annotations

import glob
import os
from pathlib import Path

import nox

PYTHONS = ["3.10", "3.11", "3.12", "3.13"]
ROOT = Path(__file__).resolve().parent

nox.options.sessions = ["smoke"]
nox.options.reuse_existing_virtualenvs = True
_pyenv = sorted(glob.glob(os.path.expanduser("~/.pyenv/versions/3.*/bin")))
os.environ["PATH"] = os.pathsep.join([*_pyenv, os.environ.get("PATH", "")])


def _wheel() -> Path:
    wheels = sorted((ROOT / "dist").glob("rkctl-*-manylinux*.whl"), key=lambda p: p.stat().st_mtime)
    if not wheels:
        raise RuntimeError("no manylinux wheel in dist/: run make wheel first")
    return wheels[-1]


@nox.session(python=PYTHONS)
def smoke(session: nox.Session) -> None:
    """The wheel on this Python: install it, run tools/smoke.py in an empty folder."""
    wheel = _wheel()
    session.install(f"{wheel}[fmi,sweep]")  # the dependencies, from the package index
    session.install("--force-reinstall", "--no-deps", str(wheel))  # this wheel, also into a reused virtualenv
    work = Path(session.create_tmp()) / "smoke"
    if work.exists():
        session.run("rm", "-rf", str(work), external=True)
    work.mkdir(parents=True)
    session.chdir(str(work))
    result = ROOT / "build" / "matrix" / f"{session.python}.json"
    session.run("python", str(ROOT / "tools" / "smoke.py"), str(result),
                env={"RKCTL_CACHE_DIR": str(work / "cache"), "MPLBACKEND": "Agg", "PYTHONDONTWRITEBYTECODE": "1"})
