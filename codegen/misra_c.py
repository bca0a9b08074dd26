"""CasADi's C for the fused controller step, rewritten into MISRA C:2012 style (docs/misra.md).

CasADi writes every scalar operation as one statement ``aNNN=(...);`` on ``casadi_real``
variables, and a fixed set of helper and query functions around them. This module rewrites
only the forms that break a MISRA rule, each into one whose value is the same for every input
(NaN and signed zeros included), so the generated step keeps its bits:

- a Boolean result stored in a real, ``a=(x<y);`` / ``a=(!x);``, becomes ``a=((x<y)?ONE:ZERO);`` /
  ``a=((x==ZERO)?ONE:ZERO);`` (Rule 10.3; NaN: ``!NaN`` is 0 and ``NaN==0`` is false);
- a real or pointer used as a condition gets its comparison written out, ``(x!=ZERO)``,
  ``(arg[i]!=NULL)``, and the integer ``0`` beside a real becomes the real ``ZERO`` (10.3, 10.4, 11.9, 14.4);
- single-statement ``if`` bodies get braces (15.6), one declaration per line (12.3);
- the query functions (name_in, sparsity_in, ...) get one exit (15.5), no ``0*sizeof`` (2.2) and
  signed sizes (10.4); the helpers ``casadi_sq`` / ``casadi_fabs`` become ``static`` (8.4);
- the symbol-prefix macros (``CASADI_PREFIX``, token pasting, Rule 20.10) are resolved to the
  model's prefix.

ZERO and ONE are ``((casadi_real)0)`` and ``((casadi_real)1)``: exact in either precision, and
no double constant in a float build (no promotion). The rewrite is checked: every statement
form it does not know is left alone and shows in ``make misra``.
"""

from __future__ import annotations

import re

__all__ = ["misra_casadi"]

ZERO, ONE = "casadi_zero", "casadi_one"
_V = r"a\d+"
_BOOL = re.compile(rf"^(\s*{_V})=\(({_V})(<=|<|>=|>|==|!=)({_V})\);$", re.M)
_LOGIC = re.compile(rf"^(\s*{_V})=\(({_V})(&&|\|\|)({_V})\);$", re.M)
_NOT = re.compile(rf"^(\s*{_V})=\(!({_V})\);$", re.M)
_SELECT = re.compile(rf"^(\s*{_V})=\(({_V})\?({_V}):0\);$", re.M)
_ARG = re.compile(r"^(\s*a\d+)=arg\[(\d+)\]\? arg\[\2\]\[(\d+)\] : 0;$", re.M)
_RES = re.compile(r"^(\s*)if \(res\[(\d+)\]!=0\) (res\[\2\]\[\d+\]=a\d+;)$", re.M)
_DECL = re.compile(r"^(\s*)casadi_real (a\d+(?:, a\d+)+);$", re.M)
_SZ = re.compile(r"^(\s*)if \((sz_\w+)\) \*\2 = (.+);$", re.M)
_SIZEOF = re.compile(r"^(\d+)\*sizeof\((.+)\)$")
_SWITCH = re.compile(
    r"^(CASADI_SYMBOL_EXPORT (const char\*|const casadi_int\*|casadi_real) (\w+)\(casadi_int i\) \{\n)"
    r"  switch \(i\) \{\n((?:    case \d+: return [^;]+;\n)*)    default: return 0;\n  \}\n\}$", re.M)
_CASE = re.compile(r"^    case (\d+): return ([^;]+);$", re.M)
_HELPER = re.compile(r"^casadi_real (casadi_sq|casadi_fabs)\(", re.M)
_PREFIX_BLOCK = re.compile(r"/\* How to prefix internal symbols \*/\n#ifdef CASADI_CODEGEN_PREFIX\n.*?\n#endif\n", re.S)
_PREFIX_USE = re.compile(r"CASADI_PREFIX\((\w+)\)")


def _bool(m: re.Match) -> str:
    return f"{m.group(1)}=(({m.group(2)}{m.group(3)}{m.group(4)})?{ONE}:{ZERO});"


def _logic(m: re.Match) -> str:
    return f"{m.group(1)}=((({m.group(2)}!={ZERO}){m.group(3)}({m.group(4)}!={ZERO}))?{ONE}:{ZERO});"


def _size(m: re.Match) -> str:
    value = m.group(3)
    s = _SIZEOF.match(value)
    if s is not None:
        value = "0" if s.group(1) == "0" else f"{s.group(1)}*(casadi_int)sizeof({s.group(2)})"
    return f"{m.group(1)}if ({m.group(2)} != NULL) {{ *{m.group(2)} = {value}; }}"


def _switch(m: re.Match) -> str:
    head, rtype = m.group(1), m.group(2)
    cases = _CASE.findall(m.group(4))
    if rtype == "casadi_real" or not cases:  # default_in: 0 for every input; no switch of one clause (16.6)
        none = ZERO if rtype == "casadi_real" else "NULL"
        return f"{head}  (void)i;\n  return {none};\n}}"
    body = "".join(f"    case {n}:\n      r = {v};\n      break;\n" for n, v in cases)
    return f"{head}  {rtype} r = NULL;\n  switch (i) {{\n{body}    default:\n      break;\n  }}\n  return r;\n}}"


def misra_casadi(c: str, prefix: str) -> str:
    """CasADi's C file ``c`` (internal symbols prefixed ``prefix``, e.g. ``tts_ctrl``) in MISRA style, the same values."""
    c = _PREFIX_BLOCK.sub("", c, count=1)
    c = _PREFIX_USE.sub(lambda m: f"{prefix}_{m.group(1)}", c)
    c = c.replace("#include <math.h>\n", "#include <math.h>\n#include <stddef.h>\n", 1)
    anchor = "/* Add prefix to internal symbols */\n"
    if anchor not in c:
        raise ValueError(f"misra_casadi: CasADi's C has no {anchor.strip()!r} (a CasADi version this rewrite does not know)")
    c = c.replace(anchor, f"#define {ZERO} ((casadi_real)0)\n#define {ONE} ((casadi_real)1)\n\n{anchor}", 1)
    c = _HELPER.sub(r"static casadi_real \1(", c)
    c = _BOOL.sub(_bool, c)
    c = _LOGIC.sub(_logic, c)
    c = _NOT.sub(lambda m: f"{m.group(1)}=(({m.group(2)}=={ZERO})?{ONE}:{ZERO});", c)
    c = _SELECT.sub(lambda m: f"{m.group(1)}=(({m.group(2)}!={ZERO})?{m.group(3)}:{ZERO});", c)
    c = _ARG.sub(lambda m: f"{m.group(1)}=(arg[{m.group(2)}]!=NULL) ? arg[{m.group(2)}][{m.group(3)}] : {ZERO};", c)
    c = _RES.sub(lambda m: f"{m.group(1)}if (res[{m.group(2)}]!=NULL) {{ {m.group(3)} }}", c)
    c = _DECL.sub(lambda m: "\n".join(f"{m.group(1)}casadi_real {v};" for v in m.group(2).split(", ")), c)
    c = _SZ.sub(_size, c)
    return _SWITCH.sub(_switch, c)
