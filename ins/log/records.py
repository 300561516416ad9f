"""MCAP records: their byte layout and the one record walker every reader of the project uses.

Layouts from the MCAP specification, "Records": each record is an opcode (u8) and a body
length (u64 LE) followed by the body; integers are little-endian, a string is a u32 length and
UTF-8 bytes. The offsets below are those of the fields this project reads, from the start of
the record's body. :func:`record_at` is the one step of a walk (compiled, inlined wherever a
walk runs: :func:`walk_records` here, the /imu extractors of :mod:`ins.log.stream`);
:func:`chunk_records` and :func:`channel_topic` are the Python parses both the indexer
(:mod:`ins.log.scan`) and the streamer need.
"""
from __future__ import annotations

import struct

import numba
import numpy as np

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_STATISTICS, OP_METADATA, OP_DATA_END = 0x0B, 0x0C, 0x0F

#: opcode u8 + body length u64: the body starts this many bytes after the record
RECORD_PREFIX = 9

# Message: channel_id u16, sequence u32, log_time u64, publish_time u64, then the payload
MESSAGE_CHANNEL_ID = 0
MESSAGE_LOG_TIME = 6
MESSAGE_HEADER = 22

# Channel: id u16, schema_id u16, topic string, message_encoding string, metadata map
CHANNEL_TOPIC = 4

# Schema: id u16, name string, encoding string, data (u32 length + bytes)
SCHEMA_NAME = 2

# Chunk: message_start_time u64, message_end_time u64, uncompressed_size u64,
# uncompressed_crc u32, compression string, records (u64 length + bytes)
CHUNK_COMPRESSION = 8 + 8 + 8 + 4

# Footer: summary_start u64, summary_offset_start u64, summary_crc u32 (a fixed-size record)
FOOTER_RECORD = RECORD_PREFIX + 8 + 8 + 4

# Statistics: message_count u64, schema_count u16, channel_count u32, attachment_count u32,
# metadata_count u32, chunk_count u32, message_start_time u64, message_end_time u64, then the
# channel_message_counts map (u32 byte length, entries channel id u16 + count u64)
STATISTICS_CHANNEL_COUNTS = 8 + 2 + 4 + 4 + 4 + 4 + 8 + 8


@numba.njit(nogil=True, cache=True, inline="always")
def record_at(b, o, end):  # pragma: no cover - compiled
    """The record at ``b[o]`` (``o + RECORD_PREFIX <= end``): (opcode, body offset, body length).
    A body length < 0 means the record is cut off at ``end`` (or its length is impossible)."""
    ln = np.int64(0)
    for i in range(8):
        ln |= np.int64(b[o + 1 + i]) << np.int64(8 * i)
    if ln < 0 or ln > end - o - RECORD_PREFIX:
        return b[o], o + RECORD_PREFIX, np.int64(-1)
    return b[o], o + RECORD_PREFIX, ln


@numba.njit(nogil=True, cache=True)
def walk_records(b, start, end):  # pragma: no cover - compiled
    """Record boundaries in b[start:end]: (opcodes, body offsets, body lengths, stop offset);
    the walk stops at ``end`` or at the first record cut off before it (``stop`` points at it)."""
    cap = 1024
    ops = np.empty(cap, np.uint8)
    offs = np.empty(cap, np.int64)
    lens = np.empty(cap, np.int64)
    k = 0
    o = start
    while o + RECORD_PREFIX <= end:
        op, body, ln = record_at(b, o, end)
        if ln < 0:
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
        ops[k] = op
        offs[k] = body
        lens[k] = ln
        k += 1
        o = body + ln
    return ops[:k], offs[:k], lens[:k], o


def read_str(b, o: int) -> tuple[str, int]:
    """The MCAP string at ``b[o]`` and the offset after it."""
    (n,) = struct.unpack_from("<I", b, o)
    o += 4
    if o + n > len(b):
        raise ValueError("string runs past its record")
    return bytes(b[o:o + n]).decode("utf-8", errors="replace"), o + n


def channel_topic(body) -> tuple[int, int, str, int]:
    """(channel id, schema id, topic, offset after the topic) of a Channel record's body."""
    cid, sid = struct.unpack_from("<HH", body, 0)
    topic, o = read_str(body, CHANNEL_TOPIC)
    return cid, sid, topic, o


def chunk_records(body) -> np.ndarray:
    """The records of a Chunk record's body, decompressed (uint8)."""
    usize = struct.unpack_from("<QQQI", body, 0)[2]  # the fixed fields before the compression
    comp, o = read_str(body, CHUNK_COMPRESSION)
    (rl,) = struct.unpack_from("<Q", body, o)
    o += 8
    if o + rl > len(body):
        raise ValueError("chunk records run past the chunk")
    return np.frombuffer(decompress(comp, bytes(body[o:o + rl]), usize), dtype=np.uint8)


def decompress(comp: str, data: bytes, size: int) -> bytes:
    """A chunk's records from their ``comp`` compression ("", "zstd" or "lz4")."""
    if comp == "":
        return data
    if comp == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if comp == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ValueError(f"unknown chunk compression '{comp}'")
