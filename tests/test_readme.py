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


def test_readme_closed_loop_object_example():
    """The ClosedLoop snippet: one sample from a measurement to a bounded command."""
    text = (REPO / "README.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "ClosedLoop(" in b)
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    u = ns["u"]
    assert len(u) == 2 and all(0.0 <= v <= 1e-4 for v in u)
    assert len(ns["loop"].x_hat) == 3 and ns["loop"].samples == 1


def test_readme_speed_claim_is_the_benchmarks():
    """The README's object/fused figures are the ones make bench wrote into BENCHMARKS.md."""
    readme = (REPO / "README.md").read_text()
    bench = (REPO / "BENCHMARKS.md").read_text()
    m = re.search(r"about (\d+)x faster per step in `BENCHMARKS.md`: ([\d.]+) µs against ([\d.]+) µs median", readme)
    assert m, "the README's speed claim moved; keep it tied to BENCHMARKS.md"
    obj = re.search(r"^\| narma-l2 \(object\) \| ([\d.]+) \|", bench, re.M).group(1)
    fused = re.search(r"^\| narma-l2 \(fused\) \| ([\d.]+) \|", bench, re.M).group(1)
    assert (m.group(2), m.group(3)) == (obj, fused)
    assert int(m.group(1)) == round(float(obj) / float(fused))
