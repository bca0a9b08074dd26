"""Writing files whole or not at all: a temporary file beside the target, then a rename.

Every file rkctl writes (trajectories, summaries, tables, figures, reports,
generated C) goes through :func:`atomic_path`: the content is written to a
hidden temporary file in the target's folder and renamed onto the target only
when writing finished. An error, Ctrl-C or SIGTERM in between leaves the old
file (or none) and removes the temporary one; a rename within one folder is
atomic on POSIX file systems.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

__all__ = ["atomic_path", "write_text", "check_writable_dir"]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path to write instead of ``path``; renamed onto ``path`` when the block ends without an error.

    Parameters
    ----------
    path : path
        The file to write (its folder is created if needed).

    Yields
    ------
    Path
        Where to write the content (same folder, same suffix, so writers that
        pick a format by suffix, like matplotlib's ``savefig``, still do).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".part{target.suffix}", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o644)
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def check_writable_dir(path: str | os.PathLike, what: str) -> Path:
    """Make sure rkctl can write into the folder ``path``; ``ValueError`` in one line otherwise.

    Nothing is created: the folder, or the nearest folder above it that
    exists, gets a probe file created and removed, so that a read-only file
    system, a path under a file, or a location like ``/sys`` fails here,
    before any work, not after it.

    Parameters
    ----------
    path : path
        The output folder.
    what : str
        How the folder is called in the message (``"--out"``).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{what}: {p} exists and is not a folder")
    base = p
    while not base.exists():
        if base.parent == base:
            break
        base = base.parent
    if not base.is_dir():
        raise ValueError(f"{what}: {p} lies under {base}, which is a file")
    try:
        fd, probe = tempfile.mkstemp(prefix=".rkctl-probe.", dir=base)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"{what}: cannot write into {p} ({exc.strerror or exc})") from None
    return p
