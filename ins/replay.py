"""Replay a recorded log through the live pipeline, and the sinks a replay writes.

A replay is the live code path fed from disk: :func:`feed` is :func:`ins.pipeline.run` (one
:class:`ins.pipeline.Navigator`, IMU batches and fixes pushed in time order as live), so live
use, replay and drills cannot drift apart. Everything here is deterministic:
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
from numba import njit

from ins.config import Profile, resolve_profile
from ins.errors import InputError
from ins.states import ATT, BA, BG, POS, VEL
from ins.types import Event, GnssFix, ImuBatch, Innovation, SolutionBatch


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


def load_log(path, *, warn: bool = False) -> LoadedLog:
    """Read a log with :class:`ins.log.LogReader` (tolerant: a damaged tail is cut off and
    reported in ``warning``)."""
    from ins.log import LogReader

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such log file")
    t0 = time.process_time()
    r = LogReader(p, warn=warn)
    imu = r.imu()
    fixes = r.fixes()
    truth = r.truth()
    profiles = r.profiles
    dt = time.process_time() - t0
    if len(imu) == 0:
        raise InputError(f"{p}: no /imu samples" + (f" ({r.warning})" if r.warning else ""))
    return LoadedLog(str(p), imu, fixes, truth, profiles, r.warning, dt)


def pipeline_config(profiles: dict[str, Profile], *, imu_profile: str | None = None,
                    filter_profile: str | None = None, mounting_profile: str | None = None,
                    gnss_profile: str | None = None, withheld=(), output_rate_hz: float | None = None,
                    heading_deg: float | None = None, source: str = "log"):
    """PipelineConfig from the log's profiles, each overridable by a path or bundled name."""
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
    return PipelineConfig(imu_profile=imu, filter_profile=pick("filter", filter_profile, "filter"),
                          mounting_profile=pick("mounting", mounting_profile, "default"),
                          gnss_profile=pick("gnss", gnss_profile, None), heading_deg=heading_deg,
                          withheld=[(float(a), float(b)) for a, b in withheld],
                          output_rate_hz=output_rate_hz)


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


# --- sinks -----------------------------------------------------------------------------------
_R2D = 180.0 / math.pi
#: trajectory.csv columns: name, unit-conversion, source (docs/replay.md)
TRAJECTORY_COLUMNS = (
    ["t_gps_s", "lat_deg", "lon_deg", "h_m", "vn_mps", "ve_mps", "vd_mps", "roll_deg", "pitch_deg", "yaw_deg",
     "sigma_n_m", "sigma_e_m", "sigma_d_m", "sigma_vn_mps", "sigma_ve_mps", "sigma_vd_mps",
     "sigma_att_n_deg", "sigma_att_e_deg", "sigma_att_d_deg",
     "ba_x_mps2", "ba_y_mps2", "ba_z_mps2", "bg_x_deg_h", "bg_y_deg_h", "bg_z_deg_h",
     "sigma_ba_x_mps2", "sigma_ba_y_mps2", "sigma_ba_z_mps2",
     "sigma_bg_x_deg_h", "sigma_bg_y_deg_h", "sigma_bg_z_deg_h"])


#: decimals written per column group: 10 µs, 1e-10° (≈ 11 µm), 0.1 mm, 10 µm/s, 1e-5°, σ 1 µm /
#: 1 µm/s / 1e-6°, accel bias 1e-7 m/s² (0.01 µg), gyro bias 1e-4 °/h
_CSV_DECIMALS = [5, 10, 10, 4] + [5] * 3 + [5] * 3 + [6] * 9 + [7] * 3 + [4] * 3 + [7] * 3 + [4] * 3


#: |value| · 10^decimals must stay below this for the integer formatter (int64, with margin)
_CSV_INT_LIMIT = 9.0e17


@njit(nogil=True, cache=True)
def _csv_rows(M, decimals, out):
    """Rows of M as CSV text into ``out`` (uint8); returns the byte count.

    Each value is rounded to its column's decimals (round half to even on x·10^d, what
    ``np.round`` does) and written as an integer part, and a fraction without trailing zeros
    when it has one: the shortest text that reads back as that rounded value. Non-finite values
    are written ``nan``/``inf``/``-inf``. drive-0708's 1.6 M values: 0.13 s CPU against 0.24 s for
    pyarrow's float formatting (the CSV had become more of a replay's CPU than the decode)."""
    n, k = M.shape
    o = 0
    digits = np.empty(24, np.uint8)
    for i in range(n):
        for j in range(k):
            if j:
                out[o] = 44  # ','
                o += 1
            x = M[i, j]
            if not math.isfinite(x):
                if x != x:
                    out[o], out[o + 1], out[o + 2] = 110, 97, 110  # nan
                    o += 3
                else:
                    if x < 0:
                        out[o] = 45
                        o += 1
                    out[o], out[o + 1], out[o + 2] = 105, 110, 102  # inf
                    o += 3
                continue
            d = decimals[j]
            p = 1
            for _ in range(d):
                p *= 10
            v = np.int64(np.rint(x * p))
            if v < 0:
                out[o] = 45  # '-'
                o += 1
                v = -v
            ip = v // p
            fp = v - ip * p
            nd = 0
            while True:
                digits[nd] = 48 + ip % 10
                nd += 1
                ip //= 10
                if ip == 0:
                    break
            for q in range(nd - 1, -1, -1):
                out[o] = digits[q]
                o += 1
            if fp:
                out[o] = 46  # '.'
                o += 1
                w = d
                while fp % 10 == 0:
                    fp //= 10
                    w -= 1
                for q in range(w - 1, -1, -1):
                    digits[q] = 48 + fp % 10
                    fp //= 10
                for q in range(w):
                    out[o] = digits[q]
                    o += 1
        out[o] = 10  # newline
        o += 1
    return o


def write_trajectory_csv(path, sol: SolutionBatch) -> None:
    """The solution as CSV (one row per epoch; header :data:`TRAJECTORY_COLUMNS`).

    σ of attitude are those of the error-state tilt about N, E, D (rad → °); for a level vehicle
    the D one is the yaw σ. Gyro biases and their σ in °/h, accelerometer in m/s². Values are
    rounded to :data:`_CSV_DECIMALS` and written as the shortest text of that rounded value
    (:func:`_csv_rows`, compiled; a value too large for its decimals' integer form sends the
    whole file through the plain formatter).
    """
    s = sol.sigma
    dph = _R2D * 3600.0
    M = np.column_stack([
        sol.t_s, sol.lat_rad * _R2D, sol.lon_rad * _R2D, sol.h_m, sol.v_ned_mps, sol.rpy_rad * _R2D,
        s[:, POS], s[:, VEL], s[:, ATT] * _R2D, sol.b_a_mps2, sol.b_g_rps * dph, s[:, BA], s[:, BG] * dph])
    M = np.ascontiguousarray(M, dtype=float)
    header = (",".join(TRAJECTORY_COLUMNS) + "\n").encode()
    dec = np.asarray(_CSV_DECIMALS, dtype=np.int64)
    with np.errstate(invalid="ignore"):
        fits = not np.any(np.abs(M) * 10.0 ** dec >= _CSV_INT_LIMIT)
    if fits:
        # per value at most: sign, 18 digits, point, and a comma or newline
        buf = np.empty(max(M.size, 1) * 24 + 16, dtype=np.uint8)
        nb = _csv_rows(M, dec, buf)
        with open(path, "wb") as f:
            f.write(header)
            f.write(buf[:nb].tobytes())
        return
    row = ",".join(f"%.{d}f" for d in _CSV_DECIMALS) + "\n"
    with open(path, "w") as f:
        f.write(header.decode())
        for i in range(0, len(M), 4096):
            blk = M[i:i + 4096]
            f.write((row * len(blk)) % tuple(blk.ravel().tolist()))


def decimate(sol: SolutionBatch, rate_hz: float | None) -> SolutionBatch:
    """The first epoch of every 1/rate_hz bin of GPS time (all epochs for None or 0)."""
    if not rate_hz or len(sol) == 0:
        return sol
    b = np.floor(sol.t_s * rate_hz)
    keep = np.r_[True, b[1:] != b[:-1]]
    return sol[keep]


# --- vectorized CDR of /nav/state and /nav/fix (byte-identical to the generic encoder, tested):
# the generic one costs ~100 µs a message, more than a filter step; fixed layouts make it numpy.
_ENCAP = b"\x00\x01\x00\x00"


def _log_ns(t_s: np.ndarray) -> np.ndarray:
    """The writer's stamp_of(): GPST as Unix ns, same float arithmetic, non-finite → 0."""
    from gnss.gpstime import GPS_UNIX_OFFSET_S

    t = np.asarray(t_s, float)
    ns = np.zeros(len(t), np.int64)
    ok = np.isfinite(t)
    ns[ok] = np.round((t[ok] + GPS_UNIX_OFFSET_S) * 1e9).astype(np.int64)
    return np.maximum(ns, 0)


def encode_nav_state(sol: SolutionBatch) -> tuple[np.ndarray, list[bytes]]:
    """ins_msgs/NavState rows: header(stamp, "ned"), t, lat, lon, h, v[3], rpy[3], b_a[3], b_g[3],
    sigma[15] — 31 float64 that start 8-aligned right after the 16-byte header."""
    n = len(sol)
    ns = _log_ns(sol.t_s)
    dt = np.dtype([("e", "V4"), ("sec", "<i4"), ("nsec", "<u4"), ("len", "<u4"), ("fid", "S4"), ("f", "<f8", (31,))])
    a = np.zeros(n, dt)
    a["e"] = np.void(_ENCAP)
    a["sec"], a["nsec"] = ns // 1_000_000_000, ns % 1_000_000_000
    a["len"], a["fid"] = 4, b"ned"
    a["f"] = np.column_stack([sol.t_s, sol.lat_rad, sol.lon_rad, sol.h_m, sol.v_ned_mps, sol.rpy_rad,
                              sol.b_a_mps2, sol.b_g_rps, sol.sigma])
    b = a.tobytes()
    w = dt.itemsize
    return ns, [b[i * w:(i + 1) * w] for i in range(n)]


def encode_nav_fix(sol: SolutionBatch) -> tuple[np.ndarray, list[bytes]]:
    """sensor_msgs/NavSatFix of the solution as the writer makes it: frame "imu", status 0 /
    service 1, degrees, ENU diagonal covariance from σ (type 2 when σ is finite, non-finite → 0)."""
    n = len(sol)
    ns = _log_ns(sol.t_s)
    dt = np.dtype([("e", "V4"), ("sec", "<i4"), ("nsec", "<u4"), ("len", "<u4"), ("fid", "S4"),
                   ("status", "i1"), ("pad", "V1"), ("service", "<u2"), ("pad2", "V4"),
                   ("llh", "<f8", (3,)), ("cov", "<f8", (9,)), ("ctype", "u1")])
    a = np.zeros(n, dt)
    a["e"] = np.void(_ENCAP)
    a["sec"], a["nsec"] = ns // 1_000_000_000, ns % 1_000_000_000
    a["len"], a["fid"] = 4, b"imu"
    a["service"] = 1
    deg = np.array([math.degrees(x) for x in sol.lat_rad]), np.array([math.degrees(x) for x in sol.lon_rad])
    a["llh"] = np.column_stack([deg[0], deg[1], sol.h_m])
    sig = sol.sigma
    cov = np.zeros((n, 9))
    cov[:, 0], cov[:, 4], cov[:, 8] = sig[:, 1] ** 2, sig[:, 0] ** 2, sig[:, 2] ** 2  # NED σ → ENU
    a["cov"] = np.where(np.isfinite(cov), cov, 0.0)
    a["ctype"] = np.where(np.all(np.isfinite(sig[:, :3]), axis=1), 2, 0)
    b = a.tobytes()
    w = dt.itemsize
    return ns, [b[i * w:(i + 1) * w] for i in range(n)]


def write_solution_fast(w, sol: SolutionBatch, state_topic: str = "/nav/state", fix_topic: str = "/nav/fix") -> None:
    """LogWriter.write_nav with the vectorized encoders (falls back to write_nav without
    LogWriter.write_encoded); the topics alternate in blocks of 50 epochs so the file stays
    close to time order."""
    if not hasattr(w, "write_encoded"):
        w.write_nav(sol)
        return
    ns, st = encode_nav_state(sol)
    _, fx = encode_nav_fix(sol)
    for i in range(0, len(sol), 50):
        w.write_encoded(state_topic, ns[i:i + 50], st[i:i + 50])
        w.write_encoded(fix_topic, ns[i:i + 50], fx[i:i + 50])


#: /nav/* rate in the replay's MCAP: even with the numpy encoders the mcap writer costs about
#: 50 µs a message (two per epoch), more than the filter's ~35 µs a sample, so the log gets 5 Hz
#: (for Foxglove; above the 4 Hz GNSS) and trajectory.csv and the .rrd every epoch.
NAV_MCAP_RATE_HZ = 5.0


def write_nav_log(path, loaded: LoadedLog, cfg, out, extra_meta: dict[str, str] | None = None,
                  rate_hz: float | None = NAV_MCAP_RATE_HZ) -> dict:
    """The replay's MCAP: /nav/state + /nav/fix (at ``rate_hz``), /nav/innovation, /events and the
    profiles used (metadata ``config`` names the source log). The fixes and truth stay in the
    source log (open both in Foxglove): re-encoding them would cost more than the filter."""
    from ins.log import LogWriter

    profiles = {"imu": cfg.imu_profile, "filter": cfg.filter_profile, "mounting": cfg.mounting_profile,
                "gnss": cfg.gnss_profile}
    meta = {"source_log": loaded.path, "withheld": json.dumps(cfg.withheld),
            "nav_rate_hz": str(rate_hz or "every epoch")}
    meta.update(extra_meta or {})
    with LogWriter(path, profiles={k: v for k, v in profiles.items() if v is not None},
                   config=meta, source="ins-replay", crash_safe=False) as w:
        write_solution_fast(w, decimate(out.solution, rate_hz))
        w.write_innovations(out.innovations)
        w.write_events(out.events)
        counts = dict(w.counts)
    return counts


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
                         timings_s={k: round(v, 3) for k, v in timings.items()}, warning=loaded.warning)


def format_summary(s: ReplaySummary) -> str:
    lines = [f"duration {s.duration_s:.1f} s, {s.imu_samples} IMU samples, {s.solution_epochs} solution epochs",
             f"GNSS fixes: {s.fixes} in the log, {s.fixes_used} position updates used, "
             f"{s.fixes_rejected} rejected by the gate, {s.fixes_unusable} not usable, {s.fixes_withheld} withheld"]
    f = s.final_sigma
    if f:
        fmt = lambda v, p: "/".join(f"{x:.{p}f}" for x in v)  # noqa: E731
        lines.append(f"final 1σ: position N/E/D {fmt(f['pos_ned_m'], 3)} m, velocity {fmt(f['vel_ned_mps'], 3)} m/s, "
                     f"attitude N/E/D {fmt(f['att_ned_deg'], 3)}°, gyro bias {fmt(f['gyro_bias_deg_h'], 1)} °/h")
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
           mcap_rate_hz: float | None = NAV_MCAP_RATE_HZ) -> tuple[ReplaySummary, object]:
    """The whole ``ins-replay``: read, navigate, write DIR/trajectory.csv, DIR/nav.mcap,
    DIR/summary.json and (optionally) an .rrd or a live viewer. Returns (summary, output).

    Timings are process CPU seconds (the machine may be shared; CPU time is what the stage
    costs), plus ``wall`` for the whole call.
    """
    t_wall = time.perf_counter()
    t_start = time.process_time()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    loaded = load_log(log_path)
    cfg = pipeline_config(loaded.profiles, output_rate_hz=output_rate_hz, source=str(log_path),
                          **(profiles_override or {}))
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(loaded.imu), unit="sample", unit_scale=True, desc="replay", leave=False)
        except ImportError:  # pragma: no cover
            bar = None
    t0 = time.process_time()
    out = feed(cfg, loaded.imu, loaded.fixes, progress=bar.update if bar else None)
    t_filter = time.process_time() - t0
    if bar:
        bar.close()
    if smooth:
        out = _smooth(cfg, loaded, out)
    t0 = time.process_time()
    # the CSV (pyarrow's C++ writer, which drops the GIL) in a thread beside the MCAP encoding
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
    t_write = time.process_time() - t0
    timings = {"decode": loaded.decode_s, "filter": t_filter, "write": t_write}
    if rrd or viewer:
        t0 = time.process_time()
        _to_rerun(cfg, loaded, out, rrd, viewer)
        timings["rerun"] = time.process_time() - t0
    timings["total"] = time.process_time() - t_start
    timings["wall"] = time.perf_counter() - t_wall
    s = summarize(loaded, cfg, out, timings)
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
    if rrd:
        V.write_rrd(rrd, out.solution, loaded.fixes, out.innovations, out.events, outages=outages,
                    truth=loaded.truth, gate_prob=gate, recording_name=name)
    if viewer:
        sink = V.send_run("spawn", None, out.solution, loaded.fixes, out.innovations, out.events,
                          outages=outages, truth=loaded.truth, gate_prob=gate, recording_name=name)
        if getattr(sink, "warning", ""):
            print(f"ins-replay: warning: {sink.warning}", file=sys.stderr)
