"""`ins-emulate`: Emulate the ADIS16354 bridge and a u-blox receiver on pseudo-terminals."""
from __future__ import annotations

from ins.cli.common import not_built, run_main


def _main(argv=None):
    return not_built("ins-emulate", "issue 5 (device emulator)", argv, "Emulate the ADIS16354 bridge and a u-blox receiver on pseudo-terminals.")


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
