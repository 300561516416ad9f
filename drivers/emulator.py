"""Device emulator: an ADIS16354 serial bridge and a u-blox LEA-6T on two pseudo-terminals.

Nobody testing ``ins-run`` has the hardware, so this plays a recording (an MCAP log) or a
simulated trajectory as the devices' own bytes, at real rate, and answers their configuration
commands the way they do. What to play is a :class:`Script`; :mod:`ins.sim.emulation` builds
one from a log or the simulator (this module depends on the core ``ins`` modules alone):

- **ADIS bridge** (../shared/docs/adis16354-serial.md): 36-byte data frames (sequence counter,
  32-bit µs bridge clock that runs ``bridge_drift_ppm`` off and wraps, 11 raw words with ND/EA,
  DIAG_STAT, CRC); 0x81 write and 0x82 read (answered with 0x02) on a register file; 0x83/0x84
  stop and start streaming. Writing SMPL_PRD changes the sample rate, as on the sensor.
- **u-blox** (u-blox 6 protocol, firmware 7.03): NAV-SOL, NAV-POSLLH, NAV-VELNED, NAV-STATUS,
  NAV-TIMEGPS each epoch (pyubx2 builds them), epochs on the GPS-time grid of the CFG-RATE
  period; CFG-* answered with ACK-ACK (CFG-MSG rate 0 disables a message), MON-VER polls with
  ``7.03 (45969)`` / ``00040007``.

Time: the emulator runs on the host's GPS-time estimate (:class:`ins.timebase.HostClock`): a
recording is shifted by a whole number of seconds so its first sample is "now", as a real
receiver always reports the current time. Faults (seeded): bit flips and cut frames damage a
frame (the CRC/checksum must catch it), garbage bursts are inserted between frames (no frame
lost), and a port can be closed and reopened (a USB unplug). :class:`EmulatorReport` counts
what was sent and damaged so tests can account for every frame.
"""
from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import select
import struct
import termios
import time
import tty
from collections import deque
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from drivers import adis16354 as adis
from gnss.gpstime import gps_minus_utc_s, gps_s_to_week_tow
from gnss.ubx_framing import UbxFramer, ubx_frame
from ins.timebase import HostClock

# --- what to play -------------------------------------------------------------------------


@dataclass
class Script:
    """What the devices will report, on a relative time axis (s from the start).

    IMU rows are in the IMU's own axes (what the sensor measures); fixes carry the receiver's
    own accuracies. ``t0_gps_s`` is the GPS time the script was recorded at (NaN for a
    simulation); ``truth`` holds (t_rel, lat, lon, h, v_ned(3), rpy(3)) rows when known.
    """

    imu_t_s: np.ndarray  # (N,)
    omega_imu_rps: np.ndarray  # (N, 3)
    f_imu_mps2: np.ndarray  # (N, 3)
    temp_c: np.ndarray  # (N, 3)
    fix_t_s: np.ndarray  # (M,)
    fix_llh: np.ndarray  # (M, 3) rad, rad, m (ellipsoidal)
    fix_v_ned_mps: np.ndarray  # (M, 3)
    fix_acc: np.ndarray  # (M, 3) hAcc m, vAcc m, sAcc m/s
    fix_num_sv: np.ndarray  # (M,)
    fix_type: np.ndarray  # (M,) 0..5
    fix_ok: np.ndarray  # (M,) bool gnssFixOK
    duration_s: float
    truth: np.ndarray | None = None
    t0_gps_s: float = math.nan
    name: str = ""


# --- faults -------------------------------------------------------------------------------


@dataclass
class Faults:
    bitflip_rate: float = 0.0  # probability per frame of one flipped bit
    cut_rate: float = 0.0  # probability per frame of sending only a prefix of it
    garbage_rate: float = 0.0  # probability per frame of a burst of random bytes before it
    saturate_rate: float = 0.0  # probability per IMU sample of a −4 g shock (beyond ±1.7 g: EA + over-range)
    reopen_at_s: float = math.nan  # close both ports at this time (s after start) ...
    reopen_gap_s: float = 2.0  # ... and reopen them this much later
    #: more unplugs: (time s, "imu" | "gps" | "both"), each for reopen_gap_s
    reopen: list = field(default_factory=list)
    #: probability per GNSS epoch of coming late (a receiver or port stalling its messages) ...
    gnss_late_rate: float = 0.0
    #: ... by a delay drawn uniformly in [0, gnss_late_max_s] on top of the latency; later epochs
    #: wait behind it, as behind a stalled port
    gnss_late_max_s: float = 0.0
    seed: int = 0


class FaultInjector:
    def __init__(self, faults: Faults, salt: int) -> None:
        self.f = faults
        self.rng = np.random.default_rng([faults.seed, salt])

    def apply(self, frame: bytes, protect: int = 0) -> tuple[bytes, str]:
        """Return (bytes to send, what was done: "" | "bitflip" | "cut" | "garbage").

        ``protect``: leading bytes a flip must not touch (none by default: a flipped sync is
        a damaged frame too)."""
        f, r = self.f, self.rng
        kind = ""
        out = frame
        u = r.random(3)
        if f.bitflip_rate and u[0] < f.bitflip_rate:
            b = bytearray(out)
            i = int(r.integers(protect, len(b)))
            b[i] ^= 1 << int(r.integers(0, 8))
            out, kind = bytes(b), "bitflip"
        elif f.cut_rate and u[1] < f.cut_rate:
            out, kind = out[: int(r.integers(1, len(out)))], "cut"
        if f.garbage_rate and u[2] < f.garbage_rate and not kind:
            # random bytes without a sync pattern in them, so they cannot form a frame
            junk = bytes(int(x) for x in r.integers(0, 256, int(r.integers(1, 40))) if x not in (0xA5, 0xB5))
            out, kind = junk + out, "garbage"
        return out, kind


# --- pseudo-terminal endpoint ---------------------------------------------------------------


class PtyEndpoint:
    """The device side of a pty pair. The host opens :attr:`path` (or the stable ``link``).

    Writes are non-blocking: bytes the host has not read wait in :attr:`pending`; beyond
    ``max_pending`` whole frames are dropped and counted (a host that does not read loses data,
    as with a real USB-serial adapter). :meth:`unread_bytes` is what was queued and not yet read
    by the host (here and in the pty's input queue): lost when the port closes, as the bytes in
    a USB-serial adapter and the host's driver are when its cable is pulled."""

    def __init__(self, name: str, link: str | None = None, max_pending: int = 1 << 20) -> None:
        self.name = name
        self.link = link
        self.max_pending = max_pending
        self.fd = -1
        self.path = ""
        self.pending = bytearray()
        self.dropped_bytes = 0
        self.queued_bytes = 0  # bytes accepted by write() since the endpoint was made (all opens)
        self.open()

    def open(self) -> None:
        leader, follower = os.openpty()
        tty.setraw(follower)
        self.path = os.ttyname(follower)
        # The follower stays open on our side too: a pty whose follower is closed by everyone
        # returns EIO to the leader, and the host may open and close the port at will.
        self._follower = follower
        os.set_blocking(leader, False)
        self.fd = leader
        if self.link:
            tmp = f"{self.link}.tmp{os.getpid()}"
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            os.symlink(self.path, tmp)
            os.replace(tmp, self.link)

    def close(self) -> None:
        """The device goes away. Its ``link`` goes with it, as udev removes a USB device's names:
        a freed pty number is soon another program's, and a host reopening the stale link
        would talk to that."""
        if self.link and self.path:
            try:
                if os.readlink(self.link) == self.path:
                    os.unlink(self.link)
            except OSError:
                pass
        for fd in (self.fd, getattr(self, "_follower", -1)):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.fd = -1
        self._follower = -1
        self.pending.clear()

    @property
    def is_open(self) -> bool:
        return self.fd >= 0

    def write(self, data: bytes) -> bool:
        """Queue ``data``; False if it was dropped because the host is not reading."""
        if not self.is_open:
            return False
        if len(self.pending) + len(data) > self.max_pending:
            self.dropped_bytes += len(data)
            self.flush()
            return False
        self.pending += data
        self.queued_bytes += len(data)
        self.flush()
        return True

    def unread_bytes(self) -> int:
        """Bytes queued that the host has not read: still here, or in the follower's input queue
        (FIONREAD on our own follower fd: the host reads the same queue through its fd)."""
        if not self.is_open:
            return 0
        n = len(self.pending)
        try:
            buf = fcntl.ioctl(self._follower, termios.FIONREAD, b"\0\0\0\0")
            n += struct.unpack("i", buf)[0]
        except OSError:
            pass
        return n

    def flush(self) -> None:
        while self.pending and self.is_open:
            try:
                n = os.write(self.fd, self.pending)
            except BlockingIOError:
                return
            except OSError as e:
                if e.errno in (errno.EIO, errno.EAGAIN):
                    return
                raise
            if n <= 0:
                return
            del self.pending[:n]

    def read(self) -> bytes:
        if not self.is_open:
            return b""
        try:
            return os.read(self.fd, 4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as e:
            if e.errno == errno.EIO:
                return b""
            raise


# --- the ADIS bridge ----------------------------------------------------------------------


@dataclass
class PortCounts:
    frames_sent: int = 0  # data frames / NAV messages written (intact or damaged)
    frames_damaged: int = 0  # bit flip or cut: the host must drop exactly these
    bitflips: int = 0
    cuts: int = 0
    garbage_bursts: int = 0
    dropped_unread: int = 0  # frames dropped because the host was not reading
    replies: int = 0  # command answers (0x02 frames, ACKs, MON-VER)
    saturated: int = 0  # intact frames sent with an over-range sample (EA set, DIAG_STAT bit 4)
    commands: int = 0
    frames_sent_since_start: int = 0  # since the last START (0x84) / CFG-MSG
    damaged_since_start: int = 0
    first_seq_since_start: int = -1
    last_seq_sent: int = -1
    reopens: int = 0
    #: one entry per START (IMU) / CFG-MSG (GNSS): {"first_seq", "sent", "damaged", "in_flight",
    #: "t0_gps_s", "rate_hz"}: a host listening from that command on must have received the
    #: sent − damaged − in_flight intact frames (in_flight: written, not yet read by the host when
    #: its port closed at an unplug, so lost with the cable)
    sessions: list = field(default_factory=list)
    #: IMU, one entry per unplug: {"t_s" (s after start), "in_flight" (frames of the host's
    #: session it had not read when the port closed), "before_start" (frames the replugged bridge
    #: sent before the host's next START: flushed when the host opened the port, or read and
    #: dropped while it configured; none of them reaches its log)}
    unplugs: list = field(default_factory=list)
    never_read: int = 0  # IMU frames sent and never delivered: in_flight + before_start of all unplugs


class AdisEmulator:
    """Register file, command parser and frame builder of the bridge."""

    def __init__(self, profile, rate_hz: float, bridge_clock_start_s: float = 1000.0,
                 bridge_drift_ppm: float = 0.0) -> None:
        self.profile = profile
        self.regs: dict[int, int] = {adis.REG_SMPL_PRD: adis.smpl_prd_for_rate(rate_hz, profile),
                                     adis.REG_SENS_AVG: adis.sens_avg_value(
                                         float(profile.get("gyro.range_dps", 300)),
                                         int(profile.get("sampling.sens_avg_taps_count", 16)), profile)}
        self.rate_hz = float(rate_hz)  # the power-up rate; SMPL_PRD writes change it
        self._power_up = (dict(self.regs), self.rate_hz)
        #: after a power cycle, until the host's START: the unplug record its frames count into
        self.after_boot: dict | None = None
        self.streaming = True
        self.seq = 0
        self.clock0_s = float(bridge_clock_start_s)
        self.drift = float(bridge_drift_ppm) * 1e-6
        self._buf = bytearray()
        self.counts = PortCounts()

    @property
    def range_dps(self) -> float:
        code = (self.regs.get(adis.REG_SENS_AVG, 0x0400) >> 8) & 0x7
        codes = [int(c) for c in self.profile.get("gyro.range_code", [1, 2, 4])]
        ranges = [float(r) for r in self.profile.get("gyro.ranges_dps", [75, 150, 300])]
        return ranges[codes.index(code)] if code in codes else float(self.profile.get("gyro.range_dps", 300))

    def handle(self, data: bytes) -> list[bytes]:
        """Parse host bytes; return the answers to send."""
        self._buf += data
        out: list[bytes] = []
        while True:
            i = self._buf.find(adis.SYNC)
            if i < 0:
                del self._buf[:-1]
                break
            del self._buf[:i]
            if len(self._buf) < adis.HEADER_LEN:
                break
            ftype, plen = self._buf[2], self._buf[3]
            if ftype not in (adis.CMD_WRITE, adis.CMD_READ, adis.CMD_STOP, adis.CMD_START) \
                    or adis.PAYLOAD_LEN[ftype] != plen:
                del self._buf[:1]
                continue
            n = adis.HEADER_LEN + plen + adis.CRC_LEN
            if len(self._buf) < n:
                break
            frame = bytes(self._buf[:n])
            (crc,) = struct.unpack_from("<H", frame, n - 2)
            if adis.crc16_ccitt_false(frame[2:n - 2]) != crc:
                del self._buf[:1]
                continue
            del self._buf[:n]
            self.counts.commands += 1
            if ftype == adis.CMD_WRITE:
                addr, value = struct.unpack_from("<BH", frame, 4)
                self.regs[addr] = value
                if addr == adis.REG_SMPL_PRD:
                    self.rate_hz = adis.smpl_prd_rate_hz(value & 0xFF, self.profile)
            elif ftype == adis.CMD_READ:
                addr = frame[4]
                out.append(adis.encode_read_reply(addr, self.regs.get(addr, 0)))
                self.counts.replies += 1
            elif ftype == adis.CMD_STOP:
                self.streaming = False
            elif ftype == adis.CMD_START:
                self.streaming = True
                self.counts.frames_sent_since_start = 0
                self.counts.damaged_since_start = 0
                self.counts.first_seq_since_start = -1
                self.after_boot = None
                self.counts.sessions.append({"first_seq": -1, "sent": 0, "damaged": 0, "in_flight": 0,
                                             "t0_gps_s": math.nan, "rate_hz": self.rate_hz})
        return out

    def frames(self, t_s: np.ndarray, omega_rps: np.ndarray, f_mps2: np.ndarray, temp_c: np.ndarray
               ) -> list[tuple[bytes, int]]:
        """Data frames of samples at emulator times ``t_s`` (N,), with (N, 3) rates, forces and
        temperatures; returns [(frame, seq)]. Vectorized: at 819.2 /s a per-sample conversion
        would cost more than the rest of the emulator."""
        words = adis.counts_from_si(omega_rps, f_mps2, temp_c, self.profile, range_dps=self.range_dps).reshape(-1, adis.N_WORDS)
        # DIAG_STAT is read only when an EA bit is set; over-range sets bit 4 and EA on every word
        sc = adis.scaling(self.profile, self.range_dps)
        over = ((np.abs(omega_rps) / sc.gyro_rps_per_lsb >= sc.gyro_sat_lsb).any(axis=1)
                | (np.abs(f_mps2) / sc.accel_mps2_per_lsb >= sc.accel_sat_lsb).any(axis=1))
        words[over] |= adis.EA_BIT
        clock_us = np.rint((self.clock0_s + np.asarray(t_s) * (1.0 + self.drift)) * 1e6).astype(np.int64) % adis.CLOCK_WRAP_US
        out = []
        for k in range(len(t_s)):
            seq = self.seq
            self.seq = (self.seq + 1) % adis.SEQ_WRAP
            out.append((adis.encode_frame(seq, int(clock_us[k]), words[k], adis.DIAG_OVERRANGE if over[k] else 0), seq))
        return out

    def power_cycle(self, t_s: float, record: dict | None = None) -> None:
        """An unplugged bridge loses power: sequence and clock restart, streaming on, the sensor's
        registers at their power-on values (the host's SMPL_PRD was never saved to flash). Its
        frames count into ``record`` (the unplug's) until the host's next START."""
        self.seq = 0
        self.clock0_s = 0.5 - t_s  # the clock reads 0.5 s (boot time) at replug
        self.streaming = True
        self.regs, self.rate_hz = dict(self._power_up[0]), self._power_up[1]
        self.after_boot = record


# --- the u-blox receiver --------------------------------------------------------------------

NAV_MESSAGES = ("NAV-SOL", "NAV-POSLLH", "NAV-VELNED", "NAV-STATUS", "NAV-TIMEGPS")
_NAV_IDS = {"NAV-SOL": 0x06, "NAV-POSLLH": 0x02, "NAV-VELNED": 0x12, "NAV-STATUS": 0x03, "NAV-TIMEGPS": 0x20}
SW_VERSION = "7.03 (45969)"
HW_VERSION = "00040007"


class UbloxEmulator:
    def __init__(self, rate_hz: float) -> None:
        self.period_ms = int(round(1000.0 / rate_hz))
        self.enabled = {m: 1 for m in NAV_MESSAGES}  # as saved in the receiver's BBR
        self.framer = UbxFramer()
        self.counts = PortCounts()
        self.t_start_s = time.monotonic()

    @property
    def rate_hz(self) -> float:
        return 1000.0 / self.period_ms

    def handle(self, data: bytes) -> list[bytes]:
        from pyubx2 import GET, UBXMessage

        out: list[bytes] = []
        for fr in self.framer.feed(data):
            self.counts.commands += 1
            cls, mid, pl = fr.msg_class, fr.msg_id, fr.payload
            if cls == 0x06:  # CFG-*: apply what we emulate, acknowledge everything
                if mid == 0x00 and pl:  # CFG-PRT: the host configures, so it listens from here
                    self.counts.sessions.append({"first_seq": -1, "sent": 0, "damaged": 0,
                                                 "t0_gps_s": math.nan, "rate_hz": self.rate_hz})
                if mid == 0x01 and len(pl) >= 3:  # CFG-MSG: class, id, rate (or 6 port rates)
                    name = next((k for k, v in _NAV_IDS.items() if pl[0] == 0x01 and pl[1] == v), None)
                    rate = pl[2] if len(pl) == 3 else max(pl[2:8])
                    if name:
                        self.enabled[name] = int(rate)
                elif mid == 0x08 and len(pl) >= 2:  # CFG-RATE: measRate ms
                    (meas,) = struct.unpack_from("<H", pl, 0)
                    if meas >= 50:
                        self.period_ms = int(meas)
                if len(pl) > 0 or mid not in (0x00, 0x01, 0x08):  # a poll of CFG-PRT/MSG/RATE has no ACK
                    out.append(UBXMessage("ACK", "ACK-ACK", GET, clsID=cls, msgID=mid).serialize())
                    self.counts.replies += 1
            elif cls == 0x0A and mid == 0x04 and not pl:  # MON-VER poll
                payload = (SW_VERSION.encode().ljust(30, b"\0") + HW_VERSION.encode().ljust(10, b"\0")
                           + b"PROTVER 13.00".ljust(30, b"\0"))
                out.append(ubx_frame(0x0A, 0x04, payload))
                self.counts.replies += 1
        return out

    def epoch(self, gps_t_s: float, llh, v_ned, acc, num_sv: int, fix_type: int, ok: bool, t_since_start_s: float
              ) -> list[bytes]:
        """The enabled NAV messages of one epoch, in the order a u-blox 6 sends them."""
        from pyubx2 import GET, UBXMessage

        from gnss.geodesy import geodetic_to_ecef

        week, tow = gps_s_to_week_tow(gps_t_s)
        itow = int(round(tow * 1000.0))
        ftow = int(round((tow * 1000.0 - itow) * 1e6))  # ns
        lat, lon, h = (float(x) for x in llh)
        xyz = np.asarray(geodetic_to_ecef(np.array([lat]), np.array([lon]), np.array([h]))).reshape(3)
        sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
        # NED → ECEF velocity: columns are the N, E, D unit vectors in ECEF
        R = np.array([[-sl * co, -so, -cl * co], [-sl * so, co, -cl * so], [cl, 0.0, -sl]])
        v_ecef = R @ np.asarray(v_ned, dtype=float)
        h_acc, v_acc, s_acc = (float(a) for a in acc)
        p_acc = math.hypot(h_acc, v_acc)
        gs = math.hypot(v_ned[0], v_ned[1])
        hdg = math.degrees(math.atan2(v_ned[1], v_ned[0])) % 360.0
        fixok = 1 if ok else 0
        # ellipsoid − MSL: a constant stands in for the geoid (EGM96 near Olsztyn is about 30 m)
        h_msl = h - 30.0
        msgs = {
            "NAV-SOL": lambda: UBXMessage(
                "NAV", "NAV-SOL", GET, iTOW=itow, fTOW=ftow, week=week, gpsFix=fix_type, gpsfixOK=fixok,
                wknSet=1, towSet=1, ecefX=int(round(xyz[0] * 100)), ecefY=int(round(xyz[1] * 100)),
                ecefZ=int(round(xyz[2] * 100)), pAcc=int(round(p_acc * 100)),
                ecefVX=int(round(v_ecef[0] * 100)), ecefVY=int(round(v_ecef[1] * 100)),
                ecefVZ=int(round(v_ecef[2] * 100)), sAcc=int(round(s_acc * 100)), pDOP=1.5, numSV=num_sv),
            "NAV-POSLLH": lambda: UBXMessage(
                "NAV", "NAV-POSLLH", GET, iTOW=itow, lon=math.degrees(lon), lat=math.degrees(lat),
                height=int(round(h * 1000)), hMSL=int(round(h_msl * 1000)), hAcc=int(round(h_acc * 1000)),
                vAcc=int(round(v_acc * 1000))),
            "NAV-VELNED": lambda: UBXMessage(
                "NAV", "NAV-VELNED", GET, iTOW=itow, velN=int(round(v_ned[0] * 100)),
                velE=int(round(v_ned[1] * 100)), velD=int(round(v_ned[2] * 100)),
                speed=int(round(float(np.linalg.norm(v_ned)) * 100)), gSpeed=int(round(gs * 100)),
                heading=hdg, sAcc=int(round(s_acc * 100)), cAcc=5.0),
            "NAV-STATUS": lambda: UBXMessage(
                "NAV", "NAV-STATUS", GET, iTOW=itow, gpsFix=fix_type, gpsFixOk=fixok, wknSet=1, towSet=1,
                ttff=25000, msss=int(t_since_start_s * 1000) & 0xFFFFFFFF),
            "NAV-TIMEGPS": lambda: UBXMessage(
                "NAV", "NAV-TIMEGPS", GET, iTOW=itow, fTOW=ftow, week=week, leapS=int(gps_minus_utc_s(gps_t_s)),
                towValid=1, weekValid=1, leapSValid=1, tAcc=20),
        }
        out = []
        for name in NAV_MESSAGES:
            r = self.enabled.get(name, 0)
            if r <= 0:
                continue
            n_epoch = int(round(gps_t_s * 1000.0)) // self.period_ms
            if n_epoch % r:
                continue
            out.append(msgs[name]().serialize())
        return out


# --- the session --------------------------------------------------------------------------


def unplug_plans(faults: Faults) -> list[dict]:
    """The unplugs of ``faults`` as plans the session steps through (state none → closed → done)."""
    plans = list(faults.reopen)
    if math.isfinite(faults.reopen_at_s):
        plans.append((faults.reopen_at_s, "both"))
    return [{"t": float(t), "ports": ("imu", "gps") if w == "both" else (w,), "state": "none"} for t, w in plans]


def count_in_flight(ends: deque, port: PtyEndpoint) -> int:
    """Frames written to ``port`` and not (wholly) read by the host, now that the port is about to
    close: they go with the cable. ``ends``: (byte offset of a frame's end in the port's stream,
    its session or None) of the frames written since the last close; each unread frame of a
    session counts into its ``in_flight``. ``ends`` is emptied."""
    read_to = port.queued_bytes - port.unread_bytes()
    n = 0
    for end, ses in ends:
        if end > read_to and ses is not None:
            ses["in_flight"] += 1
            n += 1
    ends.clear()
    return n


@dataclass
class EmulatorReport:
    imu: PortCounts = field(default_factory=PortCounts)
    gps: PortCounts = field(default_factory=PortCounts)
    imu_path: str = ""
    gps_path: str = ""
    imu_rate_hz: float = 0.0
    gnss_rate_hz: float = 0.0
    source: str = ""
    t_start_gps_s: float = math.nan
    t_end_gps_s: float = math.nan
    duration_s: float = 0.0
    script_shift_s: float = 0.0  # GPS time = script time + this
    max_late_s: float = 0.0  # worst lateness of a frame against its schedule
    #: every GNSS epoch sent: [GPS time, messages written, messages damaged]
    gps_epochs: list = field(default_factory=list)
    finished: bool = False

    def write(self, path: str | None) -> None:
        if not path:
            return
        tmp = f"{path}.tmp"
        with open(tmp, "w") as f:
            json.dump(asdict(self), f, indent=1)
        os.replace(tmp, path)


def gnss_late_delays(faults: Faults, n: int) -> np.ndarray:
    """The seeded late-epoch fault's extra delay of each of ``n`` script epochs (s; its own
    generator: the other faults draw as before)."""
    rng = np.random.default_rng([faults.seed, 3])
    return np.where(rng.random(n) < faults.gnss_late_rate, rng.uniform(0.0, faults.gnss_late_max_s, n), 0.0)


def write_truth(path: str | None, script: Script, gps_start: float) -> None:
    """The script's truth on GPS time as ``.npz`` (lat/lon rad, h m, v NED m/s, rpy rad), if asked."""
    if path and script.truth is not None:
        tr = script.truth
        np.savez(path, t_s=tr[:, 0] + gps_start, lat_rad=tr[:, 1], lon_rad=tr[:, 2], h_m=tr[:, 3],
                 v_ned_mps=tr[:, 4:7], rpy_rad=tr[:, 7:10])


class Emulator:
    """Both devices on ptys, driven by :meth:`run` at real rate."""

    def __init__(self, script: Script, imu_profile, imu_rate_hz: float = 100.0, gnss_rate_hz: float = 1.0,
                 duration_s: float | None = None, faults: Faults | None = None, link_dir: str | None = None,
                 bridge_clock_start_s: float = 1000.0, bridge_drift_ppm: float = 0.0,
                 gnss_latency_s: float = 0.0, report_path: str | None = None, truth_path: str | None = None) -> None:
        self.script = script
        self.duration_s = float(script.duration_s if duration_s is None else min(duration_s, script.duration_s))
        self.faults = faults or Faults()
        self.adis = AdisEmulator(imu_profile, imu_rate_hz, bridge_clock_start_s, bridge_drift_ppm)
        self.ublox = UbloxEmulator(gnss_rate_hz)
        self.gnss_latency_s = float(gnss_latency_s)
        link = (lambda n: str(Path(link_dir) / n)) if link_dir else (lambda n: None)  # noqa: E731
        self.imu_port = PtyEndpoint("imu", link("imu"))
        self.gps_port = PtyEndpoint("gps", link("gps"))
        self.imu_faults = FaultInjector(self.faults, 1)
        self.gps_faults = FaultInjector(self.faults, 2)
        self._fix_late = gnss_late_delays(self.faults, len(script.fix_t_s))
        self._next_fix_due = -math.inf  # when the next epoch goes out (s after start; _send_gnss)
        self.report = EmulatorReport(imu=self.adis.counts, gps=self.ublox.counts, source=script.name)
        self.report_path = report_path
        self.truth_path = truth_path
        self._stop = False
        self._cum = None
        self._t_prev = math.nan
        self._t_imu = 0.0
        self._fix_i = 0
        #: (byte offset of its end in the IMU port's stream, its session or None) of the frames
        #: written since the last unplug and maybe not read yet: bounded, as the pty's queue is
        self._imu_ends: deque = deque(maxlen=1 << 16)
        self._t_next_unplug = math.inf

    def stop(self, *_a) -> None:
        self._stop = True

    def _gnss_epoch(self, i: int, gps_start: float) -> tuple[float, bool, float]:
        """(GPS time, on the receiver's rate grid, when it goes out in s after start) of script
        epoch ``i``: epochs off the grid are never sent, so they are due without the late fault
        (they hold up no later epoch)."""
        ft = float(self.script.fix_t_s[i])
        gps_t = round((ft + gps_start) * 1000.0) / 1000.0
        on_grid = abs(gps_t * 1000.0 - round(gps_t * 1000.0 / self.ublox.period_ms) * self.ublox.period_ms) < 1.5
        return gps_t, on_grid, ft + self.gnss_latency_s + (float(self._fix_late[i]) if on_grid else 0.0)

    def _send(self, port: PtyEndpoint, inj: FaultInjector, counts: PortCounts, frame: bytes, since_start: bool,
              seq: int = -1, t_gps: float = math.nan) -> None:
        data, kind = inj.apply(frame)
        if not port.write(data):
            counts.dropped_unread += 1
            return "dropped"
        counts.frames_sent += 1
        if since_start:
            counts.frames_sent_since_start += 1
        ses = self._session(counts)
        if ses is not None:
            ses["sent"] += 1
            if ses["first_seq"] < 0:
                ses["first_seq"], ses["t0_gps_s"] = seq, t_gps
        if kind in ("bitflip", "cut"):
            counts.frames_damaged += 1
            if ses is not None:
                ses["damaged"] += 1
            if since_start:
                counts.damaged_since_start += 1
            if kind == "bitflip":
                counts.bitflips += 1
            else:
                counts.cuts += 1
        elif kind == "garbage":
            counts.garbage_bursts += 1
        return kind

    def _session(self, counts: PortCounts) -> dict | None:
        """The host's session a frame sent now belongs to: none for a replugged bridge that the
        host has not started yet (those frames are the unplug's ``before_start``)."""
        if counts is self.adis.counts and self.adis.after_boot is not None:
            return None
        return counts.sessions[-1] if counts.sessions else None

    def _imu_at(self, t_end: np.ndarray):
        """Mean rate and specific force over each new sample interval (previous end, t_end]:
        differences of the integrated script (Δθ, Δv), so resampling to another rate keeps the
        noise density of the script (point-sampling would not) and the increments exact."""
        s = self.script
        if self._cum is None:
            dt = np.diff(s.imu_t_s, prepend=s.imu_t_s[0] - (s.imu_t_s[1] - s.imu_t_s[0]))
            # one contiguous row per axis: np.interp copies a strided column (c[:, k]) whole on
            # every call, which was most of the emulator's CPU (docs/live.md)
            self._cum = (np.ascontiguousarray(np.vstack([np.zeros(3), np.cumsum(s.omega_imu_rps * dt[:, None], axis=0)]).T),
                         np.ascontiguousarray(np.vstack([np.zeros(3), np.cumsum(s.f_imu_mps2 * dt[:, None], axis=0)]).T),
                         np.r_[s.imu_t_s[0] - dt[0], s.imu_t_s],
                         np.ascontiguousarray(np.asarray(s.temp_c, dtype=float).T))
        cw, cf, ct, temp = self._cum
        prev = self._t_prev if math.isfinite(self._t_prev) else float(t_end[0]) - 1.0 / self.adis.rate_hz
        t0 = np.r_[prev, t_end[:-1]]
        self._t_prev = float(t_end[-1])
        span = np.maximum(t_end - t0, 1e-9)
        at = lambda c, t: np.column_stack([np.interp(t, ct, c[k]) for k in range(3)])  # noqa: E731
        om = (at(cw, t_end) - at(cw, t0)) / span[:, None]
        f = (at(cf, t_end) - at(cf, t0)) / span[:, None]
        tc = np.column_stack([np.interp(t_end, s.imu_t_s, temp[k]) for k in range(3)])
        return om, f, tc

    def run(self, on_ready=None, wait_host_s: float = 0.0) -> EmulatorReport:
        """Play the script. ``wait_host_s`` > 0: the devices stay silent until the host first
        writes to either port (at most that long), so a script's first second is the host's
        first second too (tests, demos); 0 plays from power-up as real devices do."""
        if on_ready and wait_host_s > 0:
            on_ready(self)
            on_ready = None
            self._wait_for_host(wait_host_s)
        t0_mono, gps_start = self._start_time(HostClock())
        self.report.imu_path, self.report.gps_path = self.imu_port.path, self.gps_port.path
        self.report.t_start_gps_s = gps_start
        self.report.script_shift_s = gps_start
        if on_ready:
            on_ready(self)
        write_truth(self.truth_path, self.script, gps_start)
        self._t_imu = 0.0  # emulator time of the next IMU sample (s since start)
        self._fix_i = 0  # the script's next fix
        unplugs = self._unplug_plans()
        last_report = 0.0
        while not self._stop:
            now = time.monotonic() - t0_mono
            if now >= self.duration_s:
                break
            self._serve_commands()
            self._unplug_step(unplugs, now)
            self._send_imu(now, gps_start)
            self._send_gnss(now, gps_start)
            if now - last_report >= 1.0:
                self._update_report(now)
                self.report.write(self.report_path)
                last_report = now
            self._sleep_until_due(t0_mono)
        self._update_report(time.monotonic() - t0_mono)
        self.report.t_end_gps_s = gps_start + self.report.duration_s
        # let the host drain what is queued before the ports go away
        t_end = time.monotonic() + 0.5
        while (self.imu_port.pending or self.gps_port.pending) and time.monotonic() < t_end:
            self.imu_port.flush()
            self.gps_port.flush()
            time.sleep(0.01)
        self.report.finished = True
        self.report.write(self.report_path)
        return self.report

    def _wait_for_host(self, wait_host_s: float) -> None:
        """Until the host first writes to either port (at most ``wait_host_s``) or a stop."""
        fds = [self.imu_port.fd, self.gps_port.fd]
        t_end = time.monotonic() + wait_host_s
        while not self._stop and time.monotonic() < t_end:
            try:
                r, _, _ = select.select(fds, [], [], 0.1)
            except InterruptedError:
                continue
            if r:
                break

    def _start_time(self, clock: HostClock) -> tuple[float, float]:
        """(monotonic start, GPS time of the script's t = 0). The start is when the host's
        GPS-time estimate has the script's sub-second phase (a whole second for a simulation):
        the script is then shifted by whole seconds, and its fixes stay on the GPS-second grid a
        receiver's epochs sit on."""
        s = self.script
        phase0 = (s.t0_gps_s % 1.0) if math.isfinite(s.t0_gps_s) else 0.0
        t_try = time.monotonic() + 0.2  # a moment for the host to open the ports
        t0_mono = t_try + ((phase0 - clock.to_gps_estimate(t_try)) % 1.0)
        gps_start = clock.to_gps_estimate(t0_mono)
        if math.isfinite(s.t0_gps_s):
            gps_start = s.t0_gps_s + round(gps_start - s.t0_gps_s)
        else:
            gps_start = float(round(gps_start))
        return t0_mono, gps_start

    def _unplug_plans(self) -> list[dict]:
        return unplug_plans(self.faults)

    def _serve_commands(self) -> None:
        """Answer what the host wrote to either device."""
        for port, dev in ((self.imu_port, self.adis), (self.gps_port, self.ublox)):
            data = port.read()
            if data:
                for ans in dev.handle(data):
                    port.write(ans)
            port.flush()

    def _unplug_step(self, unplugs: list[dict], now: float) -> None:
        """Close the ports of a plan at its time, reopen them ``reopen_gap_s`` later."""
        ports = {"imu": self.imu_port, "gps": self.gps_port}
        counts = {"imu": self.adis.counts, "gps": self.ublox.counts}
        for plan in unplugs:
            if plan["state"] == "none" and now >= plan["t"]:
                if "imu" in plan["ports"]:
                    plan["record"] = {"t_s": now, "in_flight": count_in_flight(self._imu_ends, self.imu_port),
                                      "before_start": 0}
                    self.adis.counts.unplugs.append(plan["record"])
                for name in plan["ports"]:
                    ports[name].close()
                plan["state"] = "closed"
            elif plan["state"] == "closed" and now >= plan["t"] + self.faults.reopen_gap_s:
                for name in plan["ports"]:
                    ports[name].open()
                    counts[name].reopens += 1
                    print(f"{name}: {ports[name].path}", flush=True)
                if "imu" in plan["ports"]:
                    self.adis.power_cycle(now, plan["record"])
                plan["state"] = "done"
        due = [p["t"] + (self.faults.reopen_gap_s if p["state"] == "closed" else 0.0)
               for p in unplugs if p["state"] != "done"]
        self._t_next_unplug = min(due, default=math.inf)


    def _send_imu(self, now: float, gps_start: float) -> None:
        """The data frames of the IMU samples due by ``now``."""
        chunk = []
        while self._t_imu <= now and self._t_imu < self.duration_s:
            chunk.append(self._t_imu)
            self._t_imu += 1.0 / self.adis.rate_hz
        if not chunk:
            return
        tt = np.array(chunk)
        self.report.max_late_s = max(self.report.max_late_s, now - float(tt[0]))
        # a stopped or unplugged bridge does not sample: no frames, no sequence numbers
        if not (self.adis.streaming and self.imu_port.is_open):
            return
        om, f, tc = self._imu_at(tt)
        shock = np.zeros(len(tt), dtype=bool)
        if self.faults.saturate_rate:
            shock = self.imu_faults.rng.random(len(tt)) < self.faults.saturate_rate
            f[shock, 2] = -4.0 * 9.80665  # a knock: beyond the ±1.7 g range
        c = self.adis.counts
        for k_fr, (fr, seq) in enumerate(self.adis.frames(tt, om, f, tc)):
            if c.first_seq_since_start < 0:
                c.first_seq_since_start = seq
            c.last_seq_sent = seq
            kind = self._send(self.imu_port, self.imu_faults, c, fr, True, seq, gps_start + float(tt[k_fr]))
            if kind != "dropped":
                self._imu_ends.append((self.imu_port.queued_bytes, self._session(c)))
                if self.adis.after_boot is not None:
                    self.adis.after_boot["before_start"] += 1
            if shock[k_fr] and kind in ("", "garbage"):
                c.saturated += 1

    def _send_gnss(self, now: float, gps_start: float) -> None:
        """The NAV messages of the epochs due by ``now`` (on the receiver's rate grid)."""
        s = self.script
        while self._fix_i < len(s.fix_t_s):
            i = self._fix_i
            ft = float(s.fix_t_s[i])
            gps_t, on_grid, due = self._gnss_epoch(i, gps_start)
            self._next_fix_due = due
            if due > now:
                break
            if on_grid and self.gps_port.is_open and ft >= 0:
                msgs = self.ublox.epoch(gps_t, s.fix_llh[i], s.fix_v_ned_mps[i], s.fix_acc[i], int(s.fix_num_sv[i]),
                                        int(s.fix_type[i]), bool(s.fix_ok[i]), now + 30.0)
                c = self.ublox.counts
                n0, d0 = c.frames_sent, c.frames_damaged
                for m in msgs:
                    self._send(self.gps_port, self.gps_faults, c, m, True)
                self.report.gps_epochs.append([gps_t, c.frames_sent - n0, c.frames_damaged - d0])
            self._fix_i += 1

    def _update_report(self, now: float) -> None:
        c = self.adis.counts
        c.never_read = sum(u["in_flight"] + u["before_start"] for u in c.unplugs)
        self.report.duration_s = now
        self.report.imu_rate_hz = self.adis.rate_hz
        self.report.gnss_rate_hz = self.ublox.rate_hz

    def _sleep_until_due(self, t0_mono: float) -> None:
        """Sleep to the next due sample or epoch (at most 50 ms), waking for a host command."""
        s = self.script
        # an unplug at its own time, not at the next sample's: the cable is pulled between samples
        nxt = min(self._t_imu, self.duration_s, self._t_next_unplug)
        if self._fix_i < len(s.fix_t_s):
            nxt = min(nxt, self._next_fix_due)
        wait = max(0.0, min(nxt - (time.monotonic() - t0_mono), 0.05))
        if wait <= 0:
            return
        fds = [p.fd for p in (self.imu_port, self.gps_port) if p.is_open]
        if fds:
            try:
                select.select(fds, [], [], wait)
            except (OSError, ValueError):
                time.sleep(wait)
        else:
            time.sleep(wait)

    def close(self) -> None:
        self.imu_port.close()
        self.gps_port.close()
        for p in (self.imu_port, self.gps_port):
            if p.link:
                try:
                    os.unlink(p.link)
                except OSError:
                    pass
