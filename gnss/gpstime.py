"""GPS time: the project's one time base.

``t_s`` everywhere is GPS time in seconds since the GPS epoch 1980-01-06T00:00:00 (continuous,
no leap seconds). MCAP log times are the same instant written as "GPST as Unix seconds"
(t_s + GPS_UNIX_OFFSET_S), the convention RTKLIB's time tags use, so Foxglove shows the right
date (18 s ahead of UTC since 2017, as GPST is).
"""
from __future__ import annotations

import datetime as _dt

GPS_UNIX_OFFSET_S = 315964800  # Unix time of the GPS epoch
SECONDS_PER_WEEK = 604800
#: GPS − UTC in seconds, valid since 2017-01-01 (IERS Bulletin C: no leap second announced since).
GPS_UTC_LEAP_S = 18


def week_tow_to_gps_s(week: int, tow_s: float) -> float:
    return week * SECONDS_PER_WEEK + tow_s


def gps_s_to_week_tow(t_s: float) -> tuple[int, float]:
    week = int(t_s // SECONDS_PER_WEEK)
    return week, t_s - week * SECONDS_PER_WEEK


def gps_s_to_log_ns(t_s: float) -> int:
    """MCAP log_time (ns, GPST as Unix time) of a GPS time."""
    return int(round((t_s + GPS_UNIX_OFFSET_S) * 1e9))


def log_ns_to_gps_s(ns: int) -> float:
    return ns * 1e-9 - GPS_UNIX_OFFSET_S


def gpst_datetime_to_gps_s(d: _dt.datetime) -> float:
    """A calendar date/time *in GPST* (as RTKLIB .pos files print it) → GPS seconds."""
    epoch = _dt.datetime(1980, 1, 6, tzinfo=_dt.timezone.utc)
    if d.tzinfo is None:
        d = d.replace(tzinfo=_dt.timezone.utc)
    return (d - epoch).total_seconds()


def gps_s_to_utc_datetime(t_s: float) -> _dt.datetime:
    epoch = _dt.datetime(1980, 1, 6, tzinfo=_dt.timezone.utc)
    return epoch + _dt.timedelta(seconds=t_s - GPS_UTC_LEAP_S)
