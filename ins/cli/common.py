"""Shared CLI plumbing: one error style for every command, no tracebacks for bad input."""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

from ins.errors import run_main  # noqa: F401  (the commands' entry: one error style)


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(prog=prog, description=description,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)


def not_built(prog: str, issue: str, argv: Sequence[str] | None, description: str) -> int:
    """Placeholder body for a command whose issue has not landed: parses --help, then says so."""
    p = parser(prog, description)
    p.add_argument("args", nargs="*")
    p.parse_known_args(argv)
    print(f"{prog}: not built yet ({issue})", file=sys.stderr)
    return 2
