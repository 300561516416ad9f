"""UBX frames → :class:`ins.types.GnssFix`, one per navigation epoch.

A u-blox 6 (LEA-6T, protocol 13) reports an epoch in five messages that share its iTOW:
NAV-SOL (ECEF position/velocity, pAcc, sAcc, numSV, gpsFix, gpsFixOK, week, fTOW), NAV-POSLLH
(geodetic position, ellipsoidal height, hAcc, vAcc), NAV-VELNED (NED velocity, sAcc), NAV-STATUS
(gpsFix, gpsFixOk) and NAV-TIMEGPS (week, fTOW, leap seconds). Newer receivers send NAV-PVT,
which holds all of it. :class:`UbxEpochAssembler` gathers the messages of one iTOW and emits
one fix when the epoch is complete — when every message type seen in the previous epoch has
arrived (low latency live), or at the latest when a message of a later iTOW arrives.

Field precedence when several messages carry the same quantity: position NAV-POSLLH, then
NAV-PVT, then NAV-SOL ECEF; velocity NAV-VELNED, then NAV-PVT, then NAV-SOL ECEF; fix type and
gnssFixOK NAV-PVT, NAV-SOL, NAV-STATUS; GPS week NAV-SOL, NAV-TIMEGPS, else from NAV-PVT's UTC
date. Fixes with a fix type below 3D or gnssFixOK false are kept with ``valid=False`` (logged,
not fused); so is a fix whose GPS week is unknown (its time cannot be placed).

Only complete, checksummed frames from :class:`gnss.ubx_framing.UbxFramer` reach pyubx2's
``UBXReader.parse()``: its own reader cannot resynchronize after a cut message.
"""
from __future__ import annotations

import datetime as _dt
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pyubx2 import UBXReader

from gnss.gpstime import GPS_UTC_LEAP_S, SECONDS_PER_WEEK, gpst_datetime_to_gps_s
from gnss.ubx_framing import UbxFrame, UbxFramer
from ins.errors import InputError, run_main
from ins.types import CARRIER_FIXED, CARRIER_FLOAT, CARRIER_NONE, FIX_2D, FIX_3D, FIX_GNSS_DR, FIX_NONE, GnssFix

#: (class, id) → identity of the messages the assembler reads.
NAV_MESSAGES = {
    (0x01, 0x06): "NAV-SOL",
    (0x01, 0x02): "NAV-POSLLH",
    (0x01, 0x12): "NAV-VELNED",
    (0x01, 0x03): "NAV-STATUS",
    (0x01, 0x20): "NAV-TIMEGPS",
    (0x01, 0x07): "NAV-PVT",
}
_D2R = math.pi / 180.0


def parse_frame(raw: bytes):
    """pyubx2 parse of one complete frame (checksum already verified by the framer)."""
    return UBXReader.parse(raw, validate=0)


@dataclass
class DecodeStats:
    frames: int = 0
    parsed: int = 0
    parse_errors: int = 0
    epochs: int = 0
    invalid_fixes: int = 0
    late_messages: int = 0  # a message for an epoch already emitted
    build_errors: int = 0  # epochs whose messages could not be turned into a fix
    by_identity: Counter = field(default_factory=Counter)

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["by_identity"] = dict(self.by_identity)
        return d


def _ecef_to_llh(x: float, y: float, z: float) -> tuple[float, float, float]:
    from gnss.geodesy import ecef_to_geodetic

    lat, lon, h = ecef_to_geodetic([[x, y, z]])
    return float(lat[0]), float(lon[0]), float(h[0])


def _ecef_vel_to_ned(v_ecef: np.ndarray, lat: float, lon: float) -> np.ndarray:
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    C_ne = np.array([[-sl * co, -sl * so, cl], [-so, co, 0.0], [-cl * co, -cl * so, -sl]])  # ECEF → NED
    return C_ne @ v_ecef


class UbxEpochAssembler:
    """Feed UBX frames in stream order; get :class:`GnssFix` objects as epochs complete.

    ``host_time_s`` given with a frame becomes the fix's ``device_time_s`` (the host receive time
    of the epoch's first message), which the time base uses."""

    def __init__(self, source: str = "ubx", expected=None):
        """``expected``: the message set the receiver was configured to send (e.g. the five
        of a LEA-6T); the first epoch is then emitted as soon as it is complete. Without it the
        set is learnt from the first epoch."""
        self.source = source
        self.stats = DecodeStats()
        self._itow: int | None = None
        self._msgs: dict[str, object] = {}
        self._host_t = math.nan
        self._expected: frozenset[str] = frozenset(expected or ())
        self._emitted: list[int] = []  # recent iTOWs already emitted
        self._week: int | None = None  # last GPS week seen (for epochs without week)
        self.leap_s: int | None = None
        self.messages: list = []  # non-NAV messages parsed (ACK, MON-VER …), for callers; bounded
        self.keep_other = False

    def expect(self, names) -> None:
        """The message set the receiver has just been configured to send: an epoch is emitted as
        soon as it holds all of them (an epoch that never completes still goes out when the
        next one begins, and the set is then learnt from it)."""
        self._expected = frozenset(names)

    def feed(self, frame: UbxFrame, host_time_s: float = math.nan) -> list[GnssFix]:
        self.stats.frames += 1
        ident = NAV_MESSAGES.get((frame.msg_class, frame.msg_id))
        if ident is None and not self.keep_other:
            return []
        try:
            msg = parse_frame(frame.raw)
        except Exception:  # pyubx2 raises several types on payloads it cannot read
            self.stats.parse_errors += 1
            return []
        self.stats.parsed += 1
        self.stats.by_identity[msg.identity] += 1
        if ident is None:
            self.messages.append(msg)
            del self.messages[:-100]
            return []
        return self._add(ident, msg, host_time_s)

    def feed_many(self, frames, host_time_s: float = math.nan) -> list[GnssFix]:
        out: list[GnssFix] = []
        for f in frames:
            out += self.feed(f, host_time_s)
        return out

    def _add(self, ident: str, msg, host_time_s: float) -> list[GnssFix]:
        out: list[GnssFix] = []
        itow = int(getattr(msg, "iTOW", -1))
        if ident == "NAV-TIMEGPS" and getattr(msg, "leapSValid", 0):
            self.leap_s = int(msg.leapS)
        if itow in self._emitted:
            self.stats.late_messages += 1
            return out
        if self._itow is not None and itow != self._itow:
            # a new epoch began: the previous one is as complete as it will get
            self._expected = frozenset(self._msgs)
            out += self._emit()
        if self._itow is None:
            self._itow, self._host_t = itow, host_time_s
        self._msgs[ident] = msg
        if self._expected and self._expected <= set(self._msgs):
            out += self._emit()
        return out

    def finish(self) -> list[GnssFix]:
        """End of stream: emit the epoch in progress."""
        return self._emit()

    def _emit(self) -> list[GnssFix]:
        if self._itow is None or not self._msgs:
            self._itow = None
            return []
        try:
            fix = self._build(self._itow, self._msgs, self._host_t)
        except (AttributeError, TypeError, ValueError, OverflowError):
            # a message version whose fields pyubx2 names differently, or values that make no
            # sense: the epoch is dropped and counted, the stream goes on
            self.stats.build_errors += 1
            fix = None
        self._emitted.append(self._itow)
        del self._emitted[:-8]
        self._itow, self._msgs, self._host_t = None, {}, math.nan
        if fix is None:
            return []
        self.stats.epochs += 1
        if not fix.valid:
            self.stats.invalid_fixes += 1
        return [fix]

    def _build(self, itow: int, m: dict, host_t: float) -> GnssFix | None:
        sol, llh, vel, st, tg, pvt = (m.get(k) for k in
                                      ("NAV-SOL", "NAV-POSLLH", "NAV-VELNED", "NAV-STATUS", "NAV-TIMEGPS", "NAV-PVT"))
        if sol is None and llh is None and pvt is None:
            return None  # status/time/velocity alone is no position fix
        # --- time: iTOW (ms) + fTOW (ns) where given; the week from SOL/TIMEGPS or PVT's UTC date
        ftow_ns = 0
        week = None
        if sol is not None and getattr(sol, "wknSet", 1):
            week, ftow_ns = int(sol.week), int(sol.fTOW)
        elif tg is not None and getattr(tg, "weekValid", 1):
            week, ftow_ns = int(tg.week), int(tg.fTOW)
        elif pvt is not None and getattr(pvt, "validDate", 0):
            week = self._week_from_utc(pvt, itow)
        if week is None:
            week = self._week
        else:
            self._week = week
        tow = itow * 1e-3 + ftow_ns * 1e-9
        if tow < 0:  # fTOW can be negative at the start of a week
            tow += SECONDS_PER_WEEK
            week = None if week is None else week - 1
        t_s = week * SECONDS_PER_WEEK + tow if week is not None else math.nan

        # --- position
        if llh is not None:
            lat, lon, h = float(llh.lat) * _D2R, float(llh.lon) * _D2R, float(llh.height) * 1e-3
            h_acc, v_acc = float(llh.hAcc) * 1e-3, float(llh.vAcc) * 1e-3
        elif pvt is not None:
            lat, lon, h = float(pvt.lat) * _D2R, float(pvt.lon) * _D2R, float(pvt.height) * 1e-3
            h_acc, v_acc = float(pvt.hAcc) * 1e-3, float(pvt.vAcc) * 1e-3
        else:
            lat, lon, h = _ecef_to_llh(sol.ecefX * 1e-2, sol.ecefY * 1e-2, sol.ecefZ * 1e-2)
            # pAcc is a 3-D accuracy: used for both, the conservative reading
            h_acc = v_acc = float(sol.pAcc) * 1e-2
        # --- velocity
        if vel is not None:
            v = np.array([vel.velN, vel.velE, vel.velD], dtype=float) * 1e-2
            s_acc = float(vel.sAcc) * 1e-2
        elif pvt is not None:
            v = np.array([pvt.velN, pvt.velE, pvt.velD], dtype=float) * 1e-3
            s_acc = float(pvt.sAcc) * 1e-3
        elif sol is not None:
            v = _ecef_vel_to_ned(np.array([sol.ecefVX, sol.ecefVY, sol.ecefVZ], dtype=float) * 1e-2, lat, lon)
            s_acc = float(sol.sAcc) * 1e-2
        else:
            v, s_acc = np.full(3, np.nan), math.nan
        # --- fix type, validity, satellites, carrier
        carrier = CARRIER_NONE
        if pvt is not None:
            fix_type, fix_ok, num_sv = int(pvt.fixType), bool(pvt.gnssFixOk), int(pvt.numSV)
            carrier = {1: CARRIER_FLOAT, 2: CARRIER_FIXED}.get(int(getattr(pvt, "carrSoln", 0)), CARRIER_NONE)
            if getattr(pvt, "invalidLlh", 0):
                fix_ok = False
        elif sol is not None:
            fix_type, fix_ok, num_sv = int(sol.gpsFix), bool(sol.gpsfixOK), int(sol.numSV)
        elif st is not None:
            fix_type, fix_ok, num_sv = int(st.gpsFix), bool(st.gpsFixOk), 0
        else:
            # POSLLH alone says nothing of the fix quality: a position is there, its type is not
            fix_type, fix_ok, num_sv = FIX_3D, True, 0
        if st is not None and not bool(st.gpsFixOk):
            fix_ok = False
        valid = bool(fix_ok and fix_type in (FIX_3D, FIX_GNSS_DR) and week is not None)
        return GnssFix(
            t_s=t_s, lat_rad=lat, lon_rad=lon, h_m=h, v_ned_mps=v,
            h_acc_m=h_acc, v_acc_m=v_acc, s_acc_mps=s_acc,
            fix_type=fix_type if fix_type in (FIX_NONE, 1, FIX_2D, FIX_3D, FIX_GNSS_DR, 5) else FIX_NONE,
            num_sv=num_sv, gps_week=week if week is not None else -1, tow_s=tow, valid=valid,
            carrier=carrier, device_time_s=host_t, source=self.source,
        )

    def _week_from_utc(self, pvt, itow: int) -> int | None:
        """GPS week of a NAV-PVT epoch: the UTC date gives GPS time to within the leap
        seconds (18 s since 2017, fewer earlier); iTOW then fixes the week unambiguously."""
        try:
            d = _dt.datetime(int(pvt.year), int(pvt.month), int(pvt.day), int(pvt.hour), int(pvt.min),
                             min(int(pvt.second), 59), tzinfo=_dt.timezone.utc)
        except (ValueError, OverflowError):
            return None
        approx = gpst_datetime_to_gps_s(d) + (self.leap_s if self.leap_s is not None else GPS_UTC_LEAP_S)
        tow = itow * 1e-3
        return int(round((approx - tow) / SECONDS_PER_WEEK))


def _skip_comment_header(data: bytes) -> int:
    """Byte count of leading ``#`` comment lines (gpsd test logs start with them)."""
    pos = 0
    while data.startswith(b"#", pos):
        nl = data.find(b"\n", pos)
        if nl < 0:
            return len(data)
        pos = nl + 1
    return pos


def decode_bytes(data: bytes, source: str = "ubx") -> tuple[list[GnssFix], dict]:
    """Frame and decode a whole UBX byte string. Returns ``(fixes, stats)``; stats holds the
    framer's counters, the decoder's, ``discards`` (offset, length, reason) and ``frames``."""
    start = _skip_comment_header(data)
    framer = UbxFramer(start_offset=start)
    asm = UbxEpochAssembler(source=source)
    frames = framer.feed(data[start:])
    framer.flush()
    fixes = asm.feed_many(frames)
    fixes += asm.finish()
    stats = {"framing": framer.stats.as_dict(), "decode": asm.stats.as_dict(),
             "discards": [(d.offset, d.length, d.reason) for d in framer.discards],
             "frames": len(frames), "comment_bytes": start}
    return fixes, stats


def decode_file(path: str | Path, require_frames: bool = True) -> tuple[list[GnssFix], dict]:
    """Decode a raw UBX log (a receiver capture; leading ``#`` comment lines are skipped).

    With ``require_frames`` a file holding no UBX frame at all (empty, or another format) is an
    :class:`InputError` naming the file, rather than an empty result."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(f"{p}: cannot read UBX log ({e.strerror})") from None
    fixes, stats = decode_bytes(data)
    stats["path"] = str(p)
    if require_frames and stats["frames"] == 0:
        what = "it is empty" if not data else (f"none in its {len(data)} bytes; it starts with "
                                              f"{data[:16]!r}, is it a UBX capture?")
        raise InputError(f"{p}: no UBX frame found: {what}")
    return fixes, stats


def main(argv=None) -> int:
    """``python -m gnss.ubx_decode LOG.ubx``: print the framing and decoding counters as JSON."""
    import argparse
    import json

    def run(args) -> int:
        fixes, stats = decode_file(args.log)
        stats["fixes"] = len(fixes)
        stats["fixes_valid"] = sum(f.valid for f in fixes)
        stats["discards"] = stats["discards"][:20]
        print(json.dumps(stats, indent=1))
        return 0

    ap = argparse.ArgumentParser(prog="python -m gnss.ubx_decode", description=main.__doc__)
    ap.add_argument("log", help="raw UBX capture")
    return run_main(lambda a: run(ap.parse_args(a)), argv)


if __name__ == "__main__":
    raise SystemExit(main())
