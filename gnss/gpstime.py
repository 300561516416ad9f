"""GPS time: the project's one time base.

``t_s`` everywhere is GPS time in seconds since the GPS epoch 1980-01-06T00:00:00 (continuous,
no leap seconds). MCAP log times and ROS header stamps are the same instant in ROS time, Unix
UTC (:func:`gps_s_to_log_ns`, through the dated leap-second table of :mod:`gnss.leapseconds`);
logs written before that convention hold "GPST as Unix seconds" (t_s + GPS_UNIX_OFFSET_S, the
convention RTKLIB's time tags use), which :mod:`ins.log.reader` still reads.
"""
from __future__ import annotations

import datetime as _dt

import numpy as np

from gnss.leapseconds import GPS_UNIX_OFFSET_S, GPS_UTC_LEAP_S, gps_minus_utc_s, gps_s_to_unix_s, unix_s_to_gps_s  # noqa: F401

SECONDS_PER_WEEK = 604800


def week_tow_to_gps_s(week: int, tow_s: float) -> float:
    return week * SECONDS_PER_WEEK + tow_s


def gps_s_to_week_tow(t_s: float) -> tuple[int, float]:
    week = int(t_s // SECONDS_PER_WEEK)
    return week, t_s - week * SECONDS_PER_WEEK


def gps_s_to_log_ns(t_s):
    """MCAP log_time / ROS stamp (ns, Unix UTC) of GPS time(s): int, or an int64 array for an
    array; a non-finite or pre-1970 time gives 0 (the writer's "unknown")."""
    t = np.asarray(t_s, dtype=np.float64)
    ns = np.zeros(t.shape, np.int64)
    ok = np.isfinite(t)
    ns[ok] = np.round(gps_s_to_unix_s(t[ok]) * 1e9).astype(np.int64)
    ns = np.maximum(ns, 0)
    return int(ns) if ns.ndim == 0 else ns


def log_ns_to_gps_s(ns, *, stamps_gpst: bool = False):
    """GPS seconds of log times / stamps (ns): Unix UTC, or with ``stamps_gpst`` the old
    "GPST as Unix" convention (no leap seconds)."""
    u = np.asarray(ns, dtype=np.float64) * 1e-9
    t = u - GPS_UNIX_OFFSET_S if stamps_gpst else unix_s_to_gps_s(u)
    return float(t) if np.ndim(t) == 0 else t


def gpst_datetime_to_gps_s(d: _dt.datetime) -> float:
    """A calendar date/time *in GPST* (as RTKLIB .pos files print it) → GPS seconds."""
    epoch = _dt.datetime(1980, 1, 6, tzinfo=_dt.timezone.utc)
    if d.tzinfo is None:
        d = d.replace(tzinfo=_dt.timezone.utc)
    return (d - epoch).total_seconds()


def gps_s_to_utc_datetime(t_s: float) -> _dt.datetime:
    epoch = _dt.datetime(1980, 1, 6, tzinfo=_dt.timezone.utc)
    return epoch + _dt.timedelta(seconds=float(t_s - gps_minus_utc_s(t_s)))
