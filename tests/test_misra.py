"""MISRA C:2012 (docs/misra.md): the checker tools/misra.py, the library's check, and the rewrite of CasADi's C.

With cppcheck installed (``make embedded-deps``) the library's check runs here (~2 s); the
generated C takes cppcheck ~1 min per model, so ``make misra`` checks it, and this file runs
that too when RKCTL_MISRA=1. The rewrite of CasADi's C (codegen/misra_c.py) is checked here
against CasADi's own C on the values MISRA's forms could change: NaN, infinities, signed zeros.
"""

from __future__ import annotations

import ctypes
import importlib.util
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from rkctl.codegen.misra_c import misra_casadi

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("misra_tool", ROOT / "tools" / "misra.py")
misra = importlib.util.module_from_spec(_spec)
sys.modules["misra_tool"] = misra
_spec.loader.exec_module(misra)

needs_cppcheck = pytest.mark.skipif(shutil.which("cppcheck") is None, reason="cppcheck not installed (make embedded-deps installs it)")


def _finding(rule, file="generated/tts/tts_ctrl.c", function="tts_ctrl_f0"):
    return misra.Finding(file, 10, rule, function, "misra violation")


def test_a_required_finding_fails_unless_deviated_in_scope_and_an_advisory_one_never_fails():
    cats = {"10.3": "Required", "15.5": "Advisory", "9.1": "Mandatory"}
    dev = misra.Deviation("D1", "10.3", ("generated/*/*_ctrl.c",), ("*_f[0-9]",))
    _, failing = misra.summarize([_finding("10.3"), _finding("15.5")], cats, [dev])
    assert failing == []
    out_of_scope = [_finding("10.3", function="tts_ctrl_check_params"), _finding("10.3", file="embedded/rkctl_ctrl.c")]
    _, failing = misra.summarize(out_of_scope, cats, [dev])
    assert failing == out_of_scope
    _, failing = misra.summarize([_finding("10.3")], cats, [])
    assert len(failing) == 1
    # a Mandatory rule cannot be deviated; a rule missing from the table counts as Required
    mand = misra.Deviation("D2", "9.1", ("*",), ("*",))
    _, failing = misra.summarize([_finding("9.1"), _finding("99.1")], cats, [mand])
    assert [f.rule for f in failing] == ["9.1", "99.1"]


def test_enclosing_function_of_each_line():
    text = ("#ifdef __cplusplus\nextern \"C\" {\n#endif\nstatic int a;\nint f(int x) {\n  if (x) {\n    return 1;\n  }\n"
            "  return 0;\n}\n\nconst char *g(void)\n{\n  return \"}\";\n}\n#ifdef __cplusplus\n} /* extern \"C\" */\n#endif\n")
    names = misra.functions_by_line(text)
    assert names[3] == "" and names[4:10] == ["f"] * 6 and names[10] == "" and names[12:15] == ["g"] * 3 and names[16] == ""


def test_categories_and_deviation_records_are_complete():
    cats = misra.categories()
    assert len(cats) > 140 and set(cats.values()) == {"Mandatory", "Required", "Advisory"}
    assert cats["10.3"] == "Required" and cats["15.5"] == "Advisory" and cats["9.1"] == "Mandatory"
    devs = misra.deviations()
    assert devs, "docs/misra.md has no deviation table"
    doc = (ROOT / "docs" / "misra.md").read_text()
    for d in devs:
        assert d.rule in cats and cats[d.rule] != "Mandatory", d
        section = doc.split(f"### {d.ident} ")[1].split("\n### ")[0] if f"### {d.ident} " in doc else ""
        for part in ("Scope", "Rationale", "Safe because"):
            assert f"**{part}**" in section, (d.ident, part)


@needs_cppcheck
def test_checker_reports_a_required_violation_it_is_shown(tmp_path):
    """Deliberate violations (a loop body without braces, Rule 15.6; a non-Boolean condition, 14.4) fail the check."""
    src = tmp_path / "bad.c"
    src.write_text("int bad(int x);\nint bad(int x) {\n  int y = 0;\n  if (x)\n    y = 1;\n  while (y > 3)\n    y--;\n  return y;\n}\n")
    findings, problems = misra.collect(misra.run_units([(str(src), [])], jobs=1))
    assert not problems, problems
    _, failing = misra.summarize(findings, misra.categories(), misra.deviations())
    assert {"15.6", "14.4"} <= {f.rule for f in failing}
    assert all(f.function == "bad" for f in failing)


@needs_cppcheck
def test_library_has_no_undeviated_required_violation(tmp_path):
    out = tmp_path / "summary.md"
    code = misra.main(["--part", "library", "--out", str(out)])
    assert code == 0, out.read_text()
    assert "0 undeviated Required/Mandatory" in out.read_text()


@needs_cppcheck
@pytest.mark.skipif(os.environ.get("RKCTL_MISRA") != "1", reason="the generated C takes cppcheck ~1 min per model: make misra, or RKCTL_MISRA=1")
def test_make_misra_passes():
    proc = subprocess.run(["make", "-s", "misra"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


# ------------------------------------------------------------------ the rewrite keeps every value
def _casadi_c(name: str, f: ca.Function) -> str:
    cg = ca.CodeGenerator(f"{name}.c")
    cg.add(f)
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + "/")
        return Path(tmp, f"{name}.c").read_text()


def _call(lib: ctypes.CDLL, name: str, x: np.ndarray, n_out: int) -> np.ndarray:
    fn = getattr(lib, name)
    xs = [ctypes.c_double(v) for v in x]
    args = (ctypes.POINTER(ctypes.c_double) * len(xs))(*[ctypes.pointer(v) for v in xs])
    out = (ctypes.c_double * n_out)()
    res = (ctypes.POINTER(ctypes.c_double) * 1)(ctypes.cast(out, ctypes.POINTER(ctypes.c_double)))
    iw = (ctypes.c_longlong * 16)()
    w = (ctypes.c_double * 64)()
    assert fn(args, res, iw, w, 0) == 0
    return np.frombuffer(bytes(out), dtype=np.float64).copy()


def test_rewrite_of_casadi_c_keeps_every_value_bit_for_bit(tmp_path):
    """Comparisons, not, and/or, if_else, sqrt and the optional-argument reads of CasADi's C, before and after the rewrite."""
    x, y, z = (ca.SX.sym(n) for n in "xyz")
    outs = [x < y, x <= y, x >= y, x == y, ca.logic_not(x), ca.logic_and(x, y), ca.logic_or(x, z),
            ca.if_else(x, y, 0), ca.if_else(x < y, ca.sqrt(z * z + 1), 0), ca.fabs(x) - y * y]
    f = ca.Function("chk", [x, y, z], [ca.vertcat(*outs)])
    raw = _casadi_c("chk", f)
    new = misra_casadi(raw, "chk")
    assert new != raw and "?0:" not in new.replace(" ", "") and not re.search(r"=\(!a\d+\);", new)
    libs = {}
    for tag, text in (("raw", raw), ("new", new)):
        (tmp_path / f"{tag}.c").write_text(text)
        so = tmp_path / f"{tag}.so"
        subprocess.run(["cc", "-std=c99", "-O2", "-fPIC", "-shared",
                        str(tmp_path / f"{tag}.c"), "-o", str(so), "-lm"], check=True, capture_output=True)
        libs[tag] = ctypes.CDLL(str(so))
    special = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 2.5, 1e-310]
    n = len(outs)
    for a in special:
        for b in special:
            for c in (math.nan, -0.0, 3.0):
                v = np.array([a, b, c])
                r, m = _call(libs["raw"], "chk", v, n), _call(libs["new"], "chk", v, n)
                assert r.tobytes() == m.tobytes(), (v, r, m)
