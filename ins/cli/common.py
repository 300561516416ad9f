"""Shared CLI plumbing: one error style for every command, no tracebacks for bad input."""
from __future__ import annotations

import argparse
import os
import sys
from typing import Callable, Sequence

from ins.config import ProfileError
from ins.errors import InsError


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(prog=prog, description=description,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)


def run_main(fn: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Call a command body; turn project errors into ``prog: error: …`` and exit status 2."""
    os.environ.setdefault("RERUN_ANALYTICS", "0")  # never let rerun reach the network
    prog = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "ins"
    try:
        rc = fn(argv)
        return 0 if rc is None else int(rc)
    except (InsError, ProfileError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


def not_built(prog: str, issue: str, argv: Sequence[str] | None, description: str) -> int:
    """Placeholder body for a command whose issue has not landed: parses --help, then says so."""
    p = parser(prog, description)
    p.add_argument("args", nargs="*")
    p.parse_known_args(argv)
    print(f"{prog}: not built yet ({issue})", file=sys.stderr)
    return 2
