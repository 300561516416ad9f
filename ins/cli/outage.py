"""`ins-outage`: GNSS-outage drills: drift against outage length.

    ins-outage LOG.mcap --length 10,30,60 [--every 90] [--start S] [--out DIR]

S is in seconds from the log's first IMU sample (default: 60 s after the start of motion). For
each window GNSS is withheld, the pipeline navigates on the IMU alone (with its ZUPT/NHC aids),
and the solution at the window's end is compared with /truth when the log has it, else with the
withheld fixes (through the lever arm). Writes DIR/outages.json, DIR/outages.png (error growth
with the predicted 3σ envelope) and prints the table. The log is navigated once with GNSS and
each window branches off that pass at its start (the same numbers as a run per window).
"""
from __future__ import annotations

import sys
from pathlib import Path

from ins.cli.common import parser, run_main
from ins.errors import InputError


def _lengths(s: str) -> list[float]:
    try:
        v = [float(x) for x in s.split(",") if x.strip()]
    except ValueError:
        raise InputError(f"--length: {s!r} is not a comma-separated list of seconds") from None
    if not v or any(not (x > 0) for x in v):
        raise InputError(f"--length: {s!r}: lengths must be positive seconds")
    return sorted(set(v))


def _main(argv=None):
    p = parser("ins-outage", __doc__)
    p.add_argument("log", metavar="LOG.mcap")
    p.add_argument("--length", required=True, metavar="L1,L2,...", help="outage lengths, s")
    p.add_argument("--every", type=float, metavar="S", help="repeat the windows every S seconds")
    p.add_argument("--start", type=float, metavar="S", help="first window, s after the first IMU sample")
    p.add_argument("--count", type=int, metavar="N", help="at most N windows")
    p.add_argument("--out", default=None, metavar="DIR", help="output directory (default: ./LOGNAME-outage)")
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="accepted for old command lines; ignored (one pass, one process)")
    p.add_argument("--rrd", metavar="FILE", help="also write one run with every longest window withheld, as .rrd")
    p.add_argument("--imu-profile", help="override the log's IMU profile")
    p.add_argument("--filter-profile", help="override the log's filter profile")
    p.add_argument("--mounting", help="override the log's mounting profile")
    a = p.parse_args(argv)
    if a.every is not None and not a.every > 0:
        raise InputError(f"--every: {a.every!r} must be positive seconds")
    lengths = _lengths(a.length)
    from ins import outage as O
    from ins.replay import load_log

    out = Path(a.out) if a.out else Path(Path(a.log).stem + "-outage")  # in the working directory
    out.mkdir(parents=True, exist_ok=True)
    loaded = load_log(a.log)
    if loaded.warning:
        print(f"ins-outage: warning: {loaded.warning}", file=sys.stderr)
    cfg_kw = {"imu_profile": a.imu_profile, "filter_profile": a.filter_profile, "mounting_profile": a.mounting}
    res = O.drill(loaded, lengths, every_s=a.every, start_s=a.start, count=a.count, jobs=a.jobs,
                  cfg_kw=cfg_kw, out_dir=out, rrd=a.rrd)
    print(res["table"])
    print(f"wrote {out / 'outages.json'}, {out / 'outages.png'}" + (f", {a.rrd}" if a.rrd else ""))
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
