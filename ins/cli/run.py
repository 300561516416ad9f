"""`ins-run`: Read the ADIS16354 and u-blox receiver over serial, record MCAP, navigate live."""
from __future__ import annotations

from ins.cli.common import not_built, run_main


def _main(argv=None):
    return not_built("ins-run", "issue 5 (devices and live navigation)", argv, "Read the ADIS16354 and u-blox receiver over serial, record MCAP, navigate live.")


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
