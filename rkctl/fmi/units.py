"""SI base-unit exponents of the manifest's unit strings, for ``<BaseUnit>`` in UnitDefinitions.

The manifest writes units as text (``m``, ``m^3/s``, ``cm^3/(V s)``,
``(m/(m^3/s))^2``); importing tools understand a unit from its ``BaseUnit``
(exponents of kg, m, s, A, K, mol, cd, rad and a factor) whatever its name.
:func:`base_unit` parses products (``*`` or a space), quotients, integer powers
(``^``) and parentheses over the symbols in :data:`SYMBOLS`; anything else
gives None and the unit is declared by name only.
"""

from __future__ import annotations

import re

__all__ = ["SYMBOLS", "base_unit", "conversion"]

_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

#: Unit symbol -> (factor to SI, exponents of _BASE).
SYMBOLS: dict[str, tuple[float, dict[str, int]]] = {
    "m": (1.0, {"m": 1}), "cm": (0.01, {"m": 1}), "mm": (0.001, {"m": 1}), "km": (1000.0, {"m": 1}),
    "s": (1.0, {"s": 1}), "min": (60.0, {"s": 1}), "h": (3600.0, {"s": 1}),
    "kg": (1.0, {"kg": 1}), "g": (0.001, {"kg": 1}), "A": (1.0, {"A": 1}), "K": (1.0, {"K": 1}),
    "mol": (1.0, {"mol": 1}), "cd": (1.0, {"cd": 1}), "rad": (1.0, {"rad": 1}),
    "V": (1.0, {"kg": 1, "m": 2, "s": -3, "A": -1}), "W": (1.0, {"kg": 1, "m": 2, "s": -3}),
    "N": (1.0, {"kg": 1, "m": 1, "s": -2}), "Pa": (1.0, {"kg": 1, "m": -1, "s": -2}), "bar": (1e5, {"kg": 1, "m": -1, "s": -2}),
    "J": (1.0, {"kg": 1, "m": 2, "s": -2}), "Hz": (1.0, {"s": -1}), "L": (1e-3, {"m": 3}), "l": (1e-3, {"m": 3}),
    "ml": (1e-6, {"m": 3}), "mL": (1e-6, {"m": 3}),
    "-": (1.0, {}), "1": (1.0, {}),
}

_TOKEN = re.compile(r"\s*(?:(?P<num>-?\d+)|(?P<sym>[A-Za-z]+|-(?!\d))|(?P<op>[*/^()]))")


def _tokens(text: str) -> list[str] | None:
    out, pos = [], 0
    text = text.strip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            return None
        out.append(m.group(m.lastgroup or "op"))
        pos = m.end()
    return out


class _Parser:
    def __init__(self, tokens: list[str]):
        self.t, self.i = tokens, 0

    def peek(self) -> str | None:
        return self.t[self.i] if self.i < len(self.t) else None

    def take(self) -> str:
        self.i += 1
        return self.t[self.i - 1]

    def expr(self) -> tuple[float, dict[str, int]]:
        f, e = self.power()
        while self.peek() not in (None, ")"):
            op = self.take() if self.peek() in ("*", "/") else "*"  # juxtaposition is a product
            g, d = self.power()
            s = -1 if op == "/" else 1
            f = f / g if s < 0 else f * g
            e = {k: e.get(k, 0) + s * d.get(k, 0) for k in set(e) | set(d)}
        return f, e

    def power(self) -> tuple[float, dict[str, int]]:
        f, e = self.atom()
        nxt = self.peek()
        if nxt == "^" or (nxt is not None and nxt.lstrip("-").isdigit()):  # m^3, or Modelica's m3
            if nxt == "^":
                self.take()
            n = int(self.take())
            f, e = f**n, {k: v * n for k, v in e.items()}
        return f, e

    def atom(self) -> tuple[float, dict[str, int]]:
        tok = self.take()
        if tok == "(":
            v = self.expr()
            if self.take() != ")":
                raise ValueError("unbalanced")
            return v
        f, e = SYMBOLS[tok]
        return f, dict(e)


def _parse(unit: str) -> tuple[float, dict[str, int]] | None:
    toks = _tokens(unit)
    if not toks:
        return None
    p = _Parser(toks)
    try:
        factor, exps = p.expr()
        if p.peek() is not None:
            return None
    except (KeyError, ValueError, IndexError):
        return None
    return factor, {k: v for k, v in exps.items() if v}


def conversion(from_unit: str, to_unit: str) -> float | None:
    """The factor a such that a value in ``from_unit`` times a is the value in ``to_unit`` (``cm`` -> ``m``: 0.01).

    None when either unit is not parsed or the two measure different things (``cm`` and ``s``).

    Parameters
    ----------
    from_unit, to_unit : str
        Unit texts as the manifest writes them (``m``, ``m^3/s``, ``ml/s``).
    """
    a, b = _parse(from_unit), _parse(to_unit)
    if a is None or b is None or a[1] != b[1]:
        return None
    return a[0] / b[0]


def base_unit(unit: str) -> dict[str, str] | None:
    """``<BaseUnit>`` attributes of ``unit`` (e.g. ``{"m": "3", "s": "-1"}``), or None if it is not parsed."""
    toks = _tokens(unit)
    if not toks:
        return None
    p = _Parser(toks)
    try:
        factor, exps = p.expr()
        if p.peek() is not None:
            return None
    except (KeyError, ValueError, IndexError):
        return None
    out = {k: str(exps[k]) for k in _BASE if exps.get(k)}
    if factor != 1.0:
        out["factor"] = f"{factor:.15g}"  # 0.01**3 is 1.0000000000000002e-06
    return out
