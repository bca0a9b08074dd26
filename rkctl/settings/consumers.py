"""How an object class takes its settings: a :class:`Settings`, or keywords by row name, documented from the rows.

Every class that reads settings (the RK-EKF, the sensor monitor, the
estimator, the controllers, the baselines) is built the same way::

    RKEKF(kernels, x0=..., settings=settings)        # a resolved Settings
    RKEKF(kernels, x0=..., Q=1e-8, R=1e-8, P0=1e-6)  # the plant's declared settings, these overridden

:func:`settings_of` resolves either; :func:`uses_settings` names the consumer a class is (the rows'
``uses`` say which settings it reads) and appends their names, units, defaults and docs to its
docstring (an "Other Parameters" section), so no class writes a setting's
default, check or doc itself.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence, TypeVar

from rkctl.settings.resolved import Settings
from rkctl.settings.table import CONSUMERS, SETTINGS

__all__ = ["settings_of", "uses_settings", "settings_section"]

T = TypeVar("T")


def settings_of(manifest: Any, settings: Settings | None, overrides: Mapping[str, Any], names: Sequence[str] = ()) -> Settings:
    """The settings an object is built with: ``settings`` (default: the plant's declared ones) with ``overrides`` applied.

    Parameters
    ----------
    manifest : Manifest
        The model's manifest (its declared settings are the base where ``settings`` is None).
    settings : Settings or None
        Resolved settings.
    overrides : mapping
        Setting name -> value, each checked by its row.
    names : sequence of str
        The settings the object reads: each must have a value (``ValueError`` naming the first missing one).
    """
    if settings is None:
        out = Settings.resolve(manifest, overrides, names=("settings",))  # the overrides merged first: theta0 may fit another θ
    elif isinstance(settings, Settings):
        out = settings.replace(**overrides) if overrides else settings
    else:
        raise ValueError(f"settings: expected an rkctl.settings.Settings (Settings.resolve(manifest, ...)), got {type(settings).__name__}")
    out.values_of(names)
    return out


def settings_section(names: Sequence[str]) -> str:
    """An "Other Parameters" docstring section for the settings ``names`` (NumPy style, from their rows)."""
    lines = ["", "Other Parameters", "----------------", "**settings", "    Settings by name, each checked by its row "
             "(:mod:`rkctl.settings.table`); they override ``settings``:", ""]
    for n in names:
        r = SETTINGS[n]
        default = "from the model" if callable(r.default) else repr(r.default)
        lines.append(f"    - ``{n}`` [{r.unit.replace('{', '').replace('}', '')}]: {r.doc} (default {default}).")
    return "\n".join(lines) + "\n"


def uses_settings(consumer: str) -> Callable[[type[T]], type[T]]:
    """Class decorator: the class is ``consumer`` and reads the settings whose rows name it (``cls.SETTINGS``); its docstring lists them.

    Parameters
    ----------
    consumer : str
        One of :data:`rkctl.settings.table.CONSUMERS` (the rows' ``uses``).
    """
    if consumer not in CONSUMERS:
        raise ValueError(f"uses_settings: unknown consumer {consumer!r} (one of {', '.join(CONSUMERS)})")
    names = tuple(n for n, r in SETTINGS.items() if consumer in r.uses)

    def deco(cls: type[T]) -> type[T]:
        cls.SETTINGS = tuple(names)  # type: ignore[attr-defined]
        doc = (cls.__doc__ or "").rstrip()
        cls.__doc__ = doc + "\n" + _indent(settings_section(names), _doc_indent(doc))
        return cls
    return deco


def _doc_indent(doc: str) -> str:
    """The indentation of a class docstring's body lines."""
    for line in doc.splitlines()[1:]:
        if line.strip():
            return line[: len(line) - len(line.lstrip())]
    return "    "


def _indent(text: str, pad: str) -> str:
    return "\n".join(pad + line if line else line for line in text.splitlines()) + "\n"
