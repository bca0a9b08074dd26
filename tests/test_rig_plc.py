"""rkctl connect against a server it did not write: an asyncua server laid out like a PLC (tests/plc_server.py).

Levels in cm (or Int32 mm), pumps in ml/s, an Int32 cycle counter, its own
namespace and node ids; the plant inside is tests/reference_tts.py's exact
three-tank model. Everything on 127.0.0.1, every run bounded in time.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("asyncua")

from plc_server import PlcServer, mapping  # noqa: E402
from rig_helpers import free_port  # noqa: E402
from rkctl.cli import main  # noqa: E402
from rkctl.studies.results import read_trajectory_csv  # noqa: E402

X0 = [0.29, 0.14, 0.14285482378199055]  # TTS-A
U0 = [7.51862559445808e-05, 1.669449768027751e-05]


@pytest.fixture(autouse=True)
def _shared_cache(monkeypatch, cache_dir):
    monkeypatch.setenv("RKCTL_CACHE_DIR", str(cache_dir))


def _connect(tmp: Path, endpoint: str, name: str, steps: int, *extra: str, mapping_data: dict | None = None, controller: str = "narma-l2") -> int:
    (tmp / f"{name}.json").write_text(json.dumps(mapping_data if mapping_data is not None else mapping()))
    return main(["connect", endpoint, "--plant", "tts", "--controller", controller, "--steps", str(steps), "--mapping", str(tmp / f"{name}.json"),
                 "--out", str(tmp / name), "--no-plots", "--quiet", *extra])


def _timing(out: Path) -> list[dict[str, str]]:
    with open(out / "timing.csv", newline="") as fh:
        return list(csv.DictReader(fh))


# --------------------------------------------------------------------------- 1. gaps and restarts
#: After the estimate restarts, the outputs are back within this of the reference within this many samples (stated in docs/rig.md).
TRACK_TOL, TRACK_WITHIN = 0.01, 80


def test_a_plc_restarted_in_another_state_is_tracked_again(tmp_path):
    """The PLC restarts after 80 commands with its tanks elsewhere (h1 0.15 m instead of ~0.29 m) and its counter at 0.

    Without a restart of the estimate the sensor FDI keeps every channel in dropout for good (their
    innovations against the old estimate never quieten) and y1 ends ~0.03 m off its reference.
    """
    (tmp_path / "r.csv").write_text("t,r1,r2\n0,0.30,0.15\n")  # one set point: the tracking error after the restart is the restart's
    plc = PlcServer(free_port(), X0, U0, period=0.025)
    plc.restart_after = (80, [0.15, 0.25, 0.20])  # before it starts: the restarted server is built beforehand
    with plc:
        assert _connect(tmp_path, plc.endpoint, "restart", 250, "--speed", "40", "--reference", str(tmp_path / "r.csv")) == 0
        assert plc.restarts == 1, plc.errors
    s = json.loads((tmp_path / "restart" / "summary.json").read_text())
    rig = s["rig"]
    assert s["complete"] and s["plant_changed"] is True and rig["plant_changed"] is True
    assert [r["reason"] for r in rig["restarts"]] == ["server_restart"], rig["restarts"]
    n_r = rig["restarts"][0]["sample"]
    gap = rig["gaps"][0]
    assert gap["last_sample"] + 1 == n_r and "StartTime" in rig["plant_changes"][0]["why"]
    col = read_trajectory_csv(tmp_path / "restart" / "trajectory.csv")
    y = np.column_stack([col["y.y1"], col["y.y2"]])
    r = np.column_stack([col["r.y1"], col["r.y2"]])
    xhat = np.column_stack([col["xhat.h1"], col["xhat.h2"]])
    assert abs(y[n_r, 0] - 0.15) < 0.1  # the restarted plant, far below where the estimate was
    m = np.column_stack([col["m.m1"], col["m.m2"]])
    assert np.array_equal(xhat[n_r], m[n_r])  # the estimate starts again from the measurements (H = I) ...
    assert np.max(np.abs(xhat[n_r:] - y[n_r:])) < 5e-3  # ... and follows the plant from there (a missed read costs a little)
    err = np.abs(y - r)
    back = next(n for n in range(n_r, len(y)) if np.all(err[n:] <= TRACK_TOL))
    print(f"restart at sample {n_r} after a gap of {gap['samples']} samples ({gap['seconds']:.2f} s); "
          f"outputs within {TRACK_TOL} m of the reference {back - n_r} samples ({back - n_r:.0f} s of plant time) later")
    assert back - n_r <= TRACK_WITHIN
    assert all(e["cleared_s"] is not None for e in s["sensor_faults"])  # no channel excluded for good
    rows = _timing(tmp_path / "restart")
    assert rows[n_r]["restart"] == "server_restart" and all(row["restart"] == "" for i, row in enumerate(rows) if i != n_r)
