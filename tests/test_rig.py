"""Real rigs over OPC UA: plant-server + connect on 127.0.0.1, every test bounded in time.

Servers run as child processes (``rkctl plant-server``, :class:`rig_helpers.ServerProcess`)
on free loopback ports, each with ``--duration`` as a safety net and ended in a
``finally``; clients run in-process (``rkctl.cli.main``) unless the test needs
to signal them. Certificates are made at test time in a temporary folder.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("asyncua")

from rkctl.cli import main  # noqa: E402
from rkctl.cli.connect import start_note  # noqa: E402
from rkctl.model.store import load_manifest  # noqa: E402
from rkctl.plant import PlantError  # noqa: E402
from rkctl.rig.quality import classify  # noqa: E402
from rkctl.rig.mapping import default_mapping, parse_mapping  # noqa: E402
from rig_helpers import ServerProcess, free_port  # noqa: E402
from rkctl.studies.results import read_trajectory_csv  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
STEPS = 300


def _server(tmp: Path, cache_dir: Path, *args: str, name: str = "server") -> tuple[ServerProcess, str]:
    port = free_port()
    endpoint = f"opc.tcp://127.0.0.1:{port}"
    proc = ServerProcess(["--endpoint", endpoint, "--duration", "120", *args], tmp / f"{name}.log",
                         env={"RKCTL_CACHE_DIR": str(cache_dir)}, ready_timeout=60)
    return proc.start(), endpoint


@pytest.fixture(autouse=True)
def _shared_cache(monkeypatch, cache_dir):
    monkeypatch.setenv("RKCTL_CACHE_DIR", str(cache_dir))


@pytest.fixture(scope="module", autouse=True)
def _collect_garbage():
    """asyncua's clients leave reference cycles behind; collect them here, not inside a later test's memory window (test_soak)."""
    yield
    import gc

    gc.collect()


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


# --------------------------------------------------------------------------- lockstep: identical to rkctl run
@pytest.fixture(scope="module")
def lockstep(tmp_path_factory, cache_dir):
    """A lockstep tts server; the narma-l2 and gpc runs over it (the second after rig.Reset) and rkctl run's."""
    tmp = tmp_path_factory.mktemp("lockstep")
    srv, endpoint = _server(tmp, cache_dir, "--plant", "tts", "--lockstep")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RKCTL_CACHE_DIR", str(cache_dir))
        try:
            _lockstep_runs(tmp, endpoint)
        finally:
            srv.stop()
    return tmp, endpoint


def _lockstep_runs(tmp: Path, endpoint: str) -> None:
    for i, ctrl in enumerate(("narma-l2", "gpc")):
        args = ["connect", endpoint, "--plant", "tts", "--controller", ctrl, "--case", "nominal", "--steps", str(STEPS),
                "--out", str(tmp / f"rig-{ctrl}"), "--no-plots", "--quiet"] + (["--reset"] if i else [])
        assert main(args) == 0
        assert main(["run", "--plant", "tts", "--controller", ctrl, "--case", "nominal", "--steps", str(STEPS),
                     "--out", str(tmp / f"run-{ctrl}"), "--no-plots", "--quiet"]) == 0
    # the same server through a mapping file, as a real server would be named: explicit namespace URIs, a channel it lacks
    ns = "nsu=urn:rkctl:rig:tts;"
    mapping = {"namespace": "urn:rkctl:rig:tts",
               "inputs": {"u1": "s=inputs.u1", "u2": {"node": ns + "s=inputs.u2", "scale": 1.0, "offset": 0.0}},
               "measurements": {"m1": "s=measurements.m1", "m2": ns + "s=measurements.m2", "m3": None},
               "outputs": {"y1": "s=outputs.y1", "y2": "s=outputs.y2"},
               "step": {"object": "s=rig", "method": "s=rig.Step"}, "sample": "s=rig.sample"}
    (tmp / "map.json").write_text(json.dumps(mapping))
    assert main(["connect", endpoint, "--plant", "tts", "--controller", "gpc", "--steps", "50", "--mapping", str(tmp / "map.json"),
                 "--lockstep", "--out", str(tmp / "mapped"), "--no-plots", "--quiet"]) == 0
    (tmp / "probes.json").write_text(json.dumps(asyncio.run(_probe_access(endpoint))))


async def _probe_access(endpoint: str) -> dict:
    """What a plain asyncua client may do on the default plant-server: anonymous, then as the run's owner (its token file)."""
    from asyncua import Client, ua

    from rkctl.rig.protocol import OWNER, token_path

    ns = "urn:rkctl:rig:tts"
    out: dict = {}

    async def attempt(key, coro):
        try:
            res = await coro
            out[key] = ["ok", res]
        except ua.UaStatusCodeError as exc:
            out[key] = ["refused", type(exc).__name__]

    async with Client(endpoint, timeout=5) as c:  # anonymous
        idx = await c.get_namespace_index(ns)
        u1, rig = c.get_node(f"ns={idx};s=inputs.u1"), c.get_node(f"ns={idx};s=rig")
        out["anon_u1"] = await u1.read_value()
        await attempt("anon_write", u1.write_value(ua.DataValue(ua.Variant(5e-5, ua.VariantType.Double))))
        await attempt("anon_step", rig.call_method(f"{idx}:Step"))
        await attempt("anon_reset", rig.call_method(f"{idx}:Reset"))
        out["anon_u1_after"] = await u1.read_value()
    c = Client(endpoint, timeout=5)
    c.set_user(OWNER)
    c.set_password(token_path(endpoint).read_text().strip())
    async with c:
        idx = await c.get_namespace_index(ns)
        u1, rig = c.get_node(f"ns={idx};s=inputs.u1"), c.get_node(f"ns={idx};s=rig")
        await attempt("owner_write", u1.write_value(ua.DataValue(ua.Variant(5e-5, ua.VariantType.Double))))
        for key, v in (("owner_nan", float("nan")), ("owner_high", 1.0), ("owner_negative", -1.0)):
            await attempt(key, u1.write_value(ua.DataValue(ua.Variant(v, ua.VariantType.Double))))
        out["owner_u1_after"] = await u1.read_value()
        n0 = await c.get_node(f"ns={idx};s=rig.sample").read_value()
        await attempt("step3", rig.call_method(f"{idx}:Step", ua.Variant(3, ua.VariantType.Int64)))
        await attempt("step0", rig.call_method(f"{idx}:Step", ua.Variant(0, ua.VariantType.Int64)))
        await attempt("step_text", rig.call_method(f"{idx}:Step", ua.Variant("three", ua.VariantType.String)))
        out["n0"] = n0
    return out


@pytest.mark.parametrize("ctrl", ["narma-l2", "gpc"])
def test_lockstep_equals_rkctl_run(lockstep, ctrl):
    tmp, _ = lockstep
    rig, run = read_trajectory_csv(tmp / f"rig-{ctrl}" / "trajectory.csv"), read_trajectory_csv(tmp / f"run-{ctrl}" / "trajectory.csv")
    assert len(rig["t"]) == len(run["t"]) == STEPS
    assert set(rig) == set(run)
    keys = [k for k in run if k[0] in "uym" or k.startswith(("theta", "x_hat", "share", "du", "ustar"))]
    assert {"u.u1", "u.u2", "y.y1", "y.y2", "theta_hat.az13"} <= set(keys)
    diff = {k: float(np.max(np.abs(rig[k] - run[k]))) for k in keys}
    assert max(diff.values()) <= 1e-12, diff
    s_rig, s_run = _summary(tmp / f"rig-{ctrl}"), _summary(tmp / f"run-{ctrl}")
    assert s_rig["complete"] and abs(s_rig["J"] - s_run["J"]) <= 1e-12
    rig_s = s_rig["rig"]
    assert rig_s["mode"] == "lockstep" and rig_s["deadline_misses"] == 0 and rig_s["lost_samples"] == 0
    timing = (tmp / f"rig-{ctrl}" / "timing.csv").read_text().splitlines()
    assert timing[0].split(",")[:7] == ["n", "release_s", "start_late_ms", "read_ms", "compute_ms", "write_ms", "cycle_ms"]
    assert len(timing) == STEPS + 1


def test_connect_says_whether_the_plant_started_from_its_start(lockstep):
    """The first run meets a fresh server (sample 0), the second resets it, the third (mapped) neither: the server had
    advanced STEPS samples under the gpc run, and the summary and the note say the run started from where that left it."""
    tmp, _ = lockstep
    first, reset, mapped = (_summary(tmp / name)["rig"]["start"] for name in ("rig-narma-l2", "rig-gpc", "mapped"))
    assert first == {"reset": False, "server_sample": 0, "from_start": True}
    assert reset == {"reset": True, "server_sample": 0, "from_start": True}
    assert mapped == {"reset": False, "server_sample": STEPS, "from_start": False}
    assert start_note(first) == start_note(reset) == ""
    assert start_note(mapped).startswith(f"the plant was not reset: it had run {STEPS} samples before this run")
    assert "nothing tells" in start_note({"reset": False, "server_sample": None, "from_start": None})


def test_a_mapping_file_names_the_nodes(lockstep):
    tmp, _ = lockstep
    s = _summary(tmp / "mapped")
    assert s["complete"] and s["rig"]["mapping"].endswith("map.json") and s["rig"]["mode"] == "lockstep"
    assert s["rig"]["dropouts"]["absent"] == 50
    assert s["J"] is None and s["rig"]["J_known"]["samples"] == 48  # no true theta mapped: J of eq. 45 over what is known
    col = read_trajectory_csv(tmp / "mapped" / "trajectory.csv")
    assert np.isnan(col["m.m3"]).all() and np.isfinite(col["m.m1"]).all() and np.isfinite(col["y.y1"]).all()


def test_anonymous_sessions_only_read_and_written_inputs_are_checked(lockstep):
    """The default plant-server: an anonymous asyncua client reads but cannot write an input, Step or Reset; the run's
    owner (its token file) can, and a NaN or out-of-range value is refused with BadOutOfRange and not stored; Step(n) works."""
    p = json.loads((lockstep[0] / "probes.json").read_text())
    assert p["anon_write"] == ["refused", "BadUserAccessDenied"] and p["anon_u1_after"] == p["anon_u1"]
    assert p["anon_step"] == ["refused", "BadUserAccessDenied"] and p["anon_reset"] == ["refused", "BadUserAccessDenied"]
    assert p["owner_write"][0] == "ok"
    assert p["owner_nan"] == p["owner_high"] == p["owner_negative"] == ["refused", "BadOutOfRange"]
    assert p["owner_u1_after"] == 5e-5  # the refused values were not stored
    assert p["step3"] == ["ok", p["n0"] + 3]
    assert p["step0"] == ["refused", "BadOutOfRange"] and p["step_text"] == ["refused", "BadInvalidArgument"]


def test_unreachable_server_and_bad_endpoint_are_one_line_errors(capsys, tmp_path):
    port = free_port()
    t0 = time.monotonic()
    assert main(["connect", f"opc.tcp://127.0.0.1:{port}", "--plant", "tts", "--controller", "gpc", "--steps", "5",
                 "--connect-timeout", "0.5", "--out", str(tmp_path / "a"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rkctl: error: cannot connect to opc.tcp://127.0.0.1:") and "\n" not in err
    assert time.monotonic() - t0 < 10
    assert main(["connect", "http://127.0.0.1:1", "--plant", "tts", "--controller", "gpc", "--out", str(tmp_path / "b")]) == 2
    assert "ENDPOINT: expected opc.tcp://" in capsys.readouterr().err


# --------------------------------------------------------------------------- real time at speed 50
@pytest.fixture(scope="module")
def realtime(tmp_path_factory, cache_dir):
    tmp = tmp_path_factory.mktemp("realtime")
    srv, endpoint = _server(tmp, cache_dir, "--plant", "tts", "--speed", "50", "--watchdog", "0.5")
    yield tmp, endpoint
    srv.stop()


@pytest.mark.realtime
def test_real_time_at_speed_50_tracks_like_lockstep(realtime, lockstep):
    tmp, endpoint = realtime
    out = tmp / "rt"
    t0 = time.monotonic()
    assert main(["connect", endpoint, "--plant", "tts", "--controller", "narma-l2", "--steps", str(STEPS), "--out", str(out),
                 "--no-plots", "--quiet"]) == 0
    wall = time.monotonic() - t0
    s = _summary(out)
    rig = s["rig"]
    assert rig["mode"] == "realtime" and rig["period_s"] == pytest.approx(0.02)
    assert wall >= STEPS * 0.02 * 0.95  # paced by the clock, not as fast as possible
    J_lock = _summary(lockstep[0] / "rig-narma-l2")["J"]
    misses = rig["deadline_misses"]
    # a sample whose read missed its deadline has no true outputs: J (null then) over the samples that have them
    J = s["J"] if s["J"] is not None else rig["J_known"]["J"]
    print(f"real time x50: J = {J:.4f} (lockstep {J_lock:.4f}, ratio {J / J_lock:.3f}), {misses} deadline misses "
          f"{rig['misses']}, cycle median {rig['cycle_ms']['median']:.2f} ms p99 {rig['cycle_ms']['p99']:.2f} ms")
    assert s["complete"] and s["samples"] == STEPS
    assert sum(rig["misses"].values()) == misses + rig["lost_samples"]
    assert rig["lost_samples"] == 0
    assert J <= 2 * J_lock
    col = read_trajectory_csv(out / "trajectory.csv")
    # the samples without true outputs are exactly those whose read was missed (how many depends on the machine's load:
    # the rates under load are measured by the rig benchmark, not here)
    assert int(np.sum(~np.isfinite(col["y.y1"]))) == sum(rig["misses"][k] for k in ("late", "read", "link"))


def test_another_plant_on_the_server_is_a_one_line_error(realtime, capsys, tmp_path):
    _, endpoint = realtime
    assert main(["connect", endpoint, "--plant", "quadruple_tank", "--controller", "gpc", "--steps", "5", "--out", str(tmp_path / "q")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"rkctl: error: {endpoint} has no namespace urn:rkctl:rig:quadruple_tank: it is not an rkctl plant-server serving "
                   "'quadruple_tank' (for a real server's own node ids give --mapping FILE)")


def test_a_missed_deadline_holds_the_last_good_command(realtime):
    """A budget of 0.1 % of the period (20 µs) no sample can meet: the TTS holds its last good command (none yet: u_init)."""
    tmp, endpoint = realtime
    out = tmp / "miss"
    assert main(["connect", endpoint, "--plant", "tts", "--controller", "gpc", "--steps", "20", "--budget", "0.001",
                 "--out", str(out), "--no-plots", "--quiet"]) == 0
    s = _summary(out)
    assert s["rig"]["fallback"] == "hold" and s["rig"]["lost_connection"] == "safe"
    assert s["rig"]["deadline_misses"] == 20 and s["rig"]["fallback_samples"] == 20
    u_init = json.loads((REPO / "generated" / "tts" / "manifest.json").read_text())["scenarios"]["TTS-A"]["u_init"]
    col = read_trajectory_csv(out / "trajectory.csv")
    assert np.all(col["u.u1"] == u_init[0]) and np.all(col["u.u2"] == u_init[1])


def test_a_client_that_stops_talking_gets_the_safe_input_from_the_server(realtime):
    """The server's watchdog (--watchdog 0.5): a command, then silence: the TTS's safe input (pumps off) within 0.5 s + one check.

    After the real-time runs on this server: it leaves the plant draining (the x50 run must start at x0, as lockstep does).
    """
    from asyncua import Client, ua

    from rkctl.rig.protocol import OWNER, token_path

    _, endpoint = realtime

    async def silent_client() -> tuple[float, list]:
        c = Client(endpoint, timeout=5)
        c.set_user(OWNER)
        c.set_password(token_path(endpoint).read_text().strip())
        async with c:
            idx = await c.get_namespace_index("urn:rkctl:rig:tts")
            nodes = [c.get_node(f"ns={idx};s=inputs.u{i}") for i in (1, 2)]
            for nd in nodes:
                await nd.write_value(ua.DataValue(ua.Variant(5e-5, ua.VariantType.Double)))
            t0 = time.monotonic()
            while time.monotonic() - t0 < 5:
                values = [await nd.read_value() for nd in nodes]
                if values == [0.0, 0.0]:
                    return time.monotonic() - t0, values
                await asyncio.sleep(0.01)
            return math.inf, values

    elapsed, values = asyncio.run(silent_client())
    print(f"watchdog 0.5 s: safe input on the server {elapsed:.3f} s after the last command")
    assert values == [0.0, 0.0] and 0.5 <= elapsed <= 0.5 + 0.3


def test_a_busy_port_and_an_open_address_are_one_line_errors(realtime, capsys):
    _, endpoint = realtime
    assert main(["plant-server", "--plant", "tts", "--endpoint", endpoint, "--duration", "5"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rkctl: error: --endpoint: cannot listen on 127.0.0.1:") and "\n" not in err and "Traceback" not in err
    assert main(["plant-server", "--plant", "tts", "--endpoint", "opc.tcp://192.0.2.1:4840", "--duration", "5"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("rkctl: error: --endpoint: 192.0.2.1 is not a loopback address: serving the plant beyond this machine needs "
                   "--security encrypt and --users (or --insecure to serve it unprotected)")


def test_a_missed_deadline_sends_the_safe_input_where_declared(tmp_path, cache_dir):
    """The quadruple tank declares "safe" for missed deadlines: with no command in time, the pumps go off."""
    srv, endpoint = _server(tmp_path, cache_dir, "--plant", "quadruple_tank", "--speed", "50")
    try:
        out = tmp_path / "safe"
        assert main(["connect", endpoint, "--plant", "quadruple_tank", "--controller", "narma-l2", "--steps", "15",
                     "--budget", "0.001", "--out", str(out), "--no-plots", "--quiet"]) == 0
    finally:
        srv.stop()
    s = _summary(out)
    assert s["rig"]["fallback"] == "safe" and s["rig"]["fallback_samples"] == 15
    col = read_trajectory_csv(out / "trajectory.csv")
    assert np.all(col["u.v1"] == 0.0) and np.all(col["u.v2"] == 0.0)


# --------------------------------------------------------------------------- server killed and restarted
@pytest.mark.realtime
def test_server_killed_and_restarted(tmp_path, cache_dir):
    steps = 500
    srv, endpoint = _server(tmp_path, cache_dir, "--plant", "tts", "--speed", "50", name="first")
    out = tmp_path / "kill"
    env = {**os.environ, "RKCTL_CACHE_DIR": str(cache_dir)}
    client = subprocess.Popen([sys.executable, "-m", "rkctl", "connect", endpoint, "--plant", "tts", "--controller", "narma-l2",
                               "--steps", str(steps), "--out", str(out), "--no-plots", "--give-up", "60"],
                              stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    second = None
    try:
        time.sleep(2.5)  # ~100 samples of 20 ms after the client's imports
        srv.kill()
        second = ServerProcess(srv.args, tmp_path / "second.log", env={"RKCTL_CACHE_DIR": str(cache_dir)}).start()
        stdout, stderr = client.communicate(timeout=90)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait(10)
        srv.kill()
        if second is not None:
            second.stop()
    assert client.returncode == 0, stderr
    assert "Traceback" not in stderr and "connection lost" in stderr
    s = _summary(out)
    rig = s["rig"]
    assert s["complete"] and s["samples"] == steps
    assert rig["reconnects"] == 1 and len(rig["gaps"]) == 1, rig["gaps"]
    gap = rig["gaps"][0]
    first, last = gap["first_sample"], gap["last_sample"]
    print(f"server killed: gap of {gap['samples']} samples ({gap['seconds']:.2f} s) from sample {first}; J over known samples "
          f"{rig['J_known']['J']:.4f}")
    assert 0 < first < last < steps - 1
    col = read_trajectory_csv(out / "trajectory.csv")
    timing = (out / "timing.csv").read_text().splitlines()
    head = timing[0].split(",")
    rows = [dict(zip(head, line.split(","))) for line in timing[1:]]
    # the sample the connection broke on already gets the lost-connection fallback, the safe input (pumps off), and every sample of the gap
    assert col["u.u1"][first] == 0.0 and col["u.u2"][first] == 0.0 and rows[first - 1]["link"] == "1"
    assert all(rows[n]["miss"] == "link" and rows[n]["fallback"] == "1" for n in range(first, last + 1))
    assert np.all(np.isnan(col["m.m1"][first: last + 1]))
    # after the gap the measurements are back (a few may be late or stale while the restarted server warms up)
    assert np.mean(np.isfinite(col["m.m1"][last + 1:])) > 0.9
    # control resumed: the restarted plant (back at x0) is read and driven again
    assert rows[last + 1]["link"] == "1" and int(rows[last + 1]["server_sample"]) < int(rows[first - 1]["server_sample"]) + gap["samples"]
    assert np.any(col["u.u1"][last + 1:] > 0)
    # the restarted server is another plant (back at x0): said so, and the estimate started again from its measurements
    assert s["plant_changed"] is True and [r["reason"] for r in rig["restarts"]] == ["server_restart"]
    n_r = rig["restarts"][0]["sample"]
    assert n_r > last and rows[n_r]["restart"] == "server_restart"
    assert abs(col["x_hat.h1"][-1] - col["y.y1"][-1]) < 5e-3 and all(e["cleared_s"] is not None for e in s["sensor_faults"])


# --------------------------------------------------------------------------- Ctrl-C
def test_ctrl_c_writes_the_safe_input_and_complete_files(tmp_path, cache_dir):
    srv, endpoint = _server(tmp_path, cache_dir, "--plant", "tts", "--speed", "20")
    out = tmp_path / "int"
    env = {**os.environ, "RKCTL_CACHE_DIR": str(cache_dir)}
    client = subprocess.Popen([sys.executable, "-m", "rkctl", "connect", endpoint, "--plant", "tts", "--controller", "narma-l2",
                               "--steps", "1000", "--out", str(out), "--no-plots"],
                              stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and "running" not in (client.stderr.readline() or "running"):
            pass
        time.sleep(1.0)
        client.send_signal(signal.SIGINT)
        stdout, stderr = client.communicate(timeout=30)
        from rkctl.rig import OpcUaPlant, RigOptions

        probe = OpcUaPlant(endpoint, load_manifest("tts"), [0.0, 0.0], options=RigOptions(connect_timeout=5))
        try:
            held = probe.command_on_server()
        finally:
            probe.close(write_safe=False)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait(10)
        srv.stop()
    assert client.returncode == 130, stderr
    assert "Traceback" not in stderr and "safe input written" in stderr
    s = _summary(out)
    assert s["complete"] is False and 5 <= s["samples"] < 1000 and s["rig"]["safe_input_written"] is True
    col = read_trajectory_csv(out / "trajectory.csv")
    assert len(col["t"]) == s["samples"]
    assert len((out / "timing.csv").read_text().splitlines()) == s["samples"] + 1
    assert held == [0.0, 0.0]  # the plant was left at the TTS's safe input


# --------------------------------------------------------------------------- security
@pytest.fixture(scope="module")
def secure(tmp_path_factory, cache_dir):
    from rkctl.rig.certs import make_pair

    tmp = tmp_path_factory.mktemp("secure")
    certs = make_pair(tmp / "pki")
    (tmp / "users").write_text("operator:correct horse\n")
    (tmp / "good.pw").write_text("correct horse\n")
    (tmp / "bad.pw").write_text("battery staple\n")
    srv, endpoint = _server(tmp, cache_dir, "--plant", "tts", "--lockstep", "--security", "encrypt", "--certificate", str(certs["server_cert"]),
                            "--private-key", str(certs["server_key"]), "--users", str(tmp / "users"))
    yield tmp, endpoint, certs
    srv.stop()


def _secure_args(tmp: Path, endpoint: str, certs: dict, password: str, out: str) -> list[str]:
    return ["connect", endpoint, "--plant", "tts", "--controller", "narma-l2", "--steps", "25", "--out", str(tmp / out), "--no-plots", "--quiet",
            "--security", "encrypt", "--certificate", str(certs["client_cert"]), "--private-key", str(certs["client_key"]),
            "--user", "operator", "--password-file", str(tmp / password)]


def test_encrypted_endpoint_with_password_works(secure):
    tmp, endpoint, certs = secure
    assert main(_secure_args(tmp, endpoint, certs, "good.pw", "ok")) == 0
    s = _summary(tmp / "ok")
    assert s["complete"] and s["rig"]["security"] == "encrypt" and s["rig"]["user"] == "operator"


def test_wrong_password_and_plain_session_are_refused_in_one_line(secure, capsys):
    tmp, endpoint, certs = secure
    t0 = time.monotonic()
    assert main(_secure_args(tmp, endpoint, certs, "bad.pw", "refused")) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"rkctl: error: {endpoint} refused user 'operator' (BadUserAccessDenied): wrong user name or password"
    assert time.monotonic() - t0 < 15  # refused at once, not retried
    assert main(["connect", endpoint, "--plant", "tts", "--controller", "gpc", "--out", str(tmp / "plain"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"rkctl: error: {endpoint} offers no unencrypted endpoint") and "\n" not in err


# --------------------------------------------------------------------------- pieces
def test_dropouts_status_timestamp_and_value():
    from asyncua import ua

    ref = default_mapping(load_manifest("tts")).nodes("measurements")[0]
    now = 1.0e9
    import datetime

    def dv(v, status=ua.StatusCodes.Good, age=0.0):
        ts = datetime.datetime.fromtimestamp(now - age, datetime.timezone.utc)
        return ua.DataValue(ua.Variant(v, ua.VariantType.Double if v is not None else ua.VariantType.Null), StatusCode=ua.StatusCode(status),
                            SourceTimestamp=ts)

    assert classify(dv(0.3), ref, now, 0.1)[:2] == (0.3, "ok")
    assert classify(dv(0.3, age=0.2), ref, now, 0.1)[1] == "stale"
    assert classify(dv(0.3, age=0.2), ref, now, None)[1] == "ok"
    assert classify(dv(0.3, ua.StatusCodes.BadSensorFailure), ref, now, 0.1)[1] == "status"
    assert classify(dv(0.3, ua.StatusCodes.UncertainLastUsableValue), ref, now, 0.1)[1] == "status"
    assert classify(dv(float("inf")), ref, now, 0.1)[1] == "value"
    assert classify(None, None, now, 0.1)[1] == "absent"
    v, why, _ = classify(dv(0.3), ref, now, 0.1)
    assert math.isfinite(v) and why == "ok"


def test_mapping_file_is_checked_with_the_key_named(tmp_path):
    man = load_manifest("tts")
    good = {"namespace": "urn:x", "inputs": {"u1": "s=P1", "u2": {"node": "ns=3;s=P2", "scale": 1e-6}},
            "measurements": {"m1": "s=L1", "m2": "i=17", "m3": None}, "max_age": 2.0}
    m = parse_mapping(good, man, "map.json")
    assert m.nodes("measurements")[2] is None and m.nodes("inputs")[1].to_server(2e-6) == pytest.approx(2.0)
    assert m.nodes("outputs") == () and m.max_age == 2.0
    bad = [
        ({**good, "inputs": {"u1": "s=P1"}}, r"map.json: inputs.u2: missing"),
        ({**good, "measurements": {"m1": "s=L1", "m2": "s=L2", "m3": None, "m4": "s=L4"}}, r"measurements.m4: not one of the measurements"),
        ({**good, "inputs": {"u1": "s=P1", "u2": None}}, r"inputs.u2: an input needs a writable node"),
        ({**good, "inputs": {"u1": "Pump1", "u2": "s=P2"}}, r"inputs.u1.node: expected a node id text"),
        ({**good, "inputs": {"u1": {"node": "s=P1", "scale": 0}, "u2": "s=P2"}}, r"inputs.u1.scale: must not be 0"),
        ({**good, "max_age": -1}, r"max_age: expected a number of seconds > 0"),
        ({**good, "colour": 1}, r"unknown key\(s\) colour"),
        ({"inputs": good["inputs"]}, r"measurements: required"),
    ]
    for data, msg in bad:
        with pytest.raises(ValueError, match=msg):
            parse_mapping(data, man, "map.json")
    f = tmp_path / "m.json"
    f.write_text("{not json")
    assert main(["connect", "opc.tcp://127.0.0.1:1", "--plant", "tts", "--controller", "gpc", "--mapping", str(f), "--out", str(tmp_path / "o"),
                 "--connect-timeout", "0.2"]) == 2


def test_safety_declaration_is_validated_and_typed():
    from rkctl.codegen.validate_data import check_safety
    from rkctl.codegen import load_plant

    tts = load_plant("tts")
    man = load_manifest("tts")
    assert man.safety is not None and man.safety.u_safe == (0.0, 0.0)
    assert (man.safety.fallback, man.safety.lost_connection) == ("hold", "safe")
    qt = load_manifest("quadruple_tank").safety
    assert (qt.fallback, qt.lost_connection) == ("safe", "safe")
    import dataclasses

    for safety, msg in [({"fallback": "off", "u_safe": [0, 0]}, r"^safety.fallback: must be 'safe'"),
                        ({"fallback": "safe"}, r"^safety.u_safe: required"),
                        ({"fallback": "safe", "u_safe": [0.0, 1.0]}, r"^safety.u_safe: u2 = 1.0 \[m\^3/s\] lies outside its bounds"),
                        ({"fallback": "safe", "u_safe": [0.0]}, r"^safety.u_safe: has 1 entries, expected 2"),
                        ({"fallback": "hold", "u_safe": [0, 0], "lost_connection": "off"}, r"^safety.lost_connection: must be"),
                        ({"fallback": "hold", "u_safe": [0, 0], "when": 1}, r"^safety: unknown key\(s\) when")]:
        with pytest.raises(PlantError, match=msg):
            check_safety(dataclasses.replace(tts, safety=safety))
    assert check_safety(dataclasses.replace(tts, safety={})) is None
    assert check_safety(dataclasses.replace(tts, safety={"fallback": "hold", "u_safe": [0, 0]}))["lost_connection"] == "hold"


def test_lockstep_with_a_sensor_fault_and_the_fused_step_equals_rkctl_run(tmp_path, cache_dir):
    """--fault on the server: the dropped-out sensor is published Bad, read as NaN, skipped by the EKF, as in rkctl run."""
    steps, fault = 200, ["--fault", "dropout_h1", "--fault-time", "100"]
    srv, endpoint = _server(tmp_path, cache_dir, "--plant", "tts", "--lockstep", *fault)
    try:
        assert main(["connect", endpoint, "--plant", "tts", "--controller", "gpc", "--steps", str(steps), "--mode", "fused",
                     "--out", str(tmp_path / "rig"), "--no-plots", "--quiet"]) == 0
    finally:
        srv.stop()
    assert main(["run", "--plant", "tts", "--controller", "gpc", "--case", "nominal", "--steps", str(steps), "--mode", "fused", *fault,
                 "--out", str(tmp_path / "run"), "--no-plots", "--quiet"]) == 0
    rig, run = read_trajectory_csv(tmp_path / "rig" / "trajectory.csv"), read_trajectory_csv(tmp_path / "run" / "trajectory.csv")
    assert np.isnan(rig["m.m1"][100:130]).all() and np.isfinite(rig["m.m1"][:100]).all()
    for k in run:
        if k != "t_ctrl_us":
            assert np.array_equal(rig[k], run[k], equal_nan=True), k
    s = _summary(tmp_path / "rig")
    assert s["rig"]["dropouts"]["status"] == 30 and s["rejected_measurements"] == _summary(tmp_path / "run")["rejected_measurements"]


class _FlakyPlant:
    """A PlantIO around the simulator whose actuator applies ``u_safe`` on every third sample, and which stops at sample 7."""

    def __init__(self, inner, u_safe):
        self.inner, self.u_safe, self.Ts, self.n = inner, list(u_safe), inner.Ts, 0

    @property
    def t(self):
        return self.inner.t

    def read(self):
        from rkctl.sim.plant_io import PlantStopped

        if self.n == 7:
            raise PlantStopped("gone")
        return self.inner.read()

    def write(self, u):
        self.n += 1
        if self.n % 3 == 0:
            self.inner.write(self.u_safe)
            return self.u_safe
        self.inner.write(u)
        return None

    def close(self):
        pass


@pytest.mark.parametrize("mode", ["object", "fused"])
def test_runner_records_the_applied_command_and_a_stopped_plant(kernels, cache_dir, mode):
    from rkctl.runner import ResolvedRun, RunConfig, run_closed_loop

    cfg = RunConfig(model="tts", controller="narma-l2", steps=20, mode=mode)
    man = kernels.manifest
    run = ResolvedRun.resolve(cfg, kernels)
    sc = run.scenario
    plant = _FlakyPlant(run.simulated_plant(cache_dir), [0.0, 0.0])
    res = run_closed_loop(cfg, kernels=kernels, plant=plant, keep_partial=True, cache_dir=cache_dir)
    assert res.summary["complete"] is False and res.summary["samples"] == 7
    u = res.data["u"]
    assert np.all(u[2] == 0.0) and np.all(u[5] == 0.0) and np.all(u[1] > 0)
    # the loop predicted with the applied command: the same run with the override replayed by hand agrees
    from rkctl.loop import ClosedLoop

    loop = ClosedLoop(kernels, "narma-l2", run.settings, x0=sc.x0, u_init=sc.u_init, mode=mode, cache_dir=cache_dir)  # the run's own
    inner = run.simulated_plant(cache_dir)
    for n in range(7):
        rd = inner.read()
        un = loop.step(rd.m, sc.preview(n, loop.K))
        if (n + 1) % 3 == 0:
            loop.override_command([0.0, 0.0])
            un = [0.0, 0.0]
            assert loop.u_prev == [0.0, 0.0]
        inner.write(un)
        assert np.array_equal(u[n], un)
    with pytest.raises(ValueError, match=r"^u: u1 = -1.0"):
        loop.override_command([-1.0, 0.0])


def test_a_restart_starts_the_estimate_again_alike_in_object_and_fused_mode(kernels, cache_dir):
    """ClosedLoop.restart: the next step is a first sample again (x̂ from its measurement, P0, FDI cleared), θ̂ kept; same bits in both modes."""
    from rkctl.loop import ClosedLoop
    from rkctl.settings import Settings
    from rkctl.sim.scenario import scenario_from_manifest

    man = kernels.manifest
    sc = scenario_from_manifest(man)
    loops = {mode: ClosedLoop(kernels, "narma-l2", Settings.resolve(man, {"estimator": "paper"}), x0=sc.x0, u_init=sc.u_init, mode=mode, cache_dir=cache_dir)
             for mode in ("object", "fused")}
    out = {}
    for mode, loop in loops.items():
        us, states = [], []
        for n in range(30):
            m = [0.29, 0.14, 0.143] if n < 15 else [0.15, 0.25, 0.20]  # the plant jumps at sample 15 (restarted elsewhere)
            if n in (8, 9, 10, 11):
                m = [float("nan")] * 3  # a gap: the FDI puts the channels in dropout
            if n == 15:
                theta = loop.theta
                loop.restart()
            us.append(loop.step(m, sc.preview(n, loop.K)))
            if n == 15:
                assert loop.x_hat == m and loop.theta == theta and loop.P == [1e-6 * (i == j) for i in range(3) for j in range(3)]
            states.append([h.state for h in loop.sensor_health])
        assert states[14] == ["dropout"] * 3 and states[15] == ["healthy"] * 3  # cleared by the restart, not by 30 good samples
        out[mode] = us
    assert out["object"] == out["fused"]


def test_library_messages_name_settings_and_the_cli_names_flags():
    """rkctl/rig names its settings (RigOptions.budget); the command line puts its flags in their place."""
    import re

    from rkctl.cli.rig_flags import CONNECT_FLAGS, SERVER_FLAGS, flag_message
    from rkctl.rig import RigOptions, ServerConfig

    with pytest.raises(ValueError, match=r"^RigOptions.budget: expected a fraction"):
        RigOptions(budget=2.0).check()
    with pytest.raises(ValueError, match=r"^ServerConfig.watchdog: expected a number of seconds"):
        ServerConfig(watchdog=-1.0).check()
    assert flag_message("RigOptions.budget: expected a fraction of the sample period in (0, 1], got 2.0", CONNECT_FLAGS) \
        == "--budget: expected a fraction of the sample period in (0, 1], got 2.0"
    assert flag_message("ServerConfig.endpoint: x needs ServerConfig.security encrypt", SERVER_FLAGS) == "--endpoint: x needs --security encrypt"
    flags = re.compile(r"[\"'](?:[^\"']*[\s(])?--[a-z][a-z-]+")  # a CLI flag inside a string literal of the library
    assert flags.search('raise ValueError(f"--speed: expected")') and flags.search('f"(drop --lockstep)"')
    hits = [f"{p.name}:{i}" for p in (REPO / "rkctl" / "rig").glob("*.py") for i, line in enumerate(p.read_text().splitlines(), 1)
            if flags.search(line) and "rkctl plant-server --plant" not in line]
    assert not hits, hits
