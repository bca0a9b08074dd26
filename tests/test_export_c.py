"""rkctl export-c: the exported folder, its Makefile and example, and the RAM it states."""

from __future__ import annotations

import re
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

from tests.conftest import REPO

# -- export-c ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    from rkctl.deploy.export_c import export_c

    root = tmp_path_factory.mktemp("export")
    return {m: export_c(m, root / m) for m in ("tts", "quadruple_tank")}


def test_export_writes_the_files_and_is_deterministic(exported, tmp_path):
    from rkctl.deploy.export_c import EXPORTED_FILES, export_c

    for model, out in exported.items():
        names = {p.name for p in out.iterdir()}
        assert set(EXPORTED_FILES) | {f"{model}{s}" for s in (".c", ".h", "_ctrl.c", "_ctrl.h", "_plant.c", "_plant.h")} == names
        assert (out / "rkctl_ctrl.c").read_bytes() == (REPO / "embedded" / "rkctl_ctrl.c").read_bytes()
        mk = (out / "Makefile").read_text()
        assert len(mk.splitlines()) <= 13 and "-ffast-math" not in mk and f"MODEL := {model}" in mk
        again = export_c(model, tmp_path / model)
        assert {p.name: p.read_bytes() for p in again.iterdir()} == {p.name: p.read_bytes() for p in out.iterdir()}
    readme = (exported["tts"] / "README.md").read_text()
    from rkctl.deploy.export_c import ram_bytes

    for needle in ("tts_narma_l2_step", "tts_gpc_step", "tts_ctrl_init", "m^3/s", "| `az13` |", "| `y_scale` |", "| `du_max` |",
                   f"{ram_bytes('tts', 'double')} B", f"{ram_bytes('tts', 'float')} B"):
        assert needle in readme, needle
    with pytest.raises(ValueError, match="unknown model"):
        export_c("nope", tmp_path / "nope")


@pytest.mark.parametrize("model", ["tts", "quadruple_tank"])
def test_exported_makefile_builds_and_the_example_tracks(exported, model, cc):
    out = exported[model]
    proc = subprocess.run(["make", "-C", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr.lower(), proc.stderr
    assert (out / "build" / "host-double" / f"lib{model}_ctrl.a").is_file()
    run = subprocess.run([str(out / "build" / "host-double" / "example")], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    err = float(re.search(r"settled relative error \(max over reference segments\): (\S+)", run.stdout).group(1))
    assert err < 1e-2, run.stdout
    if shutil.which("arm-none-eabi-gcc"):
        for real in ("double", "float"):
            proc = subprocess.run(["make", "-C", str(out), "CROSS=arm-none-eabi-", f"REAL={real}", "all", "size"], capture_output=True, text=True)
            assert proc.returncode == 0, proc.stderr
            assert "warning" not in proc.stderr.lower() and "TOTALS" in proc.stdout, proc.stdout + proc.stderr
            assert (out / "build" / f"cortex-m4-{real}" / f"lib{model}_ctrl.a").is_file()


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not installed")
def test_exported_cmake_builds_the_same_library_and_example(exported, tmp_path):
    """CMakeLists.txt builds what the Makefile builds: the example prints the same run; a project links the target."""
    out = exported["tts"]
    make = subprocess.run(["make", "-C", str(out)], capture_output=True, text=True)
    assert make.returncode == 0, make.stderr
    build = tmp_path / "cmake"
    for cmd in (["cmake", "-S", str(out), "-B", str(build)], ["cmake", "--build", str(build)]):
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "warning" not in (proc.stdout + proc.stderr).lower(), proc.stdout + proc.stderr
    assert (build / "libtts_ctrl.a").is_file()
    by_make = subprocess.run([str(out / "build" / "host-double" / "example")], capture_output=True, text=True, check=True).stdout
    by_cmake = subprocess.run([str(build / "tts_example")], capture_output=True, text=True, check=True).stdout
    assert by_cmake == by_make and "settled relative error" in by_cmake
    # a firmware-style project: add_subdirectory + target_link_libraries, nothing else (the target carries its flags)
    app = tmp_path / "app"
    app.mkdir()
    (app / "main.c").write_text('#include "rkctl_ctrl.h"\n#include <stdio.h>\nstatic tts_ctrl c;\n'
                                'int main(void) { tts_ctrl_params p; tts_ctrl_default_params(&p);\n'
                                '  int rc = tts_ctrl_init(&c, &p); printf("init %d %s\\n", rc, tts_ctrl_error_name(rc)); return rc != 0; }\n')
    (app / "CMakeLists.txt").write_text("cmake_minimum_required(VERSION 3.13)\nproject(app C)\n"
                                        f'add_subdirectory("{out}" tts)\nadd_executable(app main.c)\n'
                                        "target_link_libraries(app PRIVATE tts_ctrl)\n")
    for cmd in (["cmake", "-S", str(app), "-B", str(app / "build")], ["cmake", "--build", str(app / "build")]):
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout + proc.stderr
    assert not (app / "build" / "tts" / "tts_example").exists()  # the example is the folder's own, not the project's
    run = subprocess.run([str(app / "build" / "app")], capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout.startswith("init 0"), run.stdout + run.stderr


@pytest.mark.parametrize("model", ["tts", "quadruple_tank"])
def test_ram_footprint_is_the_compilers_sizeof(exported, model, cc, tmp_path):
    from rkctl.deploy.export_c import ram_bytes

    out = exported[model]
    compilers = [(cc, [], "host64")] if sys.maxsize > 2**32 else []
    if shutil.which("arm-none-eabi-gcc"):
        compilers.append(("arm-none-eabi-gcc", ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"], "cortex-m4"))
    for compiler, flags, abi in compilers:
        for real in ("double", "float"):
            n = ram_bytes(model, real, abi)
            probe = tmp_path / "probe.c"
            probe.write_text(f'#include "rkctl_ctrl.h"\ntypedef char size_is_{n}[sizeof({model}_ctrl) == {n} ? 1 : -1];\n')
            proc = subprocess.run([compiler, *flags, "-std=c99", f"-Dcasadi_real={real}", f"-I{out}", f'-DRKCTL_MODEL_HEADER="{model}_ctrl.h"',
                                   "-c", str(probe), "-o", str(tmp_path / "probe.o")], capture_output=True, text=True)
            assert proc.returncode == 0, f"{abi} {real}: sizeof({model}_ctrl) != {n}\n{proc.stderr}"
    table = (Path(__file__).resolve().parent.parent / "docs" / "embedding.md").read_text()  # the documented RAM is this one
    row = {real: re.search(rf"^\| {real} \|.*\| (\d+) B \| [^|]* \|$", table, re.M).group(1) for real in ("double", "float")}
    assert ram_bytes("tts", "double") == int(row["double"]) and ram_bytes("tts", "float") == int(row["float"])
