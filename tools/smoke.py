"""Smoke test of an installed rkctl (make matrix runs it on every supported Python, from the manylinux wheel).

Run in an empty folder with the interpreter whose rkctl is under test:

    python tools/smoke.py [RESULT.json]

It checks, as a new user would from the wheel: ``rkctl.load`` of a shipped
model; ``rkctl run`` in the fused and the object mode (the same J to the last
bit); ``rkctl export-c`` built with its Makefile and its example tracking;
``rkctl fmu`` validated by FMPy; a 2-worker ``rkctl sweep`` on Dask. Every
step is timed; the result (Python version, steps, seconds, pass/fail) goes to
RESULT.json. Exit status 1 on the first failure.
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

STEPS: list[tuple[str, float, str]] = []  # (name, seconds, "ok" or the failure)


def rkctl(*args: str) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "rkctl", *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise AssertionError(f"rkctl {' '.join(args)} -> {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    return proc


def check_load() -> None:
    import rkctl as pkg

    source = Path(__file__).resolve().parent.parent / "rkctl"
    assert Path(pkg.__file__).resolve().parent != source, f"rkctl imported from the checkout, not the wheel: {pkg.__file__}"
    assert "site-packages" in Path(pkg.__file__).parts, pkg.__file__
    k = pkg.load("tts")
    x, y = k.step([0.29, 0.14, 0.1429], [7.5e-5, 1.7e-5], [0.52])
    assert len(x) == 3 and abs(y[0] - x[0]) < 1e-15
    assert "quadruple_tank" in pkg.available_models()


def check_runs() -> None:
    js = {}
    for mode in ("fused", "object"):
        out = rkctl("run", "--controller", "narma-l2", "--case", "noise", "--steps", "300", "--mode", mode, "--out", f"run-{mode}",
                    "--no-plots", "--quiet")
        assert "J = " in out.stdout, out.stdout
        js[mode] = json.loads(Path(f"run-{mode}/summary.json").read_text())["J"]
    assert js["fused"] == js["object"], js  # the fused C step and the objects: the same run to the last bit


def check_export_c() -> None:
    rkctl("export-c", "--plant", "tts", "--out", "exported")
    subprocess.run(["make", "-s", "-C", "exported"], check=True, capture_output=True)
    ex = subprocess.run(["./exported/build/host-double/example"], check=True, capture_output=True, text=True).stdout
    err = float(re.search(r"settled relative error \(max over reference segments\): (\S+)", ex).group(1))
    assert err < 1e-2, ex


def check_fmu() -> None:
    from fmpy.validation import validate_fmu

    rkctl("fmu", "--plant", "tts", "--out", "fmus")
    fmus = sorted(Path("fmus").glob("*.fmu"))
    assert len(fmus) == 2, fmus
    for fmu in fmus:
        problems = validate_fmu(str(fmu))
        assert problems == [], (fmu.name, problems)


def check_sweep() -> None:
    proc = rkctl("sweep", "--seeds", "0:4", "--steps", "150", "--case", "noise", "--workers", "2", "--chunk-size", "2",
                 "--out", "sweep", "--quiet")
    assert "4 runs in 2 chunks (2 run, 0 cached)" in proc.stdout, proc.stdout
    assert "8787" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    rows = Path("sweep/results.csv").read_text().splitlines()
    assert len(rows) == 5, rows


def main() -> int:
    result = Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else None
    t_all = time.perf_counter()
    ok = True
    for name, fn in (("load", check_load), ("run fused + object", check_runs), ("export-c + make", check_export_c),
                     ("fmu + FMPy validate", check_fmu), ("sweep, 2 workers", check_sweep)):
        t0 = time.perf_counter()
        try:
            fn()
            STEPS.append((name, time.perf_counter() - t0, "ok"))
        except Exception as exc:  # noqa: BLE001 - report which step failed and go on to the record
            STEPS.append((name, time.perf_counter() - t0, f"FAILED: {' '.join(str(exc).split())[:500]}"))
            ok = False
            break
        print(f"smoke: {name}: ok ({STEPS[-1][1]:.1f} s)", flush=True)
    import rkctl as pkg

    doc = {"python": platform.python_version(), "rkctl": pkg.__version__, "ok": ok, "seconds": time.perf_counter() - t_all,
           "steps": [{"name": n, "seconds": s, "result": r} for n, s, r in STEPS], "cwd": os.getcwd()}
    if result is not None:
        result.parent.mkdir(parents=True, exist_ok=True)
        result.write_text(json.dumps(doc, indent=1) + "\n")
    if not ok:
        print(f"smoke: {STEPS[-1][0]}: {STEPS[-1][2]}", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
