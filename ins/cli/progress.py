"""Progress bars on stderr: shown only to a person watching (stderr a terminal, no ``-q``).

:func:`bar` returns a tqdm bar, or None where no bar should show, so a caller writes
``b = bar(...); ...; b and b.update(n)`` and nothing else changes between a terminal, a pipe,
a log file and ``-q``.
"""
from __future__ import annotations

import logging
import sys

from ins.cli.common import logger


def wanted() -> bool:
    """A bar helps here: stderr is a terminal and the logger shows notices (no ``-q``)."""
    isatty = getattr(sys.stderr, "isatty", None)
    return bool(isatty and isatty()) and logger().isEnabledFor(logging.INFO)


def bar(total: int | None, desc: str, unit: str = "sample"):
    """A tqdm bar on stderr that leaves no line behind, or None (see the module docstring)."""
    if not wanted():
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, unit_scale=True, leave=False, file=sys.stderr)


def update_fn(b):
    """``b.update`` or None: the form the library's ``progress=`` hooks take."""
    return None if b is None else b.update
