"""`ins-allan`: Overlapping Allan deviation and IEEE-952 noise fit of static IMU recordings."""
from __future__ import annotations

from ins.cli.common import not_built, run_main


def _main(argv=None):
    return not_built("ins-allan", "issue 3 (noise characterization)", argv, "Overlapping Allan deviation and IEEE-952 noise fit of static IMU recordings.")


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
