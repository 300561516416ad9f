"""GPS − UTC: the dated leap-second table and the conversions between GPS time and Unix (UTC) time.

GPS time runs without leap seconds from 1980-01-06T00:00:00 UTC, when GPS − UTC was 0; each
leap second UTC inserted since then raised GPS − UTC by one (IERS Bulletin C; the same list
is in the GPS ICD IS-GPS-200 navigation message as Δt_LS). The table gives the UTC date at whose
00:00:00 the new value took effect. ``TABLE_VALID_UNTIL`` is the last date IERS had announced as
free of a new leap second when the table was written (Bulletin C 69, January 2025: none at the
end of June 2025); times after it use the last value, which stays right until IERS announces
the next one — extend the table then.

Unix time is UTC seconds since 1970-01-01 without leap seconds (POSIX): it repeats the inserted
second, so the instant of a leap second itself maps to the second after it.
"""
from __future__ import annotations

import datetime as _dt

import numpy as np

#: Unix time of the GPS epoch 1980-01-06T00:00:00 (GPS − UTC was 0 then)
GPS_UNIX_OFFSET_S = 315964800

#: (UTC date the value took effect, GPS − UTC in s from then on)
LEAP_SECONDS: tuple[tuple[str, int], ...] = (
    ("1981-07-01", 1), ("1982-07-01", 2), ("1983-07-01", 3), ("1985-07-01", 4), ("1988-01-01", 5),
    ("1990-01-01", 6), ("1991-01-01", 7), ("1992-07-01", 8), ("1993-07-01", 9), ("1994-07-01", 10),
    ("1996-01-01", 11), ("1997-07-01", 12), ("1999-01-01", 13), ("2006-01-01", 14), ("2009-01-01", 15),
    ("2012-07-01", 16), ("2015-07-01", 17), ("2017-01-01", 18),
)
#: the table is known complete up to this UTC date (IERS Bulletin C 69)
TABLE_VALID_UNTIL = "2025-12-31"


def _unix_of(date: str) -> int:
    d = _dt.datetime.strptime(date, "%Y-%m-%d").replace(tzinfo=_dt.timezone.utc)
    return int(d.timestamp())


#: Unix time at which each table value starts, and the values (index 0: before the first, 0 s)
_START_UNIX = np.array([_unix_of(d) for d, _ in LEAP_SECONDS], dtype=np.float64)
_VALUES = np.array([0] + [v for _, v in LEAP_SECONDS], dtype=np.int64)
#: the same instants as GPS seconds (the new value already counted: GPS = Unix − offset + leap)
_START_GPS = _START_UNIX - GPS_UNIX_OFFSET_S + _VALUES[1:]

#: GPS − UTC now (the table's newest value), for code that needs one number
GPS_UTC_LEAP_S = int(_VALUES[-1])


def gps_minus_utc_s(t_gps_s):
    """GPS − UTC (s, integer) at GPS time(s) ``t_gps_s`` (s since 1980-01-06)."""
    return _VALUES[np.searchsorted(_START_GPS, np.asarray(t_gps_s, dtype=np.float64), side="right")]


def gps_minus_utc_at_unix_s(t_unix_s):
    """GPS − UTC (s, integer) at Unix (UTC) time(s) ``t_unix_s``."""
    return _VALUES[np.searchsorted(_START_UNIX, np.asarray(t_unix_s, dtype=np.float64), side="right")]


def gps_s_to_unix_s(t_gps_s):
    """GPS seconds → Unix (UTC) seconds: t − (GPS − UTC) + 315964800."""
    t = np.asarray(t_gps_s, dtype=np.float64)
    return t - gps_minus_utc_s(t) + GPS_UNIX_OFFSET_S


def unix_s_to_gps_s(t_unix_s):
    """Unix (UTC) seconds → GPS seconds: u − 315964800 + (GPS − UTC)."""
    u = np.asarray(t_unix_s, dtype=np.float64)
    return u - GPS_UNIX_OFFSET_S + gps_minus_utc_at_unix_s(u)
