"""`ins-align`: leveling and gyrocompassing from a stationary window, with an honest verdict.

    ins-align INPUT --out DIR [--imu-profile P] [--mounting P] [--filter P] [--lat DEG]
              [--start S] [--duration S] [--block S] [--heading DEG[,SIGMA_DEG]] [--expected-roll DEG] ...

INPUT is a project MCAP log (its profiles and GNSS fixes are used unless overridden) or the IMU
CSV of ``ins-allan`` (``t,gx,gy,gz,ax,ay,az``, SI, IMU axes). ``--start``/``--duration`` are
seconds from the first IMU sample. Writes ``DIR/alignment.json`` and ``DIR/report.md``; a window
that moves is reported (outputs written) and exits with status 2 naming where the motion is.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ins.cli.common import heading_spec, parser, run_main
from ins.cli.outputs import out_dir, staged_dir
from ins.errors import InputError

#: what ins-align writes into DIR
OUTPUTS = ("alignment.json", "report.md")


def _args(argv):
    p = parser("ins-align", __doc__)
    p.add_argument("input", help="MCAP log or IMU CSV (t,gx,gy,gz,ax,ay,az; s, rad/s, m/s²)")
    p.add_argument("--out", required=True, help="output directory (alignment.json, report.md)")
    p.add_argument("--imu-profile", "--imu", dest="imu", metavar="P",
                   help="IMU profile (name or .toml; --imu is the old name); default: the log's, else adis16354")
    p.add_argument("--mounting", help="mounting profile; default: the log's, else default (identity)")
    p.add_argument("--filter-profile", "--filter", dest="filter_profile",
                   help="filter profile ([alignment] settings; --filter is the old name); default: the log's, "
                        "else config/filter.toml")
    p.add_argument("--lat", type=float, help="latitude, degrees (default: the log's first GNSS fix)")
    p.add_argument("--start", type=float, default=0.0, help="window start, s from the first IMU sample (default 0)")
    p.add_argument("--duration", type=float, help="window length, s (default: to the end of the input)")
    p.add_argument("--block", type=float, help="block length for the statistics, s (default: filter alignment.block_s, 10)")
    p.add_argument("--yaw-sigma-limit", type=float, help="gyrocompass feasible when σ_yaw ≤ this, degrees "
                   "(default: filter alignment.yaw_sigma_limit_deg)")
    p.add_argument("--threshold-sigma", type=float, help="stationarity threshold k (default: filter alignment.stationary_threshold_sigma)")
    p.add_argument("--heading", "--heading-deg", dest="heading", type=heading_spec, metavar="DEG[,SIGMA_DEG]",
                   help="heading from the user, degrees, and its σ (overrides gyrocompassing)")
    p.add_argument("--heading-sigma", type=float, default=None,
                   help="σ of --heading, degrees, when --heading gives none (default 5)")
    p.add_argument("--mag", type=float, nargs=3, metavar=("MX", "MY", "MZ"),
                   help="mean magnetic field in IMU axes (any unit); needs [magnetometer] present in the IMU profile")
    p.add_argument("--platform", choices=("other", "wheeled"),
                   help="vibration allowance of the stationarity check (default: the mounting profile's platform.type)")
    p.add_argument("--no-gnss", action="store_true", help="no GNSS will be available: heading_source 'none' unless another source serves")
    p.add_argument("--expected-roll", type=float, help="known roll, degrees: adds the error to the report")
    p.add_argument("--expected-pitch", type=float, help="known pitch, degrees: adds the error to the report")
    return p.parse_args(argv)


def _load(path: Path):
    """(ImuBatch in IMU axes, fixes, log profiles) from an MCAP log or an IMU CSV."""
    from ins.imu_csv import load_imu_input

    try:
        head = path.open("rb").read(8)
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror or e}") from None
    if head.startswith(b"\x89MCAP"):
        from ins.log import LogReader

        r = LogReader(path)
        imu = r.imu()
        if len(imu) == 0:
            raise InputError(f"{path}: MCAP log has no /imu samples")
        return imu, r.fixes(), r.profiles
    return load_imu_input(path), [], {}


def _profile(arg, logp: dict, role: str, fallback: str):
    from ins.config import resolve_profile

    if arg:
        return resolve_profile(arg, role)
    if role in logp:
        return logp[role]
    return resolve_profile(fallback, role)


def _finite(name: str, v: float | None, lo: float | None = None, hi: float | None = None):
    if v is None:
        return
    if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
        rng = f" in [{lo:g}, {hi:g}]" if lo is not None and hi is not None else (f" ≥ {lo:g}" if lo is not None else "")
        raise InputError(f"--{name} must be a finite number{rng}, got {v!r}")


def _window(imu, C_b_imu: np.ndarray, start_s: float, duration_s: float | None, path: Path):
    """The IMU samples of the window [start, start + duration] s after the first sample,
    resolved in body axes (x_b = C_b_imu x_imu)."""
    from ins.types import ImuBatch

    t_first = float(imu.t_s[0])
    t_a = t_first + start_s
    t_b = t_a + duration_s if duration_s is not None else math.inf
    sel = np.flatnonzero((imu.t_s > t_a) & (imu.t_s <= t_b))
    span = float(imu.t_s[-1] - t_first)
    if len(sel) < 2:
        raise InputError(f"{path}: window --start {start_s:g} s --duration {duration_s if duration_s is not None else 'all'} "
                         f"holds {len(sel)} IMU samples; the input spans 0–{span:.2f} s from its first sample")
    win = imu[sel]
    C = C_b_imu
    return ImuBatch(t_s=win.t_s, dt_s=win.dt_s, omega_ib_b_rps=win.omega_ib_b_rps @ C.T,
                    f_ib_b_mps2=win.f_ib_b_mps2 @ C.T, flags=win.flags)


def _latitude(lat_deg: float | None, usable, body, t_first: float):
    """(lat_rad, h_m, source) from --lat, else the usable fix nearest the window's middle,
    else (None, None, None)."""
    if lat_deg is not None:
        return math.radians(lat_deg), 0.0, "--lat"
    if usable:
        mid = 0.5 * (body.t_s[0] + body.t_s[-1])
        fx = min(usable, key=lambda f: abs(f.t_s - mid))
        return fx.lat_rad, fx.h_m, f"GNSS fix at {fx.t_s - t_first:.2f} s"
    return None, None, None


def _first_cog(usable, t1_s: float, min_speed_mps: float, t_first: float) -> dict:
    """The first course over ground after the window (as stats["gnss_cog"]), or {}."""
    from ins.heading import heading_from_cog

    for f in usable:
        if f.t_s < t1_s:
            continue
        cog = heading_from_cog(f, min_speed_mps)
        if cog is not None:
            return {"gnss_cog": {"t_rel_s": f.t_s - t_first, "yaw_deg": math.degrees(cog[0]),
                                 "sigma_deg": math.degrees(cog[1]),
                                 "speed_mps": float(math.hypot(f.v_ned_mps[0], f.v_ned_mps[1]))}}
    return {}


def _stationary_stretches(imu, C_b_imu: np.ndarray, noise, k: float, platform: str, t_first: float):
    """Where the whole input is stationary, [(s0, s1)] s from its first sample, ≥ 5 s each (so
    the user can pick a window)."""
    from ins.stationary import VIBRATION_ALLOWANCE, detect_stationary, family_sigma, stationary_segments

    C = C_b_imu
    vg, va = VIBRATION_ALLOWANCE.get(platform, VIBRATION_ALLOWANCE["other"])
    w_all, f_all = imu.omega_ib_b_rps @ C.T, imu.f_ib_b_mps2 @ C.T
    kk = family_sigma(k, 6.0 * len(imu) / max(0.5 / float(np.median(imu.dt_s[np.isfinite(imu.dt_s)])), 1.0))
    m = detect_stationary(w_all, f_all, imu.dt_s, noise, 0.5, kk, vibration_gyro_rps=vg, vibration_accel_mps2=va)
    segs: list[list[float]] = []
    for s0, s1 in stationary_segments(imu.t_s, m):
        if segs and s0 - segs[-1][1] < 1.0:  # a knock shorter than 1 s does not end a stretch
            segs[-1][1] = s1
        else:
            segs.append([s0, s1])
    return [(s0 - t_first, s1 - t_first) for s0, s1 in segs if s1 - s0 >= 5.0]


def _bias_advice(path: Path, body, noise, imu_p) -> str:
    """Advice for a window refused on its means alone: the units, or a turn-on bias the IMU
    profile does not cover (measure it with ins-allan), or ""."""
    from ins.static_checks import accel_looks_like_g

    f_norm = float(np.linalg.norm(body.f_ib_b_mps2.mean(axis=0)))
    if accel_looks_like_g(f_norm):
        return (f"; the mean specific force {f_norm:.3f} looks like g, not m/s²: the IMU CSV is SI "
                f"(convert the file, or measure it with ins-allan --accel-unit g)")
    w = np.degrees(np.abs(body.omega_ib_b_rps.mean(axis=0))) * 3600.0
    g0 = np.degrees(noise.gyro_bias_sigma0_rps) * 3600.0
    if np.any(w > g0):
        i = int(np.argmax(w - g0))
        return (f"; if the IMU was at rest, its gyro {'xyz'[i]} bias ({w[i]:.4g} °/h) is beyond the turn-on "
                f"bias σ {g0[i]:.4g} °/h of the IMU profile {imu_p.path}: measure it with "
                f"`ins-allan {path} --out D` and pass --imu-profile D/noise.toml")
    return (f"; if the IMU was at rest, its accelerometer bias is beyond the turn-on bias of the IMU profile "
            f"{imu_p.path}: measure it with `ins-allan {path} --out D` and pass --imu-profile D/noise.toml")


def _refusal_reasons(verdict: str) -> str:
    """The reasons of a refused window, out of the verdict's sentences (which may begin with the
    short disturbances that were dropped, not a reason)."""
    key = "the window is not stationary: "
    return (verdict.split(key, 1)[1] if key in verdict else verdict).split(". ")[0]


def _not_stationary(path: Path, d: dict, res, segs, platform: str, advice: str = "",
                    imu_path: str = "") -> InputError:
    """The error for a moving window: where it moves, and a window, platform or profile to try."""
    hint = ""
    if advice and not d["motion_s"]:  # refused on the means alone: moving to another window will not help
        return InputError(f"{path}: alignment window is not stationary ({_refusal_reasons(res.verdict)}){advice}")
    if segs:
        s0, s1 = max(segs, key=lambda s: s[1] - s[0])
        hint = f"; the longest stationary stretch is {s0:.1f}–{s1:.1f} s: try --start {s0:.1f} --duration {s1 - s0:.1f}"
    where = (", ".join(f"{x:.2f}–{y:.2f} s" for x, y in d["motion_s"][:5]) + " from the window start"
             if d["motion_s"] else _refusal_reasons(res.verdict))
    moving_frac = sum(y - x for x, y in d["motion_s"]) / max(res.t1_s - res.t0_s, 1e-9)
    if platform == "other" and moving_frac > 0.5:
        hint += ("; judged as a bench platform (no vibration allowance): a vehicle with its engine "
                 "running needs --platform wheeled (or platform.type = \"wheeled\" in the mounting profile)")
        if imu_path:  # at rest everywhere, a sensor noisier than its profile looks like this too
            hint += (f"; a sensor at rest that is noisier than the IMU profile {imu_path} says looks the same: "
                     f"measure it with `ins-allan {path} --out D` and pass --imu-profile D/noise.toml")
    return InputError(f"{path}: alignment window is not stationary ({where}){hint}")


def _main(argv=None):
    a = _args(argv)
    out_dir(a.out)  # before the work: a --out naming a file is a sentence
    _finite("lat", a.lat, -90.0, 90.0)
    _finite("start", a.start, 0.0)
    _finite("duration", a.duration, 0.0)
    _finite("block", a.block, 1e-3)
    _finite("heading-sigma", a.heading_sigma, 0.0)
    heading_deg, heading_sigma_deg = a.heading if a.heading is not None else (None, None)
    if heading_sigma_deg is None:
        heading_sigma_deg = a.heading_sigma if a.heading_sigma is not None else 5.0
    from ins.align import align_static
    from ins.align_report import result_dict, write_outputs
    from ins.config import mounting, noise_model
    from ins.heading import magnetometer_from_profile

    path = Path(a.input)
    imu, fixes, logp = _load(path)
    imu_p = _profile(a.imu, logp, "imu", "adis16354")
    mnt_p = _profile(a.mounting, logp, "mounting", "default")
    flt_p = _profile(a.filter_profile, logp, "filter", "filter")
    noise = noise_model(imu_p)
    mnt = mounting(mnt_p)
    block_s = a.block or float(flt_p.get("alignment.block_s", 10.0))
    limit_deg = a.yaw_sigma_limit if a.yaw_sigma_limit is not None else float(flt_p.get("alignment.yaw_sigma_limit_deg", 5.0))
    k = a.threshold_sigma if a.threshold_sigma is not None else float(flt_p.get("alignment.stationary_threshold_sigma", 5.0))
    min_speed = float(flt_p.get("alignment.cog_min_speed_mps", 3.0))
    _finite("yaw-sigma-limit", limit_deg, 0.0)
    _finite("threshold-sigma", k, 0.0)

    t_first = float(imu.t_s[0])
    C = mnt.C_b_imu
    body = _window(imu, C, a.start, a.duration, path)
    usable = [f for f in fixes if f.usable]
    lat, h, lat_src = _latitude(a.lat, usable, body, t_first)
    mag = magnetometer_from_profile(imu_p, C @ np.asarray(a.mag)) if a.mag else None
    if a.mag and mag is None:
        raise InputError(f"--mag given but the IMU profile {imu_p.path} has no [magnetometer] present = true")
    platform = a.platform or mnt.platform
    res = align_static(body, noise, lat, yaw_sigma_limit_rad=math.radians(limit_deg), block_s=block_s,
                       heading_rad=None if heading_deg is None else math.radians(heading_deg),
                       heading_sigma_rad=math.radians(heading_sigma_deg), magnetometer=mag, C_b_imu=C,
                       h_m=h or 0.0, threshold_sigma=k, platform=platform,
                       gnss_available=not a.no_gnss)
    extra = {"input": str(path), "imu_profile": imu_p.path, "mounting_profile": mnt_p.path, "platform": platform,
             "filter_profile": flt_p.path, "window_start_s": float(body.t_s[0] - body.dt_s[0] - t_first),
             "latitude_source": lat_src}
    stats_extra = _first_cog(usable, res.t1_s, min_speed, t_first)
    if not res.stationary:
        extra["stationary_segments_s"] = _stationary_stretches(imu, C, noise, k, platform, t_first)
    res.stats.update(stats_extra)
    d = result_dict(res, a.expected_roll, a.expected_pitch, extra)
    with staged_dir(a.out, OUTPUTS) as stage:
        write_outputs(stage, d)
    pj, pm = (Path(a.out) / n for n in OUTPUTS)
    yaw_txt = ("not determined" if d["yaw_deg"] is None
               else f"{d['yaw_deg']:.3f}° ± {d['yaw_sigma_deg']:.3f}°")
    print(f"roll {d['roll_deg']:.4f}° ± {d['roll_sigma_deg']:.4f}°, pitch {d['pitch_deg']:.4f}° ± "
          f"{d['pitch_sigma_deg']:.4f}°, yaw {yaw_txt} (heading source: {d['heading_source']})")
    print(d["verdict"])
    print(f"wrote {pj} and {pm}")
    if not res.stationary:
        raise _not_stationary(path, d, res, extra.get("stationary_segments_s") or [], platform,
                              _bias_advice(path, body, noise, imu_p), imu_p.path)
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
