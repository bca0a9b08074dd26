"""The second shipped plant: Johansson's quadruple-tank process at P−.

References are independent of the plant file: the published numbers are
typed in here from the paper's Tables I and II, and eq. (1) is re-implemented
in NumPy.
"""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

import rkctl
from rkctl.codegen import generate, load_plant
from rkctl.codegen.plants.quadruple_tank import steady_input, steady_state
from rkctl.cli import main
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.sim.simulator import PlantSimulator

#: Johansson (2000), Table I and Table II (operating point P-).
TABLE = {"A1": 28.0, "A2": 32.0, "A3": 28.0, "A4": 32.0, "a1": 0.071, "a2": 0.057, "a3": 0.071, "a4": 0.057,
         "g": 981.0, "k1": 3.33, "k2": 3.35, "gamma1": 0.70, "gamma2": 0.60}
KC = 0.50  # [V/cm]
H_TABLE = [12.4, 12.7, 1.8, 1.4]  # [cm]
V_TABLE = [3.00, 3.00]  # [V]


def qt_rhs(h, v, eps=0.0, **over):
    """Eq. (1) in NumPy [cm/s]; eps > 0 uses the smoothed root d / (d^2 + eps^2)^(1/4)."""
    p = {**TABLE, **over}
    root = (lambda d: d / (d * d + eps * eps) ** 0.25) if eps > 0 else (lambda d: np.sqrt(abs(d)))
    q = [p[f"a{i + 1}"] * np.sqrt(2 * p["g"]) * root(h[i]) for i in range(4)]
    f1, f2 = p["k1"] * v[0], p["k2"] * v[1]
    return np.array([
        (q[2] - q[0] + p["gamma1"] * f1) / p["A1"], (q[3] - q[1] + p["gamma2"] * f2) / p["A2"],
        ((1 - p["gamma2"]) * f2 - q[2]) / p["A3"], ((1 - p["gamma1"]) * f1 - q[3]) / p["A4"],
    ])


def rk4(h, v, dt, n=1, **kw):
    x = np.array(h, float)
    for _ in range(n):
        k1 = qt_rhs(x, v, **kw)
        k2 = qt_rhs(x + dt / n / 2 * k1, v, **kw)
        k3 = qt_rhs(x + dt / n / 2 * k2, v, **kw)
        k4 = qt_rhs(x + dt / n * k3, v, **kw)
        x = x + dt / n / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """The shipped declaration generated afresh (generated/ is committed by the lead)."""
    return generate(load_plant("quadruple_tank"), tmp_path_factory.mktemp("qt"))


@pytest.fixture(scope="module")
def qt(model, cache_dir):
    return rkctl.load(model, cache_dir=cache_dir)


def _run(model, qt, cache_dir, controller="narma-l2", case="nominal", **settings):
    return run_closed_loop(RunConfig(model=str(model), controller=controller, case=case, settings=settings), kernels=qt, cache_dir=cache_dir)


def test_parameters_are_the_published_ones():
    plant = load_plant("quadruple_tank")
    assert plant.nominal == TABLE
    assert (plant.nx, plant.nu, plant.ny, plant.nm) == (4, 2, 2, 2)
    assert list(plant.theta) == ["a1"] and plant.Ts == 1.0 and plant.eps == 0.1
    assert [(s.lo, s.hi) for s in plant.inputs] == [(0.0, 10.0)] * 2
    assert [s.unit for s in plant.outputs] == ["V", "V"] and [s.unit for s in plant.states] == ["cm"] * 4


def test_initial_state_is_the_exact_equilibrium_near_table_II():
    plant = load_plant("quadruple_tank")
    x0 = np.array(plant.scenarios["QT-A"]["x0"])
    assert np.max(np.abs(qt_rhs(x0, V_TABLE))) < 1e-13  # an equilibrium of eq. (1) at v = (3, 3) V
    assert np.max(np.abs(x0 - H_TABLE)) < 0.2  # the table's measured levels, within 0.2 cm
    assert plant.scenarios["QT-A"]["u_init"] == V_TABLE
    np.testing.assert_allclose(plant.scenarios["QT-A"]["reference"]["initial"], KC * x0[:2], rtol=1e-15)
    # the helpers agree with each other and with eq. (1) away from P- too
    h = steady_state(4.0, 2.0, a1=0.06)
    assert np.max(np.abs(qt_rhs(h, [4.0, 2.0], a1=0.06))) < 1e-12
    np.testing.assert_allclose(steady_input(h[0], h[1], a1=0.06), [4.0, 2.0], rtol=1e-12)


def test_kernels_and_simulator_match_numpy(qt, model, cache_dir):
    rng = np.random.default_rng(7)
    sim = PlantSimulator(model, [10, 10, 2, 2], cache_dir=cache_dir)
    for _ in range(6):
        h, v, a1 = rng.uniform([1, 1, 0.3, 0.3], [19, 19, 19, 19]), rng.uniform(0, 10, 2), rng.uniform(0.05, 0.09)
        x_next, y_next = qt.step(h, v, a1)
        ref = rk4(h, v, 1.0, eps=0.1, a1=a1)
        assert np.max(np.abs(x_next - ref)) < 1e-12
        np.testing.assert_allclose(y_next, KC * ref[:2], rtol=1e-14)
        m, H = qt.measure(h, v)
        np.testing.assert_allclose(m, KC * np.asarray(h[:2]), rtol=1e-15)
        np.testing.assert_array_equal(H, KC * np.eye(2, 4))  # h3, h4 are not measured
        sim.reset(list(h))
        np.testing.assert_allclose(sim.make_step(v), rk4(h, v, 1.0, n=400), atol=1e-9)  # exact ODE, 40 sub-steps


def test_one_sample_gain_is_nearly_diagonal(qt):
    """The claim in the plant file: G_ii ~ kc gamma_i k_i Ts / A_i, off-diagonal small."""
    x0 = load_plant("quadruple_tank").x_nominal
    _, dY = qt.predict(x0, V_TABLE, TABLE["a1"], 1)
    G = dY[0]
    np.testing.assert_allclose(np.diag(G), [KC * 0.70 * 3.33 / 28, KC * 0.60 * 3.35 / 32], rtol=0.03)
    assert abs(G[0, 1]) < 0.02 * G[0, 0] and abs(G[1, 0]) < 0.02 * G[1, 1]


def _settled_relative_errors(res, tail=20.0):
    """|mean(r - y)| / r over the last `tail` s before each reference change (and the end)."""
    d, t = res.data, res.data["t"]
    bounds = [*sorted(set(res.scenario.changes)), t[-1] + 1.0]
    out = []
    for b in bounds:
        w = (t >= b - tail) & (t < b)
        out.append(np.abs(np.mean(d["r"][w] - d["y"][w], axis=0)) / np.mean(d["r"][w], axis=0))
    return np.array(out)


@pytest.mark.parametrize("controller", ["narma-l2", "gpc"])
def test_tracks_steps_within_one_percent(model, qt, cache_dir, controller):
    res = _run(model, qt, cache_dir, controller)
    err = _settled_relative_errors(res)
    assert err.shape == (8, 2) and err.max() <= 0.01, err  # the bound; measured ~2e-5
    assert err.max() < 1e-3  # ... and well inside it (smoothing is the only model error)
    u = res.data["u"]
    assert np.all(np.isfinite(u)) and u.min() >= 0.0 and u.max() <= 10.0
    # every step was really tracked: the reference moved by >= 0.5 V and the output followed
    assert np.ptp(res.data["y"][:, 0]) > 1.4 and np.ptp(res.data["y"][:, 1]) > 1.1
    # the EKF reconstructs the two unmeasured upper levels from the model
    t = res.data["t"]
    settled = np.isin(np.floor(t), [c - 1 for c in res.scenario.changes])
    x_err = np.abs(res.data["x_hat"][settled] - res.data["x"][settled])
    assert x_err[:, 2:].max() < 0.05  # [cm]
    assert res.summary["steady_state_error_rel"] <= 0.01 and res.summary["output_units"] == ["V", "V"]


def test_estimator_recovers_a_clogged_outlet(model, qt, cache_dir):
    """param case: a1 steps 0.071 -> 0.060 cm^2 at t = 300 s in the true plant only."""
    res = _run(model, qt, cache_dir, case="param")
    t, th, tt = res.data["t"], res.data["theta_hat"][:, 0], res.data["theta_true"][:, 0]
    assert tt[0] == 0.071 and tt[-1] == 0.060
    assert np.max(np.abs(th[t < 300] - 0.071)) < 5e-5  # measured 1.9e-5 (the smoothing)
    late = t >= 400  # 100 s after the change
    assert np.max(np.abs(th[late] - 0.060)) / 0.060 < 0.01  # recovered within 1 %
    assert abs(th[-1] - 0.060) / 0.060 < 1e-3
    assert _settled_relative_errors(res).max() <= 0.01  # and the loop still tracks


def test_estimator_recovers_from_a_wrong_initial_guess(model, qt, cache_dir):
    res = _run(model, qt, cache_dir, theta0=[0.085])
    th, t = res.data["theta_hat"][:, 0], res.data["t"]
    assert th[0] == 0.085
    assert np.max(np.abs(th[t >= 100] - 0.071)) / 0.071 < 0.01


def test_cli_run_and_reproduce_on_the_new_plant(model, tmp_path, cache_dir, monkeypatch, capsys):
    """`rkctl run --plant DIR` and `rkctl reproduce --plant DIR` on the new plant."""
    monkeypatch.setenv("RKCTL_CACHE_DIR", str(cache_dir))
    out = tmp_path / "run"
    assert main(["run", "--plant", str(model), "--controller", "gpc", "--case", "noise", "--steps", "300", "--out", str(out), "--quiet", "--no-plots"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["model"] == "quadruple_tank" and s["scenario"] == "QT-A" and s["steps"] == 300 and s["settings"]["R"] == [0.05**2, 0.05**2]
    rep = tmp_path / "rep"
    assert main(["reproduce", "--plant", str(model), "--out", str(rep), "--steps", "250", "--family-seeds", "2", "--quiet"]) == 0
    tables = (rep / "tables.md").read_text()
    assert "model `quadruple_tank`, scenario QT-A" in tables and "paper" not in tables.lower()
    for case in ("nominal", "noise", "param"):
        assert f"| {case} |" in tables
        for ctrl in ("narma-l2", "gpc"):
            assert (rep / f"{ctrl}_{case}_tracking.png").stat().st_size > 10_000
    assert (rep / "narma-l2_times.png").is_file() and not list(rep.glob("fig*"))
    assert "J = " in capsys.readouterr().out


def test_generated_c_is_deterministic_strict_and_prefixed(model, tmp_path, cc):
    again = generate(load_plant("quadruple_tank"), tmp_path)
    files = sorted(p.name for p in model.iterdir())
    assert files == sorted(p.name for p in again.iterdir())
    assert all((model / f).read_bytes() == (again / f).read_bytes() for f in files)
    for src in sorted(model.glob("*.c")):
        obj = tmp_path / (src.name + ".o")
        proc = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c", str(src), "-o", str(obj)], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        nm = shutil.which("nm")
        if nm:
            names = subprocess.run([nm, "-g", "--defined-only", str(obj)], capture_output=True, text=True, check=True).stdout.split()[2::3]
            assert names and all(n.startswith("quadruple_tank_") for n in names), names
