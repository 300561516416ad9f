"""`ins-log`: inspect and repair the project's MCAP logs.

  ins-log info LOG.mcap                 topics, message counts, time span, profiles, damage
  ins-log recover BROKEN.mcap FIXED.mcap  salvage every complete message of a cut file
  ins-log export NAV.mcap --format tum|kml|gpx|geojson --out FILE
                                        the /nav/state solution as a TUM trajectory (map ENU,
                                        Unix UTC s: what evo reads) or a WGS-84 track
"""
from __future__ import annotations

import math

from ins.cli.common import parser, run_main


def _fmt_time(t_s: float) -> str:
    from gnss.gpstime import gps_s_to_utc_datetime, gps_s_to_week_tow

    if not math.isfinite(t_s) or t_s < 1e8:  # not a GPS time (device clock before the fix)
        return f"{t_s:.3f} s"
    w, tow = gps_s_to_week_tow(t_s)
    return f"{gps_s_to_utc_datetime(t_s).strftime('%Y-%m-%d %H:%M:%S.%f')[:-3]} UTC (GPS week {w}, {tow:.3f} s)"


def cmd_info(args) -> int:
    from ins.log import LogReader

    r = LogReader(args.log, warn=False)
    summ = r.summary()
    schemas = r.schemas
    print(f"log: {args.log}")
    if summ:
        t0 = min(v[1] for v in summ.values())
        t1 = max(v[2] for v in summ.values())
        print(f"time span: {_fmt_time(t0)} → {_fmt_time(t1)}  ({t1 - t0:.3f} s)")
    print(f"{'topic':<18} {'messages':>9}  {'rate Hz':>8}  schema")
    for topic, (n, a, b) in summ.items():
        rate = (n - 1) / (b - a) if n > 1 and b > a else float("nan")
        print(f"{topic:<18} {n:>9}  {rate:>8.2f}  {schemas.get(topic, '')}")
    try:
        profs = r.profiles
        print("profiles: " + (", ".join(f"{role}={p.name}" for role, p in profs.items()) or "none"))
    except Exception as e:  # a damaged profile record: say so, keep going
        print(f"profiles: unreadable ({e})")
    sw = r.metadata.get("software", {})
    if sw:
        print(f"software: {sw.get('name', '')} {sw.get('version', '')} {sw.get('git', '')}".rstrip())
    if not r.complete:
        print(f"warning: {r.warning}")
        print(f"         run: ins-log recover {args.log} FIXED.mcap")
    return 0


def cmd_recover(args) -> int:
    from ins.log.recover import recover

    rep = recover(args.broken, args.fixed, force=args.force)
    state = "complete" if rep.complete else f"damaged at byte {rep.damage_offset} of {rep.file_size} ({rep.damage_reason})"
    print(f"{args.broken}: {state}")
    print(f"recovered {rep.messages} messages into {args.fixed}:")
    for t, n in sorted(rep.per_topic.items()):
        print(f"  {t:<18} {n:>9}")
    return 0


def cmd_export(args) -> int:
    from ins.errors import InputError
    from ins.log import LogReader
    from ins.log import ros_pose
    from ins.log.export import export

    r = LogReader(args.log)
    sol = r.nav()
    if sol is None or len(sol) == 0:
        raise InputError(f"{args.log}: no /nav/state solution to export (is it a replay's nav.mcap?)")
    meta = r.metadata.get("map_origin")
    origin = ros_pose.origin_from_metadata(meta) if meta else ros_pose.map_origin(sol, r.fixes())
    export(sol, args.format, args.out, origin)
    print(f"{args.log} → {args.out} ({args.format}, {len(sol)} epochs)")
    return 0


def _main(argv=None) -> int:
    p = parser("ins-log", __doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    pi = sub.add_parser("info", help="topics, counts, time span, profiles")
    pi.add_argument("log")
    pr = sub.add_parser("recover", help="salvage every complete message of a truncated log")
    pr.add_argument("broken")
    pr.add_argument("fixed", help="a new file: never the input, never a complete log")
    pr.add_argument("--force", action="store_true", help="replace an existing FIXED that is no complete log")
    pe = sub.add_parser("export", help="the solution as TUM, KML, GPX or GeoJSON")
    pe.add_argument("log", metavar="NAV.mcap")
    pe.add_argument("--format", required=True, choices=["tum", "kml", "gpx", "geojson"])
    pe.add_argument("--out", required=True, metavar="FILE")
    args = p.parse_args(argv)
    return {"info": cmd_info, "recover": cmd_recover, "export": cmd_export}[args.cmd](args)


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
