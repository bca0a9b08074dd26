"""The C side of the settings rows: the ``<model>_ctrl_params`` struct, its defaults, checks and packing.

Written from :mod:`rkctl.settings.table` into the generated ``<model>_ctrl.h``
(declarations, sizes, error codes) and ``<model>_ctrl.c`` (definitions), so
the embedded library (``embedded/rkctl_ctrl.c``), the controller FMU and
``rkctl export-c`` name no setting themselves:

- ``<model>_ctrl_params``: one field per C row, in row order, in the plant's units;
- ``<model>_ctrl_default_params``: the plant's declared settings as the Python runtime resolves them;
- ``<model>_ctrl_check_params``: 0, or the error code of the first invalid field (``RKCTL_ERR_<NAME>``);
- ``<model>_ctrl_pack_params``: the fused step's settings vector ``p`` (:data:`rkctl.settings.P_BLOCKS`,
  as :func:`rkctl.settings.targets.pack_p` packs it in Python);
- ``<model>_ctrl_params_entry``: entry i of the struct in flat order (the controller FMU's parameters);
- ``<model>_ctrl_param_error_name`` / ``_text``: a settings error's name and what a valid value is.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from rkctl.settings.signals import ModelSignals
from rkctl.settings.table import C_FIELDS, P_BLOCKS, Row

__all__ = ["params_header", "params_source", "c_num"]

_SIZE = {"scalar": None, "states": "NX", "states2": "NX * {P}_NX", "inputs": "NU", "outputs": "NY", "meas": "NM", "theta": "NTHETA"}


def c_num(v: float) -> str:
    """A double as a C literal (NAN, INFINITY for the non-finite)."""
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return repr(float(v))  # shortest round-trip form; always has '.' or 'e'


def _n(r: Row, P: str) -> str | None:
    """The C length of a field (None: a scalar)."""
    s = _SIZE[r.shape]
    return None if s is None else f"{P}_{s.format(P=P)}"


def _errors() -> dict[str, tuple[int, str]]:
    """RKCTL_ERR_<NAME> -> (code, text) of every field with a check (a pair of bounds shares one)."""
    out: dict[str, tuple[int, str]] = {}
    for r in C_FIELDS:
        if r.c is not None and r.c.kind != "none":
            out.setdefault(r.c_error, (r.c.code, r.c.text))
    return out


def params_header(model: str, signals: ModelSignals, defaults: Mapping[str, Sequence[float]]) -> str:
    """Declarations for ``<model>_ctrl.h``: error codes, the struct, its length, the defaults, the functions."""
    P = f"{model.upper()}_CTRL"
    L = ["/* Settings errors (negative return values of <model>_ctrl_init; the library's own are -1..-3). */"]
    for name, (code, text) in _errors().items():
        L.append(f"#define {P}_{name[len('RKCTL_'):]} ({code}) /* {text} */")
    L += ["", "/* Settings of the controller library, in the plant's units; matrices dense, column-major. */", "typedef struct {"]
    for r in C_FIELDS:
        n = _n(r, P)
        decl = f"  casadi_real {r.name}" + (f"[{n}]" if n else "") + ";"
        L.append(f"{decl:<48} /* {r.doc} [{r.unit_for(signals)}] */")
    L += [f"}} {model}_ctrl_params;", "",
          f"#define {P}_PARAMS_N {sum(signals.size(r.shape) for r in C_FIELDS)} /* entries of {model}_ctrl_params in flat order */", "",
          "/* Defaults: the plant's declared settings as the Python runtime resolves them (NAN: not declared, must be set). */"]
    for r in C_FIELDS:
        L.append(f"#define {P}_DEFAULT_{r.name.upper()} {{{', '.join(c_num(v) for v in defaults[r.name])}}}")
    L += [
        "",
        "/* Fill *params with the defaults above. */",
        f"void {model}_ctrl_default_params({model}_ctrl_params *params);",
        "/* 0, or the error code of the first invalid field (row order). */",
        f"int {model}_ctrl_check_params(const {model}_ctrl_params *params);",
        f"/* The fused step's settings vector p (length {P}_NP) from valid settings. */",
        f"void {model}_ctrl_pack_params(const {model}_ctrl_params *params, casadi_real *p);",
        f"/* Entry i (0 <= i < {P}_PARAMS_N) of the struct in flat order, field by field; NULL outside. */",
        f"casadi_real *{model}_ctrl_params_entry({model}_ctrl_params *params, int i);",
        "/* A settings error's name (\"RKCTL_ERR_Q\") and what a valid value is; NULL for another code. */",
        f"const char *{model}_ctrl_param_error_name(int code);",
        f"const char *{model}_ctrl_param_error_text(int code);",
    ]
    return "\n".join(L) + "\n"


def _check(r: Row, P: str, model: str) -> list[str]:
    kind, _, arg = r.c.kind.partition(":")  # type: ignore[union-attr]
    err = f"{P}_{r.c_error[len('RKCTL_'):]}"
    if kind == "none":
        return []
    if kind == "cov":
        return [f"  if (!is_covariance(params->{r.name})) return {err};"]
    n = _n(r, P)
    v = f"params->{r.name}[i]" if n else f"params->{r.name}"
    idx = "[i]" if n else ""
    f, _, g = arg.partition(":")
    cond = {
        "pos": f"isfinite({v}) && {v} > 0", "nonneg": f"isfinite({v}) && {v} >= 0", "unit": f"{v} > 0 && {v} <= 1",
        "gate": f"{v} == 0 || (isfinite({v}) && {v} > 0)", "rate": f"{v} > 0", "finite": f"isfinite({v})",
        "count0": f"is_count({v}, 0)", "count1": f"is_count({v}, 1)", "ge": f"{v} >= params->{f}{idx}",
        "finite_ge": f"isfinite({v}) && isfinite(params->{f}{idx}) && params->{f}{idx} <= {v}",
        "within": f"isfinite({v}) && params->{f}{idx} <= {v} && {v} <= params->{g}{idx}",
    }[kind]
    test = f"if (!({cond})) return {err};"
    if not n:
        return [f"  {test}"]
    return [f"  for (i = 0; i < {n}; ++i) {{", f"    {test}", "  }"]


def _pack(P: str) -> list[str]:
    out = []
    for b in P_BLOCKS:
        off = f"{P}_P_{b.name.upper()}"
        src = b.fields[0]
        n = _n(next(r for r in C_FIELDS if r.name == src), P)
        if b.pack == "symmetrize":
            out += [f"  for (j = 0; j < {P}_NX; ++j) {{", f"    for (i = 0; i < {P}_NX; ++i) {{",
                    f"      p[{off} + j * {P}_NX + i] = (casadi_real)0.5 * (params->{src}[j * {P}_NX + i] + params->{src}[i * {P}_NX + j]);",
                    "    }", "  }"]
        elif b.pack == "gate2":
            out.append(f"  p[{off}] = params->{src} > 0 ? params->{src} * params->{src} : (casadi_real)INFINITY;")
        elif b.pack == "inv_square":
            out.append(f"  for (i = 0; i < {n}; ++i) p[{off} + i] = 1 / (params->{src}[i] * params->{src}[i]);")
        elif b.pack == "fdi":
            out += [f"  p[{off} + {k}] = params->{f};" for k, f in enumerate(b.fields)]
            out.append(f"  p[{off} + {len(b.fields)}] = sizeof(casadi_real) == sizeof(float) ? (casadi_real)FLT_EPSILON : (casadi_real)DBL_EPSILON;")
        elif n:
            out.append(f"  for (i = 0; i < {n}; ++i) p[{off} + i] = params->{src}[i];")
        else:
            out.append(f"  p[{off}] = params->{src};")
    return out


_HELPERS = {
    "is_covariance": """/* Finite, symmetric (to 1e-12 relative, as the Python runtime checks) and positive definite (all LDL' pivots > 0). */
static int is_covariance(const casadi_real *a) {
  casadi_real L[{P}_NX * {P}_NX];
  casadi_real d[{P}_NX];
  int i, j, k;
  for (i = 0; i < {P}_NX * {P}_NX; ++i) {
    if (!isfinite(a[i])) return 0;
  }
  for (i = 0; i < {P}_NX; ++i) {
    for (j = 0; j < i; ++j) {
      casadi_real aij = a[j * {P}_NX + i], aji = a[i * {P}_NX + j];
      casadi_real diff = aij - aji, ref = aji < 0 ? -aji : aji;
      if ((diff < 0 ? -diff : diff) > (casadi_real)1e-12 * ref) return 0;
    }
  }
  for (j = 0; j < {P}_NX; ++j) {
    casadi_real s = a[j * {P}_NX + j];
    for (k = 0; k < j; ++k) s -= L[j * {P}_NX + k] * L[j * {P}_NX + k] * d[k];
    if (!(s > 0)) return 0;
    d[j] = s;
    for (i = j + 1; i < {P}_NX; ++i) {
      casadi_real t = a[j * {P}_NX + i];
      for (k = 0; k < j; ++k) t -= L[i * {P}_NX + k] * L[j * {P}_NX + k] * d[k];
      L[i * {P}_NX + j] = t / s;
    }
  }
  return 1;
}
""",
    "is_count": """/* A whole number in [lo, 1e9] (false for NaN and inf), as rkctl.settings.checks.check_fdi_samples. */
static int is_count(casadi_real v, casadi_real lo) {
  if (!(v >= lo && v <= (casadi_real)1e9)) return 0;
  return (casadi_real)(long)v == v;
}
""",
}


def params_source(model: str, signals: ModelSignals) -> str:
    """Definitions for ``<model>_ctrl.c`` (after CasADi's code)."""
    P = f"{model.upper()}_CTRL"
    kinds = {r.c.kind.split(":")[0] for r in C_FIELDS if r.c is not None}
    L = ["", "/* ---- settings of the controller library (rkctl.settings.table; rkctl.codegen.params_c) ---- */", "#include <float.h>", ""]
    if "cov" in kinds:
        L.append(_HELPERS["is_covariance"].replace("{P}", P))
    if kinds & {"count0", "count1"}:
        L.append(_HELPERS["is_count"].replace("{P}", P))
    L += [f"void {model}_ctrl_default_params({model}_ctrl_params *params) {{", "  int i;", "  (void)i;"]
    for r in C_FIELDS:
        n = _n(r, P)
        L.append(f"  {{ static const double d[] = {P}_DEFAULT_{r.name.upper()};")
        L.append(f"    for (i = 0; i < {n}; ++i) params->{r.name}[i] = (casadi_real)d[i]; }}" if n else
                 f"    params->{r.name} = (casadi_real)d[0]; }}")
    L += ["}", "", f"int {model}_ctrl_check_params(const {model}_ctrl_params *params) {{", "  int i;", "  (void)i;"]
    for r in C_FIELDS:
        L += _check(r, P, model)
    L += ["  return 0;", "}", "", f"void {model}_ctrl_pack_params(const {model}_ctrl_params *params, casadi_real *p) {{", "  int i, j;",
          "  (void)i;", "  (void)j;"]
    L += _pack(P)
    L += ["}", "", f"casadi_real *{model}_ctrl_params_entry({model}_ctrl_params *params, int i) {{", "  casadi_real *e = 0;"]
    off, first = 0, True
    for r in C_FIELDS:
        size = signals.size(r.shape)
        ref = f"&params->{r.name}[i - {off}]" if _n(r, P) else f"&params->{r.name}"
        L.append(f"  {'if' if first else '} else if'} (i >= {off} && i < {off + size}) {{")
        L.append(f"    e = {ref};")
        off, first = off + size, False
    L += ["  }", "  return e;", "}", ""]
    for fn, pick in (("name", 0), ("text", 1)):
        L += [f"const char *{model}_ctrl_param_error_{fn}(int code) {{", "  const char *s = 0;", "  switch (code) {"]
        for name, (code, text) in _errors().items():
            val = name if pick == 0 else text
            L.append(f"    case {P}_{name[len('RKCTL_'):]}: s = \"{val}\"; break;")
        L += ["    default: break;", "  }", "  return s;", "}", ""]
    return "\n".join(L)
