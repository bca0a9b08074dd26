"""docs/matrix.md from the results of ``make matrix`` (build/matrix/<python>.json, written by tools/smoke.py).

    python tools/matrix_table.py build/matrix docs/matrix.md WHEEL SECONDS

WHEEL is the wheel's file name, SECONDS the wall time of the whole target.
"""

from __future__ import annotations

import datetime
import json
import sys
from pathlib import Path

PYTHONS = ("3.10", "3.11", "3.12", "3.13")


def main(folder: str, out: str, wheel: str, seconds: str) -> int:
    rows, steps = [], None
    for v in PYTHONS:
        f = Path(folder) / f"{v}.json"
        if not f.is_file():
            rows.append(f"| {v} | not run (no result) | | |")
            continue
        doc = json.loads(f.read_text())
        steps = steps or [s["name"] for s in doc["steps"]]
        times = " / ".join(f"{s['seconds']:.1f}" for s in doc["steps"])
        verdict = "pass" if doc["ok"] else "FAIL: " + next(s["result"] for s in doc["steps"] if s["result"] != "ok")
        rows.append(f"| {doc['python']} | {verdict} | {doc['seconds']:.1f} | {times} |")
    text = "\n".join([
        "# Test matrix: the wheel on every supported Python",
        "",
        f"Written by `make matrix` on {datetime.date.today().isoformat()}: `{wheel}` installed with its dependencies from the",
        "package index into a virtualenv per Python (nox, `noxfile.py`), then `tools/smoke.py` in an empty folder:",
        "load a shipped model, `rkctl run` fused and object (the same J to the last bit), `rkctl export-c` built with its",
        "Makefile (the example tracks), `rkctl fmu` validated by FMPy, a 2-worker `rkctl sweep` on Dask.",
        f"The four nox sessions took {float(seconds):.0f} s (each: its virtualenv, reused when it exists, the installs and the",
        "smoke run; a first run creates them and downloads the dependencies), after `make wheel` (about 35 s).",
        "`make test` runs on one interpreter and does not include this.",
        "",
        "| Python | result | smoke [s] | " + " / ".join(steps or ["steps"]) + " [s] |",
        "|---|---|---:|---|",
        *rows,
        "",
    ])
    Path(out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:5]))
