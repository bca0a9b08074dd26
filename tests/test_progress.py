"""Progress of long work (rkctl.studies.progress): tqdm's bar with rate and time left on a terminal, two lines in a log."""

from __future__ import annotations

import io
import re

from rkctl.cli.common import Progress
from rkctl.studies.progress import ProgressBar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_tqdms_bar_with_rate_and_time_left():
    term = _Terminal()
    bar = ProgressBar(1000, "narma-l2 nominal", "sample", stream=term)
    for n in range(100, 1001, 100):
        bar.update_to(n)
    assert bar.closed
    last = term.getvalue().split("\r")[-1]
    # tqdm's own meter: percentage, bar, count, [elapsed<left, rate]
    assert re.search(r"narma-l2 nominal: 100%\|.*\| 1000/1000 \[\d\d:\d\d<\d\d:\d\d, +[\d.]+k? samples/s\]", last), last


def test_a_log_gets_a_line_at_the_start_and_one_with_count_time_and_rate_at_the_end():
    log = io.StringIO()
    bar = ProgressBar(8, "sweep", "chunk", initial=2, stream=log)
    for _ in range(6):
        bar.update()
    lines = log.getvalue().splitlines()
    assert lines[0] == "  sweep: running (8 chunks, 2 done before)"
    assert re.fullmatch(r"  sweep: 8/8 chunks done in \d\d:\d\d \([\d.]+k? chunks/s\)", lines[1]), lines[1]
    assert len(lines) == 2


def test_cli_progress_one_bar_per_run_and_quiet_prints_nothing(capsys):
    prog = Progress()
    for label in ("narma-l2 nominal", "gpc nominal"):
        for n in (100, 200, 300):
            prog(label, n, 300)
    err = capsys.readouterr().err.splitlines()
    assert [e.split(":")[0].strip() for e in err] == ["narma-l2 nominal"] * 2 + ["gpc nominal"] * 2
    assert "300/300 samples done" in err[1] and "samples/s" in err[1]
    Progress(quiet=True)("x", 1, 1)
    assert capsys.readouterr().err == ""
