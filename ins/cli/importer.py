"""`ins-import`: convert KF-GINS, RTKLIB or CSV data into the project's MCAP log.

    ins-import kfgins --imu IMU.txt --gnss GNSS.txt [--truth TRUTH.nav] [--rate HZ] --out LOG.mcap
    ins-import rtklib --imu IMU.csv --imu-tag IMU.csv.tag --pos SOL.pos [--as-truth] --out LOG.mcap
    ins-import csv --imu IMU.csv --gnss GNSS.csv --out LOG.mcap
    ins-import ubx --ubx FILE.ubx [--ubx-tag FILE.tag] --imu IMU.csv [--imu-tag IMU.csv.tag] --out LOG.mcap

Each prints one line of what it assumed for what was not given (the IMU profile, the mounting,
the height datum) and how many IMU rows repeat the previous one.

All take --imu-rotation-rpy-deg R,P,Y, --lever-arm-m X,Y,Z (antenna from IMU, body FRD),
--time-offset-s T and --imu-profile PROFILE: they are stored in the log (a mounting profile and
the IMU/filter profiles in its metadata), and replay and drills read them from there. The IMU
data are stored in the IMU's own axes, unrotated and unshifted, so a log can be re-mounted.
"""
from __future__ import annotations

import copy
import math
import sys
import warnings
from pathlib import Path

import numpy as np

from ins.cli.common import parser, run_main
from ins.cli.outputs import atomic_file, same_file
from ins.config import dumps_toml, loads_profile, resolve_profile
from ins.errors import InputError
from ins.nav.layout import N_X, S_POS, S_VEL
from ins.types import FLAG_REPEATED, GnssFix, ImuBatch, SolutionBatch

#: The IMU profile assumed (and said so) when none is given.
DEFAULT_IMU_PROFILE = "adis16354"



def _vec3(s: str, opt: str) -> list[float]:
    try:
        v = [float(x) for x in s.replace(" ", "").split(",")]
    except ValueError:
        raise InputError(f"{opt}: {s!r} is not three comma-separated numbers") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise InputError(f"{opt}: {s!r} is not three comma-separated finite numbers")
    return v


def build_mounting(base: str | None, rpy_deg: str | None, lever_arm_m: str | None,
                   time_offset_s: float | None, platform: str | None = None):
    """A mounting profile: ``base`` (path or bundled name; default identity) with the CLI's
    overrides applied."""
    prof = resolve_profile(base or "default", "mounting")
    data = copy.deepcopy(prof.data)
    if platform is not None:  # wheeled: alignment allows engine vibration, the filter uses the NHC
        data.setdefault("platform", {})["type"] = platform
    if rpy_deg is not None:
        data.setdefault("imu", {})["imu_to_body_rpy_deg"] = _vec3(rpy_deg, "--imu-rotation-rpy-deg")
    if lever_arm_m is not None:
        data.setdefault("antenna", {})["lever_arm_b_m"] = _vec3(lever_arm_m, "--lever-arm-m")
    if time_offset_s is not None:
        if not math.isfinite(time_offset_s):
            raise InputError(f"--time-offset-s: {time_offset_s!r} is not finite")
        data.setdefault("imu", {})["time_offset_s"] = float(time_offset_s)
    if any(x is not None for x in (rpy_deg, lever_arm_m, time_offset_s, platform)):
        data["name"] = f"{data.get('name', 'mounting')}+cli"
        data["source"] = f"ins-import options on top of {prof.path}"
    return loads_profile(dumps_toml(data), f"<ins-import mounting from {prof.path}>", "mounting")


def fixes_to_solution(fixes: list[GnssFix]) -> SolutionBatch:
    """GNSS fixes as a reference trajectory (attitude unknown: NaN; σ from the covariances)."""
    n = len(fixes)
    sig = np.full((n, N_X), np.nan)
    for k, f in enumerate(fixes):
        sig[k, S_POS] = np.sqrt(np.clip(np.diag(f.pos_cov()), 0, None))
        sig[k, S_VEL] = np.sqrt(np.clip(np.diag(f.vel_cov()), 0, None))
    return SolutionBatch(t_s=np.array([f.t_s for f in fixes]), lat_rad=np.array([f.lat_rad for f in fixes]),
                         lon_rad=np.array([f.lon_rad for f in fixes]), h_m=np.array([f.h_m for f in fixes]),
                         v_ned_mps=np.array([f.v_ned_mps for f in fixes]).reshape(n, 3),
                         rpy_rad=np.full((n, 3), np.nan), sigma=sig)


def write_log(out: str | Path, imu: ImuBatch, fixes: list[GnssFix], truth: SolutionBatch | None,
              profiles: dict, source: str, config: dict[str, str], *, crash_safe: bool = True) -> dict:
    """Write an imported recording as the project's MCAP log; returns the topic counts."""
    from ins.log import LogWriter

    out = Path(out)
    if out.parent and not out.parent.exists():
        raise InputError(f"--out {out}: directory {out.parent} does not exist")
    w = LogWriter(out, profiles=profiles, config=config, source=source, crash_safe=crash_safe)
    try:
        w.write_imu_bulk(imu)  # byte-identical to write_imu, without a Python call per message
        for f in fixes:
            w.write_fix(f)
        if truth is not None and len(truth):
            w.write_truth(truth)
    finally:
        w.close()
    return dict(w.counts)


def _add_common(p):
    p.add_argument("--out", required=True, help="output MCAP log (written under a temporary name, then renamed)")
    p.add_argument("--force", action="store_true", help="replace an existing --out log")
    p.add_argument("--imu-profile", default=None,
                   help=f"IMU noise profile (TOML path as ins-allan writes it, or a bundled name; default {DEFAULT_IMU_PROFILE})")
    p.add_argument("--filter-profile", default="filter", help="filter profile (default config/filter.toml)")
    p.add_argument("--gnss-profile", default=None, help="GNSS receiver profile (optional)")
    p.add_argument("--mounting", default=None,
                   help="mounting profile to start from (path or bundled name; default identity)")
    p.add_argument("--imu-rotation-rpy-deg", metavar="R,P,Y", help="IMU → body rotation (passive, degrees)")
    p.add_argument("--lever-arm-m", metavar="X,Y,Z", help="antenna from IMU, body FRD axes, m")
    p.add_argument("--time-offset-s", type=float, metavar="T", help="add T s to the IMU time stamps in replay")
    p.add_argument("--platform", choices=("wheeled", "other"),
                   help="vehicle type stored in the mounting: 'wheeled' enables the non-holonomic constraint "
                        "and the engine-vibration allowance of the stationarity test")
    p.add_argument("--compress", action="store_true",
                   help="zstd-compressed chunks (about 5x smaller; not crash-safe, which a conversion need not be)")


def _build_parser():
    p = parser("ins-import", __doc__)
    sub = p.add_subparsers(dest="format", required=True, metavar="FORMAT")
    k = sub.add_parser("kfgins", help="KF-GINS / awesome-gins text files")
    k.add_argument("--imu", required=True, help="7 columns: sow, dθ xyz rad, dv xyz m/s (FRD)")
    k.add_argument("--gnss", required=True, help="7 columns: sow, lat lon °, h m, σN σE σD m (or 13 with velocity)")
    k.add_argument("--truth", help="11 columns: week, sow, lat lon °, h, vN vE vD, roll pitch yaw °")
    k.add_argument("--rate", type=float, metavar="HZ", help="IMU rate (the first row's interval)")
    k.add_argument("--gps-week", type=int, help="GPS week of the data (default: the truth file's, else 0)")
    _add_common(k)
    r = sub.add_parser("rtklib", help="IMU CSV + RTKLIB .tag + RTKLIB .pos")
    r.add_argument("--imu", required=True, help="CSV: ax ay az g, gx gy gz °/s, t ms (no header)")
    r.add_argument("--imu-tag", help="RTKLIB .tag time tags of the IMU CSV (without: device time)")
    r.add_argument("--pos", required=True, help="RTKLIB .pos solution")
    r.add_argument("--as-truth", action="store_true", help="store the .pos as /truth instead of GNSS fixes")
    r.add_argument("--geoid-separation", type=float, metavar="M",
                   help="the .pos heights are above MSL: ellipsoidal = MSL + M (the bundled example: -21.39)")
    _add_common(r)
    c = sub.add_parser("csv", help="IMU and GNSS CSV with headers (docs/importers.md)")
    c.add_argument("--imu", required=True, help="header t,gx,gy,gz,ax,ay,az (GPS s, rad/s, m/s²)")
    c.add_argument("--gnss", help="header t,lat_deg,lon_deg,h_m[,vn_mps,...] (docs/importers.md)")
    _add_common(c)
    u = sub.add_parser("ubx", help="raw u-blox log (NAV-PVT, or a u-blox 6's NAV-SOL/POSLLH/VELNED/STATUS) + IMU CSV")
    u.add_argument("--ubx", required=True, help="UBX binary log as the receiver sent it")
    u.add_argument("--ubx-tag", help="RTKLIB .tag time tags of the UBX log (host receive times of the fixes)")
    u.add_argument("--imu", required=True, help="CSV: ax ay az g, gx gy gz °/s, t ms (no header), as for rtklib")
    u.add_argument("--imu-tag", help="RTKLIB .tag time tags of the IMU CSV (without: device time)")
    _add_common(u)
    return p


def _read_kfgins(a, config: dict):
    from ins.importers import kfgins

    week = a.gps_week
    if week is None:
        week = kfgins.truth_week(a.truth) if a.truth else 0
    imu = kfgins.read_imu(a.imu, gps_week=week, rate_hz=a.rate)
    fixes = kfgins.read_gnss(a.gnss, gps_week=week)
    truth = kfgins.read_truth(a.truth) if a.truth else None
    config.update(imu=a.imu, gnss=a.gnss, truth=a.truth or "", gps_week=str(week))
    return imu, fixes, truth


def _read_tagged_imu(a, config: dict) -> ImuBatch:
    from ins.importers import rtklib

    info: dict = {}
    imu = rtklib.read_imu_csv(a.imu, a.imu_tag, fit=info)
    config.update(imu=a.imu, imu_tag=a.imu_tag or "")
    if "clock" in info:
        c = info["clock"]
        config.update(tag_clock_drift_ppm=f"{c.drift * 1e6:.3f}", tag_clock_residual_ms=f"{c.residual_s * 1e3:.3f}")
    return imu


def _read_rtklib(a, config: dict, assumed: list):
    from ins.importers import rtklib

    imu = _read_tagged_imu(a, config)
    info: dict = {}
    sol = rtklib.read_pos(a.pos, geoid_separation_m=a.geoid_separation, info=info)
    if info["height_type"] == "unstated" and a.geoid_separation is None:
        assumed.append("ellipsoidal heights (the .pos header does not state the height type; if they are "
                       "above mean sea level, as RTKLIB's conversions of NAV-PVT often are, give --geoid-separation)")
    config.update(pos=a.pos, as_truth=str(a.as_truth), geoid_separation_m=str(a.geoid_separation),
                  pos_height_type=info["height_type"])
    return imu, ([] if a.as_truth else sol), (fixes_to_solution(sol) if a.as_truth else None)


def _read_ubx(a, config: dict):
    from ins.importers import ubx

    imu = _read_tagged_imu(a, config)
    fixes, stats = ubx.read_ubx(a.ubx, a.ubx_tag)
    fr = stats.get("framing", {})
    config.update(ubx=a.ubx, ubx_tag=a.ubx_tag or "", ubx_frames=str(stats.get("frames", 0)),
                  ubx_checksum_errors=str(fr.get("checksum_errors", 0)))
    if fr.get("checksum_errors") or fr.get("garbage_bytes"):
        warnings.warn(f"{a.ubx}: {fr.get('checksum_errors', 0)} frames with a bad checksum and "
                      f"{fr.get('garbage_bytes', 0)} bytes of no frame skipped")
    if not fixes:
        raise InputError(f"{a.ubx}: no navigation epoch (NAV-PVT, or NAV-SOL/POSLLH/VELNED/STATUS) in its "
                         f"{stats.get('frames', 0)} UBX frames")
    return imu, fixes, None


def _read_csv(a, config: dict):
    from ins.importers import csv as csvimp

    config.update(imu=a.imu, gnss=a.gnss or "")
    return csvimp.read_imu(a.imu), (csvimp.read_gnss(a.gnss) if a.gnss else []), None


def defaults_assumed(a) -> list[str]:
    """What the import takes for granted because an option was not given, in words."""
    out = []
    if a.imu_profile is None:
        out.append(f"IMU profile {DEFAULT_IMU_PROFILE} (no --imu-profile)")
    if a.mounting is None:
        if a.imu_rotation_rpy_deg is None:
            out.append("identity IMU-to-body rotation (no --mounting or --imu-rotation-rpy-deg)")
        if a.lever_arm_m is None:
            out.append("antenna at the IMU (no --lever-arm-m)")
        if a.time_offset_s is None:
            out.append("no IMU time offset (no --time-offset-s)")
    return out


def repeated_rows_line(imu: ImuBatch) -> str | None:
    """One sentence on IMU rows that repeat the previous one (flagged, kept, not fused)."""
    n = int(np.count_nonzero(imu.flags & FLAG_REPEATED))
    if not n:
        return None
    return (f"{n} of {len(imu)} IMU rows repeat the previous row (a stale re-read): kept in the log, "
            "flagged repeated, not fused")


def _main(argv=None):
    a = _build_parser().parse_args(argv)
    for opt in ("imu", "gnss", "truth", "pos", "imu_tag", "ubx", "ubx_tag"):
        v = getattr(a, opt, None)
        if v is not None and not Path(v).is_file():
            raise InputError(f"--{opt.replace('_', '-')} {v}: no such file")
        if v is not None and same_file(v, a.out):
            raise InputError(f"--out {a.out}: is the input --{opt.replace('_', '-')}; an import never replaces its input")
    mount = build_mounting(a.mounting, a.imu_rotation_rpy_deg, a.lever_arm_m, a.time_offset_s, a.platform)
    profiles = {"imu": resolve_profile(a.imu_profile or DEFAULT_IMU_PROFILE, "imu"), "mounting": mount,
                "filter": resolve_profile(a.filter_profile, "filter")}
    if a.gnss_profile:
        profiles["gnss"] = resolve_profile(a.gnss_profile, "gnss")
    config = {"format": a.format}
    assumed = defaults_assumed(a)
    with warnings.catch_warnings(record=True) as warned:
        warnings.simplefilter("always")
        if a.format == "kfgins":
            imu, fixes, truth = _read_kfgins(a, config)
        elif a.format == "rtklib":
            imu, fixes, truth = _read_rtklib(a, config, assumed)
        elif a.format == "ubx":
            imu, fixes, truth = _read_ubx(a, config)
        else:
            imu, fixes, truth = _read_csv(a, config)
    for w in warned:
        print(f"ins-import: warning: {w.message}", file=sys.stderr)
    rep = repeated_rows_line(imu)
    if rep:
        print(f"ins-import: {rep}", file=sys.stderr)
    if assumed:
        print(f"ins-import: assumed: {', '.join(assumed)}", file=sys.stderr)
        config["assumed"] = "; ".join(assumed)
    ref_t = [f.t_s for f in fixes] or (list(truth.t_s) if truth is not None else [])
    if len(imu) and ref_t and (min(ref_t) > imu.t_s[-1] or max(ref_t) < imu.t_s[0]):
        print(f"ins-import: warning: the IMU ({imu.t_s[0]:.1f}-{imu.t_s[-1]:.1f} s) and the GNSS/truth "
              f"({min(ref_t):.1f}-{max(ref_t):.1f} s) times do not overlap"
              + (": without --imu-tag the IMU keeps its device clock" if a.format in ("rtklib", "ubx") and not a.imu_tag
                 else ": check --gps-week" if a.format == "kfgins" else ""), file=sys.stderr)
    with atomic_file(a.out, force=a.force) as tmp:
        counts = write_log(tmp, imu, fixes, truth, profiles, source=f"ins-import {a.format}", config=config,
                           crash_safe=not a.compress)
    dur = imu.t_s[-1] - imu.t_s[0] if len(imu) else 0.0
    print(f"{a.out}: {len(imu)} IMU samples over {dur:.1f} s, {len(fixes)} GNSS fixes"
          + (f" ({sum(f.usable for f in fixes)} usable)" if a.format == "ubx" else "")
          + (f", {len(truth)} truth epochs" if truth is not None else "")
          + f"; topics: {', '.join(f'{k} {v}' for k, v in sorted(counts.items()))}")
    if "tag_clock_drift_ppm" in config:
        print(f"  IMU clock from tags: {config['tag_clock_drift_ppm']} ppm, envelope residual "
              f"{config['tag_clock_residual_ms']} ms")
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
