"""Where rkctl writes: checked before any work, whole files or none, runs cut short marked so."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rkctl.atomic import atomic_path, check_writable_dir, write_text

ROOT = Path(__file__).resolve().parent.parent


def _cli(*args: str, env: dict | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rkctl", *args], capture_output=True, text=True, cwd=ROOT, timeout=timeout,
                          env={**os.environ, **(env or {})})


def _one_line_exit_2(p: subprocess.CompletedProcess, *words: str) -> None:
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rkctl: error:"), p.stderr
    for w in words:
        assert w in lines[0], lines[0]


@pytest.fixture()
def a_file(tmp_path: Path) -> Path:
    f = tmp_path / "afile"
    f.write_text("x")
    return f


@pytest.mark.parametrize("where", ["file", "under_file", "sys", "proc"])
def test_run_out_is_checked_before_the_run(where, a_file):
    out = {"file": str(a_file), "under_file": str(a_file / "sub"), "sys": "/sys/rkctl-test", "proc": "/proc/rkctl-test"}[where]
    t0 = time.monotonic()
    p = _cli("run", "--controller", "narma-l2", "--case", "nominal", "--out", out, "--no-plots")
    _one_line_exit_2(p, "--out")
    assert "samples done" not in p.stderr  # refused before simulating
    assert time.monotonic() - t0 < 60


@pytest.mark.parametrize("cmd", [["reproduce"], ["compare"]])
def test_study_commands_check_out_first(cmd, a_file):
    p = _cli(*cmd, "--out", str(a_file / "x"))
    _one_line_exit_2(p, "--out", "is a file")


def test_report_and_faults_check_their_document_folder(a_file):
    _one_line_exit_2(_cli("report", "--out", str(a_file / "r.md")), "--out")
    _one_line_exit_2(_cli("faults", "--doc", str(a_file / "f.md")), "--doc")


def test_codegen_out_is_checked(a_file):
    _one_line_exit_2(_cli("codegen", "tts", "--out", str(a_file / "gen")), "--out")


def test_unwritable_cache_is_one_line(tmp_path):
    p = _cli("run", "--controller", "gpc", "--case", "nominal", "--steps", "5", "--out", str(tmp_path / "o"), "--no-plots",
             env={"RKCTL_CACHE_DIR": "/sys/rkctl-cache"})
    _one_line_exit_2(p, "RKCTL_CACHE_DIR")


# --------------------------------------------------------------------------- whole files
def test_atomic_path_leaves_no_file_on_error(tmp_path):
    target = tmp_path / "a" / "out.txt"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("disk full")
    assert not target.exists()
    assert list(target.parent.iterdir()) == []


def test_atomic_path_keeps_the_old_file_on_interrupt(tmp_path):
    target = write_text(tmp_path / "out.txt", "old\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_text("new, half")
            raise KeyboardInterrupt
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_a_failing_figure_leaves_no_half_png(tmp_path, monkeypatch):
    import matplotlib.figure

    from rkctl.studies.plots import save_figure

    fig = matplotlib.figure.Figure()

    def broken(self, path, **kw):  # writes part of a file, then fails, as an interrupted savefig does
        Path(path).write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", broken)
    with pytest.raises(KeyboardInterrupt):
        save_figure(fig, tmp_path / "f.png")
    assert list(tmp_path.iterdir()) == []


def test_check_writable_dir_creates_nothing(tmp_path):
    d = check_writable_dir(tmp_path / "x" / "y", "--out")
    assert d == tmp_path / "x" / "y" and list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- a run cut short
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_writes_whole_files_marked_incomplete(tmp_path, sig):
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "rkctl", "run", "--controller", "gpc", "--case", "nominal", "--steps", "2000000",
                             "--out", str(out), "--no-plots"], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stderr.readline()  # "  gpc nominal: running (2000000 samples)": the loop has started
        assert "running" in first, first
        time.sleep(1.0)
        proc.send_signal(sig)
        _, rest = proc.communicate(timeout=120)
        err = first + rest
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    n = summary["samples"]
    assert 3 <= n < 2_000_000
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) == n + 1  # header + one whole row per recorded sample
    assert len({len(r) for r in rows}) == 1
    assert all(not p.name.startswith(".") for p in out.iterdir()), list(out.iterdir())  # no temporary file left
    assert "interrupted" in err


def test_complete_run_says_so(tmp_path):
    p = _cli("run", "--controller", "gpc", "--case", "nominal", "--steps", "20", "--out", str(tmp_path / "r"), "--no-plots")
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["complete"] is True and s["samples"] == 20
