"""Every settings row reaches each of its targets: Python, the fused step's p, the C struct, the FMU, the CLI, the docs.

The rows (rkctl/settings/table.py) are the one place a setting is declared;
these tests take each row in turn, change its value and follow it to every
place it must arrive, so a row added without its plumbing fails here.
"""

from __future__ import annotations

import math
import re
import subprocess

import numpy as np
import pytest

from rkctl.baselines.nmpc import NMPCController
from rkctl.baselines.pi import PIController
from rkctl.cli.common import setting_assignment
from rkctl.control.base import PredictiveController
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.estimation import RKEKF, RKEstimator, SensorMonitor
from rkctl.settings import C_FIELDS, P_BLOCKS, ROWS, SETTINGS, Settings
from rkctl.settings.targets import c_values, flat_entries, markdown_table, pack_p
from rkctl.sim.scenario import scenario_from_manifest
from tests.conftest import GENERATED, REPO

CONSUMERS = {"ekf": RKEKF, "monitor": SensorMonitor, "estimator": RKEstimator, "controller": PredictiveController, "pi": PIController,
             "nmpc": NMPCController}


def _other(row, st: Settings):
    """A valid value of ``row`` other than its current one, chosen by its C check (or its kind of value)."""
    v = st.get(row.name)
    kind = row.c.kind.split(":")[0] if row.c else None
    if row.name in ("horizon", "iterations"):
        return v + 1
    if row.name == "expand_about":
        return "previous"
    if row.name == "range_margin":
        return 2 * v
    if row.name == "pi_tau_c":
        return 20.0
    if row.name == "nmpc_tol":
        return 1e-8
    if kind == "gate":
        return 3.0 if v is None else 2 * v
    if kind == "unit":
        return 0.25
    if kind in ("count0", "count1"):
        return v + 1
    if kind == "within":  # theta0: between its lower bound and itself
        return [0.5 * (lo + t) for lo, t in zip(st.theta_lo, v)]
    if kind == "none":  # theta_lo: lower still
        return [0.5 * t for t in v]
    if kind == "rate":
        return [1.0 if math.isinf(t) else 2 * t for t in v] if isinstance(v, list) else (1.0 if math.isinf(v) else 2 * v)
    return [2 * t for t in v] if isinstance(v, list) else 2 * v  # cov, pos, nonneg, ge: twice as large


@pytest.fixture(scope="module")
def base(kernels):
    return Settings.resolve(kernels.manifest)


@pytest.mark.parametrize("name", list(SETTINGS))
def test_each_setting_reaches_python_and_its_consumers(kernels, base, name):
    row = SETTINGS[name]
    new = _other(row, base)
    st = base.replace(**{name: new})
    assert st[name] != base[name] and Settings.resolve(kernels.manifest, {name: new}) == st  # resolved, checked, stored
    sc = scenario_from_manifest(kernels.manifest)
    for who in row.uses:
        if who == "step":  # fixed in the generated steps: the manifest says what they were generated for
            assert name in kernels.manifest.controller.__dataclass_fields__
            continue
        cls = CONSUMERS[who]
        assert name in cls.SETTINGS and f"``{name}``" in cls.__doc__, (cls.__name__, name)  # read, and documented from the row
        if who in ("controller", "nmpc") and name in ("horizon", "iterations", "expand_about"):
            continue  # other values than the generated ones select the traced step; the consumer takes them all the same
        kw = {"x0": sc.x0} if cls in (RKEKF, PIController) else {}
        kw.update({"u_init": sc.u_init} if who in ("controller", "nmpc", "pi") else {})
        cls = NarmaL2Controller if cls is PredictiveController else cls
        obj = cls(kernels, settings=base, **kw, **{name: new})
        assert obj.settings[name] == st[name], (cls.__name__, name)


@pytest.mark.parametrize("name", list(SETTINGS))
def test_each_setting_reaches_its_c_field_and_the_blocks_of_p(kernels, base, name):
    """Changing a setting changes exactly its C field (or the fields derived from it) and exactly the blocks of p made from them."""
    row = SETTINGS[name]
    st = base.replace(**{name: _other(row, base)})
    a, b = c_values(base), c_values(st)
    changed = {f for f in a if not np.array_equal(a[f], b[f], equal_nan=True)}
    derived = {r.name for r in ROWS if r.kind == "derived"}
    if row.c is not None:
        assert changed == {name}
    elif name == "range_margin":
        assert changed == derived
    else:
        assert not changed  # Python only (horizon, iterations, expand_about are fixed in the step; baselines)
    pa, pb = pack_p(base.signals, {k: v if not any(map(math.isnan, v)) else [0.0] * len(v) for k, v in a.items()}), \
        pack_p(st.signals, {k: v if not any(map(math.isnan, v)) else [0.0] * len(v) for k, v in b.items()})
    off, moved = 0, set()
    for blk in P_BLOCKS:
        n = blk.size(base.signals)
        if pa[off: off + n] != pb[off: off + n]:
            moved.add(blk.name)
        off += n
    assert moved == {blk.name for blk in P_BLOCKS if set(blk.fields) & changed}


def test_the_generated_struct_has_one_field_per_c_row_with_the_python_defaults():
    for model in ("tts", "quadruple_tank"):
        h = (GENERATED / model / f"{model}_ctrl.h").read_text()
        struct = re.search(r"typedef struct \{(.*?)\} " + model + r"_ctrl_params;", h, re.S).group(1)
        fields = re.findall(r"casadi_real (\w+)(?:\[[^\]]*\])?;", struct)
        assert fields == [r.name for r in C_FIELDS]
        import json
        defaults = json.loads((GENERATED / model / "manifest.json").read_text())["controller"]["defaults"]
        for r in C_FIELDS:
            macro = re.search(rf"#define {model.upper()}_CTRL_DEFAULT_{r.name.upper()} \{{(.*?)\}}", h).group(1)
            vals = [float(v.replace("INFINITY", "inf").replace("NAN", "nan")) for v in macro.split(", ")]
            assert vals == pytest.approx([float(v) for v in defaults[r.name]], nan_ok=True), r.name


_CHECK = r"""
#include <stdio.h>
#include <stdlib.h>
#include "tts_ctrl.h"
int main(int argc, char **argv) {   /* argv: entry index, value: prints the check's code */
  tts_ctrl_params p;
  tts_ctrl_default_params(&p);
  *tts_ctrl_params_entry(&p, atoi(argv[1])) = strtod(argv[2], 0);
  printf("%d %s\n", tts_ctrl_check_params(&p), argc > 3 ? "" : "");
  return 0;
}
"""


def _invalid(kind: str, st: Settings, row, index: int) -> float | None:
    """A value the C check of ``kind`` refuses for entry ``index`` of ``row`` (None: the check is another row's)."""
    if kind == "none":
        return None
    if kind == "cov":
        n = len(st.signals.states)
        return -1.0 if index % (n + 1) == 0 else None  # a negative diagonal entry
    return {"pos": -1.0, "nonneg": -1.0, "unit": 1.5, "gate": -1.0, "rate": 0.0, "finite": math.nan, "count0": 0.5, "count1": 0.0,
            "ge": -1e9, "finite_ge": math.inf, "within": 1e9}[kind]


def test_the_c_checks_refuse_what_the_python_checks_refuse(cc, kernels, base, tmp_path):
    """Per C field, an invalid entry: the generated check returns the row's error code; the Python check refuses it too."""
    (tmp_path / "c.c").write_text(_CHECK)
    exe = tmp_path / "check"
    gen = GENERATED / "tts"
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{gen}", str(tmp_path / "c.c"), str(gen / "tts_ctrl.c"),
                    "-lm", "-o", str(exe)], check=True)
    entries = flat_entries(base.signals)
    assert subprocess.run([str(exe), "0", repr(c_values(base)["Q"][0])], capture_output=True, text=True).stdout.split()[0] == "0"
    seen = set()
    for i, e in enumerate(entries):
        bad = _invalid(e.row.c.kind.split(":")[0], base, e.row, e.index)
        if bad is None or e.row.name in seen:
            continue
        seen.add(e.row.name)
        code = int(subprocess.run([str(exe), str(i), repr(bad)], capture_output=True, text=True, check=True).stdout.split()[0])
        assert code == e.row.c.code, (e.label, bad, code)
        if e.row.kind == "setting":
            vals = c_values(base)[e.row.name]
            vals[e.index] = bad
            value = None if e.row.name == "gate_sigma" and bad == 0 else (vals if len(vals) > 1 else vals[0])
            if e.row.shape == "states2":
                n = len(base.signals.states)
                value = np.array(vals).reshape(n, n, order="F")
            with pytest.raises(ValueError, match=f"^(settings: )?(theta_lo, )?{e.row.name}"):
                base.replace(**{e.row.name: value})
    assert seen == {r.name for r in C_FIELDS if r.c.kind != "none"}


def test_each_fmu_row_is_a_parameter_of_the_controller_fmu(kernels):
    pytest.importorskip("fmpy")
    from rkctl.fmi.specs import controller_spec

    spec = controller_spec(kernels.manifest)
    by_name = {v.name: v for v in spec.variables}
    d = kernels.manifest.controller.defaults
    for e in flat_entries(Settings.resolve(kernels.manifest).signals):
        if e.row.fmu is None:
            assert e.label not in by_name
            continue
        v = by_name[e.label]
        assert v.kind == e.row.fmu and v.start == pytest.approx(float(d[e.row.name][e.index]))
    refs = spec.value_references()
    params = [refs[e.label] for e in flat_entries(Settings.resolve(kernels.manifest).signals) if e.row.fmu]
    assert params == list(range(params[0], params[0] + len(params)))  # one contiguous block (fmu_controller.c reads it so)


@pytest.mark.parametrize("name", list(SETTINGS))
def test_each_setting_is_a_cli_key(name):
    key, value = setting_assignment(f"{name}=0.5")
    assert key == name and value == 0.5
    assert setting_assignment(f"{name}=none") == (name, None)


def test_the_docs_table_is_the_rows():
    doc = (REPO / "docs" / "settings.md").read_text()
    table = doc.split("<!-- settings-table", 1)[1].split("-->", 1)[1].split("<!-- /settings-table -->")[0].lstrip("\n")
    assert table == markdown_table(), "docs/settings.md is stale: regenerate its table from rkctl.settings.targets.markdown_table()"
    for r in ROWS:
        assert f"| `{r.name}` |" in table


def test_a_configuration_resolved_again_is_equal_and_independent(kernels):
    """A second resolve of the same overrides (checked once, then remembered) equals a fresh check of them and shares nothing
    mutable: a field set on one copy is not in the next, and a bad value is still refused every time."""
    man = kernels.manifest
    first = Settings.resolve(man, {"lam": 0.02}, {"gate_sigma": 4.0})
    first.lam = 0.5
    second = Settings.resolve(man, {"lam": 0.02}, {"gate_sigma": 4.0})
    assert second.lam == [0.02] * kernels.nu and second.gate_sigma == 4.0  # lam: one per input
    assert second == Settings(first.signals, **{**first.as_dict(), "lam": 0.02})  # every row as a fresh check gives it
    second.P0[0] = -1.0  # reads are copies
    assert Settings.resolve(man, {"lam": 0.02}, {"gate_sigma": 4.0}).P0 == first.P0
    for _ in range(2):
        with pytest.raises(ValueError):
            Settings.resolve(man, {"lam": -1.0})
