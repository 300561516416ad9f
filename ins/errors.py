"""Errors that reach the user as one clear sentence (no traceback).

Every message names what is wrong and where: the file, the byte offset or row, the field.
:func:`run_main` is where they become that sentence and an exit status, for every command
(``ins.cli.*`` and the ``python -m`` entry points of ``gnss/`` and ``drivers/``).
"""
from __future__ import annotations

import os
import sys
from typing import Callable, Sequence


#: Exit statuses of every command: a result; no result or a failed check; bad input.
EXIT_OK, EXIT_NO_RESULT, EXIT_BAD_INPUT = 0, 1, 2
#: called when a command fails with one of the sentences below (``ins.cli.outputs`` registers the
#: removal of the empty output directories the command created), and when it succeeds
FAILURE_HOOKS: list[Callable[[], None]] = []
SUCCESS_HOOKS: list[Callable[[], None]] = []


def _run_hooks(hooks) -> None:
    for hook in hooks:
        try:
            hook()
        except OSError:  # tidying up must not hide the error being reported
            pass


class InsError(Exception):
    """Base class: the CLI prints ``error: <message>`` and exits with :attr:`exit_status`."""

    exit_status = EXIT_BAD_INPUT


class InputError(InsError):
    """Bad input data: a file, row, byte offset or field that cannot be used."""


class DeviceError(InsError):
    """A serial device that cannot be opened, configured or read."""


class NoResultError(InsError):
    """The input was usable but gave no result (no solution, a check that failed): status 1.

    The message says why and, where one exists, which option would give a result."""

    exit_status = EXIT_NO_RESULT


def run_main(fn: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Call a command body; turn project errors into ``prog: error: …`` and their exit status
    (2 for bad input, 1 for no result), and an operating-system error on a named file (cannot
    create, is a directory, disk full) into one sentence and status 2."""
    from ins.config import ProfileError  # here, not at the top: every module can import ins.errors

    os.environ.setdefault("RERUN_ANALYTICS", "0")  # never let rerun reach the network
    prog = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "ins"
    try:
        rc = fn(argv)
        _run_hooks(SUCCESS_HOOKS)
        return 0 if rc is None else int(rc)
    except (InsError, ProfileError) as e:
        _run_hooks(FAILURE_HOOKS)
        print(f"{prog}: error: {e}", file=sys.stderr)
        return getattr(e, "exit_status", EXIT_BAD_INPUT)
    except BrokenPipeError:  # before OSError: a closed pipe (| head) is the reader's choice
        return 0
    except OSError as e:
        if e.filename is None:  # not about a file the user named: a bug or the machine, keep the trace
            raise
        _run_hooks(FAILURE_HOOKS)
        print(f"{prog}: error: {e.filename}: {e.strerror or e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _run_hooks(FAILURE_HOOKS)
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
