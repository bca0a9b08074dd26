"""rkctl.atomic by hand: whole files or none, the temporary file beside the target, the writable-folder probe."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import rkctl.atomic
from rkctl.atomic import atomic_path, check_writable_dir, write_text


def test_the_temporary_file_is_hidden_beside_the_target_with_its_suffix(tmp_path):
    target = tmp_path / "deep" / "er" / "fig.png"
    with atomic_path(target) as tmp:
        assert tmp.parent == target.parent and tmp.parent.is_dir()  # the folder is made
        assert tmp.name.startswith(".fig.") and tmp.name.endswith(".part.png") and tmp.exists()
        assert not target.exists()  # nothing at the target while writing
        tmp.write_bytes(b"\x89PNG")
    assert target.read_bytes() == b"\x89PNG" and not tmp.exists()
    assert sorted(p.name for p in target.parent.iterdir()) == ["fig.png"]
    assert stat.S_IMODE(target.stat().st_mode) == 0o644  # readable by all, like a file written directly


def test_write_text_writes_utf8_and_returns_the_path(tmp_path):
    p = write_text(tmp_path / "a.md", "θ̂ — 5 µs\n")
    assert p == tmp_path / "a.md" and isinstance(p, Path)
    assert (tmp_path / "a.md").read_bytes() == "θ̂ — 5 µs\n".encode("utf-8")
    write_text(str(tmp_path / "a.md"), "second\n")  # replaces, from a str path
    assert (tmp_path / "a.md").read_text() == "second\n"
    assert sorted(os.listdir(tmp_path)) == ["a.md"]


def test_write_text_writes_utf8_under_an_ascii_locale_too(tmp_path):
    """The bytes are UTF-8 whatever the locale: a second Python under the C locale (no coercion, UTF-8 mode off, so its
    default encoding is ASCII) loads rkctl/atomic.py alone and writes the same text."""
    text = "θ̂ — 5 µs\n"
    write_text(tmp_path / "here.md", text)
    code = ("import importlib.util, locale, sys; s = importlib.util.spec_from_file_location('rkctl.atomic', sys.argv[1]); "
            "m = importlib.util.module_from_spec(s); s.loader.exec_module(m); print(locale.getpreferredencoding(False)); "
            f"m.write_text(sys.argv[2], {ascii(text)})")
    env = {**os.environ, "LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}
    out = subprocess.run([sys.executable, "-c", code, rkctl.atomic.__file__, str(tmp_path / "there.md")], env=env,
                         capture_output=True, text=True, check=True).stdout.strip()
    if out.replace("-", "").lower() == "utf8":
        pytest.skip(f"the C locale's encoding is {out} here")
    assert (tmp_path / "here.md").read_bytes() == (tmp_path / "there.md").read_bytes() == text.encode("utf-8")


def test_an_error_keeps_the_old_file_and_removes_the_temporary_one(tmp_path):
    target = tmp_path / "t.csv"
    target.write_text("old")
    for exc in (ValueError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with atomic_path(target) as tmp:
                tmp.write_text("half")
                raise exc
        assert target.read_text() == "old" and sorted(os.listdir(tmp_path)) == ["t.csv"]
    with pytest.raises(RuntimeError):
        with atomic_path(tmp_path / "new.csv") as tmp:
            tmp.unlink()  # gone already: the cleanup does not fail
            raise RuntimeError
    assert sorted(os.listdir(tmp_path)) == ["t.csv"]


def test_check_writable_dir_probes_and_creates_nothing(tmp_path):
    assert check_writable_dir(tmp_path, "--out") == tmp_path
    assert check_writable_dir(str(tmp_path / "a" / "b"), "--out") == tmp_path / "a" / "b"
    assert sorted(os.listdir(tmp_path)) == []  # no folder, no probe left
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(ValueError, match=rf"^--out: {f} exists and is not a folder$"):
        check_writable_dir(f, "--out")
    with pytest.raises(ValueError, match=rf"^--cache: {f / 'sub' / 'x'} lies under {f}, which is a file$"):
        check_writable_dir(f / "sub" / "x", "--cache")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        with pytest.raises(ValueError, match=rf"^--out: cannot write into {ro / 'x'} \(Permission denied\)$"):
            check_writable_dir(ro / "x", "--out")
    finally:
        ro.chmod(0o700)


def test_check_writable_dir_names_a_folder_it_cannot_write(tmp_path, monkeypatch):
    """The probe's OSError (read-only file system, /sys, no permission) becomes one line naming the folder."""
    import tempfile

    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied")
    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(ValueError, match=rf"^--out: cannot write into {tmp_path / 'x'} \(Permission denied\)$"):
        check_writable_dir(tmp_path / "x", "--out")

    def refuse_plain(*a, **k):
        raise OSError("no strerror")
    monkeypatch.setattr(tempfile, "mkstemp", refuse_plain)
    with pytest.raises(ValueError, match=rf"^--out: cannot write into {tmp_path} \(no strerror\)$"):
        check_writable_dir(tmp_path, "--out")


def test_the_probe_is_hidden_and_removed(tmp_path, monkeypatch):
    import tempfile

    seen = []
    real = tempfile.mkstemp

    def spy(*a, **k):
        fd, path = real(*a, **k)
        seen.append((Path(path), k.get("dir")))
        return fd, path
    monkeypatch.setattr(tempfile, "mkstemp", spy)
    check_writable_dir(tmp_path / "new", "--out")
    ((path, where),) = seen
    assert Path(where) == tmp_path and path.name.startswith(".rkctl-probe.") and not path.exists()
