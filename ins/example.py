"""`make run` (``python -m ins.example``): the README's main job on the bundled drive-0708 log.

Replays ``examples/drive-0708.mcap`` through the navigation pipeline and runs the GNSS-outage
drill of the navigation issue on it (10, 30 and 60 s windows every 90 s from 60 s after the start
of motion), with no hardware and nothing outside the repository. Writes into ``out/example/``:

- ``trajectory.csv``, ``nav.mcap``, ``summary.json``, ``replay.rrd`` — the full replay;
- ``outages.json``, ``outages.png``, ``drift_table.txt`` — the drill;
- ``drill.rrd`` — one run with every 60 s window withheld, windows marked, for the viewer
  (``rerun out/example/drill.rrd``).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
EXAMPLE_LOG = REPO / "examples" / "drive-0708.mcap"

#: What others measured on this drive (../shared/data/README.md, restated in examples/README.md):
#: mean horizontal drift after 10 / 30 / 60 s of withheld GNSS, 5 windows every 90 s.
ANCHORS = {"C++ 21-state loosely coupled filter (position updates only)": (5.9, 75.0, 372.0),
           "pyins 1.0.1 with its body-velocity (non-holonomic) measurement": (1.4, 3.9, 17.5)}


def main(argv=None) -> int:
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    os.environ.setdefault("MPLBACKEND", "Agg")
    ap = argparse.ArgumentParser(prog="python -m ins.example", description=__doc__.splitlines()[0])
    ap.add_argument("--log", default=str(EXAMPLE_LOG))
    ap.add_argument("--out", default=str(Path("out") / "example"))
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--lengths", default="10,30,60", help="outage lengths, s (the navigation issue's)")
    ap.add_argument("--every", type=float, default=90.0, help="window spacing, s (0: one window)")
    a = ap.parse_args(argv)
    from ins.cli.common import run_main

    return run_main(lambda _argv: _run(a), [])


def _run(a) -> int:
    from ins import outage as O
    from ins.errors import InputError
    from ins.replay import format_summary, load_log, replay

    log, out = Path(a.log), Path(a.out)
    if not log.is_file():
        raise InputError(f"{log}: the bundled example log is missing (rebuild it: tools/make_example.py)")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    print(f"== replay of {log.name} (the live pipeline fed from the log)")
    s, _ = replay(log, out, rrd=str(out / "replay.rrd"))
    print(format_summary(s))
    lengths = [float(x) for x in a.lengths.split(",")]
    print(f"== GNSS outage drill: {', '.join(f'{x:g}' for x in lengths)} s windows every {a.every:g} s "
          "from 60 s after the start of motion")
    loaded = load_log(log)
    res = O.drill(loaded, lengths, every_s=a.every or None, jobs=a.jobs, out_dir=out,
                  rrd=str(out / "drill.rrd"))
    lines = [res["table"]]
    summ = res["summary"]
    if all(k in summ for k in ("10", "30", "60")) and log.name == EXAMPLE_LOG.name:
        lines += ["", "others on the same drive and windows (mean horizontal, m, after 10 / 30 / 60 s):"]
        for name, v in ANCHORS.items():
            lines.append(f"  {v[0]:6.1f} {v[1]:6.1f} {v[2]:6.1f}   {name}")
        lines.append(f"  {summ['10']['mean_horizontal_m']:6.1f} {summ['30']['mean_horizontal_m']:6.1f} "
                     f"{summ['60']['mean_horizontal_m']:6.1f}   this pipeline")
    table = "\n".join(lines)
    print(table)
    (out / "drift_table.txt").write_text(table + "\n")
    print(f"== wrote {out}/: trajectory.csv, nav.mcap, summary.json, replay.rrd, outages.json, outages.png, "
          f"drift_table.txt, drill.rrd  ({time.perf_counter() - t0:.0f} s)")
    print(f"   view: rerun {out / 'drill.rrd'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
