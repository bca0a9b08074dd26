"""OPC UA rig: round trip of one sample over loopback, and the largest real-time speed-up without a missed deadline.

The server is ``rkctl plant-server`` in a child process (its own interpreter and
core), the client :class:`rkctl.rig.OpcUaPlant` in this one, on 127.0.0.1.
"""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path

import numpy as np

from rkctl.model.store import load_manifest
from rkctl.rig import OpcUaPlant, RigOptions
from rkctl.rig.connect import run_connected
from tests.rig_helpers import ServerProcess, free_port
from rkctl.runner import RunConfig

#: Speed-ups tried, in order; the search stops at the first one with a missed deadline.
SPEEDS = (50, 100, 150, 200, 300, 400, 800, 1600)
SAMPLES = 300


def _server(tmp: Path, *args: str) -> tuple[ServerProcess, str]:
    endpoint = f"opc.tcp://127.0.0.1:{free_port()}"
    return ServerProcess(["--plant", "tts", "--endpoint", endpoint, "--duration", "300", *args], tmp / "server.log").start(), endpoint


def _pct(v: list[float], q: float) -> float:
    return float(np.percentile(v, q))


def run() -> str:
    man = load_manifest("tts")
    rows = []
    with tempfile.TemporaryDirectory(prefix="rkctl-bench-rig-") as d:
        tmp = Path(d)
        # 1. lockstep round trip without a controller: Read of every value + Write of u + rig.Step
        srv, ep = _server(tmp, "--lockstep")
        try:
            plant = OpcUaPlant(ep, man, list(man.u_nominal), options=RigOptions())
            try:
                u = list(man.u_nominal)
                for _ in range(2000):
                    plant.read()
                    plant.write(u)
            finally:
                plant.close(write_safe=False)
            read = [float(v) for v in plant.timing.rows["read_ms"][100:]]
            write = [float(v) for v in plant.timing.rows["write_ms"][100:]]
            rt = [a + b for a, b in zip(read, write)]
            # 2. the same with the controller in the loop (RK-NARMA-L2, object mode)
            run_ls = run_connected(RunConfig(model="tts", controller="narma-l2", steps=SAMPLES), ep, options=RigOptions(reset=True))
            cyc = [float(v) for v in run_ls.timing["cycle_ms"][1:]]
            J_lock = run_ls.result.summary["J"]
        finally:
            srv.stop()
        # 3. real time: raise the speed until a deadline is missed
        best = None
        for speed in SPEEDS:
            srv, ep = _server(tmp, "--speed", str(speed))
            try:
                r = run_connected(RunConfig(model="tts", controller="narma-l2", steps=SAMPLES), ep, options=RigOptions())
            finally:
                srv.stop()
            s = r.result.summary
            rig = s["rig"]
            misses = rig["deadline_misses"] + rig["lost_samples"]
            J = s["J"] if s["J"] == s["J"] else (rig["J_known"] or {}).get("J", float("nan"))  # a missed read leaves y unknown
            rows.append((speed, 1e3 * man.Ts / speed, misses, rig["misses"], rig["cycle_ms"]["median"], rig["cycle_ms"]["p99"], J / J_lock))
            if misses:
                break
            best = speed
    out = [
        "## OPC UA rig",
        "",
        "`rkctl plant-server` (child process) and `rkctl connect`'s `OpcUaPlant` over 127.0.0.1, no security, TTS.",
        "",
        "Round trip of one lockstep sample without a controller: one Read of every value (measurements, outputs, truth, sample counter)",
        f"+ one Write of u + the `rig.Step` call, {len(rt)} samples:",
        "",
        "| | median [ms] | p99 [ms] |",
        "| --- | ---: | ---: |",
        f"| read | {statistics.median(read):.3f} | {_pct(read, 99):.3f} |",
        f"| write + step | {statistics.median(write):.3f} | {_pct(write, 99):.3f} |",
        f"| **round trip** | **{statistics.median(rt):.3f}** | **{_pct(rt, 99):.3f}** |",
        f"| whole sample with RK-NARMA-L2 (object mode), TTS-A nominal, {SAMPLES} samples | {statistics.median(cyc):.3f} | {_pct(cyc, 99):.3f} |",
        "",
        f"Real time: {SAMPLES} samples of RK-NARMA-L2 on TTS-A nominal at increasing speed-ups (budget: half the period",
        "for read + compute + write); the search stops at the first speed-up with a missed deadline or a lost sample.",
        "",
        "| speed-up | period [ms] | misses | by kind | cycle median [ms] | cycle p99 [ms] | J / J lockstep (known samples) |",
        "| ---: | ---: | ---: | --- | ---: | ---: | ---: |",
    ]
    for speed, period, misses, kinds, med, p99, ratio in rows:
        kind = ", ".join(f"{k} {v}" for k, v in kinds.items() if v) or "-"
        out.append(f"| {speed} | {period:.2f} | {misses} | {kind} | {med:.2f} | {p99:.2f} | {ratio:.3f} |")
    out += ["", f"**Largest speed-up with zero deadline misses: {best if best is not None else 'none of ' + str(SPEEDS)}**"
            + (f" (period {1e3 * man.Ts / best:.2f} ms)." if best else "."), ""]
    return "\n".join(out)


if __name__ == "__main__":
    print(run())
