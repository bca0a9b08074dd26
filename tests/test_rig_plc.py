"""rkctl connect against a server it did not write: an asyncua server laid out like a PLC (tests/plc_server.py).

Levels in cm (or Int32 mm), pumps in ml/s, an Int32 cycle counter, its own
namespace and node ids; the plant inside is tests/reference_tts.py's exact
three-tank model. Everything on 127.0.0.1, every run bounded in time.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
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


@pytest.mark.realtime
def test_a_plc_restarted_in_another_state_is_tracked_again(tmp_path):
    """The PLC restarts after 60 commands with its tanks elsewhere (h1 0.15 m instead of ~0.29 m) and its counter at 0.

    Without a restart of the estimate the sensor FDI keeps every channel in dropout for good (their
    innovations against the old estimate never quieten) and y1 ends ~0.03 m off its reference.
    """
    (tmp_path / "r.csv").write_text("t,r1,r2\n0,0.30,0.15\n")  # one set point: the tracking error after the restart is the restart's
    plc = PlcServer(free_port(), X0, U0, period=0.025)
    plc.restart_after = (60, [0.15, 0.25, 0.20])  # before it starts: the restarted server is built beforehand
    with plc:
        assert _connect(tmp_path, plc.endpoint, "restart", 200, "--speed", "40", "--reference", str(tmp_path / "r.csv")) == 0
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
    xhat = np.column_stack([col["x_hat.h1"], col["x_hat.h2"]])
    assert abs(y[n_r, 0] - 0.15) < 0.1  # the restarted plant, far below where the estimate was
    m = np.column_stack([col["m.m1"], col["m.m2"]])
    assert np.array_equal(xhat[n_r], m[n_r])  # the estimate starts again from the measurements (H = I) ...
    assert np.nanmax(np.abs(xhat[n_r:] - y[n_r:])) < 5e-3  # ... and follows the plant (a missed read: y unknown, a little off)
    err = np.abs(y - r)
    off = np.any(err > TRACK_TOL, axis=1)  # a sample whose read missed has no y: not counted either way
    assert np.mean(np.isfinite(y[n_r:, 0])) > 0.9
    back = next(n for n in range(n_r, len(y)) if not off[n:].any())
    print(f"restart at sample {n_r} after a gap of {gap['samples']} samples ({gap['seconds']:.2f} s); "
          f"outputs within {TRACK_TOL} m of the reference {back - n_r} samples ({back - n_r:.0f} s of plant time) later")
    assert back - n_r <= TRACK_WITHIN
    assert all(e["cleared_s"] is not None for e in s["sensor_faults"])  # no channel excluded for good
    rows = _timing(tmp_path / "restart")
    assert rows[n_r]["restart"] == "server_restart" and all(row["restart"] == "" for i, row in enumerate(rows) if i != n_r)


# --------------------------------------------------------------------------- 2. pacing per sample
PACE_STEPS = 120


@pytest.fixture(scope="module")
def lockstep_J(tmp_path_factory, cache_dir):
    """J of the PLC run in lockstep (its Sim.Step): what a real-time run with no missed sample gives."""
    tmp = tmp_path_factory.mktemp("plc-lockstep")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RKCTL_CACHE_DIR", str(cache_dir))
        with PlcServer(free_port(), X0, U0) as plc:
            assert _connect(tmp, plc.endpoint, "lock", PACE_STEPS, "--lockstep", mapping_data=mapping(lockstep=True)) == 0
    return json.loads((tmp / "lock" / "summary.json").read_text())["rig"]["J_known"]["J"]


def _server_latencies(plc: PlcServer, out: Path) -> tuple[list[dict[str, str]], dict[int, float]]:
    """Per sample the client says it commanded in time: from the PLC's step to the command's arrival, by the PLC's clock [s]."""
    rows = _timing(out)
    col = read_trajectory_csv(out / "trajectory.csv")
    lat, i = {}, 0
    for n, row in enumerate(rows):
        if row["miss"]:
            continue
        u = [col["u.u1"][n], col["u.u2"][n]]
        while i < len(plc.writes) and not np.allclose(plc.writes[i][2], u, rtol=1e-12, atol=0.0):
            i += 1  # a fallback or an abandoned late command
        assert i < len(plc.writes), f"sample {n}: the client wrote {u} in time, the PLC never got it"
        lat[n] = plc.writes[i][0] - plc.step_times[int(row["server_sample"])]
        i += 1
    return rows, lat


@pytest.mark.realtime
def test_a_slow_reply_and_a_slow_plc_cycle_cost_a_sample_not_the_run(tmp_path, lockstep_J):
    """P = 50 ms: one reply 32 ms late, and one PLC cycle 14 ms late (every later step 14 ms later with it).

    Released a quarter period (12.5 ms) after the PLC's step, a client aligned once would from the slow cycle
    on read each sample 1.5 ms before the PLC steps, so its commands would land one step late for the rest
    of the run, with nothing reported; re-aligned at every sample it loses at most the samples the delays
    touch, says so, and J stays within 2 % of lockstep.
    """
    P, phase, budget = 0.05, 0.25, 0.5
    plc = PlcServer(free_port(), X0, U0, period=P)
    plc.slow_reads, plc.stalls = {30: 0.032}, {70: 0.014}
    with plc:
        assert _connect(tmp_path, plc.endpoint, "slow", PACE_STEPS, "--speed", str(1 / P)) == 0
        rows, lat = _server_latencies(plc, tmp_path / "slow")
    rig = json.loads((tmp_path / "slow" / "summary.json").read_text())["rig"]
    J = rig["J_known"]["J"]
    late = [n for n, v in lat.items() if v > (phase + budget) * P + 1e-3]
    ks = [int(r["server_sample"]) for r in rows]
    tail = [b - a for a, b in zip(ks[80:], ks[81:]) if a >= 0 and b >= 0]
    print(f"slow reply + slow cycle at P = 50 ms: J = {J:.4f} vs lockstep {lockstep_J:.4f} ({100 * (J / lockstep_J - 1):+.2f} %), "
          f"misses {rig['misses']}, repeated samples {rig['repeated_samples']}, latency median {rig['latency_ms']['median']:.1f} ms "
          f"p99 {rig['latency_ms']['p99']:.1f} ms max {rig['latency_ms']['max']:.1f} ms; by the PLC's clock max {1e3 * max(lat.values()):.1f} ms")
    assert not late, f"commands the client counted in time that reached the PLC after their deadline: {late}"
    assert rig["deadline_misses"] >= 1  # the slow reply's sample, at least, is reported
    assert set(tail) == {1}  # long after the slow cycle: one PLC step per sample, none read twice, none skipped
    assert abs(J / lockstep_J - 1) <= 0.02


LOADED_STEPS = 60


@pytest.mark.realtime
def test_on_a_loaded_machine_every_late_command_is_counted(tmp_path):
    """A busy loop on one of the two cores: whatever the client manages, every command it counts in time reached the PLC in time.

    The PLC's own clock is the judge: for each sample the client did not report as a miss, the command it
    wrote arrived within (phase + budget)·P of the PLC's step of the values it was computed from.
    """
    P, phase, budget = 0.05, 0.25, 0.5
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"])]
    try:
        with PlcServer(free_port(), X0, U0, period=P) as plc:
            assert _connect(tmp_path, plc.endpoint, "loaded", LOADED_STEPS, "--speed", str(1 / P)) == 0
            rows, lat = _server_latencies(plc, tmp_path / "loaded")
    finally:
        for h in hogs:
            h.kill()
            h.wait(10)
    rig = json.loads((tmp_path / "loaded" / "summary.json").read_text())["rig"]
    J = rig["J_known"]["J"]
    late = [n for n, v in lat.items() if v > (phase + budget) * P + 1e-3]
    assert rig["latency_ms"]["median"] is not None
    print(f"loaded machine at P = 50 ms ({LOADED_STEPS} samples): J = {J:.4f}, "
          f"{rig['deadline_misses']} misses {rig['misses']}, latency median {rig['latency_ms']['median']:.1f} ms "
          f"p99 {rig['latency_ms']['p99']:.1f} ms; by the PLC's clock max {1e3 * max(lat.values()):.1f} ms over {len(lat)} samples in time")
    assert not late, f"commands the client counted in time that reached the PLC after their deadline: {late}"
    assert sum(rig["misses"].values()) == sum(1 for r in rows if r["miss"])  # the summary counts what timing.csv shows
    assert len(lat) + sum(1 for r in rows if r["miss"]) == LOADED_STEPS


# --------------------------------------------------------------------------- 4. connect-time checks, integer and scaled tags
def test_every_mapped_node_is_checked_before_the_first_sample(tmp_path, capsys):
    """A misconfigured PLC: read-only pump tags, a text tag mapped as a level, a level in cm mapped as m, a Double as the counter."""
    bad = mapping()
    bad["measurements"] = {"m1": "s=Tank1.Level", "m2": "s=Plant.Name", "m3": {"node": "s=Tank3.Level", "unit": "cm"}}
    bad["outputs"] = {"y1": {"node": "s=Tank1.Level", "unit": "cm"}}
    bad["sample"] = "s=Tank3.Level"
    with PlcServer(free_port(), X0, U0, period=0.05, pumps_writable=False, extra_tags=True) as plc:
        assert _connect(tmp_path, plc.endpoint, "bad", 20, "--speed", "20", mapping_data=bad) == 2
        assert not plc.writes
    lines = capsys.readouterr().err.strip().splitlines()
    assert all(line.startswith(f"rkctl: error: {plc.endpoint}: ") for line in lines), lines
    text = "\n".join(lines)
    expected = [
        "measurements.m1 (ns=2;s=Tank1.Level): the server's EngineeringUnits say 'cm', the mapping expects 'm'",
        "measurements.m2 (ns=2;s=Plant.Name): holds String, not a number",
        "sample (ns=2;s=Tank3.Level): holds Double; a sample counter must be an integer",
        "inputs.u1 (ns=2;s=Pump1.Flow): the node may not write it",
        "inputs.u2 (ns=2;s=Pump2.Flow): the node may not write it",
    ]
    for e in expected:
        assert e in text, (e, text)
    assert len(lines) == 7  # the five above and both inputs' "this session may not write it"


def test_int32_tags_in_mm_and_ml_per_s_are_converted_and_quantised_levels_are_not_stuck(tmp_path):
    """Int32 levels in mm (quantised to 1 mm = 1e-3 m, ten times the declared noise) and Int32 pumps in ml/s, in lockstep."""
    with PlcServer(free_port(), X0, U0, level_type="Int32", pump_type="Int32") as plc:
        assert _connect(tmp_path, plc.endpoint, "int", 150, "--lockstep", mapping_data=mapping("Int32", lockstep=True)) == 0
        raw = [w[2] for w in plc.writes]
    s = json.loads((tmp_path / "int" / "summary.json").read_text())
    rig = s["rig"]
    assert rig["quantisation"] == [pytest.approx(1e-3)] * 3
    assert rig["fdi_stuck_rule"].startswith("off (fdi_flat = 0): m1 is quantised to 0.001")
    assert not [e for e in s["sensor_faults"] if e["state"] == "stuck"]
    assert raw and all(abs(1e6 * v - round(1e6 * v)) < 1e-6 for u in raw for v in u)  # whole ml/s on the PLC
    col = read_trajectory_csv(tmp_path / "int" / "trajectory.csv")
    assert np.all(np.abs(col["m.m1"] * 1000 - np.round(col["m.m1"] * 1000)) < 1e-9)  # levels read as whole mm
    err = np.abs(col["y.y1"][120:] - col["r.y1"][120:])
    print(f"Int32 PLC: J over known samples {rig['J_known']['J']:.4f}; |y1 - r1| after 120 s <= {err.max():.4f} m")
    assert err.max() < 0.01
