"""docs/embedding.md and docs/plants.md: every shell block runs as written.

docs/plants.md's blocks are run by tests/test_any_plant.py (marked
``<!-- tutorial-run -->``); here: that none is left unmarked. docs/embedding.md's
shell blocks are run here, verbatim and in order, with bash -e in an empty
folder that sees the repository's generated/ and embedded/ (as the page's
"from the repository's root" says); its C API example is compiled for
casadi_real double and float with every warning an error.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

BIN = Path(sys.executable).parent  # the venv's rkctl
EMBEDDING = REPO / "docs" / "embedding.md"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]


def _blocks(path: Path, lang: str) -> list[tuple[str, str]]:
    """(marker line before the block or '', code) of every ```lang block."""
    text = path.read_text()
    return [(m.group(1) or "", m.group(2)) for m in re.finditer(rf"(?:(<!-- [^\n]*-->)\n)?```{lang}\n(.*?)```", text, re.S)]


def test_every_shell_block_of_plants_md_is_run():
    blocks = _blocks(REPO / "docs" / "plants.md", "sh")
    assert blocks and all(marker == "<!-- tutorial-run -->" for marker, _ in blocks), blocks  # run by test_any_plant.py


def test_embedding_shell_blocks_run_as_written(tmp_path, cache_dir):
    blocks = _blocks(EMBEDDING, "sh")
    assert len(blocks) >= 3 and all(marker == "<!-- doc-run -->" for marker, _ in blocks)
    for name in ("generated", "embedded"):
        (tmp_path / name).symlink_to(REPO / name)
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", "RKCTL_CACHE_DIR": str(cache_dir)}
    arm = shutil.which("arm-none-eabi-gcc") is not None
    skipped = []
    for i, (_, code) in enumerate(blocks):
        if "arm-none-eabi-" in code and not arm:
            skipped.append(i)
            continue
        proc = subprocess.run(["bash", "-e", "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
        assert proc.returncode == 0, f"docs/embedding.md shell block {i}:\n{code}\nstdout:\n{proc.stdout[-2000:]}\nstderr:\n{proc.stderr[-3000:]}"
        if "example" in code:  # the exported closed loop tracks its reference
            m = re.search(r"settled relative error \(max over reference segments\): (\S+)", proc.stdout)
            assert m and float(m.group(1)) < 1e-2, proc.stdout
    if arm:
        assert (tmp_path / "rkctl_ctrl.o").is_file() and (tmp_path / "tts_ctrl.o").is_file()
        assert (tmp_path / "tts_ctrl" / "build" / "cortex-m4-float" / "libtts_ctrl.a").is_file()
    if skipped:
        pytest.skip(f"shell blocks {skipped} of docs/embedding.md need arm-none-eabi-gcc (make embedded-deps); the others ran")


@pytest.mark.parametrize("real", ["double", "float"])
def test_embedding_api_example_compiles(tmp_path, cc, real):
    (code,) = [c for _, c in _blocks(EMBEDDING, "c")]
    src = tmp_path / "app.c"
    src.write_text(code)
    cmd = [cc, *STRICT, "-O2", f"-Dcasadi_real={real}", f"-I{REPO / 'generated' / 'tts'}", f"-I{REPO / 'embedded'}",
           "-DRKCTL_MODEL_HEADER=\"tts_ctrl.h\"", "-c", str(src), "-o", str(tmp_path / "app.o")]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
