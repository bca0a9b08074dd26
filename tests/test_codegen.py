"""Generator output: determinism, standalone strict C, the C example, the build cache."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import rkctl
from rkctl.codegen import generate, load_plant, shipped_plants
from rkctl.model.build import CompilerNotFoundError, build_library
from rkctl.model.manifest import read_manifest
from tests.conftest import GENERATED, REPO

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]


def _tree(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


@pytest.mark.parametrize("name", shipped_plants())
def test_generation_is_deterministic_and_committed_is_current(tmp_path, name):
    plant = load_plant(name)
    a = generate(plant, tmp_path / "a")
    b = generate(plant, tmp_path / "b")
    assert _tree(a) == _tree(b)
    committed = _tree(GENERATED / name)
    fresh = _tree(a)
    stale = sorted(k for k in fresh if committed.get(k) != fresh[k])
    assert not stale, f"generated/{name} is stale ({stale}): run 'make codegen' and commit"
    assert sorted(committed) == sorted(fresh), f"generated/{name} has extra or missing files"


def test_manifest_contract():
    m = read_manifest(GENERATED / "tts")
    raw = m.document
    assert m.model == "tts" and m.Ts == 1.0 and m.eps == 1e-3 and m.kmax == 5
    assert m.theta == ("az13",)
    assert raw["casadi_version"] and raw["content_hash"] == m.verify()
    ks = raw["kernels"]
    assert {"step", "step_jac", "measure", "ekf_predict", *(f"predict_{k}" for k in range(1, 6))} <= set(ks)
    sj = ks["step_jac"]
    assert [p["name"] for p in sj["inputs"]] == ["x", "u", "theta"]
    assert [p["shape"] for p in sj["outputs"]] == [[3, 1], [3, 3], [3, 2], [3, 1]]
    assert sj["inputs"][0]["unit"] == "m" and sj["inputs"][1]["unit"] == "m^3/s"
    assert all(info["symbol"].startswith("tts_") for info in ks.values())
    header = (GENERATED / "tts" / "tts.h").read_text()
    assert "GENERATED FILE - DO NOT EDIT" in header and "make codegen" in header


def test_exported_symbols_are_prefixed(cc, tmp_path):
    for src in ("tts.c", "tts_plant.c"):
        obj = tmp_path / (src + ".o")
        subprocess.run([cc, *STRICT, "-c", str(GENERATED / "tts" / src), "-o", str(obj)], check=True)
        nm = shutil.which("nm")
        if nm is None:
            pytest.skip("nm not available")
        out = subprocess.run([nm, "-g", "--defined-only", str(obj)], capture_output=True, text=True, check=True).stdout
        names = [line.split()[-1] for line in out.splitlines() if line.strip()]
        assert names and all(n.startswith("tts_") for n in names), names


def test_strict_standalone_compile(cc, tmp_path):
    """cc -std=c99 -Wall -Wextra -Werror -pedantic -c generated/tts/*.c, no CasADi anywhere."""
    for src in sorted((GENERATED / "tts").glob("*.c")):
        text = src.read_text()
        assert "casadi.h" not in text and "malloc" not in text
        proc = subprocess.run([cc, *STRICT, "-c", str(src), "-o", str(tmp_path / "x.o")], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        # single precision builds too (embedded targets)
        proc = subprocess.run([cc, *STRICT, "-Dcasadi_real=float", "-c", str(src), "-o", str(tmp_path / "f.o")], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr


def test_c_example_matches_python(cc, tmp_path, kernels):
    exe = tmp_path / "tts_example"
    subprocess.run(
        [cc, *STRICT, "-O2", f"-I{GENERATED / 'tts'}", str(REPO / "examples/c/tts_example.c"), str(GENERATED / "tts/tts.c"), "-lm", "-o", str(exe)],
        check=True,
    )
    x, u, th = [0.31, 0.12, 0.2], [6e-5, 2e-5], 0.47
    out = subprocess.run([str(exe), *map(repr, x + u + [th])], capture_output=True, text=True, check=True).stdout
    rows = {line.split()[0]: np.array([float(v) for v in line.split()[1:]]) for line in out.splitlines()}
    s = kernels.step_jacobians(x, u, th)
    np.testing.assert_array_equal(rows["x_next"], s.x_next)
    np.testing.assert_array_equal(rows["A"], s.A.ravel(order="F"))
    np.testing.assert_array_equal(rows["B"], s.B.ravel(order="F"))
    np.testing.assert_array_equal(rows["dtheta"], s.dtheta.ravel(order="F"))
    Y, dY = kernels.predict(x, u, th, 5)
    np.testing.assert_array_equal(rows["Y5"], Y.ravel())
    assert subprocess.run([str(exe), "1", "2"], capture_output=True).returncode == 2


def test_cache_rebuilds_only_when_hash_changes(tmp_path):
    cache = tmp_path / "cache"
    m = read_manifest(GENERATED / "tts")
    lib1 = build_library(m, cache_dir=cache)
    mtime = lib1.stat().st_mtime_ns
    lib2 = build_library(read_manifest(GENERATED / "tts"), cache_dir=cache)
    assert lib2 == lib1 and lib2.stat().st_mtime_ns == mtime  # no rebuild
    # a model generated with another eps has another hash, hence another library
    other = generate(load_plant("tts"), tmp_path / "gen", eps=2e-3)
    lib3 = build_library(read_manifest(other), cache_dir=cache)
    assert lib3 != lib1 and lib3.is_file()
    k = rkctl.load(other, cache_dir=cache)
    assert k.eps == 2e-3


def test_hand_edited_sources_are_refused(tmp_path):
    copy = tmp_path / "tts"
    shutil.copytree(GENERATED / "tts", copy)
    src = copy / "tts.c"
    src.write_text(src.read_text().replace("a0=arg[0]", "a0=2*arg[0]", 1))
    with pytest.raises(RuntimeError, match="make codegen"):
        rkctl.load(copy, cache_dir=tmp_path / "cache")


def test_missing_compiler_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    with pytest.raises(CompilerNotFoundError, match="C compiler"):
        rkctl.load("tts", cache_dir=tmp_path / "empty-cache")


def test_unknown_model_names_the_argument():
    with pytest.raises(ValueError, match="model: unknown model 'nope'"):
        rkctl.load("nope")


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda k: k.step([0.1, 0.2], [0, 0], 0.5), r"x: expected shape \(3,\)"),
        (lambda k: k.step([0.1, 0.2, 0.1], [0, 0, 0], 0.5), r"u: expected shape \(2,\)"),
        (lambda k: k.step([0.1, float("nan"), 0.1], [0, 0], 0.5), r"x: non-finite value nan in h2 \[m\]"),
        (lambda k: k.step_jacobians([0.1, 0.2, 0.1], [0, float("inf")], 0.5), r"u: non-finite value inf in u2 \[m\^3/s\]"),
        (lambda k: k.step([0.1, 0.2, 0.1], [0, 0], [0.5, 0.1]), r"theta: expected shape \(1,\)"),
        (lambda k: k.predict([0.1, 0.2, 0.1], [0, 0], 0.5, 6), r"K: prediction horizon must be an integer in 1..5"),
        (lambda k: k.predict([0.1, 0.2, 0.1], [0, 0], 0.5, 0), r"K: prediction horizon"),
        (lambda k: k.step("abc", [0, 0], 0.5), r"x: expected 3 numbers"),
    ],
)
def test_bad_arguments_raise_value_error(kernels, call, match):
    with pytest.raises(ValueError, match=match):
        call(kernels)


def test_codegen_cli_theta_subset(tmp_path):
    """Which parameters form theta is chosen at generation time."""
    out = generate(load_plant("tts"), tmp_path, theta=["az13", "az32"], kmax=2)
    k = rkctl.load(out, cache_dir=tmp_path / "cache")
    assert k.ntheta == 2 and k.theta_names == ("az13", "az32") and k.kmax == 2
    xn, A, B, P = k.step_jacobians([0.3, 0.1, 0.2], [5e-5, 2e-5], [0.52, 0.55])
    assert P.shape == (3, 2)
    ref = rkctl.load("tts", cache_dir=tmp_path / "cache").step_jacobians([0.3, 0.1, 0.2], [5e-5, 2e-5], 0.52)
    np.testing.assert_allclose(P[:, 0], ref.dtheta[:, 0], rtol=1e-14)
