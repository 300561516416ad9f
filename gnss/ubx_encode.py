"""GnssFix → the UBX bytes a LEA-6T sends for that epoch (for the emulator, tests and fakes).

The five NAV messages of a u-blox 6 epoch are packed with ``struct`` from the payload layouts
of the u-blox 6 protocol specification (GPS.G6-SW-10018), not with pyubx2, so that decoding them
back through :mod:`gnss.ubx_decode` (which uses pyubx2) is a real check of both. Units on the
wire: position 1e-7 °, heights and accuracies mm (POSLLH) or cm (SOL), velocity cm/s, heading
1e-5 °. The geoid is not modelled: hMSL = height − ``geoid_sep_m`` (0 unless given).

Also ACK-ACK/ACK-NAK and MON-VER, which the fake receiver in the tests and the emulator send.
"""
from __future__ import annotations

import math
import struct

import numpy as np

from gnss.geodesy import geodetic_to_ecef
from gnss.gpstime import SECONDS_PER_WEEK, gps_minus_utc_s
from gnss.ubx_framing import ubx_frame
from ins.types import GnssFix

LEA6_SET = ("NAV-SOL", "NAV-POSLLH", "NAV-VELNED", "NAV-STATUS", "NAV-TIMEGPS")


def _itow_ftow(t_s: float) -> tuple[int, int, int]:
    """(week, iTOW ms, fTOW ns) with iTOW rounded to the ms and |fTOW| ≤ 500 000 ns."""
    week = int(t_s // SECONDS_PER_WEEK)
    tow = t_s - week * SECONDS_PER_WEEK
    itow = int(round(tow * 1000.0))
    ftow = int(round((tow - itow * 1e-3) * 1e9))
    if itow >= SECONDS_PER_WEEK * 1000:  # rounded up into the next week (fTOW then < 0)
        week, itow = week + 1, itow - SECONDS_PER_WEEK * 1000
    return week, itow, ftow


def _ned_to_ecef_vel(v_ned: np.ndarray, lat: float, lon: float) -> np.ndarray:
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    C_ne = np.array([[-sl * co, -sl * so, cl], [-so, co, 0.0], [-cl * co, -cl * so, -sl]])
    return C_ne.T @ v_ned


def _i(x: float) -> int:
    return int(round(x)) if math.isfinite(x) else 0


def _u(x: float) -> int:
    return max(0, min(_i(x), 0xFFFFFFFF))


def encode_epoch(fix: GnssFix, messages=LEA6_SET, geoid_sep_m: float = 0.0, leap_s: int | None = None) -> bytes:
    """The UBX frames of one epoch, in the order a u-blox 6 sends them. NAV-TIMEGPS carries
    ``leap_s`` as GPS − UTC, by default the dated table's value at the fix's time."""
    if leap_s is None:
        leap_s = int(gps_minus_utc_s(fix.t_s))
    week, itow, ftow = _itow_ftow(fix.t_s)
    lat, lon, h = fix.lat_rad, fix.lon_rad, fix.h_m
    v = np.nan_to_num(np.asarray(fix.v_ned_mps, dtype=float))
    ok = 0x01 if fix.valid else 0x00
    gps_fix = int(fix.fix_type)
    h_acc = fix.h_acc_m if math.isfinite(fix.h_acc_m) else 99.0
    v_acc = fix.v_acc_m if math.isfinite(fix.v_acc_m) else 99.0
    s_acc = fix.s_acc_mps if math.isfinite(fix.s_acc_mps) else 9.9
    out = []
    for name in messages:
        if name == "NAV-SOL":
            x = geodetic_to_ecef(lat, lon, h)[0]
            ve = _ned_to_ecef_vel(v, lat, lon)
            p_acc = math.hypot(h_acc, v_acc)  # 3-D RMS from the horizontal RMS and the vertical σ
            pl = struct.pack("<IihBBiiiIiiiIHBBI", itow, ftow, week, gps_fix, ok | 0x0C,
                             _i(x[0] * 100), _i(x[1] * 100), _i(x[2] * 100), _u(p_acc * 100),
                             _i(ve[0] * 100), _i(ve[1] * 100), _i(ve[2] * 100), _u(s_acc * 100),
                             150, 0, int(fix.num_sv) & 0xFF, 0)
            out.append(ubx_frame(0x01, 0x06, pl))
        elif name == "NAV-POSLLH":
            pl = struct.pack("<IiiiiII", itow, _i(math.degrees(lon) * 1e7), _i(math.degrees(lat) * 1e7),
                             _i(h * 1e3), _i((h - geoid_sep_m) * 1e3), _u(h_acc * 1e3), _u(v_acc * 1e3))
            out.append(ubx_frame(0x01, 0x02, pl))
        elif name == "NAV-VELNED":
            speed = float(np.linalg.norm(v))
            g_speed = float(np.hypot(v[0], v[1]))
            heading = math.degrees(math.atan2(v[1], v[0])) % 360.0
            pl = struct.pack("<IiiiIIiII", itow, _i(v[0] * 100), _i(v[1] * 100), _i(v[2] * 100),
                             _u(speed * 100), _u(g_speed * 100), _i(heading * 1e5), _u(s_acc * 100),
                             _u(180e5 if g_speed < 0.1 else 1e5))
            out.append(ubx_frame(0x01, 0x12, pl))
        elif name == "NAV-STATUS":
            pl = struct.pack("<IBBBBII", itow, gps_fix, ok | 0x0C, 0, 0, 30000, itow)
            out.append(ubx_frame(0x01, 0x03, pl))
        elif name == "NAV-TIMEGPS":
            pl = struct.pack("<IihbBI", itow, ftow, week, leap_s, 0x07, 20)
            out.append(ubx_frame(0x01, 0x20, pl))
        else:
            raise ValueError(f"encode_epoch: cannot build {name} (only {', '.join(LEA6_SET)})")
    return b"".join(out)


def ack(msg_class: int, msg_id: int) -> bytes:
    return ubx_frame(0x05, 0x01, bytes((msg_class, msg_id)))


def nak(msg_class: int, msg_id: int) -> bytes:
    return ubx_frame(0x05, 0x00, bytes((msg_class, msg_id)))


def mon_ver(sw: str = "7.03 (45969)", hw: str = "00040007", extensions=("PROTVER 13.00",)) -> bytes:
    """MON-VER answer: swVersion char[30], hwVersion char[10], extensions char[30] each."""
    pad = lambda s, n: s.encode("ascii")[: n - 1].ljust(n, b"\x00")  # noqa: E731
    return ubx_frame(0x0A, 0x04, pad(sw, 30) + pad(hw, 10) + b"".join(pad(e, 30) for e in extensions))
