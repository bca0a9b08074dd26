"""The README's Python example runs and does what it says."""

from __future__ import annotations

import re

from tests.conftest import REPO


def test_readme_closed_loop_example(capsys):
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    loop = next(b for b in blocks if "for n in range" in b)
    ns: dict = {}
    exec(compile(loop, "README.md", "exec"), ns)
    x = ns["plant"].x
    assert abs(x[0] - 0.32) < 2e-3 and abs(x[1] - 0.14) < 1e-3  # it tracked the step to 0.32 m
    kernels_block = next(b for b in blocks if "kernels.predict" in b)
    exec(compile(kernels_block, "README.md", "exec"), {})
