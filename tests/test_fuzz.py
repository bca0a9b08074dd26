"""Fuzzing: random measurements, references and settings.

Property: whatever the measurements (NaN, inf, huge, negative), references
(zero, negative, huge) and settings, either a ``ValueError`` is raised while
the loop is being set up, or every sample yields a finite command within the
input bounds, a finite state estimate and θ̂ within its bounds. Never an
exception inside the loop.

The generated C kernels get the same kind of inputs in a small harness
compiled with ``-fsanitize=address,undefined`` (any report fails the test).

Examples are derandomised, so CI runs the same examples every time; set
``RKCTL_FUZZ_EXAMPLES=N`` for a longer search.
"""

from __future__ import annotations

import math
import os
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rkctl.estimation.ekf import RKEKF
from rkctl.estimation.estimator import RKEstimator
from rkctl.control.gpc import GPCController
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.runner import RunConfig, run_closed_loop
from tests.reference_tts import UMAX

REPO = Path(__file__).resolve().parent.parent
X0 = [0.29, 0.14, 0.14285482378199055]
U0 = [0.751862559445808e-4, 0.1669449768027751e-4]
LAM = 10 * (1 / 0.0154) ** 2


def fuzz(n: int) -> settings:
    return settings(
        max_examples=int(os.environ.get("RKCTL_FUZZ_EXAMPLES", n)), deadline=None, derandomize=True, database=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large],
    )


SPECIAL = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 1.7976931348623157e308, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, 1e300, -1.0, 0.6, 0.75, -0.15]
wild = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(SPECIAL), st.floats(-1.0, 1.0), st.floats(-1e-3, 1e-3))
level = st.one_of(st.floats(-0.2, 0.8), wild)


def vec(n: int, elem=wild):
    return st.lists(elem, min_size=n, max_size=n)


def _finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


def _within(u, lo, hi) -> bool:
    return all(a <= v <= b for v, a, b in zip(u, lo, hi))


# --------------------------------------------------------------------------- one controller step
@pytest.fixture(scope="module")
def controllers(kernels):
    """One compiled controller per (kind, K, iterations), reset before each use."""
    cache = {}

    def get(kind: str, K: int, iters: int):
        key = (kind, K, iters)
        if key not in cache:
            if kind == "gpc":
                cache[key] = GPCController(kernels, u_init=U0, lam=LAM, horizon=K, iterations=iters)
            else:
                cache[key] = NarmaL2Controller(kernels, u_init=U0, lam=LAM, horizon=K, iterations=iters, expand_about=kind.split(":")[1])
        return cache[key]

    return get


@fuzz(150)
@given(
    kind=st.sampled_from(["narma:zero", "narma:previous", "gpc"]), K=st.integers(1, 5), iters=st.integers(1, 3),
    u_prev=st.tuples(st.floats(0.0, UMAX), st.floats(0.0, UMAX)),
    steps=st.lists(st.tuples(vec(3, level), vec(1, st.one_of(st.floats(0.05, 1.5), wild)), vec(10, st.one_of(st.floats(-0.1, 0.7), wild))), min_size=1, max_size=4),
)
def test_controller_step_always_finite_within_bounds(kernels, controllers, kind, K, iters, u_prev, steps):
    ctrl = controllers(kind, K, iters)
    ctrl.u_prev = list(u_prev)
    for x_hat, theta, r in steps:
        u = ctrl.make_step(x_hat, theta, r[: 2 * K])
        assert _finite(u) and _within(u, kernels.u_lo, kernels.u_hi), (x_hat, theta, r, u)
        last = ctrl.last
        assert last.u == tuple(u) and all(0.0 <= s <= 100.0 for s in last.share if math.isfinite(s))
        if _finite([*x_hat, *theta, *r[: 2 * K]]) and all(abs(v) < 10 for v in [*x_hat, *theta, *r[: 2 * K]]):
            assert not last.fallback  # moderate finite inputs never need the safety net


# --------------------------------------------------------------------------- EKF and estimator
@fuzz(120)
@given(
    zs=st.lists(st.tuples(vec(3, level), vec(3, st.sampled_from([0.0, 1.0, 1.0, 1.0]))), min_size=1, max_size=40),
    u=st.tuples(st.floats(0.0, UMAX), st.floats(0.0, UMAX)), R=st.sampled_from([1e-8, 9e-4]), gate=st.sampled_from([None, 3.0]),
)
def test_ekf_and_estimator_survive_any_measurement(kernels, zs, u, R, gate):
    ekf = RKEKF(kernels, Q=1e-8, R=R, P0=1e-6, x0=X0, gate_sigma=gate)
    est = RKEstimator(kernels, theta0=0.52)
    for z, mask in zs:
        pred = ekf.predict(list(u), est.theta)
        x_hat = ekf.update(z, mask)
        theta = est.update(x_hat, pred.x_pred, pred.dtheta)
        P = ekf.P
        assert _finite(x_hat) and all(-1.0 <= v <= 2.0 for v in x_hat), (z, x_hat)
        assert np.all(np.isfinite(P)) and np.array_equal(P, P.T) and np.linalg.eigvalsh(P).min() > 0
        assert 0.05 <= theta[0] <= 1.5
        reasons = ekf.last.reason
        for zi, mi, why in zip(z, mask, reasons):
            if not math.isfinite(zi) or mi == 0.0:
                assert why == "missing"
            elif not -0.15 <= zi <= 0.75:
                assert why == "range"


@fuzz(200)
@given(x_hat=vec(3), x_pred=vec(3), dtheta=vec(3), theta0=st.floats(0.05, 1.5), mu=st.floats(1e-6, 1.0), delta=st.sampled_from([0.0, 1e-7, 1.0]))
def test_estimator_theta_always_finite_within_bounds(kernels, x_hat, x_pred, dtheta, theta0, mu, delta):
    est = RKEstimator(kernels, theta0=theta0, mu=mu, delta=delta)
    th = est.update(x_hat, x_pred, dtheta)
    assert math.isfinite(th[0]) and 0.05 <= th[0] <= 1.5
    if not _finite([*x_hat, *x_pred, *dtheta]):
        assert th[0] == theta0  # a non-finite input gives a non-finite step, which holds θ̂


def test_estimator_holds_on_nonfinite_step(kernels):
    """NaN or inf in the residual leaves θ̂ unchanged (it used to become NaN or jump to a bound)."""
    for bad in (math.nan, math.inf, -math.inf):
        est = RKEstimator(kernels, theta0=0.6)
        assert est.update([bad, 0.1, 0.1], [0.1, 0.1, 0.1], [-0.01, 0.0, 0.01]) == [0.6]
        assert est.update([0.1, 0.1, 0.1], [0.1, 0.1, 0.1], [bad, 0.0, 0.01]) == [0.6]


# --------------------------------------------------------------------------- the closed-loop runner
extreme = st.sampled_from([*SPECIAL, 1e-200, 1e200, 1e-30, 1e30, 1e-24, 1e6])
_SETTING = {
    "lam": st.one_of(st.floats(1e-3, 1e9), extreme, wild, vec(2, st.floats(1e-3, 1e9)), vec(3, st.floats(1.0, 10.0)), st.just("abc")),
    "Q": st.one_of(st.floats(1e-14, 1e-3), extreme, wild, vec(3, st.one_of(st.floats(1e-12, 1e-4), extreme))),
    "R": st.one_of(st.floats(1e-14, 1e-2), extreme, wild, vec(3, st.one_of(st.floats(1e-12, 1e-2), extreme)), vec(2, st.floats(1e-8, 1e-6))),
    "P0": st.one_of(st.floats(1e-12, 1e-2), extreme, wild),
    "theta0": st.one_of(st.floats(-1.0, 2.0), extreme, wild, vec(2, st.floats(0.1, 1.0))),
    "mu": st.one_of(st.floats(0.0, 1.5), extreme, wild),
    "delta": st.one_of(st.floats(0.0, 1e3), extreme, wild),
    "hold_tol": st.one_of(st.floats(0.0, 1.0), extreme, wild),
    "horizon": st.integers(-1, 7),
    "iterations": st.integers(-1, 4),
    "gate_sigma": st.one_of(st.none(), st.floats(1e-3, 100.0), wild),
    "expand_about": st.sampled_from(["zero", "previous", "sideways"]),
}


@st.composite
def run_settings(draw):
    keys = draw(st.lists(st.sampled_from(sorted(_SETTING)), max_size=4, unique=True))
    return {k: draw(_SETTING[k]) for k in keys}


@st.composite
def corruption(draw, steps: int):
    """Sample -> {channel: value}: the measurements the loop will see instead of the sensor's."""
    events = draw(st.lists(st.tuples(st.integers(0, steps - 1), st.integers(0, 2), level), max_size=60))
    bursts = draw(st.lists(st.tuples(st.integers(0, steps - 1), st.integers(1, 40), st.integers(0, 2), st.sampled_from([math.nan, math.inf, 1e300, -1.0, 0.0])), max_size=3))
    out: dict[int, dict[int, float]] = {}
    for n, ch, v in events:
        out.setdefault(n, {})[ch] = v
    for n0, length, ch, v in bursts:
        for n in range(n0, min(n0 + length, steps)):
            out.setdefault(n, {})[ch] = v
    return out


_NO_DATA = object()  #: stands for st.data() in the explicit @example cases (no corruption)


class Injector:
    """A sensor fault that replaces readings per sample, and remembers how far the loop got."""

    def __init__(self, table: dict[int, dict[int, float]], Ts: float):
        self.table, self.Ts, self.latest = table, Ts, -1.0

    def __call__(self, t: float, values: list[float]) -> list[float]:
        self.latest = max(self.latest, t)
        row = self.table.get(int(round(t / self.Ts)))
        if row:
            values = list(values)
            for ch, v in row.items():
                values[ch] = v
        return values


def _check_run(res, kernels) -> None:
    d = res.data
    assert np.all(np.isfinite(d["u"])) and np.all(d["u"] >= np.array(kernels.u_lo)) and np.all(d["u"] <= np.array(kernels.u_hi))
    assert np.all(np.isfinite(d["x_hat"])) and np.all(np.isfinite(d["y"])) and np.all(np.isfinite(d["x"]))
    th = d["theta_hat"]
    assert np.all(np.isfinite(th)) and np.all(th >= 0.05) and np.all(th <= 1.5)


@fuzz(100)
@given(data=st.data(), controller=st.sampled_from(["narma-l2", "gpc"]), case=st.sampled_from(["nominal", "noise", "param"]),
       steps=st.integers(3, 150), seed=st.integers(0, 3), tuning=run_settings(), mode=st.sampled_from(["object", "object", "fused"]))
@example(data=_NO_DATA, controller="narma-l2", case="noise", steps=120, seed=0, tuning={"P0": 1.7e308}, mode="object")  # found by hand: P overflowed, x̂ NaN
@example(data=_NO_DATA, controller="gpc", case="nominal", steps=120, seed=0, tuning={"Q": 1e308}, mode="object")
@example(data=_NO_DATA, controller="narma-l2", case="nominal", steps=120, seed=0, tuning={"P0": 5e-324, "Q": 5e-324, "R": 5e-324}, mode="object")
def test_closed_loop_with_random_measurements_and_settings(kernels, data, controller, case, steps, seed, tuning, mode):
    if mode == "fused" and not kernels.manifest.has_group("controller"):
        mode = "object"  # the model has no fused step (yet)
    inj = Injector(data.draw(corruption(steps)) if data is not _NO_DATA else {}, kernels.Ts)
    cfg = RunConfig(controller=controller, case=case, steps=steps, seed=seed, settings=tuning, mode=mode)
    try:
        res = run_closed_loop(cfg, kernels=kernels, sensor_faults=[inj])
    except ValueError as exc:
        assert inj.latest <= 0.0, f"ValueError inside the loop at t = {inj.latest} s: {exc}"
        return
    assert inj.latest == (steps - 1) * kernels.Ts
    _check_run(res, kernels)


reference_value = st.one_of(st.floats(0.01, 0.59), st.sampled_from([0.0, -0.0, -0.1, -1e300, 1e-300, 0.6, 0.61, 1e300, math.nan, math.inf]))


@fuzz(40)
@given(rows=st.lists(st.tuples(st.floats(0.5, 60.0), reference_value, reference_value), min_size=1, max_size=6), controller=st.sampled_from(["narma-l2", "gpc"]))
def test_closed_loop_with_random_references(kernels, tmp_path_factory, rows, controller):
    """References with zero, negative, huge or non-finite values fail at set-up; the others run cleanly."""
    path = tmp_path_factory.mktemp("ref") / "ref.csv"
    t, lines = 0.0, ["t,r1,r2"]
    for dt, r1, r2 in rows:
        lines.append(f"{t!r},{r1!r},{r2!r}")
        t += max(1, round(dt))
    path.write_text("\n".join(lines) + "\n")
    values = [v for _, r1, r2 in rows for v in (r1, r2)]
    ok = all(math.isfinite(v) and 0.6e-6 <= v <= 0.6 for v in values)  # eq. 45: r >= a millionth of the 0.6 m range
    inj = Injector({}, kernels.Ts)
    cfg = RunConfig(controller=controller, case="noise", reference_file=str(path), steps=int(t) + 30)
    if not ok:
        with pytest.raises(ValueError, match=r"reference"):
            run_closed_loop(cfg, kernels=kernels, sensor_faults=[inj])
        assert inj.latest < 0.0  # rejected before the plant or the sensors ran
        return
    res = run_closed_loop(cfg, kernels=kernels, sensor_faults=[inj])
    _check_run(res, kernels)


def test_first_measurement_out_of_range_falls_back_to_x0(kernels):
    """A huge first reading (it used to become x̂[0] and poison the EKF with NaN) is replaced by the scenario's x0."""
    inj = Injector({0: {0: 1e300, 1: -5.0, 2: math.nan}}, kernels.Ts)
    res = run_closed_loop(RunConfig(controller="narma-l2", case="nominal", steps=50), kernels=kernels, sensor_faults=[inj])
    np.testing.assert_allclose(res.data["x_hat"][0], res.scenario.x0, rtol=0, atol=0)
    _check_run(res, kernels)
    assert np.max(np.abs(res.data["r"] - res.data["y"])) < 1e-3


# --------------------------------------------------------------------------- generated C under sanitizers
def _harness_source(manifest: dict, headers: list[str]) -> tuple[str, int]:
    """A C99 program calling every kernel (and fused step) on each record of doubles read from stdin."""
    kernels = [*manifest["kernels"].values(), *manifest["plant_kernels"].values(), *manifest.get("controller", {}).get("functions", {}).values()]
    width = max(sum(p["shape"][0] * p["shape"][1] for p in k["inputs"]) for k in kernels)
    out = ["#include <math.h>", "#include <stdio.h>", *[f'#include "{h}"' for h in headers], "", f"#define WIDTH {width}", ""]
    calls = []
    for k in kernels:
        s = k["symbol"]
        n_out = sum(p["shape"][0] * p["shape"][1] for p in k["outputs"])
        out.append(f"static long run_{s}(const casadi_real *in) {{")
        out.append(f"    const casadi_real *arg[{s}_SZ_ARG + 1];")
        out.append(f"    casadi_real *res[{s}_SZ_RES + 1];")
        out.append(f"    casadi_int iw[{s}_SZ_IW + 1];")
        out.append(f"    casadi_real w[{s}_SZ_W + 1];")
        out.append(f"    casadi_real y[{n_out}];")
        out.append("    long bad = 0;")
        out.append("    int i;")
        off = 0
        for i, p in enumerate(k["inputs"]):
            out.append(f"    arg[{i}] = in + {off};")
            off += p["shape"][0] * p["shape"][1]
        off = 0
        for i, p in enumerate(k["outputs"]):
            out.append(f"    res[{i}] = y + {off};")
            off += p["shape"][0] * p["shape"][1]
        out.append(f"    if ({s}(arg, res, iw, w, 0) != 0) return -1;")
        out.append(f"    for (i = 0; i < {n_out}; ++i) bad += !isfinite(y[i]);")
        out.append("    return bad;")
        out.append("}")
        out.append("")
        calls.append(f"run_{s}")
    out += [
        "int main(void) {",
        "    casadi_real rec[WIDTH];",
        "    long records = 0, nonfinite = 0, r;",
        "    while (fread(rec, sizeof(casadi_real), WIDTH, stdin) == WIDTH) {",
        *[f"        if ((r = {c}(rec)) < 0) return 3;\n        nonfinite += r;" for c in calls],
        "        ++records;",
        "    }",
        '    printf("%ld %ld\\n", records, nonfinite);',
        "    return 0;",
        "}",
    ]
    return "\n".join(out) + "\n", width


SANITIZE = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-g", "-O0", "-fno-omit-frame-pointer",
            "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]


@pytest.mark.parametrize("body,report", [
    ("double a[4] = {0}; volatile int i = 4; const double *p = a; printf(\"%g\\n\", p[i]);", "AddressSanitizer: stack-buffer-overflow"),
    ("volatile int x = INT_MAX; printf(\"%d\\n\", x + 1);", "runtime error"),
])
def test_sanitizers_catch_a_planted_bug(cc, tmp_path, body, report):
    """The harness's flags really detect an out-of-bounds read and a signed overflow here."""
    (tmp_path / "bug.c").write_text(f"#include <limits.h>\n#include <stdio.h>\nint main(void) {{ {body} return 0; }}\n")
    done = subprocess.run([cc, *SANITIZE, str(tmp_path / "bug.c"), "-o", str(tmp_path / "bug")], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    run = subprocess.run([str(tmp_path / "bug")], capture_output=True, text=True, timeout=60)
    assert run.returncode != 0 and report in run.stderr


@pytest.fixture(scope="module")
def sanitized_harness(cc, tmp_path_factory):
    import json

    gen = REPO / "generated" / "tts"
    manifest = json.loads((gen / "manifest.json").read_text())
    groups = [g for g in ("kernels", "plant", "controller") if g in manifest["sources"]]  # controller: the fused step, when generated
    if "controller" in groups and "controller" not in manifest:
        groups.remove("controller")
    src, width = _harness_source(manifest, [manifest["sources"][g]["h"] for g in groups])
    d = tmp_path_factory.mktemp("asan")
    (d / "harness.c").write_text(src)
    exe = d / "harness"
    cmd = [cc, *SANITIZE, "-I", str(gen), str(d / "harness.c"), *[str(gen / manifest["sources"][g]["c"]) for g in groups], "-lm", "-o", str(exe)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return exe, width


def _run_harness(harness, records: list[list[float]]) -> tuple[int, int]:
    exe, width = harness
    data = b"".join(struct.pack(f"={width}d", *(list(r) + [0.0] * width)[:width]) for r in records)
    env = dict(os.environ, ASAN_OPTIONS="abort_on_error=0:halt_on_error=1", UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1")
    done = subprocess.run([str(exe)], input=data, capture_output=True, env=env, timeout=60)
    err = done.stderr.decode(errors="replace")
    assert done.returncode == 0 and "runtime error" not in err and "Sanitizer" not in err, err[-3000:]
    n, bad = map(int, done.stdout.split())
    assert n == len(records)
    return n, bad


def test_c_kernels_special_values_under_sanitizers(sanitized_harness):
    """Every special value in every input position (the others nominal), plus all-special records."""
    _, width = sanitized_harness
    nominal = [*X0, *U0, 0.52, 0.55, 0.26, 0.28, 0.45, 0.0154, 5e-5, 9.81, 0.0, 1.0, 1.0]  # x, u, then theta = p[0] = az13, p
    base = (nominal + [0.1] * width)[:width]
    records = [base]
    for i in range(width):
        for v in SPECIAL:
            r = list(base)
            r[i] = v
            records.append(r)
    for v in SPECIAL:
        records.append([v] * width)
    n, bad = _run_harness(sanitized_harness, records)
    assert n == len(records)
    assert bad > 0  # NaN/inf inputs do propagate (the harness really reads the outputs)


@fuzz(25)
@given(batch=st.lists(st.lists(wild, min_size=64, max_size=64), min_size=1, max_size=30))
def test_c_kernels_random_inputs_under_sanitizers(sanitized_harness, batch):
    _run_harness(sanitized_harness, batch)
