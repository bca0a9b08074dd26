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
        "narma-l2/nominal 2040.0 1990.0 1200",
        "wcet narma-l2/nominal faults 2040 4040 213 1040 73 0.1 0.25 -5 0.5 0.4",
        "wcet gpc/noise nominal 640 840 0 440 4 0.1 0.2 0.3 0.5 0.4",
    ])
    rows = wcet.parse(out, "double", nm=3)
    a, b = rows
    assert (a["median"], a["max"], a["min"], a["n"], a["mean"], a["resolution"]) == (1000.0, 2000.0, 500.0, 213, 1000.0, 0.5)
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


_CI = """graph: { title: "a.c"
node: { title: "entry" label: "entry\\na.c:1:5\\n16 bytes (static)" }
node: { title: "a.c:step" label: "step\\na.c:3:12\\n56 bytes (static)" }
node: { title: "__indirect_call" label: "Indirect Call Placeholder" shape : ellipse }
node: { title: "fn" label: "fn\\na.c:9:5\\n8 bytes (static)" }
node: { title: "a.c:big" label: "big\\na.c:12:12\\n1000 bytes (static)" }
node: { title: "small" label: "small\\na.c:20:5\\n40 bytes (static)" }
node: { title: "__aeabi_dadd" label: "__aeabi_dadd\\n<built-in>" shape : ellipse }
edge: { sourcename: "entry" targetname: "a.c:step" label: "a.c:2:3" }
edge: { sourcename: "a.c:step" targetname: "__indirect_call" label: "a.c:4:3" }
edge: { sourcename: "a.c:step" targetname: "small" label: "a.c:5:3" }
edge: { sourcename: "fn" targetname: "a.c:big" label: "a.c:10:3" }
edge: { sourcename: "a.c:big" targetname: "__aeabi_dadd" }
edge: { sourcename: "a.c:big" targetname: "__aeabi_dadd" }
}
"""


def test_deepest_stack_path_from_the_call_graph_and_recursion_refused():
    nodes, edges = wcet.call_graph([_CI])
    assert nodes["a.c:big"] == (1000, "static") and "__aeabi_dadd" not in nodes and edges["a.c:big"] == ["__aeabi_dadd"] * 2
    total, path, ext = wcet.deepest("entry", nodes, edges, indirect="fn")
    assert total == 16 + 56 + 8 + 1000 and path == ["entry", "a.c:step", "fn", "a.c:big"] and ext == {"__aeabi_dadd"}
    # without the indirect call's target the deeper branch is the direct call
    total, path, _ = wcet.deepest("entry", nodes, edges, indirect="small")
    assert total == 16 + 56 + 40
    edges["a.c:big"].append("entry")
    with pytest.raises(RuntimeError, match="recursion"):
        wcet.deepest("entry", nodes, edges, indirect="fn")


def _body(text: str, start: str) -> str:
    """The text of the function whose definition starts with ``start``, to its closing brace at column 0."""
    return text.split(start, 1)[1].split("\n}\n", 1)[0]


@pytest.mark.parametrize("model", ["tts", "quadruple_tank"])
def test_the_step_is_straight_line_code_and_the_library_loops_have_constant_bounds(model):
    """The static part of the WCET argument (docs/embedding.md): no loop, jump or call but sqrt/fabs in the
    generated step; every loop of the library over a compile-time size; copy() only with such sizes."""
    gen = (ROOT / "generated" / model / f"{model}_ctrl.c").read_text()
    steps = re.findall(r"^static int (casadi_f\d+)\(", gen, re.M)
    assert len(steps) == 2
    for name in steps:
        body = _body(gen, f"static int {name}(")
        assert not re.search(r"\b(for|while|do|goto|switch)\b", body), name
        called = set(re.findall(r"\b([A-Za-z_]\w*)\(", body)) - {"if"}
        assert called <= {"sqrt", "casadi_sq", "casadi_fabs", "fabs"}, (name, called)
    lib = (ROOT / "embedded" / "rkctl_ctrl.c").read_text()
    assert not re.search(r"\b(while|do|goto)\b", re.sub(r"/\*.*?\*/", "", lib, flags=re.S))
    bounds = re.findall(r"for \((\w) = 0; \1 < ([^;]+); \+\+\1\)", lib)
    assert len(bounds) == lib.count("for (") and bounds
    for _, bound in bounds:
        assert re.fullmatch(r"RKCTL_\w+|n", bound), bound
    sizes = re.findall(r"\bcopy\([^;]*, ([^,;]+)\);", lib)
    assert sizes and all(re.fullmatch(r"RKCTL_\w+( \* RKCTL_\w+)?", s) for s in sizes), sizes
