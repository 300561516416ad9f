"""`make run` (``python -m ins.example``): the README's main job on the bundled drive-0708 log.

Replays ``examples/drive-0708.mcap`` through the navigation pipeline and runs GNSS-outage drills
on it, with no hardware and nothing outside the repository:

- the headline: 10, 30 and 60 s windows every 5 s from 45 s after the first IMU sample (the
  dense sweep: every start the drive offers, not a handful);
- the navigation issue's protocol: the same lengths every 90 s from 60 s after the start of
  motion, beside what others measured on those windows;
- long windows: 120 s and 360 s every 90 s from the same start, as many as the drive holds.

Writes into ``out/example/``:

- ``trajectory.csv``, ``nav.mcap``, ``summary.json``, ``replay.rrd`` — the full replay;
- ``outages.json``, ``outages.png`` — the 90 s protocol; ``outages-dense.json``,
  ``outages-dense.png`` — the dense sweep; ``outages-long-120.json``, ``.png`` and
  ``outages-long-360.*`` — the long windows; ``drift_table.txt`` — everything printed about the drills;
- ``drill.rrd`` — one run with every 60 s window of the protocol withheld, windows marked, for
  the viewer (``rerun out/example/drill.rrd``).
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
#: the dense sweep's first start, s after the first IMU sample (the drive moves from about 36 s)
DENSE_START_S = 45.0
#: the protocol's window spacing, s
PROTOCOL_EVERY_S = 90.0


def main(argv=None) -> int:
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    os.environ.setdefault("MPLBACKEND", "Agg")
    ap = argparse.ArgumentParser(prog="python -m ins.example", description=__doc__.splitlines()[0])
    ap.add_argument("--log", default=str(EXAMPLE_LOG))
    ap.add_argument("--out", default=str(Path("out") / "example"))
    ap.add_argument("--jobs", type=int, default=None, help="accepted for old command lines; ignored")
    ap.add_argument("--lengths", default="10,30,60", help="outage lengths, s (the navigation issue's)")
    ap.add_argument("--every", type=float, default=5.0, help="the dense sweep's window spacing, s (0: one window)")
    ap.add_argument("--long", default="120,360", help="long outage lengths, s, every 90 s where they fit")
    a = ap.parse_args(argv)
    from ins.cli.common import run_main

    return run_main(lambda _argv: _run(a), [])


def _floats(s: str) -> list[float]:
    return [float(x) for x in s.split(",") if x.strip()]


def _protocol_lines(res, log: Path) -> list[str]:
    from ins.outage import summary_table

    summ = res["summary"]
    lines = [summary_table(summ)]
    if all(k in summ for k in ("10", "30", "60")) and log.name == EXAMPLE_LOG.name:
        lines += ["", "others on the same drive and windows (mean horizontal, m, after 10 / 30 / 60 s):"]
        for name, v in ANCHORS.items():
            lines.append(f"  {v[0]:6.1f} {v[1]:6.1f} {v[2]:6.1f}   {name}")
        lines.append(f"  {summ['10']['mean_horizontal_m']:6.1f} {summ['30']['mean_horizontal_m']:6.1f} "
                     f"{summ['60']['mean_horizontal_m']:6.1f}   this pipeline")
    return lines


def _long_lines(loaded, lengths: list[float], out: Path) -> list[str]:
    """Each long length its own drill (a 360 s window fits where a 120 s one does not need to
    wait for it), the windows listed with their predicted σ."""
    from ins import outage as O
    from ins.errors import InputError

    lines = []
    for L in lengths:
        try:
            res = O.drill(loaded, [L], every_s=PROTOCOL_EVERY_S, out_dir=out, stem=f"outages-long-{L:g}")
        except InputError as e:
            lines.append(f"{L:g} s windows: none fits on this log ({e}): skipped")
            continue
        lines.append(res["table"].split("\n", 1)[1])  # the rows and summary, without the title
    return lines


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
    from ins.cli.common import configure_logging
    from ins.cli.kernels import compile_notice

    configure_logging("make run")  # the one-line notice below when the kernels compile (first run)
    with compile_notice():
        s, _ = replay(log, out, rrd=str(out / "replay.rrd"))
    print(format_summary(s))
    lengths = _floats(a.lengths)
    loaded = load_log(log)
    lines = []
    dense = O.drill(loaded, lengths, every_s=a.every or None, start_s=DENSE_START_S, out_dir=out,
                    stem="outages-dense")
    lines += [f"== GNSS outage drills, headline: {', '.join(f'{x:g}' for x in lengths)} s windows every "
              f"{a.every:g} s from {DENSE_START_S:g} s ({len(dense['starts'])} windows; outages-dense.json)",
              O.summary_table(dense["summary"])]
    proto = O.drill(loaded, lengths, every_s=PROTOCOL_EVERY_S, out_dir=out, rrd=str(out / "drill.rrd"))
    lines += ["", f"== the same lengths every {PROTOCOL_EVERY_S:g} s from 60 s after the start of motion "
              f"({len(proto['starts'])} windows; outages.json)"] + _protocol_lines(proto, log)
    long_lengths = _floats(a.long)
    if long_lengths:
        lines += ["", f"== long windows: {', '.join(f'{x:g}' for x in long_lengths)} s every {PROTOCOL_EVERY_S:g} s "
                  "from 60 s after the start of motion (outages-long-*.json)"] + _long_lines(loaded, long_lengths, out)
    table = "\n".join(lines)
    print(table)
    (out / "drift_table.txt").write_text(table + "\n")
    print(f"== wrote {out}/: trajectory.csv, nav.mcap, summary.json, replay.rrd, outages.json, outages.png, "
          f"outages-dense.*, outages-long-*, drift_table.txt, drill.rrd  ({time.perf_counter() - t0:.0f} s)")
    print(f"   view: rerun {out / 'drill.rrd'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
