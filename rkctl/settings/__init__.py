"""The settings of a closed loop: every one declared once, as a row, and one checked :class:`Settings` object.

- :mod:`~rkctl.settings.table`: the rows (:data:`ROWS`): name, default, unit,
  check, one-line doc, and where each goes: the Python classes, the C struct
  of the embedded library, the fused step's settings vector ``p``, the
  controller FMU, ``rkctl run --set`` and ``docs/settings.md``.
- :mod:`~rkctl.settings.resolved`: :class:`Settings`, the resolved values of
  one loop (defaults, the plant's declared settings, the case's, the caller's).
- :mod:`~rkctl.settings.targets`: the rows' values as the C struct, ``p``,
  the FMU parameters and the docs table.
- :mod:`~rkctl.settings.checks`: the checks the rows call.

Adding a setting is one row in :data:`ROWS` (and the algebra that reads it).
"""

from rkctl.settings.checks import MAX_ITERATIONS
from rkctl.settings.resolved import FDI_OFF, Settings
from rkctl.settings.signals import ModelSignals
from rkctl.settings.table import C_FIELDS, P_BLOCKS, REQUIRED, ROWS, SETTINGS, Row, row

__all__ = ["Settings", "ModelSignals", "FDI_OFF", "MAX_ITERATIONS", "ROWS", "SETTINGS", "C_FIELDS", "P_BLOCKS", "REQUIRED", "Row", "row"]
