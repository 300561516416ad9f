"""`ins-outage`: GNSS-outage drills: drift against outage length."""
from __future__ import annotations

from ins.cli.common import not_built, run_main


def _main(argv=None):
    return not_built("ins-outage", "issue 6 (outage drills)", argv, "GNSS-outage drills: drift against outage length.")


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
