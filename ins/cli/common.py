"""Shared CLI plumbing: one error style for every command, no tracebacks for bad input."""
from __future__ import annotations

import argparse

from ins.errors import run_main  # noqa: F401  (the commands' entry: one error style)


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(prog=prog, description=description,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
