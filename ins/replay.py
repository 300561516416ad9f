"""Replay a recorded log through the live pipeline, and the sinks a replay writes.

A replay is the live code path fed from disk: :func:`feed` is :func:`ins.pipeline.run` (one
:class:`ins.pipeline.Navigator`, IMU batches and fixes pushed in time order as live), so live
use, replay and drills cannot drift apart. A live log's fixes carry the time each reached the
navigator, and the navigator drops a fix by that time alone (``hold_s`` as the run had it):
the replay keeps and drops the fixes live kept and dropped. Everything here is deterministic:
the same log and profiles give byte-identical ``trajectory.csv``.
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ins.config import mounting, Profile, resolve_profile
from ins.errors import InputError
# the solution encoders, the decimation and the CSV writer live in ins.log; their names stay
# importable from here for the callers of the replay's sinks
from ins.log.solution import _log_ns, decimate, encode_nav_fix, encode_nav_state, write_solution_fast  # noqa: F401
from ins.log.trajectory_csv import (  # noqa: F401
    _CSV_DECIMALS, _CSV_INT_LIMIT, _R2D, TRAJECTORY_COLUMNS, _csv_rows, write_trajectory_csv)
from ins.states import ATT, BA, BG, POS, VEL
from ins.types import GnssFix, ImuBatch, SolutionBatch


@dataclass
class LoadedLog:
    """What a replay needs from a log: IMU (IMU axes), fixes, optional truth, its profiles."""

    path: str
    imu: ImuBatch
    fixes: list[GnssFix]
    truth: SolutionBatch | None
    profiles: dict[str, Profile]
    warning: str = ""
    decode_s: float = 0.0
    #: the hold ins-run used (its ``config`` metadata), None for other logs: with the fixes'
    #: arrival times it decides which fixes were too late, so a replay takes the same one
    hold_s: float | None = None


def _recorded_hold(r) -> float | None:
    try:
        return float(r.metadata.get("config", {})["hold_s"])
    except (KeyError, TypeError, ValueError):
        return None


def load_log(path, *, warn: bool = False, topics: dict[str, str] | None = None) -> LoadedLog:
    """Read a log with :class:`ins.log.LogReader` (tolerant: a damaged tail is cut off and
    reported in ``warning``). The project's own logs are read from /imu (+ /imu/meta) and
    /gnss/solution; any other ROS 2 bag, or any file with ``topics`` (role → topic, see
    :mod:`ins.log.rosbag`), from its standard Imu / NavSatFix / TwistWithCovarianceStamped
    topics. InputError names the input that is missing."""
    from ins.config import loads_profile
    from ins.log import LogReader
    from ins.log import rosbag

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such log file")
    t0 = time.process_time()
    r = LogReader(p, warn=warn)
    profiles = dict(r.profiles)
    damage = f" ({r.warning})" if r.warning else ""
    if topics is None and r.count("/imu") and r.count("/gnss/solution"):
        imu, fixes = r.imu(), r.fixes()
    else:
        try:
            b = rosbag.read_bag(r, topics)
        except InputError as e:
            raise InputError(f"{e}{damage}") from None
        imu, fixes = b.imu, b.fixes
        if "mounting" not in profiles:
            profiles["mounting"] = loads_profile(rosbag.ROS_FLU_MOUNTING, f"{p}:ros-flu-imu", "mounting")
    truth = r.truth()
    dt = time.process_time() - t0
    if len(imu) == 0:
        raise InputError(f"{p}: no /imu samples" + damage)
    if not fixes:
        raise InputError(f"{p}: no GNSS fixes (nothing to navigate from)" + damage)
    return LoadedLog(str(p), imu, fixes, truth, profiles, r.warning, dt, _recorded_hold(r))


def pipeline_config(profiles: dict[str, Profile], *, imu_profile: str | None = None,
                    filter_profile: str | None = None, mounting_profile: str | None = None,
                    gnss_profile: str | None = None, withheld=(), output_rate_hz: float | None = None,
                    heading_deg: float | None = None, heading_sigma_deg: float | None = None,
                    source: str = "log", hold_s: float | None = None, estimate: tuple[str, ...] | None = None):
    """PipelineConfig from the log's profiles, each overridable by a path or bundled name;
    ``hold_s`` (None: the default) as the live run had it (:attr:`LoadedLog.hold_s`)."""
    from ins.pipeline import PipelineConfig

    def pick(role: str, override: str | None, default: str | None):
        if override:
            return resolve_profile(override, role)
        if role in profiles:
            return profiles[role]
        return resolve_profile(default, role) if default else None

    imu = pick("imu", imu_profile, None)
    if imu is None:
        raise InputError(f"{source}: the log stores no IMU profile: give --imu-profile")
    hold = {} if hold_s is None else {"hold_s": float(hold_s)}
    return PipelineConfig(imu_profile=imu, filter_profile=pick("filter", filter_profile, "filter"),
                          mounting_profile=pick("mounting", mounting_profile, "default"),
                          gnss_profile=pick("gnss", gnss_profile, None), heading_deg=heading_deg,
                          heading_sigma_deg=heading_sigma_deg,
                          withheld=[(float(a), float(b)) for a, b in withheld],
                          output_rate_hz=output_rate_hz, estimate=estimate, **hold)


def feed(cfg, imu: ImuBatch, fixes: list[GnssFix], progress: Callable[[int], None] | None = None,
         t_stop_s: float | None = None):
    """Run the pipeline over complete streams: :func:`ins.pipeline.run` itself (the one way
    streams are time-merged into a Navigator), on data up to ``t_stop_s`` when given (GPS s on
    the log's IMU clock; drills stop at the end of their window). ``progress(n)`` is called with
    the number of IMU samples pushed.
    """
    from ins import pipeline

    if t_stop_s is not None:
        k = int(np.searchsorted(imu.t_s, t_stop_s, side="right"))
        imu = imu[:k]
        t_off = float(cfg.mounting_profile.get("imu.time_offset_s", 0.0)) if cfg.mounting_profile else 0.0
        t_last = (imu.t_s[-1] if len(imu) else -math.inf) + t_off
        fixes = [f for f in fixes if f.t_s <= t_last]
    if progress is not None:
        try:
            return pipeline.run(cfg, imu, fixes, progress=progress)
        except TypeError:  # a pipeline without the progress hook: run without a bar
            pass
    return pipeline.run(cfg, imu, fixes)


#: most passes of a replay whose learnt time offset moved too far from its start
#: (:meth:`ins.nav.installation.InstallationEstimate.moved_too_far`)
OFFSET_PASSES = 3


def feed_offset_passes(cfg, imu: ImuBatch, fixes: list[GnssFix], progress: Callable[[int], None] | None = None):
    """:func:`feed`, then, while the time offset the filter learnt moved further from the
    profile's than one run learns it, again from the learnt value (the mounting profile's
    ``imu.time_offset_s`` set to it), at most :data:`OFFSET_PASSES` runs in all: a residual of a
    quarter second is learnt 20–60 ms short by one forward run, and to within its σ by a second
    from there (docs/navigation.md "Installation states"). Returns (output, the config of the
    last pass, one sentence per extra pass)."""
    from dataclasses import replace

    from ins.config import with_values
    from ins.nav.installation import InstallationEstimate

    out = feed(cfg, imu, fixes, progress=progress)
    notes = []
    for k in range(1, OFFSET_PASSES):
        est = InstallationEstimate.from_dict(out.installation) if out.installation else None
        if est is None or not est.moved_too_far():
            break
        notes.append(f"time offset: pass {k} moved it {est.time_offset_moved_s:+.3f} s to {est.time_offset_s:+.4f} s, "
                     f"beyond {est.MOVED_PRIOR_SIGMAS:g} prior σ: pass {k + 1} starts from there")
        mount = cfg.mounting_profile or resolve_profile("default", "mounting")
        cfg = replace(cfg, mounting_profile=with_values(mount, {"imu.time_offset_s": est.time_offset_s}))
        out = feed(cfg, imu, fixes)
    return out, cfg, notes


# --- sinks -----------------------------------------------------------------------------------
#: /nav/* rate in the replay's MCAP: even with the numpy encoders the mcap writer costs more a
#: message (two per epoch) than the filter a sample (docs/log-format.md), so the log gets 5 Hz
#: (for Foxglove; above the 4 Hz GNSS) and trajectory.csv and the .rrd every epoch.
NAV_MCAP_RATE_HZ = 5.0


def write_nav_log(path, loaded: LoadedLog, cfg, out, extra_meta: dict[str, str] | None = None,
                  rate_hz: float | None = NAV_MCAP_RATE_HZ) -> dict:
    """The replay's MCAP: /nav/state + /nav/fix and the same epochs as standard messages
    (/nav/odom nav_msgs/Odometry, /tf map → base_link; ins.log.ros_pose) at ``rate_hz``,
    /tf_static (the mounting and the antenna), the log's fixes as /gnss/fix, /nav/innovation,
    /events and the profiles used (metadata ``config`` names the source log, ``map_origin`` the
    ENU origin). Truth and raw data stay in the source log."""
    from ins.log import LogWriter
    from ins.log import ros_pose

    profiles = {"imu": cfg.imu_profile, "filter": cfg.filter_profile, "mounting": cfg.mounting_profile,
                "gnss": cfg.gnss_profile}
    meta = {"source_log": loaded.path, "withheld": json.dumps(cfg.withheld),
            "nav_rate_hz": str(rate_hz or "every epoch")}
    meta.update(extra_meta or {})
    sol = decimate(out.solution, rate_hz)
    with LogWriter(path, profiles={k: v for k, v in profiles.items() if v is not None},
                   config=meta, source="ins-replay", crash_safe=False) as w:
        write_solution_fast(w, sol)
        if len(sol):
            origin = ros_pose.map_origin(sol, loaded.fixes)
            w.write_metadata("map_origin", ros_pose.origin_metadata(origin))
            ns = _log_ns(sol.t_s)
            odom, tf = ros_pose.encode_odometry_tf(sol, origin, ns)
            w.write_encoded("/nav/odom", ns, odom)
            w.write_encoded("/tf", ns, tf)
            m = mounting(cfg.mounting_profile)
            # latched mounting: stamped at the file's first message so a player has it from the start
            t0 = int(min([ns[0]] + [_log_ns([f.t_s])[0] for f in loaded.fixes[:1]]))
            w.write_messages("/tf_static", [t0], [ros_pose.tf_static_message(m.C_b_imu, m.lever_arm_b_m, t0)])
        w.write_navsatfix(loaded.fixes)
        w.write_innovations(out.innovations)
        w.write_events(out.events)
        counts = dict(w.counts)
    return counts


def write_exports(out_dir, loaded: LoadedLog, sol: SolutionBatch, formats) -> list[Path]:
    """DIR/trajectory.{tum,kml,gpx,geojson} of every solution epoch; TUM in the map frame of
    nav.mcap (the same origin: the first usable fix). Nothing is written without a solution."""
    from ins.log import export as X
    from ins.log import ros_pose

    if not formats or len(sol) == 0:
        return []
    origin = ros_pose.map_origin(sol, loaded.fixes)
    return [X.export(sol, f, Path(out_dir) / X.FILE_NAMES[f], origin) for f in formats]


@dataclass
class ReplaySummary:
    duration_s: float
    imu_samples: int
    fixes: int
    fixes_used: int
    fixes_rejected: int
    fixes_unusable: int
    fixes_withheld: int
    solution_epochs: int
    final_sigma: dict = field(default_factory=dict)
    timings_s: dict = field(default_factory=dict)
    warning: str = ""
    #: the installation states the filter estimated (``--estimate``), at the end of the run
    installation: dict | None = None
    #: one sentence per extra pass a learnt time offset asked for (:func:`feed_offset_passes`)
    offset_passes: list = field(default_factory=list)

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def summarize(loaded: LoadedLog, cfg, out, timings: dict) -> ReplaySummary:
    imu = loaded.imu
    pos = [i for i in out.innovations if i.kind == "gnss_pos"]
    used = sum(1 for i in pos if i.accepted)
    rejected = sum(1 for i in pos if not i.accepted)
    unusable = sum(1 for f in loaded.fixes if not f.usable)
    withheld = sum(1 for f in loaded.fixes if any(a <= f.t_s < b for a, b in cfg.withheld))
    sol = out.solution
    fin = {}
    if len(sol):
        s = sol.sigma[-1]
        fin = {"pos_ned_m": [round(float(x), 4) for x in s[POS]],
               "vel_ned_mps": [round(float(x), 4) for x in s[VEL]],
               "att_ned_deg": [round(float(x) * _R2D, 4) for x in s[ATT]],
               "accel_bias_mps2": [round(float(x), 6) for x in s[BA]],
               "gyro_bias_deg_h": [round(float(x) * _R2D * 3600, 3) for x in s[BG]]}
    return ReplaySummary(duration_s=float(imu.t_s[-1] - imu.t_s[0]) if len(imu) else 0.0,
                         imu_samples=len(imu), fixes=len(loaded.fixes), fixes_used=used,
                         fixes_rejected=rejected, fixes_unusable=unusable, fixes_withheld=withheld,
                         solution_epochs=len(sol), final_sigma=fin,
                         timings_s={k: round(v, 3) for k, v in timings.items()}, warning=loaded.warning,
                         installation=getattr(out, "installation", None))


def format_summary(s: ReplaySummary) -> str:
    lines = [f"duration {s.duration_s:.1f} s, {s.imu_samples} IMU samples, {s.solution_epochs} solution epochs",
             f"GNSS fixes: {s.fixes} in the log, {s.fixes_used} position updates used, "
             f"{s.fixes_rejected} rejected by the gate, {s.fixes_unusable} not usable, {s.fixes_withheld} withheld"]
    f = s.final_sigma
    if f:
        fmt = lambda v, p: "/".join(f"{x:.{p}f}" for x in v)  # noqa: E731
        lines.append(f"final 1σ: position N/E/D {fmt(f['pos_ned_m'], 3)} m, velocity {fmt(f['vel_ned_mps'], 3)} m/s, "
                     f"attitude N/E/D {fmt(f['att_ned_deg'], 3)}°, gyro bias {fmt(f['gyro_bias_deg_h'], 1)} °/h")
    lines.extend(s.offset_passes)
    if s.installation:
        from ins.nav.installation import InstallationEstimate

        lines.append(InstallationEstimate.from_dict(s.installation).text())
    t = s.timings_s
    if t:
        core = t.get("total", 0) - t.get("rerun", 0)  # the .rrd/viewer is an optional extra sink
        ratio = core / t["filter"] if t.get("filter") else float("nan")
        lines.append("CPU time: " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items() if k != "wall")
                     + f" (replay without rerun {ratio:.2f}× the filter alone); wall {t.get('wall', float('nan')):.2f} s")
    if s.warning:
        lines.append(f"warning: {s.warning}")
    return "\n".join(lines)


def replay(log_path, out_dir, *, profiles_override: dict | None = None, rrd: str | None = None,
           viewer: bool = False, smooth: bool = False, progress: bool = False,
           write_mcap: bool = True, output_rate_hz: float | None = None,
           mcap_rate_hz: float | None = NAV_MCAP_RATE_HZ, exports=(),
           topics: dict[str, str] | None = None) -> tuple[ReplaySummary, object]:
    """The whole ``ins-replay``: read, navigate, write DIR/trajectory.csv, DIR/nav.mcap,
    DIR/summary.json, DIR/trajectory.<fmt> for each of ``exports`` (ins.log.export) and
    (optionally) an .rrd or a live viewer. ``topics`` picks a ROS 2 bag's input topics
    (:func:`load_log`). Returns (summary, output).

    Timings are process CPU seconds (the machine may be shared; CPU time is what the stage
    costs), plus ``wall`` for the whole call.
    """
    t_wall = time.perf_counter()
    t_start = time.process_time()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    loaded = load_log(log_path, topics=topics)
    cfg = pipeline_config(loaded.profiles, output_rate_hz=output_rate_hz, source=str(log_path),
                          hold_s=loaded.hold_s, **(profiles_override or {}))
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(loaded.imu), unit="sample", unit_scale=True, desc="replay", leave=False)
        except ImportError:  # pragma: no cover
            bar = None
    t0 = time.process_time()
    out, cfg, passes = feed_offset_passes(cfg, loaded.imu, loaded.fixes, progress=bar.update if bar else None)
    t_filter = time.process_time() - t0
    if bar:
        bar.close()
    if smooth:
        out = _smooth(cfg, loaded, out)
    t0 = time.process_time()
    # the CSV (a compiled writer that releases the GIL) in a thread beside the MCAP encoding
    # (Python): on two cores the sinks then take the longer of the two, not the sum
    import threading

    err: list[BaseException] = []

    def csv_job():
        try:
            write_trajectory_csv(out_dir / "trajectory.csv", out.solution)
        except BaseException as e:  # re-raised in the caller's thread
            err.append(e)

    th = threading.Thread(target=csv_job, name="trajectory.csv")
    th.start()
    try:
        if write_mcap:
            write_nav_log(out_dir / "nav.mcap", loaded, cfg, out, rate_hz=mcap_rate_hz)
    finally:
        th.join()
    if err:
        raise err[0]
    write_exports(out_dir, loaded, out.solution, exports)
    t_write = time.process_time() - t0
    timings = {"decode": loaded.decode_s, "filter": t_filter, "write": t_write}
    if rrd or viewer:
        t0 = time.process_time()
        _to_rerun(cfg, loaded, out, rrd, viewer)
        timings["rerun"] = time.process_time() - t0
    timings["total"] = time.process_time() - t_start
    timings["wall"] = time.perf_counter() - t_wall
    s = summarize(loaded, cfg, out, timings)
    s.offset_passes = passes
    if len(out.solution) == 0:
        s.warning = "; ".join(x for x in (s.warning, "no solution: the filter never left alignment "
                                           "(no usable GNSS fix, or no stationary start?)") if x)
    (out_dir / "summary.json").write_text(json.dumps(s.to_json(), indent=1) + "\n")
    return s, out


def _smooth(cfg, loaded: LoadedLog, out):
    try:
        from ins import smoother
    except ImportError:
        raise InputError("--smooth: the smoother (ins/smoother.py) is not in this build") from None
    fn = getattr(smoother, "smooth", None)
    if fn is None:
        raise InputError("--smooth: ins.smoother has no smooth() function")
    return fn(cfg, loaded.imu, loaded.fixes, out)


def _to_rerun(cfg, loaded: LoadedLog, out, rrd: str | None, viewer: bool, outages=()) -> None:
    from ins import viewer as V

    gate = float(cfg.filter_profile.get("gnss.gate_prob", 0.9999))
    name = Path(loaded.path).name
    lever = mounting(cfg.mounting_profile).lever_arm_b_m  # the fix is the antenna's: compare antennas
    if rrd:
        V.write_rrd(rrd, out.solution, loaded.fixes, out.innovations, out.events, outages=outages,
                    truth=loaded.truth, gate_prob=gate, recording_name=name, lever_arm_b_m=lever)
    if viewer:
        sink = V.send_run("spawn", None, out.solution, loaded.fixes, out.innovations, out.events,
                          outages=outages, truth=loaded.truth, gate_prob=gate, recording_name=name,
                          lever_arm_b_m=lever)
        if getattr(sink, "warning", ""):
            print(f"ins-replay: warning: {sink.warning}", file=sys.stderr)
