"""Errors that reach the user as one clear sentence (no traceback).

Every message names what is wrong and where: the file, the byte offset or row, the field.
:func:`run_main` is where they become that sentence and an exit status, for every command
(``ins.cli.*`` and the ``python -m`` entry points of ``gnss/`` and ``drivers/``).
"""
from __future__ import annotations

import os
import sys
from typing import Callable, Sequence


class InsError(Exception):
    """Base class: the CLI prints ``error: <message>`` and exits with status 2."""


class InputError(InsError):
    """Bad input data: a file, row, byte offset or field that cannot be used."""


class DeviceError(InsError):
    """A serial device that cannot be opened, configured or read."""


def run_main(fn: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Call a command body; turn project errors into ``prog: error: …`` and exit status 2."""
    from ins.config import ProfileError  # here, not at the top: every module can import ins.errors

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
