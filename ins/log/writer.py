"""The MCAP log writer: every raw frame, every decoded sample, the solution, the profiles.

Crash safety (see ../shared/docs/ecosystem-notes.md: the default 1 MiB chunks left a 0-byte file
after SIGKILL): in ``crash_safe`` mode records are written unchunked and the file is flushed to
the OS at least every ``flush_interval_s`` (0.5 s), so a SIGKILL loses at most the last half
second; SIGINT/SIGTERM handlers (:func:`install_signal_handlers`) finish the file properly.
For bulk conversion (importers, replay output) ``crash_safe=False`` writes zstd chunks: smaller
files, same reader.

All times in messages are the project's GPS time; MCAP log_time/publish_time and ROS header
stamps are ROS time (Unix UTC ns, gnss.gpstime.gps_s_to_log_ns), declared by the metadata record
``time`` so readers tell these logs from older ones stamped "GPST as Unix". The format is
documented in docs/log-format.md.
"""
from __future__ import annotations

import json
import math
import os
import platform
import signal
import subprocess
import sys
import threading
import time
import zlib
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ins.nav.layout import S_POS, X_POS
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

import ins
from gnss.gpstime import gps_s_to_log_ns
from gnss.leapseconds import GPS_UTC_LEAP_S, TABLE_VALID_UNTIL
from ins.config import Profile
from ins.log import schemas as S
from ins.log.cdr import (ImuCodec, ImuMetaCodec, encoder, fixed_rows, innovation_layout, navsat_layout,
                         stamp_fields)
from ins.types import Event, GnssFix, ImuBatch, Innovation, SolutionBatch

_LEVELS = {"debug": 10, "info": 20, "warning": 30, "warn": 30, "error": 40, "fatal": 50}


#: metadata record naming the stamps' time scale (absent in logs stamped "GPST as Unix")
TIME_METADATA = "time"


def time_metadata() -> dict[str, str]:
    """The ``time`` metadata record: stamps are ROS time (UTC), t_gps_s fields GPS time."""
    return {"stamps": "utc", "message_times": "gps", "gps_minus_utc_s": str(GPS_UTC_LEAP_S),
            "leap_table_valid_until": TABLE_VALID_UNTIL}


def stamp_of(t_s: float) -> tuple[int, int, int]:
    """(sec, nanosec, log_time_ns) of a GPS time, in ROS time (Unix UTC)."""
    ns = gps_s_to_log_ns(float(t_s))
    return ns // 1_000_000_000, ns % 1_000_000_000, ns


def software_version() -> dict[str, str]:
    rev = ""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=2).stdout.strip()
    except Exception:
        pass
    return {"name": "ins-gnss", "version": ins.__version__, "git": rev,
            "python": platform.python_version(), "command": " ".join(sys.argv)}


class LogWriter:
    """Write the project's MCAP log. Use as a context manager or call :meth:`close`."""

    def __init__(self, path: str | Path, profiles: dict[str, Profile | str] | None = None,
                 config: dict[str, str] | None = None, source: str = "", *, crash_safe: bool = True,
                 flush_interval_s: float = 0.5, imu_frame_id: str = "imu"):
        self.path = str(path)
        self._f = open(self.path, "wb")
        self._crash_safe = crash_safe
        if crash_safe:
            self._w = Writer(self._f, use_chunking=False, compression=CompressionType.NONE)
        else:
            self._w = Writer(self._f, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        self._w.start(profile="ros2", library=f"ins-gnss {ins.__version__}")
        self._lock = threading.Lock()  # live use: several reader threads write
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._flush_interval = flush_interval_s
        self._last_flush = time.monotonic()
        self._closed = False
        self._imu = ImuCodec(imu_frame_id)
        self._meta = ImuMetaCodec(imu_frame_id)
        self._imu_var: tuple[np.ndarray, np.ndarray] | None = None  # fixed variances (set_imu_noise)
        #: white-noise densities (gyro rad/√s, accel m/s/√s) of the IMU profile, for /imu covariances
        self._imu_density: tuple[np.ndarray, np.ndarray] = (np.zeros(3), np.zeros(3))
        self.counts: dict[str, int] = {}
        meta = software_version()
        meta["source"] = source
        self.write_metadata("software", meta)
        self.write_metadata(TIME_METADATA, time_metadata())
        if profiles:
            self.write_profiles(profiles)
        if config:
            self.write_metadata("config", {k: str(v) for k, v in config.items()})

    # --- plumbing ------------------------------------------------------------------------
    def _channel(self, topic: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            name, msgdef = S.TOPICS[topic]
            sid = self._schemas.get(name)
            if sid is None:
                sid = self._w.register_schema(name, SchemaEncoding.ROS2, msgdef.encode())
                self._schemas[name] = sid
            cid = self._w.register_channel(topic, MessageEncoding.CDR, sid)
            self._channels[topic] = cid
            self._seq[topic] = 0
        return cid

    def _put(self, topic: str, log_ns: int, data: bytes) -> None:
        cid = self._channel(topic)
        seq = self._seq[topic]
        self._seq[topic] = seq + 1
        self._w.add_message(channel_id=cid, log_time=log_ns, data=data, publish_time=log_ns, sequence=seq & 0xFFFFFFFF)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _maybe_flush(self) -> None:
        if self._crash_safe:
            now = time.monotonic()
            if now - self._last_flush >= self._flush_interval:
                self._f.flush()
                self._last_flush = now

    def _encode(self, topic: str, msg: dict) -> bytes:
        name, msgdef = S.TOPICS[topic]
        return encoder(name, msgdef)(msg)

    def flush(self) -> None:
        with self._lock:
            if not self._closed:
                self._f.flush()
                self._last_flush = time.monotonic()

    # --- metadata ------------------------------------------------------------------------
    def write_metadata(self, name: str, data: dict[str, str]) -> None:
        with self._lock:
            self._w.add_metadata(name, {str(k): str(v) for k, v in data.items()})
            self._maybe_flush()

    def write_profiles(self, profiles: dict[str, Profile | str]) -> None:
        """Store each profile's TOML text under metadata "profiles" (key = role: imu, gnss,
        mounting, filter) so a log replays with exactly the settings it was recorded with."""
        texts = {}
        for role, p in profiles.items():
            if p is None:
                continue
            texts[role] = p if isinstance(p, str) else p.text()
        self.write_metadata("profiles", texts)
        if "imu" in texts:
            self._imu_density = _white_noise_densities(profiles["imu"])

    def set_imu_noise(self, gyro_var_rps2: np.ndarray, accel_var_mps4: np.ndarray) -> None:
        """Fixed per-sample variances for the Imu covariance diagonals, instead of those the
        IMU profile's white-noise densities give (:meth:`_imu_variances`)."""
        self._imu_var = (np.asarray(gyro_var_rps2, float), np.asarray(accel_var_mps4, float))

    def _imu_variances(self, dt_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,3) per-sample variances of ω and f: white noise of density N (unit/√Hz) averaged
        over a sample interval dt has variance N²/dt (IEEE Std 952-1997, Annex C); 0 where dt
        is unknown, which ROS reads as "covariance unknown"."""
        n = len(dt_s)
        if self._imu_var is not None:
            return np.tile(self._imu_var[0], (n, 1)), np.tile(self._imu_var[1], (n, 1))
        dt = np.asarray(dt_s, dtype=float)
        inv = np.where(np.isfinite(dt) & (dt > 0), 1.0 / np.where(dt > 0, dt, 1.0), 0.0)[:, None]
        return self._imu_density[0] ** 2 * inv, self._imu_density[1] ** 2 * inv

    # --- topics --------------------------------------------------------------------------
    def write_imu(self, batch: ImuBatch) -> None:
        """/imu (sensor_msgs/Imu in the IMU's own axes, SI) and /imu/meta for every sample."""
        vw, vf = self._imu_variances(batch.dt_s)
        with self._lock:
            cid_i, cid_m = self._channel("/imu"), self._channel("/imu/meta")
            add = self._w.add_message
            seq_i, seq_m = self._seq["/imu"], self._seq["/imu/meta"]
            t = batch.t_s
            all_ns = gps_s_to_log_ns(np.asarray(t, dtype=float)).tolist()
            for k in range(len(batch)):
                ns = all_ns[k]
                sec, nsec = divmod(ns, 1_000_000_000)
                add(channel_id=cid_i, log_time=ns, publish_time=ns, sequence=(seq_i + k) & 0xFFFFFFFF,
                    data=self._imu.encode(sec, nsec, batch.omega_ib_b_rps[k], batch.f_ib_b_mps2[k], vw[k], vf[k]))
                add(channel_id=cid_m, log_time=ns, publish_time=ns, sequence=(seq_m + k) & 0xFFFFFFFF,
                    data=self._meta.encode(sec, nsec, t[k], batch.dt_s[k], batch.device_time_s[k], int(batch.seq[k]),
                                           batch.temp_c[k], int(batch.flags[k])))
            n = len(batch)
            self._seq["/imu"] += n
            self._seq["/imu/meta"] += n
            self.counts["/imu"] = self.counts.get("/imu", 0) + n
            self.counts["/imu/meta"] = self.counts.get("/imu/meta", 0) + n
            self._maybe_flush()

    def write_imu_bulk(self, batch: ImuBatch, block: int = 32768) -> None:
        """The same /imu and /imu/meta records as :meth:`write_imu`, byte for byte, built with
            numpy ``block`` samples at a time instead of one Python call per message (a bulk import
            writes millions). Unchunked (crash-safe) files only: the records go straight to the
            stream as the MCAP spec's Message records (opcode 0x05; channel u16, sequence u32,
            log/publish time u64, data), and the writer's statistics are updated to match. A chunked
            writer, or an mcap library whose internals differ, takes the per-message path."""
        _write_imu_bulk(self, batch, block)

    def _write_raw(self, topic: str, t_s: float, data: bytes, host_time_s: float, frame_id: str) -> None:
        sec, nsec, ns = stamp_of(t_s)
        msg = {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame_id},
               "host_time_s": float(host_time_s), "data": bytes(data)}
        with self._lock:
            self._put(topic, ns, self._encode(topic, msg))
            self._maybe_flush()

    def write_imu_raw(self, t_s: float, data: bytes, host_time_s: float = math.nan) -> None:
        self._write_raw("/imu/raw", t_s, data, host_time_s, "adis16354_bridge")

    def write_ubx_raw(self, t_s: float, data: bytes, host_time_s: float = math.nan) -> None:
        self._write_raw("/gnss/ubx", t_s, data, host_time_s, "ublox")

    def write_messages(self, topic: str, log_ns: Iterable[int], msgs: Iterable[dict]) -> None:
        """Messages of ``topic`` (dicts in its schema, ins.log.schemas.TOPICS) at log times (ns)."""
        enc = encoder(*S.TOPICS[topic])
        with self._lock:
            for ns, m in zip(log_ns, msgs):
                self._put(topic, int(ns), enc(m))
            self._maybe_flush()

    def write_navsatfix(self, fixes: Iterable[GnssFix]) -> None:
        """/gnss/fix alone (sensor_msgs/NavSatFix) for each fix: the copy of a log's fixes a
        replay's nav.mcap carries beside the solution."""
        ns, datas = encode_navsat_fixes(list(fixes))
        self.write_encoded("/gnss/fix", ns, datas)

    def write_fix(self, fix: GnssFix) -> None:
        """/gnss/fix (NavSatFix, ENU covariance per REP-145), /gnss/velocity (ENU twist, REP-103)
        and /gnss/solution (lossless)."""
        sec, nsec, ns = stamp_of(fix.t_s)
        hdr = {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "gnss_antenna"}
        navsat = _navsat(fix)
        sol = {"header": hdr, "t_gps_s": float(fix.t_s), "gps_week": int(fix.gps_week), "tow_s": float(fix.tow_s),
               "latitude_rad": float(fix.lat_rad), "longitude_rad": float(fix.lon_rad), "height_m": float(fix.h_m),
               "v_ned_mps": [float(x) for x in fix.v_ned_mps], "h_acc_m": float(fix.h_acc_m),
               "v_acc_m": float(fix.v_acc_m), "s_acc_mps": float(fix.s_acc_mps), "fix_type": int(fix.fix_type) & 0xFF,
               "num_sv": int(fix.num_sv) & 0xFF, "valid": bool(fix.valid), "carrier": int(fix.carrier) & 0xFF,
               "has_pos_cov": fix.pos_cov_ned_m2 is not None,
               "pos_cov_ned_m2": [float(x) for x in (np.asarray(fix.pos_cov_ned_m2).ravel() if fix.pos_cov_ned_m2 is not None else np.zeros(9))],
               "has_vel_cov": fix.vel_cov_ned_m2ps2 is not None,
               "vel_cov_ned_m2ps2": [float(x) for x in (np.asarray(fix.vel_cov_ned_m2ps2).ravel() if fix.vel_cov_ned_m2ps2 is not None else np.zeros(9))],
               "device_time_s": float(fix.device_time_s), "source": str(fix.source),
               "arrival_gps_s": float(getattr(fix, "arrival_t_s", math.nan))}
        with self._lock:
            self._put("/gnss/fix", ns, self._encode("/gnss/fix", navsat))
            if fix.has_velocity:
                vn, ve, vd = (float(x) for x in fix.v_ned_mps)
                cov = np.zeros((6, 6))
                cov[:3, :3] = _ned_to_enu_cov(fix.vel_cov())
                cov[3:, 3:] = 1e6 * np.eye(3)  # angular rate not measured: huge variance (REP-105 habit)
                tw = {"header": {"stamp": hdr["stamp"], "frame_id": "enu"},
                      "twist": {"twist": {"linear": {"x": ve, "y": vn, "z": -vd}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}},
                                "covariance": _clean(cov.ravel())}}
                self._put("/gnss/velocity", ns, self._encode("/gnss/velocity", tw))
            self._put("/gnss/solution", ns, self._encode("/gnss/solution", sol))
            self._maybe_flush()

    def _write_solution(self, sol: SolutionBatch, state_topic: str, fix_topic: str) -> None:
        with self._lock:
            enc_s = encoder(*S.TOPICS[state_topic])
            enc_f = encoder(*S.TOPICS[fix_topic])
            for k in range(len(sol)):
                sec, nsec, ns = stamp_of(sol.t_s[k])
                hdr = {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "ned"}
                sig = sol.sigma[k]
                st = {"header": hdr, "t_gps_s": float(sol.t_s[k]), "latitude_rad": float(sol.lat_rad[k]),
                      "longitude_rad": float(sol.lon_rad[k]), "height_m": float(sol.h_m[k]),
                      "v_ned_mps": sol.v_ned_mps[k].tolist(), "rpy_rad": sol.rpy_rad[k].tolist(),
                      "accel_bias_mps2": sol.b_a_mps2[k].tolist(), "gyro_bias_rps": sol.b_g_rps[k].tolist(),
                      "sigma": sig.tolist()}
                self._put(state_topic, ns, enc_s(st))
                cov = np.diag([sig[X_POS + 1] ** 2, sig[X_POS] ** 2, sig[X_POS + 2] ** 2])  # NED σ → ENU
                fx = {"header": {"stamp": hdr["stamp"], "frame_id": "imu"}, "status": {"status": 0, "service": 1},
                      "latitude": math.degrees(sol.lat_rad[k]), "longitude": math.degrees(sol.lon_rad[k]),
                      "altitude": float(sol.h_m[k]), "position_covariance": _clean(cov.ravel()),
                      "position_covariance_type": 2 if np.all(np.isfinite(sig[S_POS])) else 0}
                self._put(fix_topic, ns, enc_f(fx))
            self._maybe_flush()

    def write_nav(self, sol: SolutionBatch) -> None:
        self._write_solution(sol, "/nav/state", "/nav/fix")

    def write_truth(self, sol: SolutionBatch) -> None:
        self._write_solution(sol, "/truth/state", "/truth/fix")

    def write_innovations(self, innovations: Iterable[Innovation]) -> None:
        ns, datas = encode_innovations(list(innovations))
        self.write_encoded("/nav/innovation", ns, datas)

    def write_event(self, ev: Event) -> None:
        sec, nsec, ns = stamp_of(ev.t_s)
        m = {"stamp": {"sec": sec, "nanosec": nsec}, "level": _LEVELS.get(ev.level, 20), "name": ev.kind,
             "msg": ev.text, "file": "", "function": "", "line": 0}
        with self._lock:
            self._put("/events", ns, self._encode("/events", m))
            self._maybe_flush()

    def write_events(self, events: Iterable[Event]) -> None:
        for ev in events:
            self.write_event(ev)

    def write_encoded(self, topic: str, log_ns: Iterable[int], datas: Iterable[bytes]) -> None:
        """Messages already CDR-encoded in ``topic``'s schema, with their log times (ns): for
        vectorized encoders of bulk topics (ins.replay encodes /nav/state and /nav/fix so)."""
        with self._lock:
            for ns, d in zip(log_ns, datas):
                self._put(topic, int(ns), d)
            self._maybe_flush()

    # --- end -----------------------------------------------------------------------------
    def close(self) -> None:
        """Finish the file (summary, footer) and close it. Safe to call twice."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._w.finish()
            self._f.flush()
            try:
                os.fsync(self._f.fileno())
            except OSError:
                pass
            self._f.close()

    finish = close

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _write_imu_bulk(writer: "LogWriter", batch: ImuBatch, block: int) -> None:
    """The body of :meth:`LogWriter.write_imu_bulk` ."""
    w = writer._w
    stats = getattr(w, "_Writer__statistics", None)
    stream = getattr(w, "_Writer__stream", None)
    pending = getattr(w, "_Writer__flush", None)  # schema/channel records still buffered
    if not writer._crash_safe or stats is None or stream is None or pending is None or len(batch) == 0:
        writer.write_imu(batch)
        return
    vw, vf = writer._imu_variances(batch.dt_s)
    with writer._lock:
        cid_i, cid_m = writer._channel("/imu"), writer._channel("/imu/meta")
        pending()
        for a in range(0, len(batch), block):
            k = slice(a, min(a + block, len(batch)))
            ns = np.asarray(gps_s_to_log_ns(np.asarray(batch.t_s[k], dtype=float)), dtype=np.int64)
            rec = _imu_records(writer._imu._fid, writer._meta._fid, ns, cid_i, cid_m, writer._seq["/imu"],
                               writer._seq["/imu/meta"], batch, k, vw[k], vf[k])
            data = rec.tobytes()
            stream.write(data)
            if getattr(w, "_Writer__enable_data_crcs", False):
                w._Writer__data_section_crc = zlib.crc32(data, w._Writer__data_section_crc)
            n = len(ns)
            lo, hi = int(ns.min()), int(ns.max())
            stats.message_start_time = lo if stats.message_count == 0 else min(lo, stats.message_start_time)
            stats.message_end_time = max(hi, stats.message_end_time)
            stats.channel_message_counts[cid_i] += n
            stats.channel_message_counts[cid_m] += n
            stats.message_count += 2 * n
            for topic in ("/imu", "/imu/meta"):
                writer._seq[topic] += n
                writer.counts[topic] = writer.counts.get(topic, 0) + n
            writer._maybe_flush()


def _imu_records(fid_i: bytes, fid_m: bytes, ns: np.ndarray, cid_i: int, cid_m: int, seq_i: int, seq_m: int,
                 batch: ImuBatch, k: slice, vw: np.ndarray, vf: np.ndarray) -> np.ndarray:
    """One packed structured row per sample: the /imu Message record then the /imu/meta one,
    each opcode, length, channel, sequence, log and publish time, then the CDR bytes that
    ImuCodec / ImuMetaCodec.encode produce (ENCAP, sec, nanosec, frame_id, the fields)."""
    def msg(p, fid, fields):
        return [(p + "op", "u1"), (p + "len", "<u8"), (p + "ch", "<u2"), (p + "sq", "<u4"), (p + "log", "<u8"),
                (p + "pub", "<u8"), (p + "encap", "V4"), (p + "sec", "<i4"), (p + "nsec", "<u4"),
                (p + "fid", f"V{len(fid)}")] + [(p + f[0],) + tuple(f[1:]) for f in fields]
    dt = np.dtype(msg("i_", fid_i, [("vals", "<f8", (37,))])
                  + msg("m_", fid_m, [("tdd", "<f8", (3,)), ("seq", "<i8"), ("temp", "<f8", (3,)), ("flags", "<u2")]))
    n = len(ns)
    r = np.zeros(n, dt)
    size_i = 4 + 8 + len(fid_i) + 37 * 8
    size_m = 4 + 8 + len(fid_m) + 58
    sec, nsec = np.divmod(ns, 1_000_000_000)
    seq = np.arange(n, dtype=np.int64)
    for p, cid, s0, size, fid in (("i_", cid_i, seq_i, size_i, fid_i), ("m_", cid_m, seq_m, size_m, fid_m)):
        r[p + "op"] = 0x05
        r[p + "len"] = 2 + 4 + 8 + 8 + size
        r[p + "ch"] = cid
        r[p + "sq"] = (s0 + seq) & 0xFFFFFFFF
        r[p + "log"] = ns
        r[p + "pub"] = ns
        r[p + "encap"] = np.void(b"\x00\x01\x00\x00")
        r[p + "sec"] = sec
        r[p + "nsec"] = nsec
        r[p + "fid"] = np.void(fid)
    v = np.zeros((n, 37))
    v[:, 3], v[:, 4] = 1.0, -1.0  # orientation (0,0,0,1) unknown: covariance[0] = -1 (REP-145)
    v[:, 13:16], v[:, 25:28] = batch.omega_ib_b_rps[k], batch.f_ib_b_mps2[k]
    v[:, [16, 20, 24]], v[:, [28, 32, 36]] = vw, vf
    r["i_vals"] = v
    r["m_tdd"] = np.column_stack([batch.t_s[k], batch.dt_s[k], batch.device_time_s[k]])
    r["m_seq"] = batch.seq[k]
    r["m_temp"] = batch.temp_c[k]
    r["m_flags"] = batch.flags[k]
    return r


def install_signal_handlers(writer: LogWriter, on_stop=None) -> None:
    """SIGINT/SIGTERM: finish the log, then exit 0 (or call ``on_stop`` to let the caller stop)."""

    def handler(signum, frame):
        if on_stop is not None:
            on_stop(signum)
            return
        writer.close()
        raise SystemExit(0)

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def _navsat(fix: GnssFix) -> dict:
    """sensor_msgs/NavSatFix of a receiver epoch: antenna frame, degrees, ellipsoidal height, ENU
    covariance (REP-145 order), status −1 (no fix) for fixes not to be used, 2 (GBAS) with a
    carrier solution."""
    sec, nsec, _ = stamp_of(fix.t_s)
    enu = _ned_to_enu_cov(fix.pos_cov())
    known = fix.pos_cov_ned_m2 is not None
    status = -1 if not fix.usable else (2 if fix.carrier else 0)
    return {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "gnss_antenna"},
            "status": {"status": status, "service": 1},
            "latitude": math.degrees(fix.lat_rad), "longitude": math.degrees(fix.lon_rad),
            "altitude": float(fix.h_m), "position_covariance": _clean(enu.ravel()),
            "position_covariance_type": 3 if known else (2 if np.all(np.isfinite(enu)) else 0)}


def encode_innovations(innovations: list[Innovation]) -> tuple[np.ndarray, list[bytes]]:
    """(log ns, CDR) of each innovation, in order: numpy rows per (kind, rows) group, the bytes
    of :func:`ins.log.cdr.encode_innovation` (tested)."""
    n = len(innovations)
    ns = np.atleast_1d(gps_s_to_log_ns(np.array([i.t_s for i in innovations], dtype=float)))
    out: list[bytes] = [b""] * n
    groups: dict[tuple[str, int], list[int]] = {}
    for k, i in enumerate(innovations):
        groups.setdefault((i.kind, int(np.size(i.z))), []).append(k)
    for (kind, m), idx in groups.items():
        z = np.array([np.ravel(innovations[k].z) for k in idx], dtype=float).reshape(len(idx), m)
        sd = np.array([np.ravel(innovations[k].S_diag) for k in idx], dtype=float).reshape(len(idx), m)
        rows = fixed_rows(innovation_layout(kind, m), len(idx), {
            **stamp_fields(ns[idx]), "t": [float(innovations[k].t_s) for k in idx], "nz": m, "z": z, "ns": m, "s": sd,
            "nis": [float(innovations[k].nis) for k in idx], "accepted": [bool(innovations[k].accepted) for k in idx]})
        for k, r in zip(idx, rows):
            out[k] = r
    return ns, out


_NAVSAT_FIX = navsat_layout("gnss_antenna")


def encode_navsat_fixes(fixes: list[GnssFix]) -> tuple[np.ndarray, list[bytes]]:
    """(log ns, CDR) of :func:`_navsat` of each fix, built as numpy rows (byte-identical to the
    generic encoder, tests/test_log.py)."""
    n = len(fixes)
    ns = np.atleast_1d(gps_s_to_log_ns(np.array([f.t_s for f in fixes], dtype=float)))
    cov = np.zeros((n, 9))
    status, ctype = np.zeros(n, np.int8), np.zeros(n, np.uint8)
    for k, f in enumerate(fixes):
        enu = _ned_to_enu_cov(f.pos_cov()).ravel()
        cov[k] = np.where(np.isfinite(enu), enu, 0.0)
        status[k] = -1 if not f.usable else (2 if f.carrier else 0)
        ctype[k] = 3 if f.pos_cov_ned_m2 is not None else (2 if np.all(np.isfinite(enu)) else 0)
    llh = np.array([[math.degrees(f.lat_rad), math.degrees(f.lon_rad), float(f.h_m)] for f in fixes]).reshape(n, 3)
    return ns, fixed_rows(_NAVSAT_FIX, n, {**stamp_fields(ns), "status": status, "service": 1, "llh": llh,
                                           "cov": cov, "ctype": ctype})


def _white_noise_densities(p: Profile | str) -> tuple[np.ndarray, np.ndarray]:
    """(gyro ARW rad/√s, accel VRW m/s/√s) per axis of an IMU profile; zeros when the profile
    has no usable [noise] section (the covariances then say "unknown")."""
    from ins.config import ProfileError, loads_profile, noise_model

    try:
        nm = noise_model(loads_profile(p, "imu profile", "imu") if isinstance(p, str) else p)
        return np.asarray(nm.gyro_arw_rad_sqrt_s, float), np.asarray(nm.accel_vrw_mps_sqrt_s, float)
    except (ProfileError, KeyError, TypeError, ValueError):
        return np.zeros(3), np.zeros(3)


def _ned_to_enu_cov(P: np.ndarray) -> np.ndarray:
    T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    return T @ np.asarray(P, dtype=float) @ T.T


def _clean(v: np.ndarray) -> list[float]:
    return [float(x) if math.isfinite(x) else 0.0 for x in np.ravel(v)]


def profiles_json(profiles: dict[str, Profile]) -> str:
    return json.dumps({k: v.name for k, v in profiles.items() if v is not None})
