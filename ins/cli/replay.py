"""`ins-replay`: replay a recorded MCAP log through the navigation pipeline.

    ins-replay LOG.mcap [--out DIR] [--smooth] [--rrd FILE | --viewer] [--export tum,kml,gpx,geojson]
    ins-replay BAG.mcap --topics imu=/imu/data,fix=/gps/fix,vel=/gps/vel --imu-profile P

The live pipeline fed from the log, as fast as the machine allows. Writes DIR/trajectory.csv
(time, position, velocity, attitude, their σ, biases), DIR/nav.mcap (/nav/state, /nav/fix,
/nav/innovation, /events beside the log's fixes) and DIR/summary.json, and prints a summary.
The profiles stored in the log are used unless overridden. A log with a damaged tail replays up
to the damage, with a warning.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ins.cli.common import parser, run_main


def _main(argv=None):
    p = parser("ins-replay", __doc__)
    p.add_argument("log", metavar="LOG.mcap")
    p.add_argument("--out", default=None, metavar="DIR", help="output directory (default: ./LOGNAME-replay)")
    p.add_argument("--smooth", action="store_true", help="run the backward smoother (ins.smoother) as well")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--rrd", metavar="FILE", help="write a rerun recording")
    g.add_argument("--viewer", action="store_true", help="open the rerun viewer")
    p.add_argument("--imu-profile", help="override the log's IMU profile (path or bundled name)")
    p.add_argument("--filter-profile", help="override the log's filter profile")
    p.add_argument("--mounting", help="override the log's mounting profile")
    p.add_argument("--gnss-profile", help="override the log's GNSS profile")
    p.add_argument("--rate", type=float, metavar="HZ", help="solution output rate (default: every IMU sample)")
    p.add_argument("--mcap-rate", type=float, default=5.0, metavar="HZ",
                   help="/nav/* rate in DIR/nav.mcap (default 5; 0 = every epoch, about 125 µs each)")
    p.add_argument("--no-mcap", action="store_true", help="do not write DIR/nav.mcap")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--export", metavar="FORMATS",
                   help="also write DIR/trajectory.{tum,kml,gpx,geojson} (comma-separated list)")
    p.add_argument("--topics", metavar="ROLE=TOPIC,...",
                   help="a ROS 2 bag's topics: imu= (sensor_msgs/Imu), fix= (NavSatFix), vel= "
                        "(TwistWithCovarianceStamped, ENU); default: found by message type")
    a = p.parse_args(argv)
    from ins.errors import InputError
    from ins.log.export import parse_formats
    from ins.log.rosbag import parse_topics
    from ins.replay import format_summary, replay

    try:
        exports = parse_formats(a.export) if a.export else []
        topics = parse_topics(a.topics) if a.topics else None
    except ValueError as e:
        raise InputError(f"ins-replay: {e}") from None

    out = Path(a.out) if a.out else Path(Path(a.log).stem + "-replay")  # in the working directory
    over = {"imu_profile": a.imu_profile, "filter_profile": a.filter_profile,
            "mounting_profile": a.mounting, "gnss_profile": a.gnss_profile}
    s, _ = replay(a.log, out, profiles_override=over, rrd=a.rrd, viewer=a.viewer, smooth=a.smooth,
                  progress=not a.no_progress and sys.stderr.isatty(), write_mcap=not a.no_mcap,
                  output_rate_hz=a.rate, mcap_rate_hz=a.mcap_rate or None, exports=exports, topics=topics)
    if s.warning:
        print(f"ins-replay: warning: {s.warning}", file=sys.stderr)
    print(f"{a.log} → {out}/trajectory.csv" + ("" if a.no_mcap else f", {out}/nav.mcap")
          + (f", {a.rrd}" if a.rrd else "") + "".join(f", {out}/trajectory.{x}" for x in exports))
    print(format_summary(s))
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
