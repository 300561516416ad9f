"""Plain CSV input with documented headers (docs/importers.md).

IMU: the project's IMU CSV (:mod:`ins.imu_csv`): header ``t,gx,gy,gz,ax,ay,az``; ``t`` GPS
seconds, rates rad/s, specific force m/s², IMU axes.

GNSS: header names columns, any order; ``t`` (GPS s), ``lat_deg``, ``lon_deg``, ``h_m``
(ellipsoidal) are required; optional ``vn_mps, ve_mps, vd_mps`` (all three or none),
``sigma_n_m, sigma_e_m, sigma_d_m`` (all three or none, else ``h_acc_m``/``v_acc_m``),
``s_acc_mps``, ``num_sv``, ``fix_type`` (u-blox codes, 3 = 3D) and ``valid`` (0/1).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gnss.gpstime import gps_s_to_week_tow
from ins.errors import InputError
from ins.importers.table import is_number
from ins.imu_csv import read_imu_csv as _read_imu_csv
from ins.types import FIX_3D, GnssFix, ImuBatch

GNSS_REQUIRED = ("t", "lat_deg", "lon_deg", "h_m")
GNSS_OPTIONAL = ("vn_mps", "ve_mps", "vd_mps", "sigma_n_m", "sigma_e_m", "sigma_d_m", "h_acc_m",
                 "v_acc_m", "s_acc_mps", "num_sv", "fix_type", "valid")
_D2R = math.pi / 180.0


def read_imu(path) -> ImuBatch:
    return _read_imu_csv(path)


def read_gnss(path) -> list[GnssFix]:
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as e:
        raise InputError(f"{p}: cannot read: {e.strerror}") from None
    header = None
    rows, nos = [], []
    for i, ln in enumerate(lines):
        s = ln.strip()
        if not s or s.startswith("#"):
            continue
        toks = [x.strip() for x in s.split(",")]
        if header is None:
            header = toks
            unknown = [c for c in header if c not in GNSS_REQUIRED + GNSS_OPTIONAL]
            missing = [c for c in GNSS_REQUIRED if c not in header]
            if unknown or missing:
                raise InputError(f"{p}: line {i + 1}: " + (f"unknown column(s) {', '.join(unknown)}; " if unknown else "")
                                 + (f"missing column(s) {', '.join(missing)}; " if missing else "")
                                 + f"required {','.join(GNSS_REQUIRED)}, optional {','.join(GNSS_OPTIONAL)}")
            for grp in (("vn_mps", "ve_mps", "vd_mps"), ("sigma_n_m", "sigma_e_m", "sigma_d_m")):
                have = [c in header for c in grp]
                if any(have) and not all(have):
                    raise InputError(f"{p}: line {i + 1}: give all of {', '.join(grp)} or none")
            continue
        if len(toks) != len(header):
            raise InputError(f"{p}: line {i + 1}: {len(toks)} fields, header has {len(header)}")
        try:
            vals = [float(x) for x in toks]
        except ValueError:
            j = next(j for j, x in enumerate(toks) if not is_number(x))
            raise InputError(f"{p}: line {i + 1}: column {header[j]!r} = {toks[j]!r} is not a number") from None
        if not all(math.isfinite(x) for x in vals[:4]):
            raise InputError(f"{p}: line {i + 1}: t/lat/lon/h must be finite")
        rows.append(vals)
        nos.append(i + 1)
    if not rows:
        raise InputError(f"{p}: no data rows (header {','.join(GNSS_REQUIRED)},...)")
    v = np.asarray(rows)
    col = {c: v[:, j] for j, c in enumerate(header)}
    back = np.nonzero(np.diff(col["t"]) <= 0)[0]
    if len(back):
        raise InputError(f"{p}: line {nos[back[0] + 1]}: time does not increase")
    n = len(v)
    fixes = []
    for r in range(n):
        g = lambda c: col[c][r] if c in col else math.nan  # noqa: E731
        cov = None
        if "sigma_n_m" in col:
            cov = np.diag([g("sigma_n_m") ** 2, g("sigma_e_m") ** 2, g("sigma_d_m") ** 2])
        vel = np.array([g("vn_mps"), g("ve_mps"), g("vd_mps")]) if "vn_mps" in col else np.full(3, np.nan)
        h_acc = g("h_acc_m") if "h_acc_m" in col else (math.hypot(g("sigma_n_m"), g("sigma_e_m"))
                                                       if cov is not None else math.nan)
        v_acc = g("v_acc_m") if "v_acc_m" in col else (g("sigma_d_m") if cov is not None else math.nan)
        week, tow = gps_s_to_week_tow(float(col["t"][r]))
        fixes.append(GnssFix(
            t_s=float(col["t"][r]), lat_rad=g("lat_deg") * _D2R, lon_rad=g("lon_deg") * _D2R,
            h_m=g("h_m"), v_ned_mps=vel, h_acc_m=h_acc, v_acc_m=v_acc, s_acc_mps=g("s_acc_mps"),
            fix_type=int(g("fix_type")) if "fix_type" in col else FIX_3D,
            num_sv=int(g("num_sv")) if "num_sv" in col else 0, gps_week=week, tow_s=tow,
            valid=bool(g("valid")) if "valid" in col else True, pos_cov_ned_m2=cov, source="csv"))
        if cov is None and not (math.isfinite(h_acc) and math.isfinite(v_acc)):
            raise InputError(f"{p}: line {nos[r]}: no position accuracy: give sigma_n_m,sigma_e_m,"
                             "sigma_d_m or h_acc_m,v_acc_m")
    return fixes

