"""Stream the /imu samples of a log of any size with bounded memory.

:class:`ins.log.LogReader` holds a whole file in memory, which is right for drives and wrong for
a 24 h static recording (8.64 M samples ≈ 3.9 GB of MCAP). :func:`stream_imu` reads the file in
windows, walks the records of each window (and of each chunk, decompressed one at a time) with
the same compiled walker, and yields ImuBatch chunks: peak memory is one window plus one chunk of
samples. A damaged tail ends the stream with a warning naming the byte offset.
"""
from __future__ import annotations

import struct
import warnings
from pathlib import Path
from typing import Iterator

import numpy as np

from gnss.gpstime import GPS_UNIX_OFFSET_S
from ins.errors import InputError
from ins.log.cdr import ImuCodec, ImuMetaCodec
from ins.log.scan import (MAGIC, OP_CHANNEL, OP_CHUNK, OP_DATA_END, OP_FOOTER, OP_MESSAGE, _decompress, _str,
                          _u16_at, _walk, gather_cols)
from ins.types import ImuBatch

_WINDOW = 16 << 20
_IMU_COLS = ImuCodec.COLS.astype(np.int64)
_META_COLS = np.arange(-58, 0, dtype=np.int64)  # the fixed-size tail after the header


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
            if size < 8 + 29 + 8:
                return None
            f.seek(size - 8 - 29)
            tail = f.read(29 + 8)
            if tail[-8:] != MAGIC or tail[0] != OP_FOOTER:
                return None
            summary_start, _, _ = struct.unpack_from("<QQI", tail, 9)
            if summary_start == 0 or summary_start >= size:
                return None
            f.seek(summary_start)
            summ = np.frombuffer(f.read(size - 8 - 29 - summary_start), np.uint8)
        ops, offs, lens, _ = _walk(summ, 0, len(summ))
        ids, counts = set(), {}
        for op, o, ln in zip(ops.tolist(), offs.tolist(), lens.tolist()):
            body = memoryview(summ[o:o + ln])
            if op == OP_CHANNEL:
                cid, _ = struct.unpack_from("<HH", body, 0)
                t, _ = _str(body, 4)
                if t == topic:
                    ids.add(cid)
            elif op == 0x0B:  # Statistics
                k = 8 + 2 + 4 + 4 + 4 + 4 + 8 + 8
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


def stream_imu(path: str | Path, chunk_size: int = 65536, *, decode: bool = True) -> Iterator[ImuBatch]:
    """Yield the log's /imu samples (joined with /imu/meta) in batches of about ``chunk_size``."""
    p = Path(path)
    try:
        f = open(p, "rb")
    except OSError as e:
        raise InputError(f"{p}: cannot read log ({e.strerror})") from None
    with f:
        if f.read(8) != MAGIC:
            raise InputError(f"{p}: not an MCAP file (no magic bytes)")
        ch_imu: set[int] = set()
        ch_meta: set[int] = set()
        acc_imu: list[np.ndarray] = []  # gathered /imu columns (n, 56)
        acc_meta: list[np.ndarray] = []  # /imu/meta tails (n, 58)
        n_imu = n_meta = 0
        pending = b""
        file_off = 8  # file offset of pending[0]
        done = False

        def take(seg: np.ndarray, ops, offs, lens) -> None:
            nonlocal n_imu, n_meta
            m = ops == OP_MESSAGE
            if not np.any(m):
                return
            o, ln = offs[m], lens[m]
            cid = _u16_at(seg, o)
            o = o.astype(np.int64)
            ln = ln.astype(np.int64)
            for ids, acc, cols, kind in ((ch_imu, acc_imu, _IMU_COLS, "imu"), (ch_meta, acc_meta, _META_COLS, "meta")):
                if not ids:
                    continue
                sel = np.isin(cid, list(ids))
                if not np.any(sel):
                    continue
                po, pl = o[sel] + 22, ln[sel] - 22
                rows = gather_cols(seg, po, pl, cols)
                if kind == "imu":
                    n_imu += len(rows)
                else:
                    n_meta += len(rows)
                acc.append(rows)

        def records(seg: np.ndarray, start: int, end: int):
            """Walk seg[start:end]; handle channel/chunk records; return the stop offset."""
            nonlocal done
            ops, offs, lens, stop = _walk(seg, start, end)
            for j in np.nonzero(ops != OP_MESSAGE)[0]:
                op = int(ops[j])
                body = memoryview(seg[int(offs[j]):int(offs[j]) + int(lens[j])])
                if op == OP_CHANNEL:
                    cid, _ = struct.unpack_from("<HH", body, 0)
                    topic, _ = _str(body, 4)
                    (ch_imu if topic == "/imu" else ch_meta if topic == "/imu/meta" else set()).add(cid)
                elif op == OP_CHUNK:
                    _, _, usize, _ = struct.unpack_from("<QQQI", body, 0)
                    comp, o = _str(body, 28)
                    (rl,) = struct.unpack_from("<Q", body, o)
                    inner = np.frombuffer(_decompress(comp, bytes(body[o + 8:o + 8 + rl]), usize), np.uint8)
                    records(inner, 0, len(inner))
                elif op in (OP_DATA_END, OP_FOOTER):
                    done = True
                    stop = int(offs[j]) - 9
                    ops, offs, lens = ops[:j], offs[:j], lens[:j]
                    break
            take(seg, ops, offs, lens)
            return stop

        def emit(final: bool):
            nonlocal acc_imu, acc_meta, n_imu, n_meta
            if not acc_imu:
                return None
            w = np.concatenate(acc_imu)
            mt = np.concatenate(acc_meta) if acc_meta else np.zeros((0, 58), np.uint8)
            n = len(w) if (final or not ch_meta) else min(len(w), len(mt))
            n = min(n, chunk_size)
            if n == 0:
                return None
            acc_imu = [w[n:]] if n < len(w) else []
            acc_meta = [mt[n:]] if n < len(mt) else []
            n_imu -= n
            n_meta -= min(n, len(mt))
            if not decode:
                return ImuBatch.empty() if n == 0 else _Count(n)
            ns, om, fb = ImuCodec.decode_cols(w[:n])
            t = ns.astype(np.float64) * 1e-9 - GPS_UNIX_OFFSET_S
            if len(mt) >= n:
                tm, dt, dev, seq, temp, flags = ImuMetaCodec.decode_rows(mt[:n])
                return ImuBatch(t_s=tm, dt_s=dt, omega_ib_b_rps=om, f_ib_b_mps2=fb, device_time_s=dev, seq=seq,
                                temp_c=temp, flags=flags)
            return ImuBatch.from_rates(t, om, fb)

        while not done:
            more = f.read(_WINDOW)
            if not more and not pending:
                break
            buf = pending + more
            seg = np.frombuffer(buf, np.uint8)
            stop = records(seg, 0, len(seg))
            if not more and stop < len(seg) and not done:
                warnings.warn(f"{p}: log damaged at byte {file_off + stop}: record cut off; "
                              f"streamed every complete sample before it")
                break
            pending = buf[stop:]
            file_off += stop
            if not more:
                if not done:
                    warnings.warn(f"{p}: log ends without a DataEnd/Footer record (recording was not finished)")
                break
            while min(n_imu, n_meta if ch_meta else n_imu) >= chunk_size:
                b = emit(False)
                if b is None:
                    break
                yield b
        while True:
            b = emit(True)
            if b is None:
                break
            yield b


class _Count:
    """Length-only stand-in used by :func:`count_imu` (no decoding)."""

    def __init__(self, n: int):
        self.n = n

    def __len__(self) -> int:
        return self.n
