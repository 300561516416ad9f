"""`ins-import`: Convert KF-GINS, RTKLIB or CSV data into the project's MCAP log."""
from __future__ import annotations

from ins.cli.common import not_built, run_main


def _main(argv=None):
    return not_built("ins-import", "issue 6 (importers)", argv, "Convert KF-GINS, RTKLIB or CSV data into the project's MCAP log.")


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
