"""Test and benchmark helpers for the rig: a free loopback port, ``rkctl plant-server`` as a child process.

Not part of :mod:`rkctl.rig`'s face: ``tests/test_rig*.py`` import it as ``rig_helpers``, ``bench/rig.py``
as ``tests.rig_helpers``.
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Mapping, Sequence

__all__ = ["free_port", "ServerProcess"]


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago (bind to port 0, read it, close).

    Parameters
    ----------
    host : str
        The address to bind (loopback by default).
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class ServerProcess:
    """``rkctl plant-server`` as a child process, for tests and benchmarks; a context manager that always ends it.

    Its stderr goes to a log file (never a pipe that could fill up and stall it).

    Parameters
    ----------
    args : sequence of str
        Arguments after ``plant-server`` (``--plant``, ``--endpoint``, ``--lockstep``, ...).
    log : path
        File that receives the server's stderr.
    env : mapping, optional
        Extra environment variables (e.g. ``RKCTL_CACHE_DIR``).
    ready_timeout : float
        How long to wait for the server to listen [s].
    """

    def __init__(self, args: Sequence[str], log: str | os.PathLike, env: Mapping[str, str] | None = None, ready_timeout: float = 60.0):
        self.args, self.log, self.ready_timeout = list(args), Path(log), ready_timeout
        self.env = {**os.environ, **(env or {})}
        self.proc: subprocess.Popen[bytes] | None = None
        self.banner = ""

    def start(self) -> "ServerProcess":
        """Start the server and wait until it listens (``RuntimeError`` with its last log lines if it does not)."""
        self.log.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log, "ab") as fh:
            offset = fh.tell()
            self.proc = subprocess.Popen([sys.executable, "-m", "rkctl", "plant-server", *self.args], stdin=subprocess.DEVNULL,
                                         stdout=subprocess.DEVNULL, stderr=fh, env=self.env)
        deadline = time.monotonic() + self.ready_timeout
        while time.monotonic() < deadline:
            text = self.log.read_bytes()[offset:].decode(errors="replace")
            for line in text.splitlines():
                if line.startswith("plant-server: ") and " on opc.tcp://" in line:
                    self.banner = line.strip()
                    return self
            if self.proc.poll() is not None:
                break
            time.sleep(0.02)
        self.kill()
        tail = self.log.read_bytes()[offset:].decode(errors="replace").strip().splitlines()[-5:]
        raise RuntimeError("plant-server did not start: " + " | ".join(tail))

    def kill(self) -> None:
        """End it now (SIGKILL) and reap it."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
        if self.proc is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=10)

    def stop(self) -> None:
        """End it politely (SIGTERM), then by force after 5 s."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.kill()

    def __enter__(self) -> "ServerProcess":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
