"""``python -m rkctl.settings [DOC]``: print the settings table, or rewrite it between the markers of DOC (docs/settings.md)."""

from __future__ import annotations

import sys
from pathlib import Path

from rkctl.atomic import write_text
from rkctl.settings.targets import markdown_table

START, END = "<!-- settings-table", "<!-- /settings-table -->"


def main(argv: list[str]) -> int:
    """Print the table, or replace it in the file ``argv[0]``; returns the exit status."""
    if not argv:
        sys.stdout.write(markdown_table())
        return 0
    path = Path(argv[0])
    text = path.read_text()
    if START not in text or END not in text:
        print(f"rkctl.settings: {path} has no {START} ... {END} markers", file=sys.stderr)
        return 2
    head, rest = text.split(START, 1)
    marker, _ = rest.split("-->", 1)
    tail = rest.split(END, 1)[1]
    write_text(path, f"{head}{START}{marker}-->\n{markdown_table()}{END}{tail}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
