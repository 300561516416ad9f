"""Stream the /imu samples of a log of any size with bounded memory.

:func:`stream_imu` yields full ImuBatch chunks; :func:`stream_imu_columns` only the times and
the six channels, channel-major (what ``ins-allan`` spools), from a second compiled extractor.

:class:`ins.log.LogReader` holds a whole file in memory, which is right for drives and wrong for
a 24 h static recording (8.64 M samples ≈ 3.9 GB of MCAP). :func:`stream_imu` reads the file in
windows, walks the records of each window (and of each chunk, decompressed one at a time) with
the same compiled walker, and yields ImuBatch chunks: peak memory is one window plus one chunk of
samples. A damaged tail ends the stream with a warning naming the byte offset.
"""
from __future__ import annotations

import struct
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numba
import numpy as np

from gnss.gpstime import log_ns_to_gps_s
from ins.errors import InputError
from ins.log import schemas as S
from ins.log.records import (FOOTER_RECORD, MAGIC, MESSAGE_CHANNEL_ID, MESSAGE_HEADER, OP_CHANNEL, OP_CHUNK,
                             OP_DATA_END, OP_FOOTER, OP_MESSAGE, OP_STATISTICS, RECORD_PREFIX,
                             STATISTICS_CHANNEL_COUNTS, channel_topic, chunk_records, record_at, walk_records)
from ins.types import ImuBatch

_WINDOW = 8 << 20
_RESERVE = 1 << 20  # room before a window for the record cut off at the end of the previous one
_ROWS = 65536  # samples per extraction buffer (7.5 MB for both topics)
#: Byte layout of one extracted /imu row (56 B = 7 × f8): stamp sec i4 + nsec u4, ω (3 f8), f (3 f8).
_IMU_ROW = 56
#: One extracted /imu/meta row, padded to 64 B = 8 × f8 so it can be viewed as numbers in place:
#: t_gps_s, dt_s, device_time_s (f8), seq (i8), temp_c (3 f8), flags (u2) + 6 pad bytes.
_META_ROW = 64


@numba.njit(nogil=True, cache=True, inline="always")
def _message_at(b, o, end, lut):  # pragma: no cover - compiled
    """One step of the record walk of :func:`_extract` and :func:`_extract_cols` (inlined into
    both, so the walk stays one compiled loop): the record at ``b[o]``, ``o + RECORD_PREFIX <= end``.

    Returns (status, kind, p, pl, next_o). status -1: a message record; ``kind`` is
    ``lut[channel_id]`` (0 when the record is too short for a Message header), its payload is
    ``b[p:p + pl]`` and the next record starts at ``next_o``. status 0: the record is cut off at
    ``end`` (or its length is impossible); 1: not a message record.
    """
    op, body, ln = record_at(b, o, end)
    if ln < 0:
        return 0, 0, o, 0, o
    if op != OP_MESSAGE:
        return 1, 0, o, 0, o
    if ln < MESSAGE_HEADER:  # shorter than a Message header: skip it
        return -1, 0, body, 0, body + ln
    c = body + MESSAGE_CHANNEL_ID
    kind = lut[np.int64(b[c]) | (np.int64(b[c + 1]) << 8)]
    return -1, kind, body + MESSAGE_HEADER, ln - MESSAGE_HEADER, body + ln


@numba.njit(nogil=True, cache=True, inline="always")
def _next_row(b, o, end, lut, n_imu, cap_i, n_meta, cap_m):  # pragma: no cover - compiled
    """The extractors' step: :func:`_message_at`, and for an /imu (kind 1) or /imu/meta
    (kind 2) message whether its row fits. Statuses as :func:`_extract` returns them (0 also
    when no record starts before ``end``; -1: go on, copy the row of ``kind`` if any)."""
    if o + RECORD_PREFIX > end:
        return 0, 0, o, 0, o
    st, kind, p, pl, nxt = _message_at(b, o, end, lut)
    if st < 0 and kind == 1:
        if n_imu == cap_i:
            st = 2
        elif pl < S.IMU_MIN_PAYLOAD:
            st = 3
    elif st < 0 and kind == 2:
        if n_meta == cap_m:
            st = 2
        elif pl < S.IMU_META_MIN_PAYLOAD:
            st = 3
    return st, kind, p, pl, nxt


@numba.njit(nogil=True, cache=True, inline="always")
def _imu_row(b, p, pl, row):  # pragma: no cover - compiled
    """The /imu payload ``b[p:p + pl]`` as one :data:`_IMU_ROW` row of bytes: the header stamp
    (sec i32, nanosec u32), ω (3 f8), f (3 f8) (offsets: :mod:`ins.log.schemas`)."""
    for j in range(8):
        row[j] = b[p + S.IMU_STAMP + j]
    q = p + pl - S.IMU_OMEGA_FROM_END
    for j in range(24):
        row[8 + j] = b[q + j]
    q = p + pl - S.IMU_F_FROM_END
    for j in range(24):
        row[32 + j] = b[q + j]


@numba.njit(nogil=True, cache=True)
def _extract(b, o, end, lut, imu, n_imu, meta, n_meta):  # pragma: no cover - compiled
    """Walk records of b[o:end] and copy the /imu and /imu/meta fields the stream needs straight
    into the row buffers ``imu`` / ``meta`` (one pass, no per-record Python).

    ``lut[channel_id]``: 1 = /imu, 2 = /imu/meta, 0 = other. Returns (offset, n_imu, n_meta,
    status): 0 = reached ``end`` or a record cut off there, 1 = stopped at a non-message record
    (the caller decodes it and resumes after it), 2 = a row buffer is full, 3 = a message of an
    IMU channel too short for its type (offset points at it).
    """
    while True:
        st, kind, p, pl, nxt = _next_row(b, o, end, lut, n_imu, imu.shape[0], n_meta, meta.shape[0])
        if st >= 0:
            return o, n_imu, n_meta, st
        if kind == 1:
            _imu_row(b, p, pl, imu[n_imu])
            n_imu += 1
        elif kind == 2:
            q = p + pl - S.IMU_META_TAIL
            for j in range(S.IMU_META_TAIL):
                meta[n_meta, j] = b[q + j]
            n_meta += 1
        o = nxt


def count_imu(path: str | Path) -> int:
    """Number of /imu samples: from the summary's Statistics record of a finished log (no pass
    over the data), else one streaming pass without decoding (a cut or unfinished log)."""
    n = _count_from_summary(path, "/imu")
    if n is not None:
        return n
    return sum(len(b) for b in stream_imu(path, chunk_size=1 << 20, decode=False))


def _count_from_summary(path: str | Path, topic: str) -> int | None:
    """Message count of ``topic`` from the summary section (Footer → Channel + Statistics
    records, MCAP spec), or None when the file has no usable summary."""
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            size = f.tell()
            m = len(MAGIC)
            if size < m + FOOTER_RECORD + m:
                return None
            f.seek(size - m - FOOTER_RECORD)
            tail = f.read(FOOTER_RECORD + m)
            if tail[-m:] != MAGIC or tail[0] != OP_FOOTER:
                return None
            summary_start, _, _ = struct.unpack_from("<QQI", tail, RECORD_PREFIX)
            if summary_start == 0 or summary_start >= size:
                return None
            f.seek(summary_start)
            summ = np.frombuffer(f.read(size - m - FOOTER_RECORD - summary_start), np.uint8)
        ops, offs, lens, _ = walk_records(summ, 0, len(summ))
        ids, counts = set(), {}
        for op, o, ln in zip(ops.tolist(), offs.tolist(), lens.tolist()):
            body = memoryview(summ[o:o + ln])
            if op == OP_CHANNEL:
                cid, _, t, _ = channel_topic(body)
                if t == topic:
                    ids.add(cid)
            elif op == OP_STATISTICS:
                k = STATISTICS_CHANNEL_COUNTS
                (mlen,) = struct.unpack_from("<I", body, k)
                k += 4
                for j in range(mlen // 10):
                    cid, c = struct.unpack_from("<HQ", body, k + 10 * j)
                    counts[cid] = c
        if not counts:
            return None
        return int(sum(counts.get(c, 0) for c in ids))
    except (OSError, struct.error, ValueError):
        return None


def _open(p: Path):
    try:
        f = open(p, "rb")
    except OSError as e:
        raise InputError(f"{p}: cannot read log ({e.strerror})") from None
    if f.read(8) != MAGIC:
        f.close()
        raise InputError(f"{p}: not an MCAP file (no magic bytes)")
    return f


def _walk_file(p: Path, f, lut: np.ndarray, extract, full) -> Iterator[None]:
    """Drive a compiled extractor over the file ``f`` (positioned after the magic), window by
    window, and over each chunk; yield after each window so the caller can emit.

    ``extract(seg, o, end) -> (o, status)`` is a closure over the caller's buffers (statuses of
    :func:`_extract`); ``full()`` is called when a buffer is full, to empty it. Channel records
    set ``lut`` (1 /imu, 2 /imu/meta). A damaged tail warns with its byte offset and ends the walk.
    """
    done = False

    def records(seg: np.ndarray, start: int, end: int, base) -> int:
        nonlocal done
        o = start
        while True:
            o, st = extract(seg, o, end)
            if st == 0:
                return o
            if st == 2:
                full()
                continue
            if st == 3:
                where = f"byte {base + o}" if base is not None else "a chunk"
                raise InputError(f"{p}: log damaged at {where}: an /imu or /imu/meta message too short for its type")
            op = int(seg[o])
            (ln,) = struct.unpack_from("<Q", seg, o + 1)
            body = memoryview(seg[o + RECORD_PREFIX:o + RECORD_PREFIX + ln])
            if op == OP_CHANNEL:
                cid, _, topic, _ = channel_topic(body)
                lut[cid] = 1 if topic == "/imu" else 2 if topic == "/imu/meta" else 0
            elif op == OP_CHUNK:
                inner = chunk_records(body)
                records(inner, 0, len(inner), None)
            elif op in (OP_DATA_END, OP_FOOTER):
                done = True
                return o
            o += RECORD_PREFIX + ln

    # Two window buffers: a thread reads the next window into one (readinto releases the GIL)
    # while the extractor (nogil) walks the other, so reading and decoding overlap on two cores.
    # Each buffer keeps _RESERVE bytes in front for the record cut off at the end of the previous
    # window, which moves there (a record longer than that, e.g. a big chunk, is joined by copy).
    bufs = [np.empty(_RESERVE + _WINDOW, np.uint8) for _ in range(2)]
    tail = np.zeros(0, np.uint8)
    file_off = 8  # file offset of tail[0]
    cur = 0
    try:
        with ThreadPoolExecutor(1) as pool:
            fut = pool.submit(f.readinto, memoryview(bufs[0])[_RESERVE:])
            while not done:
                got = fut.result()
                buf = bufs[cur]
                T = len(tail)
                if T <= _RESERVE:
                    buf[_RESERVE - T:_RESERVE] = tail
                    seg, start = buf, _RESERVE - T
                else:
                    seg, start = np.concatenate([tail, buf[_RESERVE:_RESERVE + got]]), 0
                end = start + T + got
                more = got > 0
                if end == start:
                    break
                if more:
                    fut = pool.submit(f.readinto, memoryview(bufs[1 - cur])[_RESERVE:])
                stop = records(seg, start, end, file_off - start)
                if not more and stop < end and not done:
                    warnings.warn(f"{p}: log damaged at byte {file_off + stop - start}: record cut off; "
                                  f"streamed every complete sample before it")
                    break
                if not more:
                    if not done:
                        warnings.warn(f"{p}: log ends without a DataEnd/Footer record (recording was not finished)")
                    break
                file_off += stop - start
                tail = seg[stop:end].copy()
                cur = 1 - cur
                yield
            fut.cancel()
    finally:
        records = None  # noqa: F841 - the recursive closure is a cycle that would keep the caller's buffers


def stream_imu(path: str | Path, chunk_size: int = 65536, *, decode: bool = True) -> Iterator[ImuBatch]:
    """Yield the log's /imu samples (joined with /imu/meta) in batches of about ``chunk_size``."""
    p = Path(path)
    with _open(p) as f:
        lut = np.zeros(1 << 16, np.uint8)  # channel id → 1 /imu, 2 /imu/meta
        rows_imu = np.empty((_ROWS, _IMU_ROW), np.uint8)
        rows_meta = np.zeros((_ROWS, _META_ROW), np.uint8)
        acc_imu: list[np.ndarray] = []  # extracted /imu rows (n, 56)
        acc_meta: list[np.ndarray] = []  # /imu/meta rows (n, 64)
        n_imu = n_meta = 0  # rows in the accumulators
        k = [0, 0]  # rows in the extraction buffers (imu, meta)

        def extract(seg, o, end):
            o, k[0], k[1], st = _extract(seg, o, end, lut, rows_imu, k[0], rows_meta, k[1])
            return o, st

        def flush() -> None:
            nonlocal n_imu, n_meta
            if k[0]:
                acc_imu.append(rows_imu[:k[0]].copy())
                n_imu += k[0]
            if k[1]:
                acc_meta.append(rows_meta[:k[1]].copy())
                n_meta += k[1]
            k[0] = k[1] = 0

        def emit(final: bool):
            nonlocal acc_imu, acc_meta, n_imu, n_meta
            if not acc_imu:
                return None
            has_meta = bool((lut == 2).any())
            w = acc_imu[0] if len(acc_imu) == 1 else np.concatenate(acc_imu)
            if acc_meta:
                mt = acc_meta[0] if len(acc_meta) == 1 else np.concatenate(acc_meta)
            else:
                mt = np.zeros((0, _META_ROW), np.uint8)
            n = len(w) if (final or not has_meta) else min(len(w), len(mt))
            n = min(n, chunk_size)
            if n == 0:
                return None
            acc_imu = [w[n:]] if n < len(w) else []
            acc_meta = [mt[n:]] if n < len(mt) else []
            n_imu -= n
            n_meta -= min(n, len(mt))
            if not decode:
                return _Count(n)
            w = w[:n]
            v = w.view("<f8")  # (n, 7): stamp, ω, f
            om, fb = v[:, 1:4].copy(), v[:, 4:7].copy()
            if len(mt) >= n:
                mt = mt[:n]
                mf = mt.view("<f8")  # (n, 8): t, dt, device time, seq, temp ×3, flags
                return ImuBatch(t_s=mf[:, 0].copy(), dt_s=mf[:, 1].copy(), omega_ib_b_rps=om, f_ib_b_mps2=fb,
                                device_time_s=mf[:, 2].copy(), seq=mt.view("<i8")[:, 3].copy(),
                                temp_c=mf[:, 4:7].copy(), flags=mt.view("<u2")[:, 28].copy())
            ns = w.view("<i4")[:, 0].astype(np.int64) * 1_000_000_000 + w.view("<u4")[:, 1].astype(np.int64)
            return ImuBatch.from_rates(log_ns_to_gps_s(ns), om, fb)  # no /imu/meta: another tool's bag, ROS time

        for _ in _walk_file(p, f, lut, extract, flush):
            flush()
            has_meta = bool((lut == 2).any())
            while min(n_imu, n_meta if has_meta else n_imu) >= chunk_size:
                b = emit(False)
                if b is None:
                    break
                yield b
        flush()
        while True:
            b = emit(True)
            if b is None:
                break
            yield b


@dataclass
class ImuColumns:
    """/imu samples column-major, for the Allan analysis: ``y`` (6, N) = ω (rad/s), f (m/s²) in
    the IMU's axes, one contiguous row per channel; ``t_s`` GPS s; ``dt_s`` interval (s)."""

    t_s: np.ndarray
    dt_s: np.ndarray
    y: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def omega_ib_b_rps(self) -> np.ndarray:
        return self.y[0:3].T

    @property
    def f_ib_b_mps2(self) -> np.ndarray:
        return self.y[3:6].T


def stream_imu_columns(path: str | Path, chunk_size: int = 262144) -> Iterator[ImuColumns]:
    """The times and six channels of :func:`stream_imu`, the same values and batches, written by
    the compiled extractor straight into per-channel arrays (no row gathering, no decode copies,
    the meta fields other than t and dt skipped): what ``ins-allan`` spools from a 24 h log."""
    p = Path(path)
    C = int(chunk_size)
    cap = C + 4096  # slack: /imu may run ahead of its /imu/meta by a few messages

    def fresh():
        return np.empty(cap, np.int64), np.empty((6, cap)), np.empty(cap), np.empty(cap)

    with _open(p) as f:
        lut = np.zeros(1 << 16, np.uint8)
        ns, y, t, dt = fresh()
        k = [0, 0]

        def extract(seg, o, end):
            o, k[0], k[1], st = _extract_cols(seg, o, end, lut, ns, y, k[0], t, dt, k[1])
            return o, st

        def take(n: int) -> ImuColumns:
            """The first n samples as a batch; the rest moves to fresh buffers."""
            nonlocal ns, y, t, dt
            ki, km = k
            if km >= n:
                tt, dd = t[:n], dt[:n]
            else:  # no meta for these samples: times from the header stamps (as stream_imu)
                b = ImuBatch.from_rates(log_ns_to_gps_s(ns[:n]), np.zeros((n, 3)),
                                        np.zeros((n, 3)))
                tt, dd = b.t_s, b.dt_s
            out = ImuColumns(tt, dd, y[:, :n])
            ns2, y2, t2, dt2 = fresh()
            ns2[:ki - n], y2[:, :ki - n] = ns[n:ki], y[:, n:ki]
            m = max(km - n, 0)
            t2[:m], dt2[:m] = t[n:n + m], dt[n:n + m]
            ns, y, t, dt = ns2, y2, t2, dt2
            k[0], k[1] = ki - n, m
            return out

        def ready() -> bool:
            return k[0] >= C and (k[1] >= C or not (lut == 2).any())

        out: list[ImuColumns] = []

        def full() -> None:
            # a buffer is full: emit what is complete; a topic missing for > 4096 samples
            # (a damaged log) emits with header-stamp times, as stream_imu does at its end
            if k[0] == 0:
                raise InputError(f"{p}: more than {cap} /imu/meta messages without their /imu samples: "
                                 f"not an IMU log of this project's layout")
            out.append(take(min(k[0], C)))

        for _ in _walk_file(p, f, lut, extract, full):
            while ready():
                out.append(take(C))
            yield from out
            out.clear()
        yield from out
        while k[0]:
            yield take(min(k[0], C))


class _Count:
    """Length-only stand-in used by :func:`count_imu` (no decoding)."""

    def __init__(self, n: int):
        self.n = n

    def __len__(self) -> int:
        return self.n


@numba.njit(nogil=True, cache=True)
def _extract_cols(b, o, end, lut, ns, y, k_imu, t, dt, k_meta):  # pragma: no cover - compiled
    """Like :func:`_extract`, but writes the numbers themselves, column-major: stamp ns[k] (ns),
    y[0:3, k] ω (rad/s), y[3:6, k] f (m/s²) of each /imu message, and t[k], dt[k] (s) of each
    /imu/meta message, skipping the rest of the meta (the Allan analysis needs only the times).

    Fields are unaligned in the file: their bytes are copied into an aligned scratch row that
    is viewed as numbers once (LLVM turns the fixed-length copies into wide moves); faster than
    a ``.view`` of each slice or assembling words from bytes. Releases the GIL.
    """
    sc = np.empty(64, np.uint8)
    f8 = sc.view(np.float64)
    i4 = sc.view(np.int32)
    u4 = sc.view(np.uint32)
    while True:
        st, kind, p, pl, nxt = _next_row(b, o, end, lut, k_imu, ns.shape[0], k_meta, t.shape[0])
        if st >= 0:
            return o, k_imu, k_meta, st
        if kind == 1:
            _imu_row(b, p, pl, sc)  # stamp: sec i32, nsec u32; then ω, f
            ns[k_imu] = np.int64(i4[0]) * 1_000_000_000 + np.int64(u4[1])
            for c in range(6):
                y[c, k_imu] = f8[1 + c]
            k_imu += 1
        elif kind == 2:
            q = p + pl - S.IMU_META_TAIL  # fixed tail: t_gps_s, dt_s, ...
            for i in range(16):
                sc[i] = b[q + i]
            t[k_meta] = f8[0]
            dt[k_meta] = f8[1]
            k_meta += 1
        o = nxt
