"""Every settings row reaches each of its targets: Python, the fused step's p, the C struct, the FMU, the CLI, the docs.

The rows (rkctl/settings/table.py) are the one place a setting is declared;
these tests take each row in turn, change its value and follow it to every
place it must arrive, so a row added without its plumbing fails here.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from rkctl.baselines.nmpc import NMPCController
from rkctl.baselines.pi import PIController
from rkctl.cli.common import setting_assignment
from rkctl.control.base import PredictiveController
from rkctl.control.narma_l2 import NarmaL2Controller
from rkctl.estimation import RKEKF, RKEstimator, SensorMonitor
from rkctl.model.store import load_manifest
from rkctl.settings import C_FIELDS, P_BLOCKS, ROWS, SETTINGS, Settings
from rkctl.settings.table import FDI_ROWS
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
    if row.name == "estimator":
        return "paper" if v == "derived" else "derived"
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
    assert st[name] != base[name]
    if name == "estimator":  # a preset: resolving with it applies its values too (tests/test_estimator_scales.py)
        assert Settings.resolve(kernels.manifest, {name: new})[name] == st[name]
    else:
        assert Settings.resolve(kernels.manifest, {name: new}) == st  # resolved, checked, stored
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


# --------------------------------------------------------------------------- every invalid value, every entry
_CHECK_MANY = r"""
#include <stdio.h>
#include <stdlib.h>
#include "tts_ctrl.h"
int main(void) {   /* each stdin line: "i v [i v ...]", entries set on the defaults: prints the check's code */
  char line[4096];
  while (fgets(line, sizeof line, stdin)) {
    tts_ctrl_params p;
    char *s = line, *end;
    tts_ctrl_default_params(&p);
    for (;;) {
      long i = strtol(s, &end, 10);
      if (end == s) break;
      s = end;
      *tts_ctrl_params_entry(&p, (int)i) = strtod(s, &end);
      s = end;
    }
    printf("%d\n", tts_ctrl_check_params(&p));
  }
  return 0;
}
"""

_INF, _NAN = math.inf, math.nan


def _down(v: float) -> float:
    return math.nextafter(v, -math.inf)


def _up(v: float) -> float:
    return math.nextafter(v, math.inf)


def _cases_for(e, vals: dict[str, list[float]], n: int) -> tuple[list[float], list[float]]:
    """(invalid, valid) values of entry ``e`` alone, written from the rows' documented meaning (C_CHECKS), not from the generator."""
    kind, _, arg = e.row.c.kind.partition(":")
    f, _, g = arg.partition(":")
    if kind == "cov":
        if e.index % (n + 1) == 0:  # a diagonal entry of a diagonal default: > 0 and finite
            return [0.0, -1e-300, -1.0, _NAN, _INF, -_INF], [1e-300, 1e300]
        return [_NAN, _INF], []  # an off-diagonal entry alone: finite (asymmetry: its own test below)
    if kind in ("ge", "finite_ge", "within"):
        lo, own = vals[f][e.index], vals[e.row.name][e.index]  # (an upper bound's own default: theta0 and u_init lie below it)
        if kind == "ge":
            return [_down(lo), -_INF, _NAN], [own, _INF]
        if kind == "finite_ge":
            return [_down(lo), _NAN, _INF, -_INF], [own, 1e300]
        hi = vals[g][e.index]
        return [_down(lo), _up(hi), _NAN, _INF, -_INF], [lo, hi]
    return {
        "pos": ([0.0, -0.0, -1e-300, -1.0, _NAN, _INF, -_INF], [1e-300, 1e300]),
        "nonneg": ([-1e-300, -1.0, _NAN, _INF, -_INF], [0.0, 1e300]),
        "unit": ([0.0, -1e-300, _up(1.0), 2.0, _NAN, _INF, -_INF], [1.0, 1e-300, 0.5]),
        "gate": ([-1e-300, -1.0, _NAN, _INF, -_INF], [0.0, 1e-300, 1e300]),
        "rate": ([0.0, -1e-300, -1.0, _NAN, -_INF], [1e-300, _INF]),
        "finite": ([_NAN, _INF, -_INF], [-1e300]),
        "count0": ([-1.0, 0.5, 2.5, 1e9 + 1, _NAN, _INF, -_INF], [0.0, 1.0, 1e9]),
        "count1": ([0.0, -1.0, 0.5, 2.5, 1e9 + 1, _NAN, _INF, -_INF], [1.0, 2.0, 1e9]),
        "none": ([], []),
    }[kind]


def _pair_cases(e, vals: dict[str, list[float]]) -> list[float]:
    """The lower field of a pair (kind ``none``, or ``finite`` for u_lo): above its upper field, or NaN, is the pair's error."""
    upper = {"theta_lo": "theta_hi", "meas_lo": "meas_hi", "u_lo": "u_hi"}.get(e.row.name)
    return [] if upper is None else [_up(vals[upper][e.index]), _NAN]


@pytest.fixture(scope="module")
def check_many(cc, tmp_path_factory):
    d = tmp_path_factory.mktemp("check_many")
    (d / "c.c").write_text(_CHECK_MANY)
    gen = GENERATED / "tts"
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{gen}", str(d / "c.c"), str(gen / "tts_ctrl.c"),
                    "-lm", "-o", str(d / "check")], check=True)

    def run(lines: list[list[tuple[int, float]]]) -> list[int]:
        text = "".join(" ".join(f"{i} {v!r}" for i, v in ln) + "\n" for ln in lines)
        out = subprocess.run([str(d / "check")], input=text, capture_output=True, text=True, check=True).stdout.split()
        return [int(c) for c in out]
    return run


def _python_value(e, base: Settings, bad: float):
    vals = c_values(base)[e.row.name]
    vals[e.index] = bad
    if e.row.shape == "states2":
        n = len(base.signals.states)
        return np.array(vals).reshape(n, n, order="F")
    return vals if len(vals) > 1 else vals[0]


def test_every_invalid_value_of_every_c_entry_returns_its_fields_code(check_many, base):
    """Each entry of the C struct alone set to each kind of invalid value (zero, negative, NaN, ±inf, a fraction, one ulp past a
    bound) gets its own field's error code from <model>_ctrl_check_params, and each valid edge (0 where allowed, inf where
    allowed, exactly at a bound) gets 0. The setting rows' Python checks refuse every invalid value with a message naming the
    setting and saying what is wrong, never a later, unrelated check (e.g. the variance's numerically safe range)."""
    vals = c_values(base)
    n = len(base.signals.states)
    lines, want, where = [], [], []
    for i, e in enumerate(flat_entries(base.signals)):
        bad, good = _cases_for(e, vals, n)
        pair = _pair_cases(e, vals)
        code = e.row.c.code
        if pair:
            code = next(r.c.code for r in C_FIELDS if r.c_error == e.row.c_error and r.c.kind != "none")
        for v in bad + pair:
            lines.append([(i, v)]), want.append(code), where.append((e.label, v))
        for v in good:
            lines.append([(i, v)]), want.append(0), where.append((e.label, v))
        if e.row.kind == "setting":
            for v in bad + pair:
                if e.row.name == "gate_sigma" and v == 0:
                    continue
                with pytest.raises(ValueError) as exc:
                    base.replace(**{e.row.name: _python_value(e, base, v)})
                msg = str(exc.value)
                assert re.match(rf"^(settings: )?(theta_lo, )?{e.row.name}\b", msg) and "numerically safe range" not in msg, (e.label, v, msg)
    got = check_many(lines)
    wrong = [(w, g, c) for w, g, c in zip(where, got, want) if g != c]
    assert not wrong, wrong[:10]
    assert len(got) > 300  # every entry, every kind of value


def test_an_infinite_theta0_is_refused_within_infinite_parameter_bounds(check_many, base):
    """theta_lo/theta_hi may be infinite (theta_hi >= theta_lo is their only check), so theta0's 'within' check must ask for a
    finite theta0 itself: theta0 = ±inf between -inf and +inf gets theta0's own code; a finite theta0 there is valid."""
    at = {(e.row.name, e.index): i for i, e in enumerate(flat_entries(base.signals))}
    code = next(r.c.code for r in C_FIELDS if r.name == "theta0")
    wide = [(at[("theta_lo", 0)], -_INF), (at[("theta_hi", 0)], _INF)]
    got = check_many([wide + [(at[("theta0", 0)], _INF)], wide + [(at[("theta0", 0)], -_INF)], wide + [(at[("theta0", 0)], 1e300)], wide])
    assert got == [code, code, 0, 0]


def test_a_negative_measurement_variance_is_refused_for_its_sign():
    """R < 0 (any size, also inside the numerically safe range in magnitude) fails on its sign, with R's own message."""
    st = Settings.resolve(load_manifest("tts"))
    for bad in (-1e-4, [-1e-4, 1e-4, 1e-4], [1e-4, 1e-4, -1e-300], -1e6, [[1e-4, 0, 0], [0, -1e-4, 0], [0, 0, 1e-4]]):
        with pytest.raises(ValueError, match=r"^R: variances must be finite and > 0 \[m\^2\], got") as exc:
            st.replace(R=bad)
        assert "safe range" not in str(exc.value)


def test_the_covariance_checks_want_symmetry_and_positive_definiteness(check_many, base):
    """Q and P0 in C: an asymmetric pair (beyond 1e-12 relative) and a symmetric indefinite pair are refused, each with the
    field's code; a pair symmetric to within 1e-13 and a positive definite pair are accepted (as the Python check does)."""
    n = len(base.signals.states)
    idx = {r.name: i for i, r in reversed(list(enumerate(e.row for e in flat_entries(base.signals))))}
    vals = c_values(base)
    for name in ("Q", "P0"):
        a = np.array(vals[name]).reshape(n, n, order="F")
        o = idx[name]
        ij, ji = o + 1 * n + 0, o + 0 * n + 1  # entries (0, 1) and (1, 0), column-major
        big = 1.0001 * math.sqrt(a[0, 0] * a[1, 1])  # |a01| > sqrt(a00 a11): indefinite
        ok = 0.5 * math.sqrt(a[0, 0] * a[1, 1])
        lines = [[(ij, ok), (ji, ok * (1 + 1e-9))], [(ij, big), (ji, big)], [(ij, ok), (ji, ok * (1 + 1e-14))], [(ij, ok), (ji, ok)]]
        code = next(r.c.code for r in C_FIELDS if r.name == name)
        assert check_many(lines) == [code, code, 0, 0], name
        asym, indef = a.copy(), a.copy()
        asym[0, 1], asym[1, 0] = ok, ok * (1 + 1e-9)
        indef[0, 1] = indef[1, 0] = big
        with pytest.raises(ValueError, match=f"^{name}: covariance must be symmetric"):
            base.replace(**{name: asym})
        with pytest.raises(ValueError, match=f"^{name}: covariance must be positive definite"):
            base.replace(**{name: indef})


def test_every_c_error_has_its_own_code():
    """One code per error name, < -3 (the library's own are -1..-3), and only a pair of bounds shares one."""
    by_name: dict[str, set[int]] = {}
    for r in C_FIELDS:
        by_name.setdefault(r.c_error, set()).add(r.c.code)
    assert all(len(c) == 1 for c in by_name.values()), by_name
    codes = [next(iter(c)) for c in by_name.values()]
    assert len(set(codes)) == len(codes) and max(codes) < -3
    shared = {k for k in by_name if sum(r.c_error == k for r in C_FIELDS) > 1}
    assert shared == {"RKCTL_ERR_MEAS_RANGE", "RKCTL_ERR_THETA_BOUNDS", "RKCTL_ERR_U_BOUNDS"}


# ------------------------------------------------------------------ the Settings object itself, by hand
def test_settings_built_directly_from_values(kernels, base):
    """Settings(signals, **values): the resolved values give an equal object; a required row left out has no value
    (the one-line message on use) and the rows after it are still set; a row left out whose default is computed
    from the model takes it (θ bounds: the declared ranges, here 0.05..1.5); unknown names are refused, the first one named."""
    from rkctl.settings.signals import ModelSignals
    from rkctl.settings.table import REQUIRED, row

    sig = ModelSignals.from_manifest(kernels.manifest)
    d = base.as_dict()
    assert Settings(sig, **d) == base
    st = Settings(sig, **{k: v for k, v in d.items() if k != "lam"})
    with pytest.raises(ValueError, match=r"^settings: model 'tts' declares no lam and none was given; pass lam=\.\.\.$"):
        st.lam  # noqa: B018
    later = list(SETTINGS)[list(SETTINGS).index("lam") + 1:]
    assert later and all(st[k] == d[k] for k in later)
    assert "lam" not in st and "mu" in st and "nope" not in st and st.keys() == [k for k in SETTINGS if k != "lam"]
    assert st.missing() == ["lam"] and base.missing() == [] and base.keys() == list(SETTINGS)
    r = repr(base)
    assert r.startswith("Settings('tts', Q=[1e-08, 0.0, 0.0, 0.0, 1e-08, 0.0, 0.0, 0.0, 1e-08], R=[1e-08, 1e-08, 1e-08], P0=[1e-08, ")  # derived: P0 = diag R
    assert r.endswith(", fdi_gate=5.0, pi_tau_c=None, nmpc_tol=None)") and "lam=" not in repr(st)
    own = Settings(sig, **{k: v for k, v in d.items() if k not in ("theta_lo", "theta_hi")})
    assert (own.theta_lo, own.theta_hi) == ([0.05], [1.5])
    known = ", ".join(SETTINGS)
    with pytest.raises(ValueError, match=r"^settings: unknown setting 'nope' \(known: " + re.escape(known) + r"\)$"):
        Settings(sig, **d, nope=1, also=2)
    with pytest.raises(ValueError, match=r"^unknown setting 'nope' \(known: " + re.escape(known) + r"\)$"):
        row("nope")
    assert repr(REQUIRED) == "REQUIRED"


def test_settings_read_as_copies_and_compare_by_model_and_value(kernels, base):
    from rkctl.settings.consumers import settings_of

    lam = base.lam
    lam.append(1.0)
    base.as_dict()["lam"].append(2.0)
    assert base.lam == base["lam"] == [42165.62658121099] * 2  # what a caller does to a list it read stays with it
    with pytest.raises(AttributeError, match="^not_a_setting$"):
        base.not_a_setting  # noqa: B018
    assert not hasattr(base, "not_a_setting")
    quad = Settings.resolve(load_manifest("quadruple_tank"))
    assert base != quad and base != SimpleNamespace(signals=base.signals, as_dict=base.as_dict)
    # the settings an object is built with
    man = kernels.manifest
    assert settings_of(man, None, {"mu": 0.25}).mu == 0.25 and settings_of(man, None, {}) == base
    assert settings_of(man, base, {"mu": 0.25}).mu == 0.25 and settings_of(man, base, {}) == base
    with pytest.raises(ValueError, match=r"^settings: unknown setting 'nope' "):
        settings_of(man, None, {"nope": 1})
    with pytest.raises(ValueError, match=r"^settings: expected an rkctl.settings.Settings \(Settings.resolve\(manifest, \.\.\.\)\), got dict$"):
        settings_of(man, {"mu": 0.25}, {})


def test_the_p_blocks_by_hand(kernels, base):
    """p from the struct's fields as the C library packs it: Q symmetrized (an asymmetric one here), the gate squared
    (none: inf; 0 gates nothing through: inf too), the output weights 1/y_scale², the FDI block ending in the working
    precision's epsilon; each block's length in the layout is its packed length."""
    from rkctl.settings.targets import p_blocks, p_layout

    fields = {k: v if not any(map(math.isnan, v)) else [0.0] * len(v) for k, v in c_values(base).items()}
    q = np.arange(1.0, 10.0).reshape(3, 3)
    fields["Q"] = list(q.ravel())
    layout = {b["name"]: b for b in p_layout(base.signals)}

    def block(f, name, eps=None):
        p = pack_p(base.signals, f) if eps is None else pack_p(base.signals, f, eps)
        b = layout[name]
        return p[b["offset"]:b["offset"] + b["size"]], len(p)

    got, n = block(fields, "Q")
    assert got == list((0.5 * (q + q.T)).ravel())
    assert n == sum(b["size"] for b in layout.values()) and n == sum(len(v) for v in p_blocks(base).values())
    assert all(layout[name]["size"] == len(v) for name, v in p_blocks(base).items())
    for g, want in ((3.0, 9.0), (0.5, 0.25), (0.0, math.inf), (math.inf, math.inf)):
        assert block({**fields, "gate_sigma": [g]}, "gate2")[0] == [want], g
    assert block({**fields, "y_scale": [0.5, 2.0]}, "w_y")[0] == [4.0, 0.25]
    fdi = block(fields, "fdi")[0]
    assert fdi[-1] == sys.float_info.epsilon and block(fields, "fdi", 1e-7)[0][-1] == 1e-7
    assert fdi[:-1] == [v for f in FDI_ROWS for v in fields[f]]


def test_layers_are_named_in_refusals_and_resolved_per_model(kernels):
    """Settings.from_layers / resolve: the plant's declared settings are "plant settings", each layer after them the
    name given for it, or "settings" past the names; the same overrides on another model resolve for that model."""
    from rkctl.settings.signals import ModelSignals

    sig, man = ModelSignals.from_manifest(kernels.manifest), kernels.manifest
    with pytest.raises(ValueError, match=r"^plant settings: unknown setting 'nope' \(known: "):
        Settings.from_layers(sig, {"nope": 1})
    with pytest.raises(ValueError, match=r"^cli: unknown setting 'nope' \(known: "):
        Settings.resolve(man, {}, {"nope": 1}, names=("case", "cli"))
    with pytest.raises(ValueError, match=r"^settings: unknown setting 'nope' \(known: " + re.escape(", ".join(SETTINGS)) + r"\)$"):
        Settings.resolve(man, {}, {"nope": 1}, names=("case",))
    with pytest.raises(ValueError, match=r"^case: expected a mapping of setting names to values, got list$"):
        Settings.resolve(man, [("mu", 0.5)], names=("case",))
    quad = ModelSignals.from_manifest(load_manifest("quadruple_tank"))
    a, b = Settings.from_layers(sig, {}, {"mu": 0.25}), Settings.from_layers(quad, {}, {"mu": 0.25})  # the same layers
    assert a.theta_lo == [t.lo for t in sig.theta_info] == [0.05] and b.theta_lo == [t.lo for t in quad.theta_info] != a.theta_lo
    assert b.signals.model == "quadruple_tank" and b.mu == 0.25


def test_flat_entries_and_the_p_layout_name_their_units(kernels, base):
    from rkctl.settings.targets import p_layout

    units = {e.label: e.unit for e in flat_entries(base.signals)}
    assert units["Q[1,2]"] == "(m)^2" and units["R.m1"] == "(m)^2" and units["mu"] == "-"
    assert units["gate_sigma"] == "innovation standard deviations"
    first = p_layout(base.signals)[0]
    assert first == {"name": "Q", "offset": 0, "size": 9, "unit": "(m)^2", "description": "EKF process noise covariance (symmetric)"}
