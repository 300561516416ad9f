"""RTKLIB-style recordings: an IMU CSV with its stream time-tag file, and RTKLIB ``.pos`` solutions.

The layout is that of rtklibexplorer's GNSS_IMU recorder (``../shared/data/drive-0708``):

* ``imu_*.csv`` — no header; ``ax, ay, az`` in g, ``gx, gy, gz`` in °/s (IMU's own axes), ``t`` in
  ms of the IMU's clock since power-up. The recorder re-reads a stale sample now and then (same
  six values, new ``t``): those rows are kept and flagged :data:`~ins.types.FLAG_REPEATED`.
  The first and last line may be cut by the start/stop of the recording.
* ``imu_*.csv.tag`` — RTKLIB stream time tags: a 60-byte text header, u32 ``tick_f`` (PC ms at
  the start), u32 start time (GPST written as Unix seconds), f64 fraction of that second, then
  (u32 tick_ms, u32 file_pos) records: at PC time start + tick_ms the file held file_pos bytes.
  The positions count CRLF line ends (the recorder ran on Windows), whatever the CSV has now.
* ``*.pos`` — RTKLIB solution text: GPST date and time (or week and seconds), lat, lon (°),
  height, Q, ns, sdn/sde/sdu/sdne/sdeu/sdun, age, ratio and optionally vn/ve/vu and their sd.

The tag records give the *receive* time of bytes on the PC, i.e. sample time plus a variable
USB/OS latency that is never negative. The latency's lower envelope is what follows the IMU clock,
so the device-ms → GPST map is a straight line fitted to that envelope (:func:`fit_tag_clock`).
"""
from __future__ import annotations

import datetime as _dt
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gnss.gpstime import GPS_UNIX_OFFSET_S, GPS_UTC_LEAP_S, SECONDS_PER_WEEK, gps_s_to_week_tow
from ins.errors import InputError
from ins.importers.table import DataWarning, is_number
from ins.types import (CARRIER_FIXED, CARRIER_FLOAT, CARRIER_NONE, FIX_3D, FIX_NONE, FLAG_REPEATED,
                       GnssFix, ImuBatch)

#: Standard gravity, the "g" of the CSV's accelerations (ISO 80000-3; what the recorder divides by).
G_MPS2 = 9.80665
_D2R = math.pi / 180.0

#: Geoid separation N at the drive-0708 site (EGM96, Longmont CO); .pos heights there are MSL.
DRIVE0708_GEOID_SEPARATION_M = -21.39

_TAG_HEADER_BYTES = 60
_TAG_FIXED_BYTES = _TAG_HEADER_BYTES + 4 + 4 + 8


# --- time-tag file ---------------------------------------------------------------------------
def read_tag(tag_path) -> dict:
    """Read an RTKLIB stream ``.tag`` file.

    Returns ``{"header": str, "tick_f": int, "start_gps_s": float, "records": (N,2) int64}``
    where records are (tick_ms since tick_f, file_pos bytes).
    """
    p = Path(tag_path)
    try:
        b = p.read_bytes()
    except OSError as e:
        raise InputError(f"{p}: cannot read time-tag file: {e.strerror}") from None
    if len(b) < _TAG_FIXED_BYTES:
        raise InputError(f"{p}: time-tag file is {len(b)} bytes, shorter than its "
                         f"{_TAG_FIXED_BYTES}-byte header")
    header = b[:_TAG_HEADER_BYTES].split(b"\0", 1)[0].decode("ascii", "replace")
    if not header.startswith("TIMETAG"):
        raise InputError(f"{p}: byte 0: not an RTKLIB time-tag file (header {header[:20]!r}, "
                         "expected 'TIMETAG ...')")
    tick_f = int(np.frombuffer(b, "<u4", 1, _TAG_HEADER_BYTES)[0])
    start_unix = int(np.frombuffer(b, "<u4", 1, _TAG_HEADER_BYTES + 4)[0])
    frac = float(np.frombuffer(b, "<f8", 1, _TAG_HEADER_BYTES + 8)[0])
    if not (0.0 <= frac < 1.0):
        raise InputError(f"{p}: byte {_TAG_HEADER_BYTES + 8}: start-time fraction {frac!r} "
                         "is not in [0, 1)")
    body = b[_TAG_FIXED_BYTES:]
    n = len(body) // 8
    if len(body) % 8:
        warnings.warn(DataWarning(f"{p}: byte {_TAG_FIXED_BYTES + 8 * n}: {len(body) % 8} trailing "
                                  "bytes of a cut record ignored"), stacklevel=2)
    rec = np.frombuffer(body[: 8 * n], "<u4").reshape(n, 2).astype(np.int64)
    # Some RTKLIB builds store absolute PC ticks instead of ticks since tick_f.
    if n and tick_f and np.median(rec[:, 0]) > tick_f // 2:
        rec[:, 0] = (rec[:, 0] - tick_f) % (1 << 32)
    return {"header": header, "tick_f": tick_f,
            "start_gps_s": start_unix - GPS_UNIX_OFFSET_S + frac, "records": rec}


@dataclass
class TagClockFit:
    """``t_gps_s = offset_s + (1 + drift) · device_s`` fitted to the lower latency envelope."""

    offset_s: float
    drift: float  # dimensionless (multiply by 1e6 for ppm)
    residual_s: float  # RMS of the envelope points about the line
    n_points: int
    line_end_bytes: int  # 2 = CRLF positions matched the tags, 1 = LF

    def __call__(self, device_s):
        return self.offset_s + (1.0 + self.drift) * np.asarray(device_s, dtype=float)


def fit_tag_clock(device_s: np.ndarray, line_end_pos: np.ndarray, tag: dict,
                  bin_s: float | None = None) -> TagClockFit:
    """Fit device time → GPST from tag records.

    ``device_s[k]`` is the device time of the line that ends at byte ``line_end_pos[k]`` (both
    sorted). For each record the newest complete line gives one point (device_s, receive − device);
    the minimum of each ``bin_s`` bin samples the latency's lower envelope, and a least-squares
    line through those minima (with one 3σ rejection pass) is the clock map. By default the
    bins are span/50 long, 0.5–10 s: long enough that each holds a low-latency record (10 s
    bins reproduce the bundled example's clock fit, docs/importers.md), short enough for 50 points.
    """
    rec = tag["records"]
    t_rx = tag["start_gps_s"] + rec[:, 0] * 1e-3
    k = np.searchsorted(line_end_pos, rec[:, 1], side="right") - 1
    ok = k >= 0
    k, t_rx = k[ok], t_rx[ok]
    if len(k) < 2:
        raise InputError("time-tag records cover fewer than 2 lines of the CSV")
    # the first record that shows line k is the earliest time it is known to have arrived
    first = np.r_[True, k[1:] != k[:-1]]
    k, t_rx = k[first], t_rx[first]
    d = device_s[k]
    y = t_rx - d
    if bin_s is None:
        bin_s = float(np.clip((d[-1] - d[0]) / 50.0, 0.5, 10.0))
    b = np.floor((d - d[0]) / bin_s).astype(np.int64)
    order = np.lexsort((y, b))
    keep = order[np.r_[True, b[order][1:] != b[order][:-1]]]
    dm, ym = d[keep], y[keep]
    sel = np.ones(len(dm), bool)
    for _ in range(2):
        A = np.c_[np.ones(sel.sum()), dm[sel] - dm[0]]
        coef, *_ = np.linalg.lstsq(A, ym[sel], rcond=None)
        r = ym - (coef[0] + coef[1] * (dm - dm[0]))
        s = 1.4826 * np.median(np.abs(r[sel] - np.median(r[sel]))) + 1e-6
        sel = np.abs(r) < 3 * s
    offset = coef[0] - coef[1] * dm[0]
    res = float(np.sqrt(np.mean(r[sel] ** 2)))
    return TagClockFit(offset_s=float(offset), drift=float(coef[1]), residual_s=res,
                       n_points=int(sel.sum()), line_end_bytes=0)


# --- IMU CSV ---------------------------------------------------------------------------------
def _parse_imu_lines(path: Path, raw_lines: list[bytes]):
    """Parse the 7-column rows. Returns (values (M,7), line_index (M,)); comment/blank lines are
    skipped, a bad first/last line is skipped with a warning, any other bad line is an error."""
    n = len(raw_lines)
    good_idx, good_txt = [], []
    bad_first = bad_last = None
    for i, rl in enumerate(raw_lines):
        s = rl.strip()
        if not s or s[:1] in (b"#", b"%"):
            continue
        good_idx.append(i)
        good_txt.append(s)
    if not good_idx:
        raise InputError(f"{path}: no data rows")

    def parse_one(s: bytes):
        parts = s.split(b",")
        if len(parts) != 7:
            raise ValueError(f"{len(parts)} fields, expected 7 (ax,ay,az g; gx,gy,gz °/s; t ms)")
        try:
            v = [float(x) for x in parts]
        except ValueError:
            raise ValueError("a field is not a number") from None
        if not all(math.isfinite(x) for x in v):
            raise ValueError("a field is not finite")
        return v

    rows = []
    last_data = len(good_idx) - 1
    keep_idx = []
    for j, (i, s) in enumerate(zip(good_idx, good_txt)):
        try:
            rows.append(parse_one(s))
            keep_idx.append(i)
        except ValueError as e:
            where = f"{path}: line {i + 1}"
            if j == 0:
                bad_first = i
                warnings.warn(DataWarning(f"{where}: cut first line skipped ({e})"), stacklevel=3)
            elif j == last_data:
                bad_last = i
                warnings.warn(DataWarning(f"{where}: cut last line skipped ({e})"), stacklevel=3)
            else:
                raise InputError(f"{where}: {e}: {s[:80].decode('ascii', 'replace')!r}") from None
    del bad_first, bad_last, n
    if not rows:
        raise InputError(f"{path}: no usable data rows")
    # A first line cut inside its first field still has 7 fields ("19,0.027,…" for "0.119,…"):
    # the recorder prints every value with fixed decimals, so a first field whose decimals differ
    # from the next line's marks the cut.
    if len(rows) >= 2 and keep_idx[0] == good_idx[0]:
        first, second = good_txt[0].split(b","), good_txt[1].split(b",")

        def decimals(f: bytes) -> int:
            return len(f.split(b".", 1)[1]) if b"." in f else 0

        if len(second) == 7 and decimals(first[0]) != decimals(second[0]):
            warnings.warn(DataWarning(f"{path}: line {keep_idx[0] + 1}: cut first line skipped (first "
                                      f"field {first[0].decode('ascii', 'replace')!r} has "
                                      f"{decimals(first[0])} decimals, the next line {decimals(second[0])})"),
                          stacklevel=3)
            rows, keep_idx = rows[1:], keep_idx[1:]
    vals = np.asarray(rows, dtype=np.float64)
    idx = np.asarray(keep_idx, dtype=np.int64)
    # A cut last line that still parses (e.g. "…,8104" instead of "…,810496") shows as time
    # running backwards at the very end.
    if len(vals) >= 2 and vals[-1, 6] < vals[-2, 6]:
        warnings.warn(DataWarning(f"{path}: line {idx[-1] + 1}: cut last line skipped (time "
                                  f"{vals[-1, 6]:g} ms before the previous {vals[-2, 6]:g} ms)"),
                      stacklevel=3)
        vals, idx = vals[:-1], idx[:-1]
    dtm = np.diff(vals[:, 6])
    back = np.nonzero(dtm < 0)[0]
    if len(back):
        j = back[0] + 1
        raise InputError(f"{path}: line {idx[j] + 1}: time {vals[j, 6]:g} ms goes back from "
                         f"{vals[j - 1, 6]:g} ms on line {idx[j - 1] + 1}")
    return vals, idx


def read_imu_csv(csv_path, tag_path=None, *, time_offset_s: float = 0.0,
                 fit: dict | None = None) -> ImuBatch:
    """Read a GNSS_IMU recorder CSV into an :class:`ImuBatch` (IMU axes, SI).

    ``t_s`` is GPS seconds from the ``.tag`` clock fit (device time if ``tag_path`` is None)
    plus ``time_offset_s``; ``device_time_s`` is the CSV's ``t``/1000. Pass a dict as ``fit`` to
    receive the :class:`TagClockFit` under ``"clock"``.
    """
    path = Path(csv_path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputError(f"{path}: cannot read IMU CSV: {e.strerror}") from None
    raw_lines = data.split(b"\n")
    if raw_lines and raw_lines[-1] == b"":
        raw_lines.pop()
    vals, idx = _parse_imu_lines(path, raw_lines)
    device_s = vals[:, 6] * 1e-3
    n = len(vals)

    t_s = device_s.copy()
    if tag_path is not None:
        tag = read_tag(tag_path)
        body_len = np.fromiter((len(l.rstrip(b"\r")) for l in raw_lines), np.int64, len(raw_lines))
        best = None
        # The tag positions count the bytes as written; try CRLF (Windows recorder) and LF.
        for eol in (2, 1):
            ends = np.cumsum(body_len + eol)[idx]
            try:
                f = fit_tag_clock(device_s, ends, tag)
            except InputError:
                continue
            f.line_end_bytes = eol
            if best is None or f.residual_s < best.residual_s:
                best = f
        if best is None:
            raise InputError(f"{Path(tag_path)}: its records cover fewer than 2 lines of {path}")
        if abs(best.drift) > 1e-3 or best.residual_s > 0.05:
            raise InputError(f"{Path(tag_path)}: does not match {path}: clock fit drift "
                             f"{best.drift * 1e6:.0f} ppm, residual {best.residual_s * 1e3:.1f} ms")
        t_s = best(device_s)
        if fit is not None:
            fit["clock"] = best
    t_s = t_s + time_offset_s

    acc = vals[:, 0:3] * G_MPS2
    gyr = vals[:, 3:6] * _D2R
    flags = np.zeros(n, np.uint16)
    rep = np.r_[False, np.all(vals[1:, :6] == vals[:-1, :6], axis=1) | (np.diff(vals[:, 6]) == 0)]
    flags[rep] |= FLAG_REPEATED
    dt = np.diff(t_s, prepend=np.nan)
    if n:
        dt[0] = float(np.median(np.diff(t_s))) if n > 1 else 0.01
    return ImuBatch(t_s=t_s, dt_s=dt, omega_ib_b_rps=gyr, f_ib_b_mps2=acc, device_time_s=device_s,
                    flags=flags)


# --- .pos solutions --------------------------------------------------------------------------
_POS_STD = ["latitude(deg)", "longitude(deg)", "height(m)", "Q", "ns", "sdn(m)", "sde(m)", "sdu(m)",
            "sdne(m)", "sdeu(m)", "sdun(m)", "age(s)", "ratio", "vn(m/s)", "ve(m/s)", "vu(m/s)",
            "sdvn", "sdve", "sdvu", "sdvne", "sdveu", "sdvun"]


def _signed_sq(x):
    """RTKLIB writes off-diagonal covariances as sign(c)·√|c|: undo that."""
    return x * np.abs(x)


@dataclass
class _PosText:
    """The lines of a .pos file, split: header facts and the data rows' tokens."""
    cols: list
    utc: bool
    msl_declared: bool
    ell_declared: bool
    rows: list
    line_no: list
    date_fmt: bool | None


def _scan_pos(path: Path, text: str) -> _PosText:
    """Header (column names, time system, height datum) and tokenized data rows of a .pos file."""
    cols = None
    utc = False
    msl_declared = ell_declared = False
    rows, line_no = [], []
    date_fmt = None
    for i, line in enumerate(text.splitlines()):
        s = line.strip()
        if not s:
            continue
        if s[0] == "%":
            low = s.lower()
            if "latitude" in low and "longitude" in low:
                toks = s[1:].split()
                cols = toks[1:]  # toks[0] is the time-system word
                utc = toks[0].upper() == "UTC"
                if toks[0].upper() not in ("GPST", "UTC"):
                    raise InputError(f"{path}: line {i + 1}: time system {toks[0]!r} not supported "
                                     "(GPST or UTC)")
            elif "x-ecef" in low:
                raise InputError(f"{path}: line {i + 1}: ECEF .pos output is not supported; "
                                 "export lat/lon/height from RTKLIB")
            # RTKLIB's header states the datum as "height=WGS84/ellipsoidal" or
            # "height=WGS84/geodetic" (geodetic: above the geoid, i.e. mean sea level).
            if "geodetic" in low and "height" in low:
                msl_declared = True
            if "ellipsoidal" in low and "height" in low:
                ell_declared = True
            continue
        toks = s.split()
        if date_fmt is None:
            date_fmt = "/" in toks[0]
        rows.append(toks)
        line_no.append(i + 1)
    if not rows:
        raise InputError(f"{path}: no solution epochs")
    return _PosText(cols if cols is not None else _POS_STD, utc, msl_declared, ell_declared, rows, line_no,
                    date_fmt)


def _pos_values(path: Path, pt: _PosText) -> tuple[np.ndarray, np.ndarray]:
    """(t GPS s as written, (N, ncol) field values, NaN where a row is short) of the data rows."""
    ncol = len(pt.cols)
    t = np.empty(len(pt.rows))
    vals = np.full((len(pt.rows), ncol), np.nan)
    for r, (toks, ln) in enumerate(zip(pt.rows, pt.line_no)):
        if len(toks) < 2 + 4:
            raise InputError(f"{path}: line {ln}: {len(toks)} fields, expected {2 + ncol}")
        try:
            if pt.date_fmt:
                d = _dt.datetime.strptime(toks[0] + " " + toks[1], "%Y/%m/%d %H:%M:%S.%f")
                epoch = _dt.datetime(1980, 1, 6)
                t[r] = (d - epoch).total_seconds()
            else:
                t[r] = int(toks[0]) * SECONDS_PER_WEEK + float(toks[1])
        except ValueError:
            raise InputError(f"{path}: line {ln}: time {' '.join(toks[:2])!r} is not "
                             f"{'yyyy/mm/dd hh:mm:ss.sss' if pt.date_fmt else 'week seconds'}") from None
        f = toks[2:2 + ncol]
        try:
            vals[r, :len(f)] = [float(x) for x in f]
        except ValueError:
            bad = next(j for j, x in enumerate(f) if not is_number(x))
            raise InputError(f"{path}: line {ln}: field {pt.cols[bad]!r} = {f[bad]!r} is not a number") from None
    return t, vals


def _snap(t: np.ndarray, snap_s: float | None) -> np.ndarray:
    """Stamps within 1.5 ms below a multiple of snap_s moved onto it."""
    if not snap_s:
        return t
    g = np.round(t / snap_s) * snap_s
    near = (g - t >= -1e-9) & (g - t <= 1.5e-3)
    return np.where(near, g, t)


def _cov_ned(sn, se, su, ne, eu, un) -> np.ndarray:
    """(N,3,3) NED covariance from RTKLIB's ENU σ and (already squared) covariances."""
    # ENU → NED: D = −U flips the sign of the two covariances that involve U.
    C = np.empty((len(sn), 3, 3))
    C[:, 0, 0], C[:, 1, 1], C[:, 2, 2] = sn**2, se**2, su**2
    C[:, 0, 1] = C[:, 1, 0] = np.nan_to_num(ne)
    C[:, 1, 2] = C[:, 2, 1] = -np.nan_to_num(eu)
    C[:, 0, 2] = C[:, 2, 0] = -np.nan_to_num(un)
    return C


def read_pos(pos_path, *, geoid_separation_m: float | None = None, snap_s: float | None = 0.25,
             time_offset_s: float = 0.0, info: dict | None = None) -> list[GnssFix]:
    """Read an RTKLIB ``.pos`` file into GNSS fixes (ellipsoidal heights, NED velocity, covariance).

    ``geoid_separation_m``: N added to the file's heights when they are above mean sea level
    (h = H + N; the bundled example's is DRIVE0708_GEOID_SEPARATION_M). ``snap_s``: stamps
    within 1.5 ms below a multiple of it (NAV-PVT times with truncated ms, e.g. .499/.749) are
    moved onto it.
    """
    path = Path(pos_path)
    try:
        text = path.read_text(encoding="ascii", errors="replace")
    except OSError as e:
        raise InputError(f"{path}: cannot read .pos file: {e.strerror}") from None
    pt = _scan_pos(path, text)
    if info is not None:  # what the header says of the heights, for the importer's report
        info["height_type"] = "geodetic" if pt.msl_declared else "ellipsoidal" if pt.ell_declared else "unstated"
    if pt.msl_declared and geoid_separation_m is None:
        raise InputError(f"{path}: heights are geodetic (above mean sea level): give the geoid "
                         "separation (--geoid-separation M)")
    ci = {c.lower(): j for j, c in enumerate(pt.cols)}
    need = {"lat": "latitude(deg)", "lon": "longitude(deg)", "h": "height(m)", "q": "q"}
    for k, v in need.items():
        if v not in ci:
            raise InputError(f"{path}: header has no {k} column (have: {' '.join(pt.cols)})")
    t, vals = _pos_values(path, pt)
    if pt.utc:
        t = t + GPS_UTC_LEAP_S
    t = _snap(t, snap_s) + time_offset_s

    def c(name):
        j = ci.get(name)
        return vals[:, j] if j is not None else np.full(len(t), np.nan)

    lat, lon, h = c("latitude(deg)") * _D2R, c("longitude(deg)") * _D2R, c("height(m)")
    if geoid_separation_m is not None:
        h = h + geoid_separation_m
    q, ns = c("q"), c("ns")
    sdn, sde, sdu = c("sdn(m)"), c("sde(m)"), c("sdu(m)")
    svn, sve, svu = c("sdvn"), c("sdve"), c("sdvu")
    P = _cov_ned(sdn, sde, sdu, _signed_sq(c("sdne(m)")), _signed_sq(c("sdeu(m)")), _signed_sq(c("sdun(m)")))
    V = (_cov_ned(svn, sve, svu, _signed_sq(c("sdvne")), _signed_sq(c("sdveu")), _signed_sq(c("sdvun")))
         if "sdvn" in ci else None)
    v_ned = (np.stack([c("vn(m/s)"), c("ve(m/s)"), -c("vu(m/s)")], -1) if "vn(m/s)" in ci
             else np.full((len(t), 3), np.nan))
    fixes = []
    for r in range(len(t)):
        qi = int(q[r]) if np.isfinite(q[r]) else 0
        week, tow = gps_s_to_week_tow(float(t[r]))
        pc = P[r] if np.all(np.isfinite(P[r].diagonal())) else None
        vc = V[r] if V is not None and np.all(np.isfinite(V[r].diagonal())) else None
        fixes.append(GnssFix(
            t_s=float(t[r]), lat_rad=float(lat[r]), lon_rad=float(lon[r]), h_m=float(h[r]),
            v_ned_mps=v_ned[r].copy(),
            h_acc_m=float(math.hypot(sdn[r], sde[r])), v_acc_m=float(sdu[r]),
            s_acc_mps=float(np.sqrt((svn[r] ** 2 + sve[r] ** 2 + svu[r] ** 2) / 3.0)),
            fix_type=FIX_3D if qi > 0 else FIX_NONE,
            num_sv=int(ns[r]) if np.isfinite(ns[r]) else 0,
            gps_week=week, tow_s=tow, valid=qi > 0,
            carrier={1: CARRIER_FIXED, 2: CARRIER_FLOAT}.get(qi, CARRIER_NONE),
            pos_cov_ned_m2=pc, vel_cov_ned_m2ps2=vc, source="rtklib"))
    return fixes


def load_drive0708(directory) -> tuple[ImuBatch, list[GnssFix]]:
    """The drive-0708 recording (IMU in IMU axes, tag-fitted GPST; RTK fixes, ellipsoidal h)."""
    d = Path(directory)
    imu = read_imu_csv(d / "imu_1934.csv", d / "imu_1934.csv.tag")
    fixes = read_pos(d / "gnss_1934_sf.pos", geoid_separation_m=DRIVE0708_GEOID_SEPARATION_M)
    return imu, fixes
