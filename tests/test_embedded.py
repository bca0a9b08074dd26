"""The C controller library (embedded/) in closed loop: host, sanitizers, valgrind, emulated Cortex-M4.

The reference is the Python runtime (object mode) on the TTS-A cases; the C
test program simulates the true plant in C (generated tts_plant.c), so a
controller computing a different u would drive the plant elsewhere. Required:
u, θ̂, x̂ within 1e-9 relative over all 1200 samples (measured: bit-equal on
the host and on the emulated Cortex-M4 in double precision).

The Cortex-M4 tests need Debian's gcc-arm-none-eabi, libnewlib-arm-none-eabi
and qemu-system-arm (`make embedded-deps`, which CI runs); they skip, saying
so, only when those are not installed.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from types import SimpleNamespace

import numpy as np
import pytest

import rkctl
from rkctl.codegen import generate
from embedded import harness as H
from rkctl.algebra.fdi import STATES
from rkctl.control.fused import FusedController
from rkctl.metrics import performance_index
from rkctl.settings import Settings
from rkctl.sim.scenario import scenario_from_manifest
from tests.test_fused import _toy_plant

RTOL = 0.0  # bit for bit: docs/embedding.md says so
KEYS = ("u", "x_hat", "theta_hat")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    return tmp_path_factory.mktemp("embedded")


@pytest.fixture(scope="module")
def runs(kernels, cache_dir):
    return H.python_runs(kernels, cache_dir=cache_dir)


@pytest.fixture(scope="module")
def cases(runs, build):
    return H.write_cases(build / "cases.h", runs)


def _scales(kernels):
    """Per-signal scale for the relative deviation near zero (1e-9 of the range)."""
    return {"u": 1e-9 * np.asarray(kernels.u_hi), "x_hat": 1e-12, "theta_hat": 1e-12, "y": 1e-12}


def _assert_matches(kernels, out, runs, what):
    sc = _scales(kernels)
    for r in runs:
        c = H.columns(kernels, out[r.name])
        assert len(c["u"]) == len(r.result.data["u"]) == 1200, r.name
        for key in (*KEYS, "y"):
            dev = H.max_rel_dev(c[key], r.result.data[key], sc[key])
            assert dev <= RTOL, f"{what} {r.name} {key}: {dev:.3g} > {RTOL}"


# ------------------------------------------------------------------ host
def test_library_is_strict_c99_with_wconversion_and_uses_only_math(build):
    """Hand-written parts: -Wall -Wextra -Werror -pedantic -Wconversion, double and float."""
    H.make("check-strict", build)
    allowed = {"tts_ctrl_narma_l2", "tts_ctrl_gpc", "_GLOBAL_OFFSET_TABLE_", "memcpy", "memset",  # GCC may emit mem*
               # the settings struct's generated functions (<model>_ctrl.c, from the settings rows)
               "tts_ctrl_check_params", "tts_ctrl_pack_params", "tts_ctrl_param_error_name"}
    math_fns = {"sqrt", "sqrtf", "fabs", "fabsf", "memcpy", "memset", "_GLOBAL_OFFSET_TABLE_"}
    for obj, ok in (("d.o", allowed), ("f.o", allowed), ("gd.o", math_fns), ("gf.o", math_fns)):
        path = build / "strict" / obj
        undef = subprocess.run(["nm", "-u", str(path)], capture_output=True, text=True, check=True).stdout.split()
        undef = {u for u in undef if u != "U"}
        assert undef <= ok, f"{obj} needs {undef - ok}"
        defined = subprocess.run(["nm", "-g", "--defined-only", str(path)], capture_output=True, text=True, check=True).stdout
        names = [line.split()[-1] for line in defined.splitlines() if line.strip()]
        assert names and all(n.startswith("tts_") for n in names), names


def test_host_closed_loop_matches_python(kernels, build, cases, runs):
    H.make("host", build, cases)
    proc = H.run_host(build / "host" / "closed_loop")
    assert proc.returncode == 0, proc.stderr
    _assert_matches(kernels, H.parse_output(proc.stdout), runs, "host")


def _script(kernels, cache_dir):
    """Bad inputs: dropouts, inf, implausible values, masked channels, NaN and unreachable references."""
    sc = scenario_from_manifest(kernels.manifest)
    # the FDI's outlier gate off: it would exclude the implausible values first (reason "fdi"), and this script is
    # about the EKF's own range and gate checks (the FDI's gate: tests/test_fdi.py)
    st = Settings.resolve(kernels.manifest).replace(gate_sigma=3.0, fdi_gate=math.inf)
    rng = np.random.default_rng(11)
    N, nm = 150, kernels.nm
    m = np.asarray(sc.x0) + rng.normal(0, 0.01, (N, nm))
    r = np.column_stack([0.29 + 0.05 * rng.random(N), 0.14 + 0.03 * rng.random(N)])
    mask = np.ones((N, nm))
    for n in range(N):
        kind = n % 10
        if kind == 1:
            m[n, 0] = math.nan
        elif kind == 2:
            m[n, 1] = math.inf
        elif kind == 3:
            m[n, 2] = -5.0
        elif kind == 4:
            m[n] = math.nan
        elif kind == 5:
            r[n, 0] = math.nan
        elif kind == 6:
            r[n] = [5.0, 5.0]
        elif kind == 7:
            mask[n, 1] = 0.0
        elif kind == 8:
            m[n, 0] += 0.2  # a jump: beyond the 3-sigma gate
    return sc, st, m, r, mask


SENSOR_CODE = {name: code for code, name in enumerate(STATES)}  # RKCTL_SENSOR_*


def _python_script_lines(kernels, sc, st, m, r, mask, controller, cache_dir):
    """The lines of embedded/test/api_check.c, from FusedController: n u x_hat theta flags meas[] held[] sensor[]."""
    f = FusedController(kernels, controller, settings=st, x0=sc.x0, u_init=sc.u_init, cache_dir=cache_dir)
    reason = {"ok": 0, "missing": 1, "range": 2, "gate": 3, "fdi": 4}  # RKCTL_MEAS_*
    lines = []
    for n in range(len(m)):
        f.mask = mask[n].tolist()
        u = f.make_step(m[n].tolist(), r[n].tolist())
        cs, ek, es = f.last, f.ekf_last, f.estimator_last
        flags = (1 * cs.fallback | 2 * cs.ill_conditioned | 4 * any(cs.saturated)
                 | 8 * bool(ek and not all(ek.accepted)) | 16 * bool(es and any(es.held))
                 | 32 * any(v <= lo or v >= hi for v, lo, hi in zip(f.theta, f.c_params()["theta_lo"], f.c_params()["theta_hi"]))
                 | 64 * any(h.state != "healthy" for h in f.sensor_health))
        meas = [reason[w] for w in ek.reason] if ek else [0] * kernels.nm
        held = [int(h) for h in es.held] if es else [0] * kernels.ntheta
        sensor = [SENSOR_CODE[h.state] for h in f.sensor_health]
        lines.append([n, *u, *f.x_hat, *f.theta, flags, *meas, *held, *sensor])
    return np.array(lines)


EXPECTED_INIT = {
    "Q_nan": -10, "Q_indefinite": -10, "Q_asymmetric": -10, "R_zero": -11, "R_negative": -11, "R_nan": -11, "R_inf": -11,
    "P0_indefinite": -12, "P0_nan": -12, "x0_inf": -13,
    "theta_bounds": -14, "theta0_out": -15, "u_bounds": -16, "u_init_out": -17, "meas_range": -18, "gate_negative": -19,
    "mu_zero": -20, "mu_big": -20, "delta_negative": -21, "hold_tol_nan": -22, "lam_zero": -23, "lam_negative": -23, "lam_inf": -23,
    "y_scale_zero": -24, "y_scale_negative": -24, "du_max_nan": -25, "du_max_negative": -25, "theta_hi_nan": -14, "u_hi_inf": -16,
    "gate_nan": -19, "delta_inf": -21, "fdi_k_negative": -26, "fdi_k_inf": -26, "fdi_h_zero": -27, "fdi_h_nan": -27, "fdi_h_inf": 0,
    "fdi_flat_fraction": -28, "fdi_flat_off": 0, "fdi_dropout_zero": -29, "fdi_bias_samples_big": -30, "fdi_recover_nan": -31,
    "fdi_quiet_zero": -32, "fdi_startup_zero": -33, "fdi_tau_zero": -37,
    "fdi_k_large_negative": -34, "fdi_h_large_zero": -35, "fdi_gate_nan": -36,
    "good": 0,
}


@pytest.mark.parametrize("controller", ["narma-l2", "gpc"])
def test_c_api_behaves_as_python_on_bad_inputs(kernels, build, cache_dir, controller):
    """Settings checks, misuse, and a sequence of bad inputs: C lines equal the Python runtime's."""
    sc, st, m, r, mask = _script(kernels, cache_dir)
    f = FusedController(kernels, controller, settings=st, x0=sc.x0, u_init=sc.u_init, cache_dir=cache_dir)
    script = H.write_script(build / f"script-{controller}.h", f.c_params(), m, r, mask, controller == "gpc")
    sub = build / f"api-{controller}"
    H.make("host-api", sub, script=script)
    proc = H.run_host(sub / "host" / "api_check")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[-1] == "done"
    init = {ln.split()[1]: int(ln.split()[2]) for ln in lines if ln.startswith("init ")}
    assert init == EXPECTED_INIT
    misuse = {ln.split()[1]: (int(ln.split()[2]), int(ln.split()[3])) for ln in lines if ln.startswith("misuse ")}
    assert misuse == {"before_init": (-2, 1), "null_y": (-1, 1), "null_r": (-1, 1), "null_u": (-1, 1), "samples": (0, 1)}
    got = np.array([[float(v) for v in ln.split()] for ln in lines if ln[0].isdigit()])
    want = _python_script_lines(kernels, sc, st, m, r, mask, controller, cache_dir)
    np.testing.assert_array_equal(got, want)  # bit for bit, flags and per-channel reasons included
    flags = got[:, 1 + kernels.nu + kernels.nx + kernels.ntheta].astype(int)
    reasons = got[:, 2 + kernels.nu + kernels.nx + kernels.ntheta:][:, : kernels.nm]
    assert (flags & 1).any() and (flags & 4).any() and (flags & 8).any()  # fallback, saturation, rejection happened
    assert {1, 2, 3} <= set(reasons.ravel().astype(int).tolist())  # missing, range and gate all seen
    u = got[:, 1:1 + kernels.nu]
    assert np.all(np.isfinite(u)) and np.all(u >= np.asarray(kernels.u_lo)) and np.all(u <= np.asarray(kernels.u_hi))
    # the same invalid settings are refused by the Python runtime too
    bad = [{"Q": [[1e-8, 0, 0], [0, -1e-8, 0], [0, 0, 1e-8]]}, {"R": [0.0, 1e-8, 1e-8]}, {"R": [-1e-8, 1e-8, 1e-8]}, {"P0": -1e-6}, {"mu": 0.0},
           {"mu": 1.5}, {"lam": [0.0, 1.0]}, {"gate_sigma": -1.0}, {"delta": -1.0}, {"theta0": [99.0]},
           {"fdi_k": -1.0}, {"fdi_k": math.inf}, {"fdi_h": 0.0}, {"fdi_h": math.nan}, {"fdi_flat": 2.5}, {"fdi_dropout": 0},
           {"fdi_bias_samples": 2e9}, {"fdi_recover": math.nan}]
    for over in bad:
        with pytest.raises(ValueError):
            FusedController(kernels, controller, x0=sc.x0, u_init=sc.u_init, cache_dir=cache_dir, **{**st, **over})


def _fdi_script(kernels):
    """Sensor faults on a quiet steady state: a stuck, a biased and a dropped-out channel, each recovering."""
    sc = scenario_from_manifest(kernels.manifest)
    st = Settings.resolve(kernels.manifest).replace(fdi_bias_samples=20, fdi_recover=15)
    rng = np.random.default_rng(5)
    N, nm = 280, kernels.nm
    sd = math.sqrt(st.R[0])
    m = np.asarray(sc.x0) + rng.normal(0, sd, (N, nm))
    # one fault at a time: two at once leave the EKF too few channels to tell an offset from a drifting model
    m[30:60, 0] = m[29, 0]  # stuck: the same reading, bit for bit
    m[100:180, 1] += 50 * sd  # an offset of 50 standard deviations, then gone again
    m[215:221, 2] = math.nan  # dropout
    m[250:255, 2] = m[249, 2]  # flat, but shorter than fdi_flat: no fault
    y0 = [sc.x0[i] for i in range(kernels.ny)]
    r = np.tile(y0, (N, 1))
    mask = np.ones((N, nm))
    mask[260:265, 0] = 0.0  # the application masks a channel meanwhile
    return sc, st, m, r, mask


@pytest.mark.parametrize("controller", ["narma-l2", "gpc"])
def test_c_sensor_fdi_equals_python_sensor_health(kernels, build, cache_dir, controller):
    """Stuck, bias and dropout faults: the library's last.sensor[] and flags equal FusedController.sensor_health, sample by sample."""
    sc, st, m, r, mask = _fdi_script(kernels)
    f = FusedController(kernels, controller, settings=st, x0=sc.x0, u_init=sc.u_init, cache_dir=cache_dir)
    cs = f.c_params()
    assert cs["fdi_bias_samples"] == [20.0]  # eps is not a field: the library sets its own precision's
    script = H.write_script(build / f"fdi-{controller}.h", cs, m, r, mask, controller == "gpc")
    sub = build / f"fdi-{controller}"
    H.make("host-api", sub, script=script)
    proc = H.run_host(sub / "host" / "api_check")
    assert proc.returncode == 0, proc.stderr
    got = np.array([[float(v) for v in ln.split()] for ln in proc.stdout.splitlines() if ln[0].isdigit()])
    want = _python_script_lines(kernels, sc, st, m, r, mask, controller, cache_dir)
    np.testing.assert_array_equal(got, want)  # bit for bit, sensor states, flags and reasons included
    nm, o = kernels.nm, 1 + kernels.nu + kernels.nx + kernels.ntheta
    flags, meas, sensor = got[:, o].astype(int), got[:, o + 1: o + 1 + nm].astype(int), got[:, -nm:].astype(int)
    # the FDI acted as scripted: each fault isolated on its channel, and each channel healthy again at the end
    assert (sensor[45, 0], sensor[110, 1], sensor[218, 2]) == (STATES.index("stuck"), STATES.index("bias"), STATES.index("dropout"))
    assert set(sensor.ravel().tolist()) == {0, 1, 2, 3} and not sensor[-1].any()
    assert not sensor[80:, 0].any() and not sensor[:100, 1].any() and not sensor[240:, 2].any()
    np.testing.assert_array_equal((flags & 64) != 0, sensor.any(axis=1))  # RKCTL_FLAG_SENSOR_FAULT
    # an excluded channel is reported so: stuck, dropout (missing values first) and a bias whose offset is still being estimated
    health = FusedController(kernels, controller, settings=st, x0=sc.x0, u_init=sc.u_init, cache_dir=cache_dir)
    for n in range(len(m)):
        health.mask = mask[n].tolist()
        health.make_step(m[n].tolist(), r[n].tolist())
        for i, h in enumerate(health.sensor_health):
            assert sensor[n, i] == STATES.index(h.state)
            if n > 0 and not h.used:
                assert meas[n, i] in (1, 4), (n, i, h)  # RKCTL_MEAS_MISSING where the value is not finite, else RKCTL_MEAS_FDI
    assert (meas[102:119, 1] == 4).all() and (meas[125:175, 1] == 0).all()  # estimating (excluded by the FDI), then corrected and used


# ------------------------------------------------------------------ safety
def test_sanitizers_address_and_undefined_are_clean(kernels, build, cases, runs, cache_dir):
    H.make("asan", build, cases)
    env = {"ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1:abort_on_error=0", "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
           "PATH": "/usr/bin:/bin"}
    proc = H.run_host(build / "asan" / "closed_loop", env=env)
    assert proc.returncode == 0 and "runtime error" not in proc.stderr and "Sanitizer" not in proc.stderr, proc.stderr[-3000:]
    _assert_matches(kernels, H.parse_output(proc.stdout), runs, "asan")
    sc, st, m, r, mask = _script(kernels, cache_dir)
    f = FusedController(kernels, "narma-l2", settings=st, x0=sc.x0, u_init=sc.u_init, cache_dir=cache_dir)
    script = H.write_script(build / "script-asan.h", f.c_params(), m, r, mask, False)
    H.make("asan-api", build / "api-asan", script=script)
    proc = H.run_host(build / "api-asan" / "asan" / "api_check", env=env)
    assert proc.returncode == 0 and "runtime error" not in proc.stderr and "Sanitizer" not in proc.stderr, proc.stderr[-3000:]


def test_valgrind_memcheck_is_clean(kernels, build, cases, runs):
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind not installed (make embedded-deps installs it)")
    H.make("host", build, cases)
    vg = ["valgrind", "--error-exitcode=99", "--leak-check=full", "--show-leak-kinds=all", "--errors-for-leak-kinds=all"]
    proc = H.run_host(build / "host" / "closed_loop", wrapper=vg)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "ERROR SUMMARY: 0 errors from 0 contexts" in proc.stderr
    assert "All heap blocks were freed" in proc.stderr or "no leaks are possible" in proc.stderr
    _assert_matches(kernels, H.parse_output(proc.stdout), runs, "valgrind")


# ------------------------------------------------------------------ Cortex-M4
@pytest.fixture(scope="module")
def toolchain():
    ok, why = H.toolchain()
    if not ok:
        pytest.skip(why)


def test_cortex_m4_size_report(build, toolchain):
    out = H.make("size", build).stdout
    for variant in ("double", "float"):
        block = out.split(f"casadi_real = {variant}")[1].split("==")[0]
        total = re.search(r"^\s*(\d+)\s+(\d+)\s+(\d+)\s+\d+\s+\w+\s+\(TOTALS\)", block, re.M)
        assert total, block
        assert int(total.group(1)) > 1000 and int(total.group(2)) == 0 and int(total.group(3)) == 0  # code only, no static data
        assert re.search(r"RAM: controller struct \(tts_ctrl, static\) \d+ bytes", block)
        # each step with its CasADi body, inlined or kept as GCC's renamed copy (tts_ctrl_f0.isra.0)
        steps = H.step_listing(block, H.EMBEDDED.parent / "generated" / "tts" / "tts_ctrl.c", ["tts_ctrl_narma_l2", "tts_ctrl_gpc"])
        assert all(flash > 10_000 and stack > 0 for flash, stack in steps.values()), steps


def test_cortex_m4_closed_loop_on_qemu(kernels, build, cases, runs, toolchain):
    """The same closed loop on an emulated Cortex-M4 (mps2-an386): double equals the host; float is close."""
    H.make("host", build, cases)
    host = H.parse_output(H.run_host(build / "host" / "closed_loop").stdout)
    H.make("m4-double", build, cases)
    H.make("m4-float", build, cases)
    with ThreadPoolExecutor(2) as pool:  # the two emulations in parallel (~20 s each)
        procs = dict(zip(("double", "float"), pool.map(lambda v: H.run_qemu(build / f"m4-{v}" / "closed_loop.elf", timeout=900),
                                                         ("double", "float"))))
    for v, p in procs.items():
        assert p.returncode == 0, f"{v}: {p.stderr[-2000:]}"
    double, single = H.parse_output(procs["double"].stdout), H.parse_output(procs["float"].stdout)
    _assert_matches(kernels, double, runs, "cortex-m4 double")
    sc = _scales(kernels)
    for r in runs:
        a, b = H.columns(kernels, double[r.name]), H.columns(kernels, host[r.name])
        for key in KEYS:
            assert H.max_rel_dev(a[key], b[key], sc[key]) <= RTOL, (r.name, key)
        # single precision, at 2x what docs/embedding.md states (7e-5 of the input range, +0.03 % of J; measured 7.05e-5, +0.025 %)
        f, d = H.columns(kernels, single[r.name]), r.result.data
        umax = np.asarray(kernels.u_hi)
        assert np.all(np.isfinite(f["u"])) and np.all(f["u"] >= 0) and np.all(f["u"] <= umax)
        assert np.max(np.abs(f["u"] - d["u"]) / umax) < 1.4e-4, r.name
        J = performance_index(d["r"], f["y"], f["u"], kernels.u_hi, d["theta_true"], f["theta_hat"])["J"]
        assert J == pytest.approx(r.result.summary["J"], rel=6e-4), r.name


def test_c_library_is_generic_in_plant_sizes(build, tmp_path):
    """Another plant (nx=2, nu=ny=nm=1, two θ, H != I, K = 2): the same library, same lines as Python."""
    gen = generate(_toy_plant(), tmp_path / "gen", kmax=3)
    k = rkctl.load(gen, cache_dir=tmp_path / "cache")
    st = Settings.resolve(k.manifest)
    x0, u0 = [0.4, 0.2], [1.2e-4]
    rng = np.random.default_rng(2)
    N = 80
    m = 0.6 + 0.05 * np.sin(0.1 * np.arange(N))[:, None] + 0.001 * rng.normal(size=(N, 1))
    m[::13] = math.nan
    r = np.column_stack([0.42 + 0.02 * rng.random(N), np.full(N, 0.43)])
    r[40] = math.nan
    mask = np.ones((N, 1))
    for controller in ("narma-l2", "gpc"):
        f = FusedController(k, controller, settings=st, x0=x0, u_init=u0, cache_dir=tmp_path / "cache")
        script = H.write_script(build / f"toy-{controller}.h", f.c_params(), m, r, mask, controller == "gpc")
        sub = build / f"toy-{controller}"
        H.make("host-api", sub, script=script, model="toy", generated=gen)
        H.make("check-strict", sub, model="toy", generated=gen)
        proc = H.run_host(sub / "host" / "api_check")
        assert proc.returncode == 0, proc.stderr
        lines = proc.stdout.splitlines()
        init = {ln.split()[1]: int(ln.split()[2]) for ln in lines if ln.startswith("init ")}
        assert init == EXPECTED_INIT
        got = np.array([[float(v) for v in ln.split()] for ln in lines if ln[0].isdigit()])
        want = _python_script_lines(k, SimpleNamespace(x0=x0, u_init=u0), st, m, r, mask, controller, tmp_path / "cache")
        np.testing.assert_array_equal(got, want)
