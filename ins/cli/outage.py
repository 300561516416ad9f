"""`ins-outage`: GNSS-outage drills: drift against outage length.

    ins-outage LOG.mcap --length 10,30,60 [--every 90] [--start S] [--out DIR] [--heading DEG[,SIGMA_DEG]]

S is in seconds from the log's first IMU sample (default: 60 s after the start of motion). For
each window GNSS is withheld, the pipeline navigates on the IMU alone (with its ZUPT/NHC aids),
and the solution at the window's end is compared with /truth when the log has it, else with the
withheld fixes (through the lever arm). Writes DIR/outages.json, DIR/outages.png (error growth
with the predicted 3σ envelope) and prints the table. The log is navigated once with GNSS and
each window branches off that pass at its start (the same numbers as a run per window). When no
window has a solution (the filter never navigated) it exits with status 1 naming why; a damaged
log is drilled up to the damage and exits with status 1 naming it.
"""
from __future__ import annotations

from pathlib import Path

from ins.cli.common import add_estimate, add_heading, logger, parser, run_main
from ins.errors import InputError, NoResultError

#: what ins-outage writes into DIR
OUTPUTS = ("outages.json", "outages.png")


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
    p.add_argument("--gnss-profile", help="override the log's GNSS profile")
    add_heading(p)
    add_estimate(p)
    a = p.parse_args(argv)
    if a.every is not None and not a.every > 0:
        raise InputError(f"--every: {a.every!r} must be positive seconds")
    lengths = _lengths(a.length)
    from ins import outage as O
    from ins.cli.kernels import compile_notice
    from ins.cli.outputs import atomic_file, out_dir, staged_dir
    from ins.replay import load_log

    out = out_dir(a.out if a.out else Path(a.log).stem + "-outage")  # default: in the working directory
    loaded = load_log(a.log)
    if loaded.warning:
        logger().warning(loaded.warning)
    cfg_kw = {"imu_profile": a.imu_profile, "filter_profile": a.filter_profile, "mounting_profile": a.mounting,
              "gnss_profile": a.gnss_profile}
    if a.heading is not None:
        cfg_kw.update(heading_deg=a.heading[0], heading_sigma_deg=a.heading[1])
    if a.estimate is not None:
        cfg_kw.update(estimate=a.estimate)
    with staged_dir(out, OUTPUTS) as stage, compile_notice():
        with atomic_file(a.rrd, "--rrd") if a.rrd else _no_file() as rrd:
            res = O.drill(loaded, lengths, every_s=a.every, start_s=a.start, count=a.count, jobs=a.jobs,
                          cfg_kw=cfg_kw, out_dir=stage, rrd=str(rrd) if rrd else None)
    print(res["table"])
    print(f"wrote {out / 'outages.json'}, {out / 'outages.png'}" + (f", {a.rrd}" if a.rrd else ""))
    if all(len(w.curve_t_s) == 0 for w in res["runs"]):
        raise NoResultError(f"{a.log}: no window could be evaluated: " + _why(loaded, res, lengths, cfg_kw, a))
    if loaded.warning:
        raise NoResultError(f"{a.log}: the log is damaged ({loaded.warning}); drilled up to the damage")
    return 0


def _no_file():
    import contextlib

    return contextlib.nullcontext(None)


def _why(loaded, res, lengths, cfg_kw: dict, a) -> str:
    """Why the filter never navigated: the first window's run again, up to its end, for its events."""
    from ins.cli.nosolution import no_solution_reason
    from ins.replay import feed, pipeline_config

    cfg = pipeline_config(loaded.profiles, source=a.log, **cfg_kw)
    t_stop = float(loaded.imu.t_s[0]) + min(res["starts"] or [0.0]) + max(lengths)
    run = feed(cfg, loaded.imu, loaded.fixes, t_stop_s=t_stop)
    if len(run.solution):
        return "the filter navigated, but no reference point (truth or withheld fix) falls in the windows"
    return no_solution_reason(run.events, loaded.fixes, cfg.filter_profile, heading_given=a.heading is not None)


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
