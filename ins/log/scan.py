"""A tolerant, fast, sequential MCAP record scanner.

Walks the data section record by record (unchunked records and chunks, compressed with zstd or
lz4 or not) and stops cleanly at the first record that is cut or malformed, reporting its byte
offset. It never needs the summary or footer, so a file killed mid-write (SIGKILL, power loss)
yields every complete message before the damage: the basis of ``ins-log recover`` and of
replaying a damaged log. Record layouts: MCAP specification, "Records" (opcode u8, length u64,
body).

Speed: the record walk is a numba loop (the Python loop cost 1.4 µs a record, more than the
navigation filter spends on an IMU epoch); message headers are then parsed with numpy, and the
result is an index (offsets into one byte buffer) that callers decode in bulk.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Iterator

import numba
import numpy as np

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_METADATA, OP_DATA_END = 0x0C, 0x0F
_MAX_RECORD = 1 << 40
_MSG_HDR = 22  # channel_id u16, sequence u32, log_time u64, publish_time u64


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
def _walk(b, start, end):  # pragma: no cover - compiled
    """Record boundaries in b[start:end]: (opcodes, body offsets, body lengths, stop offset)."""
    cap = 1024
    ops = np.empty(cap, np.uint8)
    offs = np.empty(cap, np.int64)
    lens = np.empty(cap, np.int64)
    k = 0
    o = start
    while o + 9 <= end:
        ln = np.int64(0)
        for i in range(8):
            ln |= np.int64(b[o + 1 + i]) << np.int64(8 * i)
        if ln < 0 or ln > end - o - 9:
            break
        if k == cap:
            cap *= 2
            ops2 = np.empty(cap, np.uint8)
            offs2 = np.empty(cap, np.int64)
            lens2 = np.empty(cap, np.int64)
            ops2[:k] = ops[:k]
            offs2[:k] = offs[:k]
            lens2[:k] = lens[:k]
            ops, offs, lens = ops2, offs2, lens2
        ops[k] = b[o]
        offs[k] = o + 9
        lens[k] = ln
        k += 1
        o += 9 + ln
    return ops[:k], offs[:k], lens[:k], o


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


def _str(b, o: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", b, o)
    o += 4
    if o + n > len(b):
        raise ValueError("string runs past its record")
    return bytes(b[o:o + n]).decode("utf-8", errors="replace"), o + n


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


def _decompress(comp: str, data: bytes, size: int) -> bytes:
    if comp == "":
        return data
    if comp == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if comp == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ValueError(f"unknown chunk compression '{comp}'")


class _Cut(Exception):
    def __init__(self, offset: int, reason: str):
        self.offset = offset
        self.reason = reason


def _u64_at(b: np.ndarray, offs: np.ndarray) -> np.ndarray:
    return b[offs[:, None] + np.arange(8)].copy().view("<u8").ravel().astype(np.int64)


def _u16_at(b: np.ndarray, offs: np.ndarray) -> np.ndarray:
    return (b[offs].astype(np.int64) | (b[offs + 1].astype(np.int64) << 8))


def index_file(raw: bytes) -> ScanResult:
    """Index every complete message of an MCAP file held in memory (bytes or mmap)."""
    res = ScanResult(file_size=len(raw))
    if len(raw) < 8 or bytes(raw[:8]) != MAGIC:
        res.damage_offset = 0
        res.damage_reason = "not an MCAP file (no magic bytes)"
        res.data = np.zeros(0, np.uint8)
        return res
    filebuf = np.frombuffer(raw, dtype=np.uint8)
    segments = [filebuf]
    seg_base = [0]
    total = len(filebuf)
    msg_parts: list[tuple[np.ndarray, np.ndarray]] = []  # (body offsets, lengths) in combined space

    def meta_record(op: int, off_file: int, body) -> None:
        try:
            if op == OP_SCHEMA:
                (sid,) = struct.unpack_from("<H", body, 0)
                name, o = _str(body, 2)
                enc, o = _str(body, o)
                (dl,) = struct.unpack_from("<I", body, o)
                if o + 4 + dl > len(body):
                    raise ValueError("schema data runs past its record")
                res.schemas[sid] = Schema(sid, name, enc, bytes(body[o + 4:o + 4 + dl]))
            elif op == OP_CHANNEL:
                cid, sid = struct.unpack_from("<HH", body, 0)
                topic, o = _str(body, 4)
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
                walk_chunk(body, file_off_of(o - 9))
            else:
                meta_record(op, file_off_of(o - 9), body)
            last = j + 1
        if stop < len(seg):
            raise _Cut(file_off_of(stop), "record runs past the end of the data (cut off)")

    def walk_chunk(body, off_file: int) -> None:
        nonlocal total
        try:
            _, _, usize, _ = struct.unpack_from("<QQQI", body, 0)
            comp, o = _str(body, 28)
            (rl,) = struct.unpack_from("<Q", body, o)
            o += 8
            if o + rl > len(body):
                raise ValueError("chunk records run past the chunk")
            inner = np.frombuffer(_decompress(comp, bytes(body[o:o + rl]), usize), dtype=np.uint8)
        except Exception as e:
            raise _Cut(off_file, f"chunk does not decode ({e})") from None
        base = total
        segments.append(inner)
        seg_base.append(base)
        total += len(inner)
        walk_segment(inner, base, 0, lambda _o: off_file)

    try:
        walk_segment(filebuf, 0, 8, lambda o: o)
        res.damage_offset = len(raw)
        res.damage_reason = "file ends without a DataEnd/Footer record (recording was not finished)"
    except _Done:
        pass
    except _Cut as c:
        res.damage_offset = c.offset
        res.damage_reason = c.reason

    data = segments[0] if len(segments) == 1 else np.concatenate(segments)
    res.data = data
    if msg_parts:
        offs = np.concatenate([p[0] for p in msg_parts])
        lens = np.concatenate([p[1] for p in msg_parts])
        ok = lens >= _MSG_HDR
        offs, lens = offs[ok], lens[ok]
        cids = _u16_at(data, offs)
        log_ns = _u64_at(data, offs + 6)
        order = np.arange(len(offs))
        for cid in np.unique(cids):
            sel = cids == cid
            if int(cid) not in res.channels:
                continue  # message before its channel record: unreadable, skipped
            res.index[int(cid)] = ChannelIndex(log_ns[sel], offs[sel] + _MSG_HDR, lens[sel] - _MSG_HDR, order[sel])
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
