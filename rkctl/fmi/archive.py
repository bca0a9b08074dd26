"""An FMU archive opened with limits: member count, total size, compression ratio, and only plain relative member paths.

An FMU is a ZIP file from someone else. :func:`check_archive` reads its
directory (nothing is decompressed) and refuses, in one line, an archive
with more than :data:`MAX_MEMBERS` members, more than :data:`MAX_BYTES`
uncompressed, a compression ratio above :data:`MAX_RATIO` (a ZIP bomb: the
declared sizes bound what :mod:`zipfile` will inflate), or a member path that
is absolute, has a drive, a backslash or a ``..`` component. :func:`extract`
checks first, then unpacks into a new temporary folder that it removes again
if anything fails: nothing is left behind.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from pathlib import Path, PurePosixPath

__all__ = ["MAX_MEMBERS", "MAX_BYTES", "MAX_RATIO", "check_archive", "extract"]

#: Most members an FMU may have.
MAX_MEMBERS = 10_000
#: Most bytes its members may hold once uncompressed [bytes].
MAX_BYTES = 512 * 2**20
#: Highest compression ratio of the archive, and of any member above 1 MiB [-].
MAX_RATIO = 100.0
_RATIO_MIN_BYTES = 2**20


def _bad_path(name: str) -> str | None:
    if "\\" in name:
        return "a backslash"
    if name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        return "an absolute path"
    if ".." in PurePosixPath(name).parts:
        return "a '..' component"
    return None


def check_archive(path: str | os.PathLike, *, max_members: int = MAX_MEMBERS, max_bytes: int = MAX_BYTES,
                  max_ratio: float = MAX_RATIO) -> list[zipfile.ZipInfo]:
    """The archive's members, after the checks of the module docstring; one-line ``ValueError`` otherwise.

    Parameters
    ----------
    path : path
        The ``.fmu`` file.
    max_members : int
        Most members [-].
    max_bytes : int
        Most uncompressed bytes in total [bytes].
    max_ratio : float
        Highest compression ratio [-].
    """
    where = f"FMU {os.fspath(path)!r}"
    try:
        with zipfile.ZipFile(path) as zf:
            members = zf.infolist()
    except (zipfile.BadZipFile, OSError) as exc:
        raise ValueError(f"{where}: not a valid FMU (not a ZIP archive, or a corrupt one: {' '.join(str(exc).split())})") from None
    if len(members) > max_members:
        raise ValueError(f"{where}: {len(members)} members, more than the {max_members} an FMU may have")
    for m in members:
        why = _bad_path(m.filename)
        if why is not None:
            raise ValueError(f"{where}: member {m.filename!r} has {why}; an FMU's member paths are relative, with '/'")
    total = sum(m.file_size for m in members)
    packed = sum(m.compress_size for m in members)
    if total > max_bytes:
        raise ValueError(f"{where}: {total} bytes once unpacked, more than the {max_bytes} an FMU may hold")
    for m in members:
        if m.file_size > _RATIO_MIN_BYTES and m.file_size > max_ratio * max(m.compress_size, 1):
            raise ValueError(f"{where}: member {m.filename!r} would unpack from {m.compress_size} to {m.file_size} bytes, "
                             f"a compression ratio above {max_ratio:g} (a ZIP bomb?)")
    if total > _RATIO_MIN_BYTES and total > max_ratio * max(packed, 1):
        raise ValueError(f"{where}: would unpack from {packed} to {total} bytes, a compression ratio above {max_ratio:g} (a ZIP bomb?)")
    return members


def extract(path: str | os.PathLike, prefix: str = "rkctl-fmu-") -> Path:
    """Unpack a checked FMU into a new temporary folder (removed again on any failure); returns the folder.

    Parameters
    ----------
    path : path
        The ``.fmu`` file.
    prefix : str
        Name prefix of the temporary folder.
    """
    members = check_archive(path)
    folder = Path(tempfile.mkdtemp(prefix=prefix))
    try:
        with zipfile.ZipFile(path) as zf:
            for m in members:
                target = folder.joinpath(*PurePosixPath(m.filename).parts)
                if m.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with zf.open(m) as src, open(target, "wb") as dst:
                    shutil.copyfileobj(src, dst, 2**20)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    return folder
