"""ADIS16354 serial bridge, protocol version 1 (../shared/docs/adis16354-serial.md, docs/drivers.md).

The bridge forwards raw register words; everything that turns them into physics happens here:

- :class:`AdisDecoder` frames a byte stream (sync ``A5 5A``, type, length, CRC-16/CCITT-FALSE),
  resynchronizes on the next sync after a bad CRC, a wrong length or an unknown type, counts the
  samples lost from sequence gaps and unwraps the 32-bit microsecond bridge clock.
- :func:`frames_to_batch` scales the words with the factors of the IMU profile (gyro per the
  configured range, accelerometer 0.4672 mg/LSB — never the ADIS16350's 2.522 mg the Linux
  driver applies) and sets the ND/EA/saturation/gap flags of the data model.
- :func:`encode_frame`, :func:`encode_command`, :func:`counts_from_si` are the inverse, for the
  emulator and tests.
- :class:`AdisBridge` configures range, SMPL_PRD and SENS_AVG over a pyserial port and reads
  the registers back.

All frames are little-endian. A data frame is 36 bytes; its CRC covers bytes 2…33 (type,
length, payload).
"""
from __future__ import annotations

import binascii
import math
import struct
import time
import weakref
from collections import deque
from dataclasses import dataclass

import numpy as np

from ins.errors import DeviceError, InputError
from ins.framing import Discard, DiscardingBuffer  # noqa: F401  (Discard: public name kept here)
from ins.types import (
    FLAG_ALARM,
    FLAG_GAP_BEFORE,
    FLAG_NEW_DATA,
    FLAG_REPEATED,
    FLAG_SATURATED,
    ImuBatch,
)

SYNC = b"\xa5\x5a"
# frame types (protocol doc, "Data frame" and "Command frames")
TYPE_DATA = 0x01
TYPE_READ_REPLY = 0x02
CMD_WRITE = 0x81
CMD_READ = 0x82
CMD_STOP = 0x83
CMD_START = 0x84

#: Payload length of every frame type either end may send; anything else is a framing error.
PAYLOAD_LEN = {TYPE_DATA: 30, TYPE_READ_REPLY: 3, CMD_WRITE: 3, CMD_READ: 1, CMD_STOP: 0, CMD_START: 0}
#: What the host accepts from the bridge.
BRIDGE_TO_HOST = (TYPE_DATA, TYPE_READ_REPLY)
HEADER_LEN = 4
CRC_LEN = 2
DATA_FRAME_LEN = HEADER_LEN + PAYLOAD_LEN[TYPE_DATA] + CRC_LEN  # 36

# register addresses (datasheet Table 7)
REG_SUPPLY_OUT = 0x02
REG_XGYRO_OUT = 0x04
REG_XACCL_OUT = 0x0A
REG_XTEMP_OUT = 0x10
REG_AUX_ADC = 0x16
REG_SMPL_PRD = 0x36
REG_SENS_AVG = 0x38
REG_DIAG_STAT = 0x3C
#: The 11 output registers a data frame carries, in address order.
OUTPUT_REGISTERS = tuple(range(REG_SUPPLY_OUT, REG_AUX_ADC + 1, 2))
N_WORDS = 11
# word indices inside a frame
W_SUPPLY, W_GYRO, W_ACCEL, W_TEMP, W_AUX = 0, slice(1, 4), slice(4, 7), slice(7, 10), 10

ND_BIT = 0x8000  # new data since the last read
EA_BIT = 0x4000  # an alarm is set in DIAG_STAT
# DIAG_STAT bits (protocol doc table)
DIAG_OVERRANGE = 1 << 4
DIAG_SPI_ERROR = 1 << 3
DIAG_SUPPLY_HIGH = 1 << 1
DIAG_SUPPLY_LOW = 1 << 0
DIAG_SELFTEST_MASK = 0xFC00

CLOCK_WRAP_US = 1 << 32
SEQ_WRAP = 1 << 16


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor.

    ``binascii.crc_hqx`` is exactly this polynomial without reflection; seeding it with 0xFFFF
    gives the CCITT-FALSE variant (check value of b"123456789" is 0x29B1)."""
    return binascii.crc_hqx(data, 0xFFFF)


# --- encoding (host → bridge commands; bridge → host frames for emulator and tests) -------------
def encode_command(type_: int, payload: bytes = b"") -> bytes:
    """Any frame: sync, type, length, payload, CRC over type…payload."""
    body = bytes((type_ & 0xFF, len(payload) & 0xFF)) + bytes(payload)
    return SYNC + body + struct.pack("<H", crc16_ccitt_false(body))


def encode_write(address: int, value: int) -> bytes:
    return encode_command(CMD_WRITE, struct.pack("<BH", address & 0xFF, value & 0xFFFF))


def encode_read(address: int) -> bytes:
    return encode_command(CMD_READ, bytes((address & 0xFF,)))


def encode_read_reply(address: int, value: int) -> bytes:
    return encode_command(TYPE_READ_REPLY, struct.pack("<BH", address & 0xFF, value & 0xFFFF))


_DATA_STRUCT = struct.Struct("<HI11HH")  # seq, clock, 11 words, DIAG_STAT


def encode_frame(seq: int, clock_us: int, words, diag_stat: int = 0) -> bytes:
    """A 36-byte data frame. ``seq`` and ``clock_us`` are taken modulo their wrap."""
    w = [int(x) & 0xFFFF for x in np.asarray(words).reshape(-1)]
    if len(w) != N_WORDS:
        raise ValueError(f"a data frame carries {N_WORDS} words, got {len(w)}")
    payload = _DATA_STRUCT.pack(int(seq) % SEQ_WRAP, int(clock_us) % CLOCK_WRAP_US, *w, int(diag_stat) & 0xFFFF)
    return encode_command(TYPE_DATA, payload)


# --- register value helpers ----------------------------------------------------------------
def twos(value, bits: int):
    """Sign-extend the low ``bits`` of value (int or int array)."""
    v = np.asarray(value, dtype=np.int64) & ((1 << bits) - 1)
    return np.where(v >= (1 << (bits - 1)), v - (1 << bits), v)


def smpl_prd_rate_hz(smpl_prd: int, profile=None) -> float:
    """Sample rate of a SMPL_PRD value: t_s = t_b·(N_s + 1), bit 7 picks t_b (datasheet Table 12)."""
    fast = profile.si("sampling.base_period_fast_ms") if profile is not None else 0.61035e-3
    slow = profile.si("sampling.base_period_slow_ms") if profile is not None else 18.921e-3
    tb = slow if smpl_prd & 0x80 else fast
    return 1.0 / (tb * ((smpl_prd & 0x7F) + 1))


def smpl_prd_for_rate(rate_hz: float, profile=None) -> int:
    """The SMPL_PRD value whose rate is closest to ``rate_hz`` (fast base when it reaches it)."""
    best, best_err = 1, math.inf
    for code in range(256):
        err = abs(smpl_prd_rate_hz(code, profile) - rate_hz)
        if err < best_err - 1e-12:
            best, best_err = code, err
    return best


def sens_avg_value(range_dps: float, taps: int, profile) -> int:
    """SENS_AVG register: bits 10:8 range code, bits 2:0 M with 2^M filter taps."""
    code = range_code(range_dps, profile)
    m = int(round(math.log2(taps))) if taps >= 1 else -1
    if not (0 <= m <= 7) or (1 << m) != int(taps):
        raise InputError(f"SENS_AVG filter taps must be a power of two 1…128, got {taps}")
    return (code << 8) | m


def _gyro_table(profile) -> tuple[list[float], list[float], list[int]]:
    ranges = [float(x) for x in profile.get("gyro.ranges_dps", [75, 150, 300])]
    scales = [float(x) for x in profile.get("gyro.scale_dps_per_lsb", [0.01832, 0.03663, 0.07326])]
    codes = [int(x) for x in profile.get("gyro.range_code", [1, 2, 4])]
    return ranges, scales, codes


def range_code(range_dps: float, profile) -> int:
    ranges, _, codes = _gyro_table(profile)
    for r, c in zip(ranges, codes):
        if abs(r - float(range_dps)) < 1e-9:
            return c
    raise InputError(f"{profile.path}: gyro range {range_dps} °/s is not one of gyro.ranges_dps {ranges}")


def gyro_scale_dps_per_lsb(profile, range_dps: float | None = None) -> float:
    """Gyro scale for the configured range (profile ``gyro.range_dps`` unless given)."""
    rng = float(profile.get("gyro.range_dps", 300) if range_dps is None else range_dps)
    ranges, scales, _ = _gyro_table(profile)
    for r, s in zip(ranges, scales):
        if abs(r - rng) < 1e-9:
            return s
    raise InputError(f"{profile.path}: gyro range {rng} °/s is not one of gyro.ranges_dps {ranges}")


@dataclass(frozen=True)
class Scaling:
    """SI per LSB of each output, and the saturation limits in LSB (from the IMU profile)."""

    gyro_rps_per_lsb: float
    accel_mps2_per_lsb: float
    temp_c_per_lsb: float
    temp_offset_c: float
    supply_v_per_lsb: float
    aux_v_per_lsb: float
    gyro_sat_lsb: float  # |code| ≥ this is saturated
    accel_sat_lsb: float
    range_dps: float
    nominal_period_s: float  # 1 / sampling.rate_hz


_SCALING_CACHE: dict[tuple[int, float | None], tuple[weakref.ref, Scaling]] = {}


def scaling(profile, range_dps: float | None = None) -> Scaling:
    """The profile's scale factors for a gyro range (profile ``gyro.range_dps`` unless given).
    Cached per profile object, as the decoder asks for every batch."""
    key = (id(profile), range_dps)
    hit = _SCALING_CACHE.get(key)
    if hit is not None and hit[0]() is profile:
        return hit[1]
    sc = _scaling(profile, range_dps)
    if len(_SCALING_CACHE) > 64:
        _SCALING_CACHE.clear()
    _SCALING_CACHE[key] = (weakref.ref(profile), sc)
    return sc


def _scaling(profile, range_dps: float | None) -> Scaling:
    rng = float(profile.get("gyro.range_dps", 300) if range_dps is None else range_dps)
    g_dps = gyro_scale_dps_per_lsb(profile, rng)
    a_mg = float(profile.get("accel.scale_mg_per_lsb", 0.4672))
    full14 = (1 << 13) - 1  # 8191: the largest code a 14-bit two's-complement word holds
    # "Saturated" = at or within the margin of the measurement range (±range °/s, ±1.7 g), or of
    # the code limit, whichever is smaller: beyond the range the datasheet guarantees nothing.
    g_lim = min(rng / g_dps, full14) - float(profile.get("gyro.saturation_margin_lsb", 2))
    a_lim = min(float(profile.get("accel.range_g", 1.7)) * 1000.0 / a_mg, full14) - float(
        profile.get("accel.saturation_margin_lsb", 2))
    return Scaling(
        gyro_rps_per_lsb=math.radians(g_dps),
        accel_mps2_per_lsb=profile.si("accel.scale_mg_per_lsb", a_mg * 1e-3 * 9.80665),
        temp_c_per_lsb=float(profile.get("temperature.scale_c_per_lsb", 0.1453)),
        temp_offset_c=float(profile.get("temperature.offset_c", 25.0)),
        supply_v_per_lsb=profile.si("supply.scale_mv_per_lsb", 1.8315e-3),
        aux_v_per_lsb=profile.si("aux_adc.scale_mv_per_lsb", 0.6105e-3),
        gyro_sat_lsb=g_lim,
        accel_sat_lsb=a_lim,
        range_dps=rng,
        nominal_period_s=1.0 / float(profile.get("sampling.rate_hz", 819.2)),
    )


# --- decoding -------------------------------------------------------------------------------
@dataclass
class AdisFrame:
    """One data frame as received. ``offset`` is the byte offset of its sync in the stream fed
    to the decoder; ``lost_before`` the samples missing before it (sequence gap)."""

    offset: int
    raw: bytes
    seq: int
    clock_us_unwrapped: int
    words: np.ndarray  # (11,) uint16, SUPPLY_OUT … AUX_ADC, ND/EA bits included
    diag_stat: int
    host_time_s: float
    lost_before: int
    dt_us: float = math.nan  # bridge-clock interval to the previous frame (NaN for the first)
    repeated: bool = False  # same sequence number as the previous frame (a duplicate)
    restarted: bool = False  # first frame after a bridge restart or a reconnect: a gap of unknown size


@dataclass
class AdisStats:
    frames_ok: int = 0
    crc_errors: int = 0
    length_errors: int = 0  # sync followed by an unknown type or a wrong length
    resyncs: int = 0  # discarded runs (each a resynchronization)
    garbage_bytes: int = 0  # bytes in discarded runs
    samples_lost: int = 0  # from sequence gaps
    duplicates: int = 0
    restarts: int = 0  # bridge restarts, reconnects, stop/start (sequence continuity unknown)
    samples_lost_estimated: int = 0  # across restarts: gap × nominal rate, an estimate
    replies: int = 0
    bytes_in: int = 0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class AdisDecoder(DiscardingBuffer):
    """Incremental bridge-stream decoder.

    ``feed(data, host_time_s)`` returns the complete data frames in ``data`` (plus bytes left from
    earlier calls); read replies (type 0x02) go to :attr:`replies` as ``(address, value,
    host_time_s)``. Discarded byte runs are counted in :attr:`stats` and the last 1000 kept in
    :attr:`discards` (bounded so hours of a noisy line cannot grow memory).

    ``nominal_rate_hz`` (profile ``sampling.rate_hz``) is used only to unwrap a bridge-clock gap
    longer than a wrap (71.6 min) from the host clock.
    """

    def __init__(self, profile=None, nominal_rate_hz: float | None = None, max_discards: int = 1000):
        self.profile = profile
        if nominal_rate_hz is None:
            nominal_rate_hz = float(profile.get("sampling.rate_hz", 819.2)) if profile is not None else 819.2
        self.nominal_rate_hz = nominal_rate_hz
        super().__init__(max_discards)
        self.stats = AdisStats()
        self.replies: deque[tuple[int, int, float]] = deque(maxlen=256)
        self._prev_seq: int | None = None
        self._prev_clock_raw: int | None = None
        self._clock_unwrapped = 0
        self._prev_host: float = math.nan
        self._seen_frames = False
        self._last_clock_raw = 0

    def _count_run(self) -> None:  # a closed discarded run (ins.framing) is one resynchronization
        self.stats.resyncs += 1

    def reset_sequence(self) -> None:
        """Call after reopening the port or restarting the stream: the gap is unknown (not a
        wrap) and the bridge may have rebooted. The next frame is marked ``restarted`` (GAP flag);
        device time runs on with the bridge clock if it still agrees with the host clock, else it
        is bridged by the host clock. Nothing is added to ``samples_lost`` (the sequence says
        nothing across a restart); the estimate goes to ``samples_lost_estimated``."""
        self._prev_seq = None
        self._prev_clock_raw = None
        if self._buf:
            self._drop(len(self._buf), "port reopened")
        self._close_run()

    def mark(self) -> tuple:
        """Where the stream's continuity stands (the last frame's sequence, clocks and host time),
        for :meth:`forget_since`."""
        return (self._prev_seq, self._prev_clock_raw, self._clock_unwrapped, self._prev_host, self._seen_frames,
                self._last_clock_raw)

    def forget_since(self, mark: tuple) -> None:
        """The frames decoded since ``mark`` were dropped by the caller (read while configuring):
        the next frame's interval (``dt_us``, device time) runs from the last frame kept, so a gap
        they sat in is not hidden in frames nobody sees. Counters keep them."""
        (self._prev_seq, self._prev_clock_raw, self._clock_unwrapped, self._prev_host, self._seen_frames,
         self._last_clock_raw) = mark

    def feed(self, data: bytes, host_time_s: float = math.nan) -> list[AdisFrame]:
        self.stats.bytes_in += len(data)
        self._buf += data
        out: list[AdisFrame] = []
        buf = self._buf
        while True:
            i = buf.find(SYNC)
            if i < 0:
                # keep a trailing 0xA5: it may be the first half of the next sync
                keep = 1 if buf and buf[-1] == SYNC[0] else 0
                self._drop(len(buf) - keep, "no sync")
                break
            if i:
                self._drop(i, "no sync")
            if len(buf) < HEADER_LEN:
                break
            ftype, plen = buf[2], buf[3]
            if ftype not in BRIDGE_TO_HOST or PAYLOAD_LEN[ftype] != plen:
                self.stats.length_errors += 1
                self._drop(1, f"bad type 0x{ftype:02x}/length {plen}")
                continue
            n = HEADER_LEN + plen + CRC_LEN
            if len(buf) < n:
                break
            (crc_rx,) = struct.unpack_from("<H", buf, n - CRC_LEN)
            if crc16_ccitt_false(bytes(buf[2 : n - CRC_LEN])) != crc_rx:
                # skip only the sync's first byte: a real frame may start inside this one
                self.stats.crc_errors += 1
                self._drop(1, "bad CRC")
                continue
            self._close_run()
            raw = bytes(buf[:n])
            offset = self._buf_offset
            del buf[:n]
            self._buf_offset += n
            if ftype == TYPE_DATA:
                out.append(self._data_frame(offset, raw, host_time_s))
            else:
                addr, value = struct.unpack_from("<BH", raw, HEADER_LEN)
                self.stats.replies += 1
                self.replies.append((addr, value, host_time_s))
        return out

    def _data_frame(self, offset: int, raw: bytes, host_time_s: float) -> AdisFrame:
        vals = _DATA_STRUCT.unpack_from(raw, HEADER_LEN)
        seq, clock = vals[0], vals[1]
        words = np.array(vals[2:13], dtype=np.uint16)
        diag = vals[13]
        lost, repeated, dt_us, restarted, clock_runs_on = 0, False, math.nan, False, False
        host_dt = host_time_s - self._prev_host  # NaN until two host times are known
        if self._prev_seq is not None:
            d_clock = (clock - self._prev_clock_raw) % CLOCK_WRAP_US
            if math.isfinite(host_dt) and host_dt * 1e6 > CLOCK_WRAP_US / 2:
                # a silence longer than half a clock wrap: count the wraps from the host clock
                d_clock += CLOCK_WRAP_US * max(0, round((host_dt * 1e6 - d_clock) / CLOCK_WRAP_US))
            d_seq = (seq - self._prev_seq) % SEQ_WRAP
            expect = d_clock * 1e-6 * self.nominal_rate_hz  # samples the clock says went by
            if (math.isfinite(host_dt) and host_dt > 0 and d_clock * 1e-6 > host_dt + max(1.0, 0.01 * host_dt)) \
                    or (expect < SEQ_WRAP / 2 and d_seq > 1.5 * expect + 16):
                # the bridge clock ran ahead of the host by more than any USB latency, or the
                # sequence jumped far more than the clock: the bridge restarted (Arduino boards
                # reboot when the port opens), and its sequence and clock mean nothing
                restarted = True
            else:
                if d_seq == 0:
                    repeated = True
                    self.stats.duplicates += 1
                else:
                    lost = d_seq - 1
                    # the sequence counter wraps every 80 s at 819.2 /s: a longer gap is counted
                    # from the clock instead (nominal period), which the sequence then refines
                    if expect > SEQ_WRAP / 2:
                        lost += SEQ_WRAP * max(0, round((expect - d_seq) / SEQ_WRAP))
                self._clock_unwrapped += d_clock
                dt_us = float(d_clock)
        elif self._seen_frames:
            # after reset_sequence() (a reopened port, or a stop/start): if the bridge clock still
            # agrees with the host clock it is the same clock running on, which keeps device time
            # exact; otherwise the bridge rebooted
            restarted = True
            d_clock = (clock - self._last_clock_raw) % CLOCK_WRAP_US
            # (0.25 s: well above USB latency and a loaded host's read delays, far below any reboot)
            if math.isfinite(host_dt) and host_dt >= 0 and abs(d_clock * 1e-6 - host_dt) <= max(0.25, 0.01 * host_dt):
                self._clock_unwrapped += d_clock
                dt_us = float(d_clock)
                clock_runs_on = True
        else:
            self._clock_unwrapped = clock
        if restarted and not clock_runs_on:
            # keep device time continuous across the restart, bridged by the host clock
            if math.isfinite(host_dt) and host_dt > 0:
                dt_us = float(round(host_dt * 1e6))
            else:
                dt_us = 1e6 / self.nominal_rate_hz
            self._clock_unwrapped += int(dt_us)
        if restarted:
            # the samples missing across a restart are not known, only estimated from the gap
            # at the nominal rate: kept apart from samples_lost, which counts sequence gaps only
            self.stats.restarts += 1
            self.stats.samples_lost_estimated += max(0, round(dt_us * 1e-6 * self.nominal_rate_hz) - 1)
        self.stats.samples_lost += lost
        self._seen_frames = True
        self._prev_seq, self._prev_clock_raw = seq, clock
        self._last_clock_raw = clock
        if math.isfinite(host_time_s):
            self._prev_host = host_time_s
        self.stats.frames_ok += 1
        return AdisFrame(offset, raw, seq, self._clock_unwrapped, words, diag, host_time_s, lost, dt_us, repeated,
                         restarted)


# --- scaling to the data model --------------------------------------------------------------
def decode_words(words, profile, range_dps: float | None = None) -> dict[str, np.ndarray]:
    """Raw words (N, 11) → SI arrays: omega_rps (N,3), f_mps2 (N,3), temp_c (N,3), supply_v,
    aux_v, nd (all gyro/accel ND bits set), ea (any EA bit), saturated (N,)."""
    w = np.asarray(words, dtype=np.int64).reshape(-1, N_WORDS)
    sc = scaling(profile, range_dps)
    g = twos(w[:, W_GYRO], 14)
    a = twos(w[:, W_ACCEL], 14)
    sat = (np.abs(g) >= sc.gyro_sat_lsb).any(axis=1) | (np.abs(a) >= sc.accel_sat_lsb).any(axis=1)
    return {
        "omega_rps": g * sc.gyro_rps_per_lsb,
        "f_mps2": a * sc.accel_mps2_per_lsb,
        "temp_c": twos(w[:, W_TEMP], 12) * sc.temp_c_per_lsb + sc.temp_offset_c,
        "supply_v": (w[:, W_SUPPLY] & 0x0FFF) * sc.supply_v_per_lsb,
        "aux_v": (w[:, W_AUX] & 0x0FFF) * sc.aux_v_per_lsb,
        "nd": ((w[:, 1:7] & ND_BIT) != 0).all(axis=1),
        "ea": ((w & EA_BIT) != 0).any(axis=1),
        "saturated": sat,
    }


def frames_to_batch(frames: list[AdisFrame], profile, range_dps: float | None = None) -> ImuBatch:
    """Data frames → :class:`ImuBatch` in the IMU's own axes, SI.

    ``device_time_s`` (and, until the time base maps it, ``t_s``) is the unwrapped bridge clock;
    ``dt_s`` the clock interval to the previous frame (it spans a gap, so integrating it bridges
    lost samples), or the nominal period for a first frame. Flags: NEW_DATA when every gyro and
    accel word has ND; REPEATED when ND is clear (a stale re-read) or the sequence repeats;
    ALARM on any EA bit or a nonzero DIAG_STAT; SATURATED at the range (or on DIAG_STAT
    over-range); GAP_BEFORE after lost samples or a restart/reconnect.
    """
    if not frames:
        return ImuBatch.empty()
    n = len(frames)
    # words and DIAG_STAT straight from the frames' bytes (little-endian u16 at offsets 10…33)
    raw = np.frombuffer(b"".join(f.raw for f in frames), dtype=np.uint8).reshape(n, DATA_FRAME_LEN)
    u16 = raw[:, 10:34].copy().view("<u2")
    d = decode_words(u16[:, :N_WORDS], profile, range_dps)
    diag = u16[:, N_WORDS].astype(np.int64)
    meta = np.array([(f.clock_us_unwrapped, f.dt_us, f.seq, f.repeated, f.lost_before > 0 or f.restarted)
                     for f in frames], dtype=np.float64)
    t_dev = meta[:, 0] * 1e-6
    dt = meta[:, 1] * 1e-6
    dt[~np.isfinite(dt)] = scaling(profile, range_dps).nominal_period_s
    flags = np.zeros(n, dtype=np.uint16)
    flags[d["nd"]] |= FLAG_NEW_DATA
    flags[~d["nd"] | (meta[:, 3] != 0)] |= FLAG_REPEATED
    flags[d["ea"] | (diag != 0)] |= FLAG_ALARM
    flags[d["saturated"] | ((diag & DIAG_OVERRANGE) != 0)] |= FLAG_SATURATED
    flags[meta[:, 4] != 0] |= FLAG_GAP_BEFORE
    seq = meta[:, 2].astype(np.int64)
    return ImuBatch(
        t_s=t_dev.copy(),
        dt_s=dt,
        omega_ib_b_rps=d["omega_rps"],
        f_ib_b_mps2=d["f_mps2"],
        device_time_s=t_dev,
        seq=seq,
        temp_c=d["temp_c"],
        flags=flags,
    )


def counts_from_si(omega_rps, f_mps2, temp_c=25.0, profile=None, range_dps: float | None = None,
                   supply_v: float = 5.0, aux_v: float = 0.0, nd: bool = True, ea: bool = False) -> np.ndarray:
    """SI → raw words, the inverse of :func:`decode_words` (rounded to the LSB, clipped to the
    14-bit code range, ND set unless told otherwise). Shapes: (3,) → (11,), (N,3) → (N,11)."""
    if profile is None:
        raise InputError("counts_from_si needs the IMU profile (scale factors)")
    sc = scaling(profile, range_dps)
    om = np.asarray(omega_rps, dtype=float)
    single = om.ndim == 1
    om = om.reshape(-1, 3)
    f = np.asarray(f_mps2, dtype=float).reshape(-1, 3)
    n = len(om)
    t = np.broadcast_to(np.asarray(temp_c, dtype=float), (n, 3)) if np.ndim(temp_c) else np.full((n, 3), float(temp_c))
    lim14 = (-(1 << 13), (1 << 13) - 1)
    lim12 = (-(1 << 11), (1 << 11) - 1)
    w = np.zeros((n, N_WORDS), dtype=np.int64)
    q = lambda x, lo, hi: np.clip(np.rint(np.nan_to_num(x)), lo, hi).astype(np.int64)  # noqa: E731
    w[:, W_SUPPLY] = q(supply_v / sc.supply_v_per_lsb, 0, 4095)
    w[:, W_GYRO] = q(om / sc.gyro_rps_per_lsb, *lim14) & 0x3FFF
    w[:, W_ACCEL] = q(f / sc.accel_mps2_per_lsb, *lim14) & 0x3FFF
    w[:, W_TEMP] = q((t - sc.temp_offset_c) / sc.temp_c_per_lsb, *lim12) & 0x0FFF
    w[:, W_AUX] = q(aux_v / sc.aux_v_per_lsb, 0, 4095)
    if nd:
        w |= ND_BIT
    if ea:
        w |= EA_BIT
    w = w.astype(np.uint16)
    return w[0] if single else w


# --- the bridge over a serial port ------------------------------------------------------------
class AdisBridge:
    """Configure and stream an ADIS16354 bridge on an open pyserial-like port (``read``,
    ``write``, ``in_waiting`` optional). Data frames that arrive while configuring are kept in
    :attr:`pending` and returned first by :meth:`read_frames`, stamped with ``stamp()`` (the
    caller's host clock: the decoder's intervals across a restart come from those stamps)."""

    def __init__(self, serial_port, profile, decoder: AdisDecoder | None = None, clock=time.monotonic,
                 stamp=time.time):
        self.port = serial_port
        self.profile = profile
        self.decoder = decoder or AdisDecoder(profile)
        self.clock = clock
        self.stamp = stamp
        self.pending: list[AdisFrame] = []
        self.range_dps = float(profile.get("gyro.range_dps", 300))
        self.name = getattr(serial_port, "port", None) or getattr(serial_port, "name", "ADIS bridge")

    def _write(self, data: bytes) -> None:
        try:
            self.port.write(data)
            if hasattr(self.port, "flush"):
                self.port.flush()
        except Exception as e:  # serial.SerialException, OSError, a closed port's TypeError
            raise DeviceError(f"{self.name}: write to the ADIS bridge failed ({e})") from None

    def _pump(self) -> None:
        try:
            n = getattr(self.port, "in_waiting", 0) or 1
            data = self.port.read(max(1, min(int(n), 4096)))
        except Exception as e:
            raise DeviceError(f"{self.name}: read from the ADIS bridge failed ({e})") from None
        if data:
            self.pending += self.decoder.feed(data, self.stamp())

    def read_register(self, address: int, timeout_s: float = 0.5, retries: int = 2) -> int:
        """Send a read command and wait for its reply (type 0x02) for ``timeout_s``; retry."""
        for _ in range(retries + 1):
            self.decoder.replies.clear()
            self._write(encode_read(address))
            t_end = self.clock() + timeout_s
            while self.clock() < t_end:
                self._pump()
                while self.decoder.replies:
                    addr, value, _ = self.decoder.replies.popleft()
                    if addr == address:
                        return value
        raise DeviceError(f"{self.name}: no answer from the ADIS bridge reading register 0x{address:02x} "
                          f"within {timeout_s:g} s ({retries + 1} tries): is it the bridge, at the right baud?")

    def write_register(self, address: int, value: int) -> None:
        self._write(encode_write(address, value))

    def configure(self, range_dps: float | None = None, smpl_prd: int | None = None,
                  sens_avg: int | None = None, timeout_s: float = 0.5) -> dict:
        """Write range, SMPL_PRD and SENS_AVG, read both registers back and raise
        :class:`DeviceError` on a mismatch. ``smpl_prd`` is the register value (bit 7 base, bits
        6:0 N_s); ``sens_avg`` the filter taps (2^M). Defaults come from the profile. Returns
        ``{"range_dps", "smpl_prd", "sens_avg_reg", "taps", "rate_hz"}``."""
        p = self.profile
        rng = float(p.get("gyro.range_dps", 300) if range_dps is None else range_dps)
        if smpl_prd is None:
            smpl_prd = int(p.get("sampling.smpl_prd_code", smpl_prd_for_rate(float(p.get("sampling.rate_hz", 819.2)), p)))
        taps = int(p.get("sampling.sens_avg_taps_count", 16) if sens_avg is None else sens_avg)
        if not 0 <= int(smpl_prd) <= 0xFF:
            raise InputError(f"SMPL_PRD must be 0…255, got {smpl_prd}")
        sens = sens_avg_value(rng, taps, p)
        self._write(encode_command(CMD_STOP))
        self.write_register(REG_SMPL_PRD, int(smpl_prd))
        self.write_register(REG_SENS_AVG, sens)
        got_prd = self.read_register(REG_SMPL_PRD, timeout_s) & 0xFF
        got_sens = self.read_register(REG_SENS_AVG, timeout_s) & 0x0707
        if got_prd != int(smpl_prd) or got_sens != sens:
            raise DeviceError(
                f"{self.name}: ADIS configuration did not stick: wrote SMPL_PRD=0x{int(smpl_prd):02x} "
                f"SENS_AVG=0x{sens:04x}, read back 0x{got_prd:02x} and 0x{got_sens:04x}")
        self.range_dps = rng
        return {"range_dps": rng, "smpl_prd": int(smpl_prd), "sens_avg_reg": sens, "taps": taps,
                "rate_hz": smpl_prd_rate_hz(int(smpl_prd), p)}

    def start(self) -> None:
        """Resume streaming. The bridge's sequence counts every data-ready edge, also those
        while stopped, so the decoder is told the stream restarts (no false loss)."""
        self.decoder.reset_sequence()
        self._write(encode_command(CMD_START))

    def stop(self) -> None:
        self._write(encode_command(CMD_STOP))

    def read_frames(self) -> list[AdisFrame]:
        """Frames kept while configuring, then whatever one read of the port completes."""
        self._pump()
        out, self.pending = self.pending, []
        return out

    def to_batch(self, frames: list[AdisFrame]) -> ImuBatch:
        return frames_to_batch(frames, self.profile, self.range_dps)
