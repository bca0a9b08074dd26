"""``rkctl cache list|clear``: the compiled-library cache."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``cache`` command on the sub-parsers ``sub``."""
    p = sub.add_parser("cache", help="list or clear the compiled-library cache")
    p.add_argument("action", choices=["list", "clear"])
    p.add_argument("--model", default=None, help="clear: only this model's libraries")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the command with the parsed ``args``; returns the exit status."""
    from rkctl.model.build import cache_root
    from rkctl.model.cache import cache_entries, clear_cache

    if args.action == "list":
        entries = cache_entries()
        for e in entries:
            when = time.strftime("%Y-%m-%d %H:%M", time.localtime(e.mtime))
            print(f"{e.model:16s} {e.group:10s} {e.size / 1e3:7.0f} kB  {when}  {e.compiler}  {e.path}")
        print(f"{len(entries)} libraries, {sum(e.size for e in entries) / 1e6:.1f} MB in {cache_root()}", file=sys.stderr)
        return 0
    gone = clear_cache(model=args.model)
    print(f"cache: removed {len(gone)} libraries ({sum(e.size for e in gone) / 1e6:.1f} MB) from {cache_root()}")
    return 0
