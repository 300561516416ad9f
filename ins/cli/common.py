"""Shared CLI plumbing: one parser style, one error style, one log style for every command.

Every command's parser takes ``--version``, ``-v/--verbose`` and ``-q/--quiet`` (sub-commands
too, before or after their name). Results go to stdout; warnings, notices and progress go to
stderr through :mod:`logging` (logger ``ins``): ``-q`` silences notices and progress, never
warnings or errors; ``-v`` adds debug messages.
"""
from __future__ import annotations

import argparse
import logging
import math
import sys

from ins.errors import run_main  # noqa: F401  (the commands' entry: one error style)

LOGGER = "ins"


def version_text(prog: str) -> str:
    import ins

    return f"{prog} (ins-gnss) {ins.__version__}"


def _add_habits(p: argparse.ArgumentParser, sub: bool) -> None:
    # a sub-command's copies leave the attribute alone unless given, so that `ins-log -q info`
    # and `ins-log info -q` both count
    kw = {"default": argparse.SUPPRESS} if sub else {}
    p.add_argument("--version", action="version", version=version_text(p.prog.split()[0]))
    p.add_argument("-v", "--verbose", action="count", help="more messages on stderr (debug)",
                   **(kw or {"default": 0}))
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress bars or notices on stderr (warnings and errors still print)", **kw)


class _Parser(argparse.ArgumentParser):
    _sub = False

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)
        _add_habits(self, self._sub)

    def add_subparsers(self, **kwargs):
        kwargs.setdefault("parser_class", _SubParser)
        return super().add_subparsers(**kwargs)

    def parse_args(self, args=None, namespace=None):
        ns = super().parse_args(args, namespace)
        configure_logging(self.prog, int(getattr(ns, "verbose", 0) or 0), bool(getattr(ns, "quiet", False)))
        return ns


class _SubParser(_Parser):
    _sub = True


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    return _Parser(prog=prog, description=description)


class _Format(logging.Formatter):
    """``prog: message`` for notices, ``prog: warning: message`` above them."""

    def __init__(self, prog: str):
        super().__init__()
        self.prog = prog

    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.levelno >= logging.WARNING:
            return f"{self.prog}: {record.levelname.lower()}: {msg}"
        return f"{self.prog}: {msg}"


def configure_logging(prog: str, verbose: int = 0, quiet: bool = False) -> logging.Logger:
    """The ``ins`` logger to stderr at INFO (DEBUG with ``-v``, WARNING with ``-q``); replaces
    the handler a previous call installed (tests call several commands in one process)."""
    log = logging.getLogger(LOGGER)
    for h in [h for h in log.handlers if getattr(h, "_ins_cli", False)]:
        log.removeHandler(h)
    h = logging.StreamHandler(sys.stderr)
    h._ins_cli = True  # type: ignore[attr-defined]
    h.setFormatter(_Format(prog))
    log.addHandler(h)
    log.setLevel(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)
    log.propagate = False
    return log


def logger() -> logging.Logger:
    return logging.getLogger(LOGGER)


def heading_spec(s: str) -> tuple[float, float | None]:
    """``DEG[,SIGMA_DEG]`` → (heading °, its σ ° or None for the filter profile's)."""
    parts = [x.strip() for x in s.split(",")]
    try:
        v = [float(x) for x in parts]
    except ValueError:
        v = []
    if len(v) not in (1, 2) or not all(math.isfinite(x) for x in v) or (len(v) == 2 and not v[1] > 0):
        raise argparse.ArgumentTypeError(f"{s!r} is not DEG or DEG,SIGMA_DEG (finite degrees, σ > 0)")
    return v[0], (v[1] if len(v) == 2 else None)


def estimate_spec(s: str) -> tuple[str, ...]:
    """``lever_arm,time_offset`` | ``all`` | ``none`` → the installation states named."""
    from ins.nav.installation import parse_estimate

    try:
        return parse_estimate(s)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def add_estimate(p: argparse.ArgumentParser) -> None:
    """``--estimate lever_arm,time_offset``: installation states the filter estimates while it
    navigates (ins.nav.installation), the same on every command that navigates."""
    p.add_argument("--estimate", type=estimate_spec, metavar="STATES", default=None,
                   help="estimate the installation while navigating: lever_arm, time_offset (comma-separated), "
                        "all or none (default: the filter profile's [estimate]); for a vehicle nobody calibrated")


def add_heading(p: argparse.ArgumentParser) -> None:
    """``--heading DEG[,SIGMA_DEG]`` (``--heading-deg`` the old spelling): the same on every
    command that navigates."""
    p.add_argument("--heading", "--heading-deg", dest="heading", type=heading_spec, metavar="DEG[,SIGMA_DEG]",
                   help="initial heading, degrees from north, and its 1σ (default σ: the filter profile's "
                        "init.yaw_sigma_deg); without it the heading comes from gyrocompassing or the GNSS course")
