"""Building kernels: a compiler only on a cache miss, the cache key, prebuilt libraries, rkctl cache list/clear."""

from __future__ import annotations

import json
import os
import shutil
import stat
from pathlib import Path

import numpy as np
import pytest

import rkctl
from rkctl.model import build as B
from rkctl.model.cache import cache_entries, clear_cache
from rkctl.model.manifest import read_manifest
from tests.conftest import GENERATED

TTS_X, TTS_U, TTS_TH = [0.29, 0.14, 0.1429], [7.5e-5, 1.7e-5], 0.52


def _script(path: Path, text: str) -> Path:
    path.write_text("#!/bin/sh\n" + text)
    path.chmod(path.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return path


@pytest.fixture()
def no_compiler(monkeypatch, tmp_path):
    """CC names nothing and PATH holds no compiler."""
    empty = tmp_path / "empty-bin"
    empty.mkdir()
    monkeypatch.setenv("CC", "/nonexistent")
    monkeypatch.setenv("PATH", str(empty))


# -- compiler only on a cache miss -----------------------------------------------------------
def test_warm_cache_needs_no_compiler(tmp_path, monkeypatch, cc):
    from rkctl.runner import RunConfig, run_closed_loop
    from rkctl.sim.simulator import PlantSimulator

    cache = tmp_path / "cache"
    cfg = RunConfig(model="tts", controller="narma-l2", case="nominal", steps=20, mode="fused")
    ref = run_closed_loop(cfg, cache_dir=cache)  # builds kernels, plant, controller (in parallel) and the C loop
    assert {e.group for e in cache_entries(cache)} == {"kernels", "plant", "controller", "engine"}  # engine: the C loop (rkctl.engine)
    empty = tmp_path / "empty-bin"
    empty.mkdir()
    monkeypatch.setenv("CC", "/nonexistent")
    monkeypatch.setenv("PATH", str(empty))
    k = rkctl.load("tts", cache_dir=cache)
    assert np.all(np.isfinite(k.step(TTS_X, TTS_U, TTS_TH)[0]))
    PlantSimulator("tts", TTS_X, cache_dir=cache)
    again = run_closed_loop(cfg, cache_dir=cache)
    np.testing.assert_array_equal(again.data["u"], ref.data["u"])
    with pytest.raises(B.CompilerNotFoundError, match=r"\$CC='/nonexistent'"):
        rkctl.load("tts", cache_dir=tmp_path / "cold")


def test_a_first_use_compiles_every_missing_group_at_once_with_the_serial_commands(tmp_path, monkeypatch):
    """build_libraries: each missing group once, with the command and flags build_library uses (so the same bits), in parallel."""
    import threading
    import time

    man = read_manifest(GENERATED / "tts")
    calls, active, peak = [], [0], [0]
    lock = threading.Lock()

    def fake_compile(cmd, directory, c_file, out, cflags=B.CFLAGS):
        with lock:
            active[0] += 1
            peak[0] = max(peak[0], active[0])
        time.sleep(0.2)
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_bytes(b"lib")
        with lock:
            active[0] -= 1
            calls.append((tuple(cmd), Path(directory), c_file, tuple(cflags)))
        return Path(out)

    monkeypatch.setattr(B, "compile_library", fake_compile)
    monkeypatch.setattr(B.os, "cpu_count", lambda: 2)
    cache = tmp_path / "cache"
    todo = B.missing_groups(man, cache)
    assert sorted(todo) == sorted(man.sources)
    lines: list[str] = []
    libs = B.build_libraries(man, todo, cache, progress=lines.append)
    assert sorted(libs) == sorted(todo) and B.missing_groups(man, cache) == []
    assert sorted(c for _, _, c, _ in calls) == sorted(man.sources[g]["c"] for g in todo)
    assert {(d, f) for _, d, _, f in calls} == {(man.directory, tuple(B.CFLAGS))} and peak[0] == 2
    assert lines[0].startswith("compiling tts: 4 source groups") and lines[-1].startswith("compiled tts ") and "(4/4, " in lines[-1]
    assert B.build_library(man, "plant", cache) == libs["plant"]  # what build_library finds afterwards, without compiling
    assert len(calls) == 4


def test_cc_may_be_a_command_with_arguments(tmp_path, monkeypatch, cc):
    bindir = tmp_path / "bin"
    bindir.mkdir()
    log = tmp_path / "wrapper.log"
    _script(bindir / "wrapcc", f'echo "$@" >> {log}\nexec "$@"\n')  # like ccache: runs the compiler it is given
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("CC", f"wrapcc {cc}")
    assert B.compiler_command() == [str(bindir / "wrapcc"), cc]
    # its identity is the wrapped compiler's: the cache key does not depend on the wrapper or the path
    assert B.compiler_identity(B.compiler_command()) == B.compiler_identity([cc]) == B.compiler_identity([os.path.basename(cc)])
    lib = B.build_library(read_manifest(GENERATED / "tts"), cache_dir=tmp_path / "cache")
    assert lib.is_file() and "-fno-math-errno" in log.read_text()
    assert lib.parent.name == B.compiler_dir(B.compiler_identity([cc]))  # the wrapper is not part of the key ...
    monkeypatch.setenv("CC", f"{cc} -DRKCTL_TEST_OPTION")
    with_option = B.build_library(read_manifest(GENERATED / "tts"), cache_dir=tmp_path / "cache2")
    assert with_option.parent.name != lib.parent.name  # ... options are (on a miss: a warm entry is used as it is)
    info = json.loads((lib.parent / B.BUILD_INFO_NAME).read_text())
    assert info["compiler"] == B.compiler_identity([cc]) and info["command"].startswith(str(bindir / "wrapcc"))
    assert "-ffast-math" not in B.CFLAGS
    if shutil.which("ccache"):
        monkeypatch.setenv("CC", f"ccache {cc}")
        assert B.build_library(read_manifest(GENERATED / "tts"), cache_dir=tmp_path / "ccache").is_file()


def test_cache_key_is_content_flags_and_compiler_identity_not_path(tmp_path, monkeypatch, cc):
    bindir = tmp_path / "bin"
    bindir.mkdir()
    _script(bindir / "othercc", f'if [ "$1" = --version ]; then echo "othercc 9.9 (test)"; exit 0; fi\nexec {cc} "$@"\n')
    man = read_manifest(GENERATED / "tts")
    cache = tmp_path / "cache"
    monkeypatch.setenv("CC", str(bindir / "othercc"))
    lib_other = B.build_library(man, cache_dir=cache)
    entry = lib_other.parent.parent
    assert entry.name == f"tts-kernels-{B.cache_key(man.verify(), 'kernels')}" and str(bindir) not in entry.name
    assert lib_other.parent.name == B.compiler_dir("othercc 9.9 (test)")
    # a warm entry is used whatever the compiler now is (no compiler is looked up) ...
    monkeypatch.setenv("CC", cc)
    assert B.build_library(man, cache_dir=cache) == lib_other
    # ... another compiler builds its own entry when the cache misses
    clear_cache(cache)
    lib_cc = B.build_library(man, cache_dir=cache)
    assert lib_cc.parent.name == B.compiler_dir(B.compiler_identity([cc])) != lib_other.parent.name


def test_libraries_do_not_depend_on_where_the_sources_lie(tmp_path, cc):
    libs = []
    for where in ("a", "bb/deeper"):
        d = tmp_path / where / "tts"
        shutil.copytree(GENERATED / "tts", d)
        libs.append(B.build_library(read_manifest(d), "plant", cache_dir=tmp_path / where / "cache"))
    assert libs[0].read_bytes() == libs[1].read_bytes()


# -- prebuilt libraries (what the wheel carries) --------------------------------------------
def test_prebuilt_libraries_are_used_without_compiler_or_cache(tmp_path, monkeypatch, cc):
    from rkctl.runner import RunConfig, run_closed_loop

    model = tmp_path / "site" / "tts"
    shutil.copytree(GENERATED / "tts", model)
    info = B.prebuild_model(read_manifest(model), [cc])
    assert set(info["libraries"]) == {"kernels", "plant", "controller", "objects"} and info["cflags"] == list(B.CFLAGS)
    first = {g: (model / n).read_bytes() for g, n in info["libraries"].items()}
    B.prebuild_model(read_manifest(model), [cc])  # deterministic: the same bytes again
    assert {g: (model / n).read_bytes() for g, n in info["libraries"].items()} == first
    cache = tmp_path / "cache"
    monkeypatch.setenv("CC", "/nonexistent")
    monkeypatch.setenv("PATH", str(tmp_path / "nothing"))
    k = rkctl.load(model, cache_dir=cache)
    assert k.manifest.directory == model
    res = run_closed_loop(RunConfig(model=str(model), controller="narma-l2", case="nominal", steps=30, mode="fused"), cache_dir=cache)
    assert np.all(np.isfinite(res.data["u"]))
    assert not cache.exists()  # nothing compiled, nothing cached
    # a prebuilt.json for other sources, flags or platform is ignored (and then a compiler is needed)
    for key, value in (("platform", "other-platform"), ("content_hash", "0" * 64), ("cflags", ["-O0"])):
        bad = json.loads(json.dumps(info))
        bad[key] = value
        (model / B.PREBUILT_NAME).write_text(json.dumps(bad))
        with pytest.raises(B.CompilerNotFoundError):
            rkctl.load(model, cache_dir=cache)


# -- rkctl cache list / clear ----------------------------------------------------------------
def test_cache_entries_and_clear(tmp_path, cc):
    cache = tmp_path / "cache"
    assert cache_entries(cache) == [] and clear_cache(cache) == []
    for model, group in (("tts", "kernels"), ("tts", "plant"), ("quadruple_tank", "kernels")):
        B.build_library(read_manifest(GENERATED / model), group, cache_dir=cache)
    (cache / "tts-0123456789abcdef0123").mkdir()  # a library of an older rkctl (no compiler level)
    (cache / "tts-0123456789abcdef0123" / "libtts.so").write_bytes(b"old")
    (cache / "notes.txt").write_text("not rkctl's")  # a stranger's file in the cache root
    (cache / "unrelated").mkdir()
    entries = cache_entries(cache)
    assert [(e.model, e.group) for e in entries] == [("quadruple_tank", "kernels"), ("tts", "?"), ("tts", "kernels"), ("tts", "plant")]
    ident = B.compiler_identity([cc])
    assert all(e.compiler == ident for e in entries if e.group != "?") and all(e.size > 0 and e.path.is_file() for e in entries)
    gone = clear_cache(cache, model="tts")
    assert {(e.model, e.group) for e in gone} == {("tts", "?"), ("tts", "kernels"), ("tts", "plant")}
    assert [(e.model, e.group) for e in cache_entries(cache)] == [("quadruple_tank", "kernels")]
    assert len(clear_cache(cache)) == 1 and cache_entries(cache) == []
    assert (cache / "notes.txt").is_file() and (cache / "unrelated").is_dir()  # only cache entries are removed


def test_default_cache_root_honours_the_environment(tmp_path, monkeypatch):
    monkeypatch.delenv("RKCTL_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert B.cache_root() == tmp_path / "xdg" / "rkctl"
    assert cache_entries() == []
    monkeypatch.setenv("RKCTL_CACHE_DIR", str(tmp_path / "mine"))
    assert B.cache_root() == tmp_path / "mine"
