"""`ins-run`: read the ADIS16354 and u-blox receiver over serial, record MCAP, navigate live.

    ins-run --imu PORT --gps PORT [--duration S] [--record LOG.mcap]
            [--viewer spawn|connect URL|save FILE|none] [--imu-profile ..] [--mounting ..]

Records every raw frame and decoded sample (crash-safe: a killed run leaves a log that
``ins-log recover`` reads up to the last half second), aligns while stationary, navigates with
the same pipeline as ``ins-replay``, and prints one status line a second. Ctrl-C or SIGTERM ends
cleanly with the log finished. A port that vanishes is reopened when it comes back.
"""
from __future__ import annotations

import datetime as _dt
import os
import signal

from ins.cli.common import add_estimate, add_heading, parser, run_main
from ins.config import resolve_profile
from ins.errors import InputError

VIEWER_MODES = ("spawn", "connect", "save", "none")


def build_parser():
    p = parser("ins-run", __doc__)
    p.add_argument("--imu", required=True, metavar="PORT", help="ADIS16354 bridge serial port (e.g. /dev/ttyUSB0)")
    p.add_argument("--gps", required=True, metavar="PORT", help="u-blox receiver serial port (e.g. /dev/ttyACM0)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    p.add_argument("--record", metavar="LOG.mcap", default=None,
                   help="log file (default: ins-YYYYmmdd-HHMMSS.mcap in the current folder); made once both "
                        "devices answered; an existing file is refused unless --force")
    p.add_argument("--force", action="store_true", help="let --record replace an existing file")
    p.add_argument("--stop-when-gone", type=float, default=10.0, metavar="S",
                   help="end the run (log finished) when both devices have been gone S seconds (default 10; 0: never)")
    p.add_argument("--viewer", nargs="+", default=["none"], metavar=("MODE", "TARGET"),
                   help="rerun viewer: spawn | connect [URL] | save [FILE.rrd] (default: the log's name with .rrd) | "
                        "none (default)")
    p.add_argument("--imu-profile", default="adis16354", help="IMU profile name or .toml (default adis16354)")
    p.add_argument("--gnss-profile", default="lea-6t", help="GNSS profile name or .toml (default lea-6t)")
    p.add_argument("--mounting", default="default", help="mounting profile name or .toml (default: default)")
    p.add_argument("--filter-profile", "--filter", dest="filter", default="filter",
                   help="filter profile name or .toml (default: filter; --filter is the old name)")
    p.add_argument("--imu-baud", type=int, default=None, help="bridge baud (default: the IMU profile's, 500000)")
    p.add_argument("--gps-baud", type=int, default=None, help="receiver baud (default: the GNSS profile's)")
    p.add_argument("--imu-rate-hz", type=float, default=None,
                   help="configure this sample rate (SMPL_PRD; default the profile's sampling.rate_hz)")
    p.add_argument("--gnss-rate-hz", type=float, default=None,
                   help="configure this navigation rate (CFG-RATE, ≤ 5 Hz; default the profile's)")
    p.add_argument("--no-configure", action="store_true", help="do not configure the devices, just listen")
    add_heading(p)
    add_estimate(p)
    p.add_argument("--nav-rate-hz", type=float, default=10.0, help="solution output rate to log and viewer (default 10)")
    p.add_argument("--stats", metavar="FILE.json", help="write a summary (counts, latency percentiles) at the end")
    return p


def _viewer(args: list[str], record: str) -> tuple[str, str | None]:
    mode = args[0]
    if mode not in VIEWER_MODES:
        raise InputError(f"--viewer: unknown mode '{mode}' (one of {', '.join(VIEWER_MODES)})")
    if mode == "save" and len(args) == 1:
        return mode, os.path.splitext(record)[0] + ".rrd"  # beside the log
    if mode in ("spawn", "none") and len(args) != 1:
        raise InputError(f"--viewer {mode} takes no target, got {' '.join(args[1:])}")
    if len(args) > 2:
        raise InputError(f"--viewer takes a mode and at most one target, got {' '.join(args)}")
    return mode, (args[1] if len(args) == 2 else None)


def _main(argv=None):
    a = build_parser().parse_args(argv)
    record = a.record or _dt.datetime.now().strftime("ins-%Y%m%d-%H%M%S.mcap")
    mode, target = _viewer(a.viewer, record)
    if not a.stop_when_gone >= 0:
        raise InputError(f"--stop-when-gone must be ≥ 0 s, got {a.stop_when_gone}")
    if a.duration is not None and not a.duration > 0:
        raise InputError(f"--duration must be > 0, got {a.duration}")
    for name in ("imu_rate_hz", "gnss_rate_hz", "nav_rate_hz"):
        v = getattr(a, name)
        if v is not None and not v > 0:
            raise InputError(f"--{name.replace('_', '-')} must be > 0, got {v}")
    for flag, port in (("--imu", a.imu), ("--gps", a.gps)):
        # a port missing at start is a typo, an unplugged device, or an emulator started a
        # moment ago: waited for a few seconds (during the start-up), then one clear error
        if "://" not in port and not os.path.exists(port):
            print(f"ins-run: {port} ({flag}) is not there yet: waiting a few seconds for it", flush=True)
    _check_outputs(record, target if mode == "save" else None, a.force)
    from ins.live import LiveConfig

    cfg = LiveConfig(
        imu_port=a.imu, gps_port=a.gps,
        imu_profile=resolve_profile(a.imu_profile, "imu"), gnss_profile=resolve_profile(a.gnss_profile, "gnss"),
        mounting_profile=resolve_profile(a.mounting, "mounting"), filter_profile=resolve_profile(a.filter, "filter"),
        record_path=record, duration_s=a.duration, viewer_mode=mode, viewer_target=target,
        imu_baud=a.imu_baud, gps_baud=a.gps_baud, configure=not a.no_configure, imu_rate_hz=a.imu_rate_hz,
        gnss_rate_hz=a.gnss_rate_hz, heading_deg=a.heading[0] if a.heading else None,
        heading_sigma_deg=a.heading[1] if a.heading else None, estimate=a.estimate, output_rate_hz=a.nav_rate_hz,
        status=not a.quiet, stats_path=a.stats, stop_when_gone_s=a.stop_when_gone)
    from ins.live import LiveSession
    from ins.live.report import lost_text

    sess = LiveSession(cfg)
    old = {s: signal.signal(s, sess.stop) for s in (signal.SIGINT, signal.SIGTERM)}
    print(f"ins-run: the log {record} is made once both devices answer", flush=True)
    try:
        rc = sess.run()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    s = sess.summary()
    print(f"ins-run: {s['imu_samples']} IMU samples ({lost_text(s)}; {s['imu_flagged']} flagged), "
          f"{s['fixes']} fixes; " + (f"log finished: {record}" if sess.writer.opened
                                      else "no device answered: no log written"), flush=True)
    return rc


def _check_outputs(record: str, rrd: str | None, force: bool) -> None:
    """A recording is never replaced by accident, and its folder must be there."""
    for path, what in ((record, "--record"), (rrd, "--viewer save")):
        if path is None:
            continue
        if os.path.isdir(path):
            raise InputError(f"{path}: {what} names a folder, not a file")
        if os.path.exists(path) and not force:
            raise InputError(f"{path}: exists ({what}); choose another name, or add --force to replace it")
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise InputError(f"{path}: {what}: no such folder {folder}")
        if not os.access(folder, os.W_OK):
            raise InputError(f"{path}: {what}: cannot write in {folder}")


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
