"""KF-GINS text formats (also those of the "awesome-gins" datasets).

* IMU file, 7 columns: GPS seconds of week; Δθx, Δθy, Δθz (rad); Δvx, Δvy, Δvz (m/s); axes
  forward-right-down; each an increment over the interval since the previous row.
* GNSS file, 7 columns: seconds of week; lat, lon (°); ellipsoidal height (m); σN, σE, σD (m);
  the antenna's position. 13 columns add vN, vE, vD (m/s) and their σ (the velocity variant some
  datasets ship).
* Truth (reference) file, 11 columns: week; seconds of week; lat, lon (°); h (m); vN, vE, vD
  (m/s); roll, pitch, yaw (°).

Whitespace or commas separate the fields. Seconds of week become GPS seconds with the week from
the truth file, or ``gps_week`` (a file without weeks cannot say which week it is).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gnss.gpstime import SECONDS_PER_WEEK
from ins.errors import InputError
from ins.importers.table import read_table, unwrap_sow
from ins.types import FIX_3D, GnssFix, ImuBatch, SolutionBatch

_D2R = math.pi / 180.0


def read_imu(path, *, gps_week: int = 0, rate_hz: float | None = None) -> ImuBatch:
    """KF-GINS IMU increments → ImuBatch (rates = increment / dt, lossless). ``rate_hz`` gives
    the first row's interval (it has no previous row); without it the median spacing is used."""
    v, ln = read_table(path, (7,), "seconds of week, dθx dθy dθz rad, dvx dvy dvz m/s")
    t = unwrap_sow(v[:, 0], path, ln) + gps_week * SECONDS_PER_WEEK
    dt = np.diff(t, prepend=np.nan)
    if len(t) > 1:
        dt[0] = 1.0 / rate_hz if rate_hz else float(np.median(dt[1:]))
    elif rate_hz:
        dt[0] = 1.0 / rate_hz
    else:
        raise InputError(f"{Path(path)}: one IMU row and no --rate: its interval is unknown")
    return ImuBatch(t_s=t, dt_s=dt, omega_ib_b_rps=v[:, 1:4] / dt[:, None],
                    f_ib_b_mps2=v[:, 4:7] / dt[:, None], device_time_s=t.copy())


def read_gnss(path, *, gps_week: int = 0) -> list[GnssFix]:
    """KF-GINS GNSS positions (7 columns, or 13 with NED velocity and its σ)."""
    v, ln = read_table(path, (7, 13), "seconds of week, lat lon °, h m, σN σE σD m [, vN vE vD m/s, σ m/s]")
    t = unwrap_sow(v[:, 0], path, ln) + gps_week * SECONDS_PER_WEEK
    if np.any(v[:, 4:7] <= 0):
        r = int(np.nonzero(np.any(v[:, 4:7] <= 0, axis=1))[0][0])
        raise InputError(f"{Path(path)}: line {ln[r]}: position σ must be > 0, got {v[r, 4:7].tolist()}")
    if np.any(np.abs(v[:, 1]) > 90) or np.any(np.abs(v[:, 2]) > 360):
        r = int(np.nonzero((np.abs(v[:, 1]) > 90) | (np.abs(v[:, 2]) > 360))[0][0])
        raise InputError(f"{Path(path)}: line {ln[r]}: lat/lon {v[r, 1]}, {v[r, 2]} are not degrees")
    fixes = []
    for r in range(len(t)):
        sd = v[r, 4:7]
        vel = v[r, 7:10] if v.shape[1] == 13 else np.full(3, np.nan)
        vsd = v[r, 10:13] if v.shape[1] == 13 else None
        fixes.append(GnssFix(
            t_s=float(t[r]), lat_rad=float(v[r, 1] * _D2R), lon_rad=float(v[r, 2] * _D2R),
            h_m=float(v[r, 3]), v_ned_mps=np.array(vel, dtype=float),
            h_acc_m=float(math.hypot(sd[0], sd[1])), v_acc_m=float(sd[2]),
            s_acc_mps=float(np.sqrt(np.mean(vsd**2))) if vsd is not None else math.nan,
            fix_type=FIX_3D, gps_week=int(t[r] // SECONDS_PER_WEEK),
            tow_s=float(t[r] % SECONDS_PER_WEEK), valid=True,
            pos_cov_ned_m2=np.diag(sd**2),
            vel_cov_ned_m2ps2=np.diag(vsd**2) if vsd is not None else None, source="kfgins"))
    return fixes


def read_truth(path) -> SolutionBatch:
    """KF-GINS reference trajectory (11 columns) → SolutionBatch (σ unknown: NaN)."""
    v, ln = read_table(path, (11,), "week, seconds of week, lat lon °, h m, vN vE vD m/s, roll pitch yaw °")
    t = v[:, 0] * SECONDS_PER_WEEK + v[:, 1]
    back = np.nonzero(np.diff(t) <= 0)[0]
    if len(back):
        j = back[0] + 1
        raise InputError(f"{Path(path)}: line {ln[j]}: time does not increase "
                         f"(week {v[j, 0]:.0f}, {float(v[j, 1])!r} s after {float(v[j - 1, 1])!r} s)")
    return SolutionBatch(t_s=t, lat_rad=v[:, 2] * _D2R, lon_rad=v[:, 3] * _D2R, h_m=v[:, 4].copy(),
                         v_ned_mps=v[:, 5:8].copy(), rpy_rad=v[:, 8:11] * _D2R)


def truth_week(path) -> int:
    """The GPS week of a truth file's first row."""
    v, _ = read_table(path, (11,), "week, seconds of week, lat lon °, h m, vN vE vD m/s, roll pitch yaw °")
    return int(v[0, 0])


# --- writers: the same formats, so KF-GINS can run on a project log for comparison -----------
def write_imu(path, imu: ImuBatch, C_b_imu: np.ndarray | None = None) -> None:
    """KF-GINS IMU file (sow, Δθ rad, Δv m/s, FRD) from a batch; ``C_b_imu`` rotates IMU axes
    into body axes first (KF-GINS has no mounting rotation of its own)."""
    C = np.eye(3) if C_b_imu is None else np.asarray(C_b_imu, float)
    sow = imu.t_s % SECONDS_PER_WEEK
    M = np.column_stack([sow, imu.dtheta_b_rad @ C.T, imu.dv_b_mps @ C.T])
    np.savetxt(path, M, fmt=["%.6f"] + ["%.12e"] * 6, delimiter=" ")


def write_gnss(path, fixes: list[GnssFix], with_velocity: bool = False) -> None:
    """KF-GINS GNSS file: 7 columns (sow, lat, lon °, h, σN σE σD), 13 with NED velocity and σ."""
    rows = []
    for f in fixes:
        if not f.usable:
            continue
        P = np.sqrt(np.clip(np.diag(f.pos_cov()), 0, None))
        r = [f.t_s % SECONDS_PER_WEEK, math.degrees(f.lat_rad), math.degrees(f.lon_rad), f.h_m, *P]
        if with_velocity:
            V = np.sqrt(np.clip(np.diag(f.vel_cov()), 0, None))
            r += [*f.v_ned_mps, *V]
        rows.append(r)
    fmt = ["%.6f", "%.10f", "%.10f", "%.4f"] + ["%.4f"] * (3 if not with_velocity else 9)
    np.savetxt(path, np.asarray(rows).reshape(len(rows), -1), fmt=fmt, delimiter=" ")
