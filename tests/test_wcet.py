"""The measured part of the WCET argument (bench/wcet.py, `make wcet`): how bench_step.elf's lines are read.

The QEMU runs themselves take minutes (``make wcet``); here the reading of their output is checked
on hand-written lines, and the description of the injected faults against bench_step.c's source.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from bench import wcet

ROOT = Path(__file__).resolve().parent.parent


def test_lines_become_instructions_less_the_loop():
    # 200,000 ticks for 100,000 nop: two ticks per instruction; the empty loop takes 40 ticks per sample
    out = "\n".join([
        "calibration 200000",
        "overhead 40 46",
        "narma-l2/nominal 2000.0 1990.0 1200",
        "wcet narma-l2/nominal faults 2040 4040 213 1040 73 0.1 0.25 -5 0.5 0.4",
        "wcet gpc/noise nominal 640 840 0 440 4 0.1 0.2 0.3 0.5 0.4",
    ])
    rows = wcet.parse(out, "double", nm=3)
    a, b = rows
    assert (a["median"], a["max"], a["min"], a["n"]) == (1000.0, 2000.0, 500.0, 213)
    assert a["m"] == [0.1, 0.25, -5.0] and a["r"] == [0.5, 0.4]
    assert a["fault"] == "m[0] + 0.2 (gate), m[0] stuck"  # 213 = 10 * 20 + 13, inside the stuck range 200..259
    assert wcet.flag_names(a["flags"]) == "fallback, rejected, sensor fault"  # 73 = 1 + 8 + 64
    assert (b["median"], b["max"], b["fault"]) == (300.0, 400.0, "none")  # nominal replay: no fault
    assert wcet.flag_names(b["flags"]) == "saturated"


def test_fault_descriptions_follow_bench_step_c():
    src = (ROOT / "embedded" / "test" / "bench_step.c").read_text()
    body = src.split("static void inject_faults")[1].split("\n}\n")[0]
    cases = {int(n) for n in re.findall(r"case (\d+):", body)}
    assert cases == set(wcet._EVERY_20)
    ranges = {(int(lo), int(hi)) for lo, hi in re.findall(r"if \(n >= (\d+) && n < (\d+)\)", body)}
    assert ranges == {(lo, hi) for lo, hi, _ in wcet._RANGES}
    assert wcet.fault_at(0) == "none" and wcet.fault_at(605) == "m[-1] NaN run (dropout)"
    assert wcet.fault_at(617) == "r = 5 (unreachable)"


@pytest.mark.parametrize("bits,names", [(0, "none"), (127, ", ".join(wcet.FLAGS))])
def test_flag_names_cover_the_library_flags(bits, names):
    header = (ROOT / "embedded" / "rkctl_ctrl.h").read_text()
    values = [int(v) for v in re.findall(r"#define RKCTL_FLAG_\w+ (\d+)u", header)]
    assert values == [1 << i for i in range(len(wcet.FLAGS))]
    assert wcet.flag_names(bits) == names
