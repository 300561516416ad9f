"""`ins-replay`: Replay a recorded MCAP log through the navigation pipeline."""
from __future__ import annotations

from ins.cli.common import not_built, run_main


def _main(argv=None):
    return not_built("ins-replay", "issue 6 (replay)", argv, "Replay a recorded MCAP log through the navigation pipeline.")


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
