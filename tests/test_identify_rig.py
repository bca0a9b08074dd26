"""The open-loop player through ``rkctl connect`` on a plant-server (lockstep on 127.0.0.1).

A schedule that runs both pumps flat out fills the tanks: the player stops at the
state bound, the client writes the declared safe input, the command exits
with status 3, and the samples up to the stop equal ``rkctl run``'s on the
simulator to the last bit.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("asyncua")

from rkctl.cli import main  # noqa: E402
from rig_helpers import ServerProcess, free_port  # noqa: E402
from rkctl.studies.results import read_trajectory_csv  # noqa: E402


def _fill_schedule(path, steps=400):
    t = np.arange(float(steps))
    np.savetxt(path, np.column_stack([t, np.full(steps, 1e-4), np.full(steps, 1e-4)]), delimiter=",", header="t,u.u1,u.u2", comments="")
    units = {"columns": [{"name": "t", "unit": "s"}, {"name": "u.u1", "unit": "m^3/s"}, {"name": "u.u2", "unit": "m^3/s"}]}
    path.with_suffix(".units.json").write_text(json.dumps(units))


def test_open_loop_on_a_rig_stops_at_a_state_bound_with_the_safe_input(tmp_path, cache_dir, monkeypatch, capsys):
    monkeypatch.setenv("RKCTL_CACHE_DIR", str(cache_dir))
    _fill_schedule(tmp_path / "fill.csv")
    endpoint = f"opc.tcp://127.0.0.1:{free_port()}"
    srv = ServerProcess(["--endpoint", endpoint, "--duration", "120", "--plant", "tts", "--lockstep"], tmp_path / "server.log",
                        env={"RKCTL_CACHE_DIR": str(cache_dir)}, ready_timeout=60).start()
    try:
        rc = main(["connect", endpoint, "--plant", "tts", "--controller", "open-loop", "--input", str(tmp_path / "fill.csv"),
                   "--out", str(tmp_path / "rig"), "--no-plots", "--quiet"])
    finally:
        srv.stop()
    err = capsys.readouterr().err
    s = json.loads((tmp_path / "rig" / "summary.json").read_text())
    assert rc == 3 and "reached its bound" in err and "safe input written" in err
    assert not s["complete"] and s["rig"]["safe_input_written"] and "h1" in s["stopped"]  # tank 1 fills first
    assert main(["run", "--plant", "tts", "--controller", "open-loop", "--input", str(tmp_path / "fill.csv"), "--case", "nominal",
                 "--out", str(tmp_path / "sim"), "--no-plots", "--quiet"]) == 3
    rig, sim = read_trajectory_csv(tmp_path / "rig" / "trajectory.csv"), read_trajectory_csv(tmp_path / "sim" / "trajectory.csv")
    assert len(rig["t"]) == len(sim["t"]) == s["samples"] and 100 < s["samples"] < 400
    for k in ("u.u1", "m.m1", "x_hat.h1"):
        assert np.max(np.abs(rig[k] - sim[k])) <= 1e-12, k
