"""Read the project's MCAP log back into the data model — fast, and tolerant of damage.

The whole file is scanned once (:mod:`ins.log.scan`); the two high-rate topics are decoded in
bulk with numpy (:mod:`ins.log.cdr`), the rest with mcap-ros2-support's generic decoder. A cut
or corrupt file yields everything up to the damage and sets :attr:`LogReader.warning` with the
byte offset; it never raises for damage after the first message.
"""
from __future__ import annotations

import math
import struct
import warnings
from functools import cached_property
from pathlib import Path
from typing import Iterator

import numpy as np

from gnss.gpstime import log_ns_to_gps_s
from ins.config import Profile, ProfileError, loads_profile
from ins.errors import InputError
from ins.log import schemas as S
from ins.log.cdr import NAV_STATE_TAIL_DOUBLES, ImuCodec, ImuMetaCodec, decode_gnss_solution, decoder
from ins.log.scan import ChannelIndex, index_file
from ins.types import Event, GnssFix, ImuBatch, Innovation, SolutionBatch

_LEVEL_NAMES = {10: "debug", 20: "info", 30: "warning", 40: "error", 50: "fatal"}


class LogReader:
    """Random access to a log's topics. The file is read into memory once (logs of hours at
    819 Hz are a few hundred MB; :meth:`iter_imu` streams for larger ones)."""

    def __init__(self, path: str | Path, *, warn: bool = True):
        self.path = str(path)
        try:
            raw = Path(path).read_bytes()
        except OSError as e:
            raise InputError(f"{path}: cannot read log ({e.strerror})") from None
        self._res = index_file(raw)
        if self._res.damage_offset == 0 and not self._res.channels:
            raise InputError(f"{path}: {self._res.damage_reason or 'not an MCAP log'}")
        # topic → index (several channels of one topic are merged in time order)
        self._by_topic: dict[str, ChannelIndex] = {}
        for cid, ix in self._res.index.items():
            topic = self._res.channels[cid].topic
            if topic in self._by_topic:
                a = self._by_topic[topic]
                cat = [np.concatenate([getattr(a, k), getattr(ix, k)]) for k in ("log_ns", "off", "length", "order")]
                o = np.argsort(cat[3], kind="stable")
                ix = ChannelIndex(*(c[o] for c in cat))
            self._by_topic[topic] = ix
        self.warning = ""
        if self._res.damage_offset is not None:
            self.warning = (f"{path}: log damaged at byte {self._res.damage_offset} of {self._res.file_size}: "
                            f"{self._res.damage_reason}; read {self.message_count} complete messages before it")
            if warn:
                warnings.warn(self.warning, stacklevel=2)

    def _payloads(self, topic: str) -> list[bytes]:
        ix = self._by_topic.get(topic)
        if ix is None:
            return []
        d = self._res.data
        return [d[o:o + n].tobytes() for o, n in zip(ix.off.tolist(), ix.length.tolist())]

    def _rows(self, topic: str, cols: np.ndarray | None = None) -> np.ndarray | None:
        """(n, L) uint8 payloads when every message of the topic has the same length, else None.

        With ``cols`` (byte positions, negative = from the end) only those columns are gathered."""
        ix = self._by_topic.get(topic)
        if ix is None or len(ix.off) == 0:
            return None
        L = int(ix.length[0])
        if not np.all(ix.length == L):
            return None
        c = np.arange(L) if cols is None else np.where(cols < 0, cols + L, cols)
        return self._res.data[ix.off[:, None] + c]

    # --- time scale of the stamps ------------------------------------------------------------
    @cached_property
    def stamps_gpst(self) -> bool:
        """True for the project's logs written before the ``time`` metadata record: their
        stamps are "GPST as Unix". Logs that declare ``stamps = utc`` and other tools' bags
        (ROS time) are UTC."""
        declared = self.metadata.get("time", {}).get("stamps")
        if declared:
            return declared == "gpst"
        return self.metadata.get("software", {}).get("name") == "ins-gnss"

    def _ns_to_gps(self, ns) -> np.ndarray:
        """GPS seconds of log times or header stamps (ns) in this file's time scale."""
        return log_ns_to_gps_s(np.asarray(ns, dtype=np.int64), stamps_gpst=self.stamps_gpst)

    def _stamp_to_gps(self, stamp) -> float:
        return float(self._ns_to_gps(stamp.sec * 1_000_000_000 + stamp.nanosec))

    # --- what is in the file ---------------------------------------------------------------
    @property
    def complete(self) -> bool:
        return self._res.complete

    @property
    def damage_offset(self) -> int | None:
        return self._res.damage_offset

    @property
    def topics(self) -> list[str]:
        return sorted(self._by_topic)

    @property
    def message_count(self) -> int:
        return sum(len(v.off) for v in self._by_topic.values())

    def count(self, topic: str) -> int:
        ix = self._by_topic.get(topic)
        return 0 if ix is None else len(ix.off)

    def summary(self) -> dict[str, tuple[int, float, float]]:
        """topic → (message count, first and last log time as GPS seconds)."""
        out = {}
        for t, ix in sorted(self._by_topic.items()):
            if len(ix.off):
                out[t] = (len(ix.off), float(self._ns_to_gps(ix.log_ns.min())), float(self._ns_to_gps(ix.log_ns.max())))
        return out

    @property
    def schemas(self) -> dict[str, str]:
        """topic → schema name."""
        return {c.topic: self._res.schemas[c.schema_id].name if c.schema_id in self._res.schemas else ""
                for c in self._res.channels.values()}

    @cached_property
    def metadata(self) -> dict[str, dict[str, str]]:
        out: dict[str, dict[str, str]] = {}
        for name, meta in self._res.metadata:
            out.setdefault(name, {}).update(meta)
        return out

    @cached_property
    def profiles(self) -> dict[str, Profile]:
        """Profiles stored in the log (role → Profile); a damaged one raises InputError naming it."""
        out = {}
        for role, text in self.metadata.get("profiles", {}).items():
            try:
                out[role] = loads_profile(text, f"{self.path}:metadata/profiles/{role}")
            except ProfileError as e:
                raise InputError(str(e)) from None
        return out

    # --- decoding --------------------------------------------------------------------------
    def topic_schema(self, topic: str) -> tuple[str, str]:
        """(schema name, ros2msg text) the file stores for ``topic`` ("", "" if none)."""
        for c in self._res.channels.values():
            sch = self._res.schemas.get(c.schema_id)
            if c.topic == topic and sch is not None:
                return sch.name, bytes(sch.data).decode("utf-8", errors="replace")
        return "", ""

    def _decoded(self, topic: str):
        ix = self._by_topic.get(topic)
        if ix is None:
            return []
        # the project's own topics by their definitions; any other (a ROS 2 bag's) by its schema
        dec = decoder(*(S.TOPICS.get(topic) or self.topic_schema(topic)))
        out = []
        for ns, data in zip(ix.log_ns.tolist(), self._payloads(topic)):
            try:
                out.append((ns, dec(data)))
            except Exception as e:  # one corrupt payload must not hide the rest
                warnings.warn(f"{self.path}: {topic} message at log time {ns} ns does not decode ({e}); skipped")
        return out

    def imu(self) -> ImuBatch:
        """Every /imu sample (IMU axes, SI) joined with /imu/meta; empty batch when absent."""
        n = self.count("/imu")
        if n == 0:
            return ImuBatch.empty()
        rows = self._rows("/imu", ImuCodec.COLS)
        if rows is not None:
            ns, w, f = ImuCodec.decode_cols(rows)
        else:
            ns, w, f = ImuCodec.decode_many(self._payloads("/imu"))
        t = self._ns_to_gps(ns)
        nm = self.count("/imu/meta")
        if nm:
            m = min(nm, n)  # a damaged tail may cut /imu/meta one message short: common prefix
            mrows = self._rows("/imu/meta")
            if mrows is not None:
                tm, dt, dev, seq, temp, flags = ImuMetaCodec.decode_rows(mrows[:m])
            else:
                tm, dt, dev, seq, temp, flags = ImuMetaCodec.decode_many(self._payloads("/imu/meta")[:m])
            if np.all(np.abs(tm - t[:m]) < 1e-6):
                return ImuBatch(t_s=tm, dt_s=dt, omega_ib_b_rps=w[:m], f_ib_b_mps2=f[:m], device_time_s=dev,
                                seq=seq, temp_c=temp, flags=flags)
            warnings.warn(f"{self.path}: /imu/meta does not line up with /imu; using /imu stamps only")
        return ImuBatch.from_rates(t, w, f)

    def iter_imu(self, chunk_size: int = 65536) -> Iterator[ImuBatch]:
        """The /imu samples in batches of ``chunk_size``."""
        b = self.imu()
        for i in range(0, len(b), chunk_size):
            yield b[i:i + chunk_size]

    def fixes(self) -> list[GnssFix]:
        """GNSS fixes from /gnss/solution (lossless), in time order."""
        out = []
        for data in self._payloads("/gnss/solution"):
            try:
                m = decode_gnss_solution(data)
            except (struct.error, UnicodeDecodeError, IndexError) as e:
                warnings.warn(f"{self.path}: a /gnss/solution message does not decode ({e}); skipped")
                continue
            out.append(GnssFix(
                t_s=m["t_gps_s"], lat_rad=m["latitude_rad"], lon_rad=m["longitude_rad"], h_m=m["height_m"],
                v_ned_mps=np.array(m["v_ned_mps"], dtype=float), h_acc_m=m["h_acc_m"], v_acc_m=m["v_acc_m"],
                s_acc_mps=m["s_acc_mps"], fix_type=m["fix_type"], num_sv=m["num_sv"], gps_week=m["gps_week"],
                tow_s=m["tow_s"], valid=m["valid"], carrier=m["carrier"],
                pos_cov_ned_m2=np.array(m["pos_cov_ned_m2"], dtype=float).reshape(3, 3) if m["has_pos_cov"] else None,
                vel_cov_ned_m2ps2=np.array(m["vel_cov_ned_m2ps2"], dtype=float).reshape(3, 3) if m["has_vel_cov"] else None,
                device_time_s=m["device_time_s"], source=m["source"], arrival_t_s=m["arrival_gps_s"]))
        out.sort(key=lambda f: f.t_s)
        return out

    def _solution(self, topic: str) -> SolutionBatch | None:
        n = self.count(topic)
        if n == 0:
            return None
        rows = self._rows(topic, np.arange(-8 * NAV_STATE_TAIL_DOUBLES, 0))
        if rows is None:  # frame ids of different lengths: the generic decoder
            ms = [m for _, m in self._decoded(topic)]
            v = np.array([[m.t_gps_s, m.latitude_rad, m.longitude_rad, m.height_m, *m.v_ned_mps, *m.rpy_rad,
                           *m.accel_bias_mps2, *m.gyro_bias_rps, *m.sigma] for m in ms], dtype=float)
        else:
            v = rows.copy().view("<f8")
        return SolutionBatch(t_s=v[:, 0].copy(), lat_rad=v[:, 1].copy(), lon_rad=v[:, 2].copy(), h_m=v[:, 3].copy(),
                             v_ned_mps=v[:, 4:7].copy(), rpy_rad=v[:, 7:10].copy(), b_a_mps2=v[:, 10:13].copy(),
                             b_g_rps=v[:, 13:16].copy(), sigma=v[:, 16:31].copy())

    def nav(self) -> SolutionBatch | None:
        return self._solution("/nav/state")

    def truth(self) -> SolutionBatch | None:
        return self._solution("/truth/state")

    def innovations(self) -> list[Innovation]:
        return [Innovation(t_s=m.t_gps_s, kind=m.kind, z=np.array(m.z, dtype=float), S_diag=np.array(m.s_diag, dtype=float),
                           nis=m.nis, accepted=bool(m.accepted)) for _, m in self._decoded("/nav/innovation")]

    def events(self) -> list[Event]:
        out = []
        for ns, m in self._decoded("/events"):
            t = self._stamp_to_gps(m.stamp)
            out.append(Event(t_s=t, kind=m.name, text=m.msg, level=_LEVEL_NAMES.get(m.level, "info")))
        return out

    def raw(self, topic: str) -> Iterator[tuple[float, float, bytes]]:
        """(t_s, host_time_s, bytes) of every frame on a raw topic (/imu/raw, /gnss/ubx)."""
        for _, m in self._decoded(topic):
            t = self._stamp_to_gps(m.header.stamp)
            yield t, m.host_time_s, bytes(m.data)

    def messages(self, topic: str):
        """Decoded messages of any topic: list of (log_time_ns, message object)."""
        return self._decoded(topic)


def time_span(reader: LogReader) -> tuple[float, float]:
    s = reader.summary()
    if not s:
        return math.nan, math.nan
    return min(v[1] for v in s.values()), max(v[2] for v in s.values())
