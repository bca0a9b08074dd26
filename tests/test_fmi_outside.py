"""FMUs as they come: a plant FMU rkctl did not write (pythonfmu, its own RK4, levels in cm, no start-state
parameters), FMU archives that must not be unpacked, and rkctl's own FMUs under FMPy's defaults."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from rkctl.cli import main  # noqa: E402
from rkctl.studies.results import read_trajectory_csv  # noqa: E402

#: The plant, written for pythonfmu alone: three tanks (Table 1 values), levels in cm, pump flows in m^3/s.
TANKS = '''
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class tankplant(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.pump1 = self.pump2 = 0.0
        self.level1, self.level2, self.level3 = 20.0, 10.0, 12.0  # its own initial state [cm]
        self.register_variable(Real("pump1", causality=Fmi2Causality.input))
        self.register_variable(Real("pump2", causality=Fmi2Causality.input))
        for i in (1, 2, 3):
            self.register_variable(Real(f"level{i}", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        h = [self.level1 / 100, self.level2 / 100, self.level3 / 100]
        n = max(1, int(round(step_size / 0.05)))
        for _ in range(n):
            h = rk4(h, (self.pump1, self.pump2), step_size / n)
        self.level1, self.level2, self.level3 = (100 * v for v in h)
        return True


def rhs(h, u):
    c = 5e-5 * math.sqrt(2 * 9.81)
    root = lambda d: math.copysign(math.sqrt(abs(d)), d)
    q13, q32 = 0.52 * c * root(h[0] - h[2]), 0.55 * c * root(h[2] - h[1])
    q10, q20, q30 = (a * c * math.sqrt(max(x, 0.0)) for a, x in ((0.26, h[0]), (0.28, h[1]), (0.45, h[2])))
    return [(u[0] - q13 - q10) / 0.0154, (u[1] + q32 - q20) / 0.0154, (q13 - q32 - q30) / 0.0154]


def rk4(h, u, dt):
    k1 = rhs(h, u)
    k2 = rhs([a + dt / 2 * b for a, b in zip(h, k1)], u)
    k3 = rhs([a + dt / 2 * b for a, b in zip(h, k2)], u)
    k4 = rhs([a + dt * b for a, b in zip(h, k3)], u)
    return [min(max(a + dt / 6 * (b + 2 * c + 2 * d + e), 0.0), 0.6) for a, b, c, d, e in zip(h, k1, k2, k3, k4)]
'''


def _rewrite(src: Path, dst: Path, edit=None, extra: dict | None = None) -> Path:
    """A copy of the FMU archive ``src``: each member through ``edit(name, data)``, then the ``extra`` members (name -> bytes)."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zo:
        for item in zi.infolist():
            data = zi.read(item)
            zo.writestr(item, edit(item.filename, data) if edit else data)
        for name, data in (extra or {}).items():
            zo.writestr(zipfile.ZipInfo(name), data, compress_type=zipfile.ZIP_DEFLATED)
    return dst


@pytest.fixture(scope="module")
def tank_fmus(tmp_path_factory) -> dict[str, Path]:
    """The pythonfmu plant as built (no units declared), and with its levels declared in cm (modelDescription edited)."""
    d = tmp_path_factory.mktemp("pythonfmu")
    (d / "tankplant.py").write_text(TANKS)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(d / "tankplant.py"), "-d", str(d)], check=True, timeout=60,
                   capture_output=True)
    plain = d / "tankplant.fmu"

    def declare_cm(name: str, data: bytes) -> bytes:
        if name != "modelDescription.xml":
            return data
        text = data.decode()
        text = text.replace("<ModelVariables>", '<UnitDefinitions><Unit name="cm"><BaseUnit m="1" factor="0.01"/></Unit></UnitDefinitions>\n'
                            "\t<ModelVariables>", 1)
        for i in (1, 2, 3):
            head = f'<ScalarVariable name="level{i}"'
            at = text.index(head)
            real = text.index("<Real", at)
            text = text[:real] + '<Real unit="cm"' + text[real + len("<Real"):]
        return text.encode()

    return {"plain": plain, "cm": _rewrite(plain, d / "tank_cm.fmu", declare_cm)}


def _run(tmp: Path, fmu: Path, mapping: dict, name: str, steps: int = 120) -> int:
    (tmp / f"{name}.json").write_text(json.dumps(mapping))
    return main(["run", "--plant", "tts", "--controller", "gpc", "--case", "nominal", "--steps", str(steps), "--plant-fmu", str(fmu),
                 "--fmu-map", str(tmp / f"{name}.json"), "--out", str(tmp / name), "--no-plots", "--quiet"])


_NAMES = {"inputs": {"u1": "pump1", "u2": "pump2"}, "outputs": {"y1": "level1", "y2": "level2"},
          "measurements": {"m1": "level1", "m2": "level2", "m3": "level3"}}


def test_a_plant_fmu_in_cm_without_start_states_runs_from_its_own_state(tank_fmus, tmp_path, capsys):
    """Declared cm converted to the model's m; no x0.* parameters: the FMU's own initial state (20, 10, 12 cm), said on the
    first attempt, the estimate from the first readings; the same run with the mapping's scale on the undeclared FMU."""
    assert _run(tmp_path, tank_fmus["cm"], _NAMES, "cm") == 0
    err = capsys.readouterr().err
    assert "rkctl: note: FMU tank_cm.fmu has no start-state parameter for x0.h1, x0.h2, x0.h3: it runs from its own initial state" in err
    s = json.loads((tmp_path / "cm" / "summary.json").read_text())
    assert len(s["plant_notes"]) == 1 and "own initial state" in s["plant_notes"][0]
    col = read_trajectory_csv(tmp_path / "cm" / "trajectory.csv")
    assert [col[f"m.m{i}"][0] for i in (1, 2, 3)] == pytest.approx([0.20, 0.10, 0.12], abs=1e-12)  # cm read as m
    assert [col[f"x_hat.h{i}"][0] for i in (1, 2, 3)] == [col[f"m.m{i}"][0] for i in (1, 2, 3)]  # the estimate from the first reading
    err_y = np.abs(col["y.y1"][60:100] - col["r.y1"][60:100])
    print(f"pythonfmu plant in cm from its own state: J = {s['J_track']:.4f} (tracking), |y1 - r1| over 60-100 s <= {err_y.max():.4f} m")
    assert err_y.max() < 0.01
    scaled = {**_NAMES, "outputs": {k: {"name": v, "scale": 0.01} for k, v in _NAMES["outputs"].items()},
              "measurements": {k: {"name": v, "scale": 0.01} for k, v in _NAMES["measurements"].items()}}
    assert _run(tmp_path, tank_fmus["plain"], scaled, "scaled") == 0
    other = read_trajectory_csv(tmp_path / "scaled" / "trajectory.csv")
    assert np.array_equal(other["u.u1"], col["u.u1"]) and np.array_equal(other["y.y2"], col["y.y2"])
    bad = {**_NAMES, "outputs": {"y1": {"name": "level1", "unit": "s"}, "y2": "level2"}}
    assert _run(tmp_path, tank_fmus["plain"], bad, "bad") == 2
    assert "has unit 's', which does not convert to 'm'" in capsys.readouterr().err


@pytest.mark.parametrize("member, why", [("resources/zeros.bin", "compression ratio above 100"), ("/etc/evil", "an absolute path"),
                                         ("resources\\evil.txt", "a backslash"), ("../evil.txt", "a '..' component")])
def test_a_bad_fmu_archive_is_one_line_exit_2_and_leaves_nothing(tank_fmus, tmp_path, monkeypatch, capsys, member, why):
    data = bytes(20 * 2**20) if member.endswith("zeros.bin") else b"x"
    bad = _rewrite(tank_fmus["plain"], tmp_path / "bad.fmu", extra={member: data})
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    assert _run(tmp_path, bad, _NAMES, "out") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rkctl: error: FMU ") and why in err[0], err
    assert not any(scratch.iterdir()) and not (tmp_path / "out").exists()
