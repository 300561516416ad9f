"""A tolerant, fast, sequential MCAP record scanner.

Walks the data section record by record (unchunked records and chunks, compressed with zstd or
lz4 or not) and stops cleanly at the first record that is cut or malformed, reporting its byte
offset. It never needs the summary or footer, so a file killed mid-write (SIGKILL, power loss)
yields every complete message before the damage: the basis of ``ins-log recover`` and of
replaying a damaged log. Record layouts and the compiled walker: :mod:`ins.log.records`.

Speed: the record walk is a numba loop (a Python loop cost more a record than the navigation
filter spends on an IMU epoch, docs/log-format.md); message headers are then parsed with numpy, and the
result is an index (offsets into one byte buffer) that callers decode in bulk.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Iterator

import numba
import numpy as np

from ins.log.records import (  # noqa: F401  (MAGIC and the opcodes: names the readers import from here)
    MAGIC, MESSAGE_CHANNEL_ID, MESSAGE_HEADER, MESSAGE_LOG_TIME, OP_CHANNEL, OP_CHUNK, OP_DATA_END, OP_FOOTER,
    OP_HEADER, OP_MESSAGE, OP_METADATA, OP_SCHEMA, RECORD_PREFIX, SCHEMA_NAME, channel_topic, chunk_records,
    decompress, read_str, walk_records)

# the walker and its string parse under the names this module has always had
_walk, _str, _decompress = walk_records, read_str, decompress


@dataclass
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict


@dataclass
class ChannelIndex:
    """Messages of one channel: log times and (offset, length) of each payload in ``ScanResult.data``."""

    log_ns: np.ndarray  # (n,) int64
    off: np.ndarray  # (n,) int64 payload start
    length: np.ndarray  # (n,) int64 payload length
    order: np.ndarray  # (n,) int64 position in file order (across channels)


@dataclass
class ScanResult:
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[tuple[str, dict]] = field(default_factory=list)
    index: dict[int, ChannelIndex] = field(default_factory=dict)
    data: np.ndarray | None = None  # uint8: the file, followed by every decompressed chunk
    complete: bool = False  # reached DataEnd/Footer
    damage_offset: int | None = None  # byte offset (in the file) of the first cut/bad record
    damage_reason: str = ""
    profile: str = ""
    library: str = ""
    file_size: int = 0

    @property
    def message_count(self) -> int:
        return sum(len(ix.off) for ix in self.index.values())

    def payload(self, off: int, length: int) -> bytes:
        return self.data[off:off + length].tobytes()


@numba.njit(nogil=True, cache=True)
def gather_cols(b, off, length, cols):  # pragma: no cover - compiled
    """(n, len(cols)) bytes of n payloads at ``off`` (lengths ``length``); a negative column
    counts from the payload's end. The bulk-decode primitive of the high-rate topics."""
    n = off.shape[0]
    k = cols.shape[0]
    out = np.empty((n, k), np.uint8)
    for i in range(n):
        o = off[i]
        ln = length[i]
        for j in range(k):
            c = cols[j]
            out[i, j] = b[o + (c + ln if c < 0 else c)]
    return out


def _map(b, o: int) -> tuple[dict, int]:
    (n,) = struct.unpack_from("<I", b, o)
    o += 4
    end = o + n
    if end > len(b):
        raise ValueError("map runs past its record")
    out = {}
    while o < end:
        k, o = _str(b, o)
        v, o = _str(b, o)
        out[k] = v
    return out, end


class _Cut(Exception):
    def __init__(self, offset: int, reason: str):
        self.offset = offset
        self.reason = reason


def _u64_at(b: np.ndarray, offs: np.ndarray) -> np.ndarray:
    return b[offs[:, None] + np.arange(8)].copy().view("<u8").ravel().astype(np.int64)


def _u16_at(b: np.ndarray, offs: np.ndarray) -> np.ndarray:
    return (b[offs].astype(np.int64) | (b[offs + 1].astype(np.int64) << 8))


def _meta_record(res: ScanResult, op: int, off_file: int, body) -> None:
    """A Schema, Channel, Metadata or Header record into ``res``; malformed: :class:`_Cut`."""
    try:
        if op == OP_SCHEMA:
            (sid,) = struct.unpack_from("<H", body, 0)
            name, o = _str(body, SCHEMA_NAME)
            enc, o = _str(body, o)
            (dl,) = struct.unpack_from("<I", body, o)
            if o + 4 + dl > len(body):
                raise ValueError("schema data runs past its record")
            res.schemas[sid] = Schema(sid, name, enc, bytes(body[o + 4:o + 4 + dl]))
        elif op == OP_CHANNEL:
            cid, sid, topic, o = channel_topic(body)
            menc, o = _str(body, o)
            meta, o = _map(body, o)
            res.channels[cid] = Channel(cid, sid, topic, menc, meta)
        elif op == OP_METADATA:
            name, o = _str(body, 0)
            meta, o = _map(body, o)
            res.metadata.append((name, meta))
        elif op == OP_HEADER:
            res.profile, o = _str(body, 0)
            res.library, o = _str(body, o)
    except (struct.error, ValueError) as e:
        raise _Cut(off_file, f"malformed record (opcode 0x{op:02x}: {e})") from None


def _index_messages(res: ScanResult, data: np.ndarray, msg_parts: list) -> None:
    """Per-channel index of the message records (body offsets, lengths in ``data``), read
    from their headers with numpy: channel id and log time of each."""
    if not msg_parts:
        return
    offs = np.concatenate([p[0] for p in msg_parts])
    lens = np.concatenate([p[1] for p in msg_parts])
    ok = lens >= MESSAGE_HEADER
    offs, lens = offs[ok], lens[ok]
    cids = _u16_at(data, offs + MESSAGE_CHANNEL_ID)
    log_ns = _u64_at(data, offs + MESSAGE_LOG_TIME)
    order = np.arange(len(offs))
    for cid in np.unique(cids):
        sel = cids == cid
        if int(cid) not in res.channels:
            continue  # message before its channel record: unreadable, skipped
        res.index[int(cid)] = ChannelIndex(log_ns[sel], offs[sel] + MESSAGE_HEADER, lens[sel] - MESSAGE_HEADER,
                                           order[sel])


def index_file(raw: bytes) -> ScanResult:
    """Index every complete message of an MCAP file held in memory (bytes or mmap)."""
    res = ScanResult(file_size=len(raw))
    if len(raw) < len(MAGIC) or bytes(raw[:len(MAGIC)]) != MAGIC:
        res.damage_offset = 0
        res.damage_reason = "not an MCAP file (no magic bytes)"
        res.data = np.zeros(0, np.uint8)
        return res
    filebuf = np.frombuffer(raw, dtype=np.uint8)
    segments = [filebuf]
    total = len(filebuf)
    msg_parts: list[tuple[np.ndarray, np.ndarray]] = []  # (body offsets, lengths) in combined space

    def walk_segment(seg: np.ndarray, base: int, start: int, file_off_of) -> None:
        ops, offs, lens, stop = _walk(seg, start, len(seg))
        special = np.nonzero(ops != OP_MESSAGE)[0]
        last = 0
        for j in list(special) + [len(ops)]:
            if j > last:  # a run of message records
                msg_parts.append((offs[last:j] + base, lens[last:j]))
            if j == len(ops):
                break
            op = int(ops[j])
            o, ln = int(offs[j]), int(lens[j])
            body = memoryview(seg[o:o + ln])
            if op in (OP_DATA_END, OP_FOOTER):
                res.complete = True
                raise _Done()
            if op == OP_CHUNK:
                walk_chunk(body, file_off_of(o - RECORD_PREFIX))
            else:
                _meta_record(res, op, file_off_of(o - RECORD_PREFIX), body)
            last = j + 1
        if stop < len(seg):
            raise _Cut(file_off_of(stop), "record runs past the end of the data (cut off)")

    def walk_chunk(body, off_file: int) -> None:
        nonlocal total
        try:
            inner = chunk_records(body)
        except Exception as e:
            raise _Cut(off_file, f"chunk does not decode ({e})") from None
        base = total
        segments.append(inner)
        total += len(inner)
        walk_segment(inner, base, 0, lambda _o: off_file)

    try:
        walk_segment(filebuf, 0, len(MAGIC), lambda o: o)
        res.damage_offset = len(raw)
        res.damage_reason = "file ends without a DataEnd/Footer record (recording was not finished)"
    except _Done:
        pass
    except _Cut as c:
        res.damage_offset = c.offset
        res.damage_reason = c.reason
    res.data = segments[0] if len(segments) == 1 else np.concatenate(segments)
    _index_messages(res, res.data, msg_parts)
    return res


class _Done(Exception):
    pass


def iter_messages(res: ScanResult) -> Iterator[tuple[Channel, int, bytes]]:
    """(channel, log_time_ns, payload) of every indexed message, in file order."""
    parts = [(ix.order, np.full(len(ix.order), cid), np.arange(len(ix.order))) for cid, ix in res.index.items()]
    if not parts:
        return
    order = np.concatenate([p[0] for p in parts])
    cids = np.concatenate([p[1] for p in parts])
    pos = np.concatenate([p[2] for p in parts])
    for k in np.argsort(order, kind="stable"):
        ix = res.index[int(cids[k])]
        i = int(pos[k])
        yield res.channels[int(cids[k])], int(ix.log_ns[i]), res.payload(int(ix.off[i]), int(ix.length[i]))
