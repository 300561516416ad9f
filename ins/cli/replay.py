"""`ins-replay`: replay a recorded MCAP log through the navigation pipeline.

    ins-replay LOG.mcap [--out DIR] [--smooth] [--rrd FILE | --viewer] [--heading DEG[,SIGMA_DEG]]
        [--export tum,kml,gpx,geojson]
    ins-replay BAG.mcap --topics imu=/imu/data,fix=/gps/fix,vel=/gps/vel --imu-profile P

The live pipeline fed from the log, as fast as the machine allows. Writes DIR/trajectory.csv
(time, position, velocity, attitude, their σ, biases), DIR/nav.mcap (/nav/state, /nav/fix,
/nav/innovation, /events beside the log's fixes) and DIR/summary.json, and prints a summary.
The profiles stored in the log are used unless overridden. A log with a damaged tail replays up
to the damage, writes its outputs and exits with status 1 naming the damage; so does a run that
never navigated (no solution), naming why and the option that would give one.
"""
from __future__ import annotations

from pathlib import Path

from ins.cli.common import add_estimate, add_heading, logger, parser, run_main
from ins.errors import InputError, NoResultError

#: what ins-replay writes into DIR (all replaced together; one not written this time is removed)
OUTPUTS = ("trajectory.csv", "nav.mcap", "summary.json", "trajectory.tum", "trajectory.kml", "trajectory.gpx",
           "trajectory.geojson")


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
    p.add_argument("--nav-rate-hz", "--rate", dest="rate", type=float, metavar="HZ",
                   help="solution output rate (default: every IMU sample; --rate is the old name)")
    add_heading(p)
    add_estimate(p)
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
    from ins.log.export import parse_formats
    from ins.log.rosbag import parse_topics

    try:
        exports = parse_formats(a.export) if a.export else []
        topics = parse_topics(a.topics) if a.topics else None
    except ValueError as e:
        raise InputError(f"ins-replay: {e}") from None
    out = Path(a.out) if a.out else Path(Path(a.log).stem + "-replay")  # in the working directory
    over = {"imu_profile": a.imu_profile, "filter_profile": a.filter_profile,
            "mounting_profile": a.mounting, "gnss_profile": a.gnss_profile}
    if a.heading is not None:
        over.update(heading_deg=a.heading[0], heading_sigma_deg=a.heading[1])
    if a.estimate is not None:
        over.update(estimate=a.estimate)
    s, res = _run(a, out, over, exports, topics)
    print(f"{a.log} → {out}/trajectory.csv" + ("" if a.no_mcap else f", {out}/nav.mcap")
          + (f", {a.rrd}" if a.rrd else "") + "".join(f", {out}/trajectory.{x}" for x in exports))
    from ins.replay import format_summary

    print(format_summary(s))
    _verdict(a, s, res)
    return 0


def _run(a, out: Path, over: dict, exports=(), topics=None):
    """The replay, its files staged and renamed into ``out`` (and the .rrd) when all are written."""
    import contextlib

    from ins.cli.kernels import compile_notice
    from ins.cli.outputs import atomic_file, out_dir, staged_dir
    from ins.cli.progress import wanted
    from ins.replay import replay

    out_dir(out)  # before the slow part: a --out that names a file is a sentence, not a traceback
    with contextlib.ExitStack() as st:
        stage = st.enter_context(staged_dir(out, OUTPUTS))
        rrd = str(st.enter_context(atomic_file(a.rrd, "--rrd"))) if a.rrd else None
        st.enter_context(compile_notice())
        return replay(a.log, stage, profiles_override=over, rrd=rrd, viewer=a.viewer, smooth=a.smooth,
                      progress=not a.no_progress and wanted(), write_mcap=not a.no_mcap,
                      output_rate_hz=a.rate, mcap_rate_hz=a.mcap_rate or None, exports=list(exports),
                      topics=topics)


def _verdict(a, s, res) -> None:
    """Status 1 for a run without a solution (why, and the option that fixes it) or a cut log."""
    k = s.warning.find("no solution:")  # the replay appends its own no-solution note to the log's warning
    damage = (s.warning[:k] if k >= 0 else s.warning).rstrip("; ")
    if len(res.solution):
        if damage:
            raise NoResultError(f"{a.log}: the log is damaged ({damage}); the outputs cover it up to the damage")
        return
    from ins.cli.nosolution import no_solution_reason
    from ins.replay import load_log, pipeline_config

    loaded = load_log(a.log)
    cfg = pipeline_config(loaded.profiles, source=a.log, filter_profile=a.filter_profile)
    if damage:
        logger().warning(f"{a.log}: the log is damaged ({damage})")
    raise NoResultError(f"{a.log}: " + no_solution_reason(res.events, loaded.fixes, cfg.filter_profile,
                                                          heading_given=a.heading is not None))


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
