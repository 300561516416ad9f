"""`ins-align`: Levelling and gyrocompassing from a stationary window."""
from __future__ import annotations

from ins.cli.common import not_built, run_main


def _main(argv=None):
    return not_built("ins-align", "issue 4 (static alignment)", argv, "Levelling and gyrocompassing from a stationary window.")


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
