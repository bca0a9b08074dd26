"""The sdist and wheel, installed into a fresh venv, work with no checkout and no C compiler.

One module-scoped fixture builds the sdist and, from it, the wheel
(``python -m build``, as a user would), repairs it to a manylinux wheel with
``auditwheel`` (as ``make wheel`` does) and installs that into a fresh venv. Dependencies come from a local wheelhouse (``$RKCTL_WHEELHOUSE``, default
``~/.cache/rkctl-test/wheelhouse``), filled once from the package index with
``pip download`` and then used with ``--no-index``, so a rerun needs no
network and takes about a minute (measured here: build ~15 s, install ~15 s).

Marked ``wheel``: ``pytest -m "not wheel"`` skips it.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tarfile
import time
import zipfile
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.wheel

WHEELHOUSE = Path(os.environ.get("RKCTL_WHEELHOUSE") or Path.home() / ".cache" / "rkctl-test" / "wheelhouse")
BUILD_DEPS = ["setuptools>=77", "build>=1"]


def _project_deps() -> list[str]:
    text = (REPO / "pyproject.toml").read_text()
    block = re.search(r"^dependencies = \[(.*?)\]", text, re.S | re.M).group(1)
    return re.findall(r'"([^"]+)"', block)


def _run(cmd, **kw) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))}\nstdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-5000:]}"
    return proc


def _wheelhouse() -> Path:
    """Wheels of the build and runtime dependencies for this Python, downloaded once."""
    deps = BUILD_DEPS + _project_deps()
    tag = f"py{sys.version_info[0]}{sys.version_info[1]}-" + hashlib.sha256("\n".join(deps).encode()).hexdigest()[:12]
    stamp = WHEELHOUSE / f".complete-{tag}"
    if not stamp.is_file():
        WHEELHOUSE.mkdir(parents=True, exist_ok=True)
        _run([sys.executable, "-m", "pip", "download", "--quiet", "--dest", str(WHEELHOUSE), *deps])
        stamp.write_text("\n".join(deps) + "\n")
    return WHEELHOUSE


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "RKCTL_", "VIRTUAL_ENV", "CC", "XDG_"))}
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory):
    """(venv python, wheel, sdist, timings, tmp root): rkctl installed from its wheel into a fresh venv."""
    root = tmp_path_factory.mktemp("wheel")
    times = {}
    t0 = time.perf_counter()
    wh = _wheelhouse()
    times["wheelhouse"] = time.perf_counter() - t0
    venv = root / "venv"
    t0 = time.perf_counter()
    _run([sys.executable, "-m", "venv", str(venv)])
    py = venv / "bin" / "python"
    pip_offline = {"PIP_NO_INDEX": "1", "PIP_FIND_LINKS": str(wh), "PIP_DISABLE_PIP_VERSION_CHECK": "1"}
    env = _clean_env(**pip_offline, SOURCE_DATE_EPOCH="1700000000")
    _run([str(py), "-m", "pip", "install", "--quiet", "build>=1"], env=env)
    times["venv"] = time.perf_counter() - t0
    dist = root / "dist"
    t0 = time.perf_counter()
    built = _run([str(py), "-m", "build", "--outdir", str(dist), str(REPO)], env=env)  # sdist, then the wheel from the sdist
    (root / "build.log").write_text(built.stdout + built.stderr)
    times["build"] = time.perf_counter() - t0
    (plain,) = dist.glob("rkctl-*.whl")
    (sdist,) = dist.glob("rkctl-*.tar.gz")
    t0 = time.perf_counter()  # as make wheel: auditwheel checks the libraries against the manylinux policy and retags
    _run([sys.executable, "-m", "auditwheel", "repair", "--wheel-dir", str(root / "repaired"), str(plain)],
         env={**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"})
    (whl,) = (root / "repaired").glob("rkctl-*.whl")
    times["auditwheel"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    _run([str(py), "-m", "pip", "install", "--quiet", str(whl)], env=env)
    times["install"] = time.perf_counter() - t0
    (root / "timings.json").write_text(json.dumps(times, indent=1))
    print(f"\ntest_wheel timings [s]: {json.dumps({k: round(v, 1) for k, v in times.items()})}", file=sys.stderr)
    return py, whl, sdist, times, root


def _site_packages(py: Path) -> Path:
    return Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['platlib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())


def _no_compiler_env(py: Path, root: Path) -> dict[str, str]:
    """No checkout on sys.path, no C compiler anywhere on PATH, CC pointing at nothing, a private HOME and cache."""
    home = root / "home"
    home.mkdir(exist_ok=True)
    env = _clean_env(PATH=str(py.parent), HOME=str(home), CC="/nonexistent", RKCTL_CACHE_DIR=str(root / "cache"),
                     MPLBACKEND="Agg", MPLCONFIGDIR=str(home / "mpl"))
    for name in ("cc", "gcc", "clang", "c99", "tcc"):
        assert shutil.which(name, path=env["PATH"]) is None
    return env


def test_build_prints_no_setuptools_warning(wheel_env):
    log = (wheel_env[4] / "build.log").read_text()
    for warning in ("is absent from the `packages` configuration", "BuildBackendWarning", "SetuptoolsDeprecationWarning",
                    "no previously-included files"):
        assert warning not in log, warning


def test_the_wheel_is_manylinux_and_auditwheel_finds_nothing_to_graft(wheel_env):
    _, whl, _, _, _ = wheel_env
    if sys.platform != "linux":
        pytest.skip("manylinux is a Linux policy")
    # a platform wheel for any Python 3, tagged for the manylinux policy its libraries satisfy
    assert re.fullmatch(r"rkctl-[\w.]+-py3-none-(manylinux\w+\.)*manylinux_2_\d+_" + platform.machine() + r"\.whl", whl.name), whl.name
    show = _run([sys.executable, "-m", "auditwheel", "show", str(whl)]).stdout
    text = " ".join(show.split())
    assert re.search(r'is consistent with the following platform tag: "manylinux_2_\d+_' + platform.machine(), text), show
    assert "external shared libraries" not in text  # nothing grafted in: the kernels need libc and libm only
    libs = set(re.findall(r"(\w+\.so\.\d+) with versions", text))
    assert libs <= {"libc.so.6", "libm.so.6"}, show
    print(f"{whl.name}\n{show}", file=sys.stderr)


def test_wheel_and_sdist_contents(wheel_env):
    py, whl, sdist, _, _ = wheel_env
    names = {n for n in zipfile.ZipFile(whl).namelist() if not n.endswith("/")}  # auditwheel writes folder entries too
    suffix = ".dylib" if sys.platform == "darwin" else ".so"
    shipped = {p.stem for p in (REPO / "codegen" / "plants").glob("*.py") if not p.name.startswith("_")}
    assert {n.split("/")[3] for n in names if n.startswith("rkctl/_data/generated/")} == shipped == {"tts", "quadruple_tank"}
    for model in ("tts", "quadruple_tank"):
        base = f"rkctl/_data/generated/{model}/"
        for f in ("manifest.json", "prebuilt.json", f"{model}_ctrl.c", f"{model}_ctrl.h", f"{model}.c", f"{model}_plant.c"):
            assert base + f in names, base + f
        for lib in (f"lib{model}", f"lib{model}_plant", f"lib{model}_ctrl"):
            assert base + lib + suffix in names
    for f in ("rkctl/_data/embedded/rkctl_ctrl.h", "rkctl/_data/embedded/rkctl_ctrl.c", "rkctl/_data/examples/plants/tank.py",
              "rkctl/_data/examples/plants/closed_loop.py", "rkctl/deploy/templates/Makefile.in", "rkctl/codegen/plants/tts.py"):
        assert f in names, f
    assert not any(n.startswith(("tests/", "generated/", "embedded/")) or n.endswith((".o", ".pyc")) for n in names)
    members = tarfile.open(sdist).getnames()
    top = members[0].split("/")[0]
    for f in ("generated/tts/manifest.json", "embedded/rkctl_ctrl.c", "examples/plants/tank.py", "setup.py", "MANIFEST.in"):
        assert f"{top}/{f}" in members, f
    assert not any(m.endswith((".so", ".o", "prebuilt.json")) for m in members)
    print(f"wheel {whl.name}: {whl.stat().st_size / 1e3:.0f} kB; sdist {sdist.stat().st_size / 1e3:.0f} kB", file=sys.stderr)


def test_installed_wheel_needs_no_checkout_and_no_compiler(wheel_env):
    py, _, _, _, root = wheel_env
    env = _no_compiler_env(py, root)
    work = root / "elsewhere"
    work.mkdir()
    site = _site_packages(py)
    before = sorted(str(p) for p in site.rglob("*") if "__pycache__" not in p.parts)
    proc = _run([str(py), "-c", "import rkctl, sys; k = rkctl.load('tts'); x, y = k.step([0.29, 0.14, 0.1429], [7.5e-5, 1.7e-5], 0.52);"
                 " print(rkctl.__file__); print(k.manifest.directory); print(rkctl.available_models())"], cwd=work, env=env)
    mod, directory, models = proc.stdout.splitlines()
    assert mod.startswith(str(site)) and directory.startswith(str(site)), proc.stdout  # not the checkout
    assert "'quadruple_tank', 'tts'" in models
    run = _run([str(py), "-m", "rkctl", "run", "--controller", "narma-l2", "--case", "nominal", "--mode", "fused", "--out", "run", "--quiet"],
               cwd=work, env=env)
    assert "J = " in run.stdout and (work / "run" / "summary.json").is_file() and (work / "run" / "tracking.png").is_file()
    _run([str(py), "-c", "from rkctl.runner import RunConfig, run_closed_loop; "
          "run_closed_loop(RunConfig(mode='fused', steps=20))"], cwd=work, env=env)  # the prebuilt C loop, no compiler
    rep = _run([str(py), "-m", "rkctl", "reproduce", "--steps", "60", "--out", "rep", "--quiet"], cwd=work, env=env)
    assert (work / "rep" / "tables.md").is_file(), rep.stdout
    _run([str(py), "-c", "import rkctl; rkctl.load('quadruple_tank')"], cwd=work, env=env)
    # the baselines rebuild the model from the shipped plant declaration (rkctl.codegen.plants)
    _run([str(py), "-m", "rkctl", "run", "--controller", "pi", "--case", "nominal", "--steps", "50", "--out", "pi", "--no-plots", "--quiet"],
         cwd=work, env=env)
    assert not (root / "cache").exists() or not any((root / "cache").iterdir())  # prebuilt: nothing compiled, nothing cached
    exp = _run([str(py), "-m", "rkctl", "export-c", "--plant", "tts", "--out", "exported"], cwd=work, env=env)
    assert (work / "exported" / "Makefile").is_file() and (work / "exported" / "tts_ctrl.c").is_file(), exp.stdout
    ver = _run([str(py), "-m", "rkctl", "--version"], cwd=work, env=env)
    meta = _run([str(py), "-c", "import importlib.metadata as m, rkctl; print(m.version('rkctl'), rkctl.__version__)"], cwd=work, env=env)
    v1, v2 = meta.stdout.split()
    assert v1 == v2
    assert ver.stdout.strip() == f"rkctl {v1}"
    after = sorted(str(p) for p in site.rglob("*") if "__pycache__" not in p.parts)
    assert after == before  # nothing written into site-packages

    # a compiler back on PATH: the exported C builds with its own Makefile and runs
    env_cc = {**env, "PATH": f"{py.parent}{os.pathsep}{os.environ['PATH']}"}
    env_cc.pop("CC")
    _run(["make", "-C", str(work / "exported")], env=env_cc)
    ex = _run([str(work / "exported" / "build" / "host-double" / "example")], env=env_cc)
    err = float(re.search(r"settled relative error \(max over reference segments\): (\S+)", ex.stdout).group(1))
    assert err < 1e-2, ex.stdout
    if shutil.which("arm-none-eabi-gcc"):
        _run(["make", "-C", str(work / "exported"), "CROSS=arm-none-eabi-"], env=env_cc)
        assert (work / "exported" / "build" / "cortex-m4-double" / "libtts_ctrl.a").is_file()


def test_user_plant_from_the_installed_wheel(wheel_env):
    """rkctl codegen without --out writes to the user folder (never site-packages); the new model compiles on first load."""
    py, _, _, _, root = wheel_env
    mine = root / "user"
    mine.mkdir()
    env = {**_no_compiler_env(py, mine), "PATH": f"{py.parent}{os.pathsep}{os.environ['PATH']}"}
    env.pop("CC")
    work = mine / "work"
    work.mkdir()
    site = _site_packages(py)
    tank = site / "rkctl" / "_data" / "examples" / "plants" / "tank.py"
    _run([str(py), "-m", "rkctl", "codegen", str(tank), "--kmax", "1"], cwd=work, env=env)
    _run([str(py), "-m", "rkctl", "codegen", "tts", "--out", "gen"], cwd=work, env=env)  # a shipped plant by name
    assert (work / "gen" / "tts" / "manifest.json").is_file()
    user_models = Path(env["HOME"]) / ".local" / "share" / "rkctl" / "models"
    assert (user_models / "tank" / "manifest.json").is_file()
    assert not (site / "rkctl" / "_data" / "generated" / "tank").exists()
    proc = _run([str(py), "-c", "import rkctl; k = rkctl.load('tank'); print(k.manifest.directory)"], cwd=work, env=env)
    assert proc.stdout.strip() == str(user_models / "tank")
    cache = Path(env["RKCTL_CACHE_DIR"])
    assert any(p.name.startswith("tank-kernels-") for p in cache.iterdir())
    # warm now: a PATH without a compiler is enough
    _run([str(py), "-c", "import rkctl; rkctl.load('tank')"], cwd=work, env={**env, "PATH": str(py.parent), "CC": "/nonexistent"})
