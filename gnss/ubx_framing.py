"""UBX framing with resynchronization (u-blox 6 protocol specification, section "UBX Protocol").

A UBX frame is ``B5 62 class id len(u16 LE) payload CK_A CK_B``; the 8-bit Fletcher checksum
covers class … payload. pyubx2's reader takes the next ``B5 62`` after a cut message as a header
and swallows the rest of the stream (../shared/docs/ecosystem-notes.md), so framing is done here
and only complete, checksummed frames go to ``UBXReader.parse()`` (:mod:`gnss.ubx_decode`).

Resynchronization: after a bad checksum, an oversize length or an impossible header, only the
first sync byte is dropped and the search restarts right behind it, so a good frame that begins
inside a broken one is still found: a corrupt stream loses only the broken frame. NMEA sentences
(``$…*hh\\r\\n``) and RTCM3 frames (``D3``, 10-bit length, CRC-24Q) interleaved on the same port
are recognized and skipped (counted, not reported as garbage). Every frame and every discarded
run carries its byte offset in the stream.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ins.framing import Discard, DiscardingBuffer  # noqa: F401  (Discard: public name kept here)

SYNC = b"\xb5\x62"
HEADER_LEN = 6
#: Largest payload accepted. The longest messages a receiver sends routinely are RXM-RAWX
#: (16 + 32·numMeas: 4 KiB for 128 measurements) and NAV-SAT/MON-SPAN; anything claiming more is
#: taken to be a corrupt length, so a cut frame cannot hold up the stream for long.
MAX_PAYLOAD = 8192

#: Fixed payload lengths of the messages the navigation uses (u-blox 6/8 protocol
#: specifications). A header with one of these class/id pairs and another length is corrupt:
#: rejecting it at once keeps a flipped length byte from stalling the stream.
FIXED_LEN: dict[tuple[int, int], tuple[int, ...]] = {
    (0x01, 0x06): (52,),  # NAV-SOL
    (0x01, 0x02): (28,),  # NAV-POSLLH
    (0x01, 0x12): (36,),  # NAV-VELNED
    (0x01, 0x03): (16,),  # NAV-STATUS
    (0x01, 0x20): (16,),  # NAV-TIMEGPS
    (0x01, 0x07): (84, 92),  # NAV-PVT (protocol 14-15: 84, later: 92)
    (0x05, 0x01): (2,),  # ACK-ACK
    (0x05, 0x00): (2,),  # ACK-NAK
}
#: Message classes of the u-blox protocols up to version 27+ (NAV … NAV2, plus the NMEA/RTCM
#: pseudo-classes used in CFG-MSG payloads). A header with another class is not a UBX frame.
KNOWN_CLASSES = frozenset({0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x08, 0x09, 0x0A, 0x0B, 0x0C, 0x0D,
                           0x10, 0x13, 0x21, 0x27, 0x28, 0x29})

_NMEA_RE = re.compile(rb"\$([A-Z0-9]{2,12},[\x20-\x7e]{0,90}?)\*([0-9A-Fa-f]{2})\r?\n")
_NMEA_MAX = 100  # NMEA 0183: at most 82 characters; allow proprietary overlong sentences a bit
_RTCM_PREAMBLE = 0xD3


def ubx_checksum(body: bytes | bytearray | memoryview) -> tuple[int, int]:
    """8-bit Fletcher over class, id, length and payload.

    CK_A = Σx mod 256 and CK_B = Σ(n−i)·x_i mod 256 (i from 0), so long bodies are summed
    with numpy: a garbage stream full of false headers claiming long payloads must not make the
    framer crawl."""
    n = len(body)
    if n > 64:
        x = np.frombuffer(bytes(body), dtype=np.uint8).astype(np.int64)
        return int(x.sum()) & 0xFF, int(x @ np.arange(n, 0, -1, dtype=np.int64)) & 0xFF
    a = b = 0
    for x in body:
        a = (a + x) & 0xFF
        b = (b + a) & 0xFF
    return a, b


def _crc24q_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 16
        for _ in range(8):
            crc <<= 1
            if crc & 0x1000000:
                crc ^= 0x1864CFB
        table.append(crc & 0xFFFFFF)
    return table


_CRC24Q = _crc24q_table()


def crc24q(data: bytes | bytearray) -> int:
    """RTCM3 CRC-24Q (poly 0x1864CFB, init 0, no reflection), table-driven."""
    crc = 0
    for x in data:
        crc = ((crc << 8) & 0xFFFFFF) ^ _CRC24Q[(crc >> 16) ^ x]
    return crc


def ubx_frame(msg_class: int, msg_id: int, payload: bytes = b"") -> bytes:
    """Build one UBX frame (for the emulator, the driver's commands and tests)."""
    body = bytes((msg_class & 0xFF, msg_id & 0xFF, len(payload) & 0xFF, (len(payload) >> 8) & 0xFF)) + bytes(payload)
    a, b = ubx_checksum(body)
    return SYNC + body + bytes((a, b))


@dataclass
class UbxFrame:
    offset: int  # byte offset of the frame's B5 in the stream
    raw: bytes  # the whole frame, sync to checksum
    msg_class: int
    msg_id: int

    @property
    def payload(self) -> bytes:
        return self.raw[HEADER_LEN:-2]


@dataclass
class UbxStats:
    frames_ok: int = 0
    checksum_errors: int = 0
    garbage_bytes: int = 0  # bytes in discarded runs
    oversize: int = 0  # headers claiming a length above the cap or a fixed-length mismatch
    bad_headers: int = 0  # sync followed by an unknown class
    cut_frames: int = 0  # headers given up early: a complete frame lay inside their claimed span
    discarded_runs: int = 0
    nmea_sentences: int = 0
    rtcm_frames: int = 0
    other_protocol_bytes: int = 0  # NMEA + RTCM bytes skipped
    bytes_in: int = 0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class UbxFramer(DiscardingBuffer):
    """Incremental UBX framer: ``feed(bytes) -> list[UbxFrame]``; bytes of an unfinished frame
    wait for the next call. ``discards`` keeps the last ``max_discards`` discarded runs."""

    def __init__(self, max_payload: int = MAX_PAYLOAD, skip_nmea: bool = True, skip_rtcm: bool = True,
                 max_discards: int = 1000, start_offset: int = 0):
        self.max_payload = max_payload
        self.skip_nmea = skip_nmea
        self.skip_rtcm = skip_rtcm
        super().__init__(max_discards, start_offset)
        self.stats = UbxStats()
        self._scan_key, self._scan_pos = -1, 2  # _complete_frame_inside's resume point
        alts = [re.escape(SYNC)] + ([rb"\$"] if skip_nmea else []) + ([rb"\xd3"] if skip_rtcm else [])
        self._start_re = re.compile(b"|".join(alts))

    def _count_run(self) -> None:  # a closed discarded run (ins.framing)
        self.stats.discarded_runs += 1

    def _skip_other(self, n: int) -> None:
        self._close_run()
        self.stats.other_protocol_bytes += n
        del self._buf[:n]
        self._buf_offset += n

    def flush(self) -> None:
        """End of stream: whatever is left is a cut frame or garbage."""
        if self._buf:
            self._drop(len(self._buf), "cut at end of stream")
        self._close_run()

    def _next_start(self) -> int:
        """Index of the next byte that may begin a frame of any protocol we know (one regex
        search: this runs once per frame and per discarded byte run)."""
        m = self._start_re.search(self._buf)
        return m.start() if m else -1

    def feed(self, data: bytes) -> list[UbxFrame]:
        self.stats.bytes_in += len(data)
        self._buf += data
        buf = self._buf
        out: list[UbxFrame] = []
        while buf:
            i = self._next_start()
            if i < 0:
                keep = 1 if buf[-1] == SYNC[0] else 0  # maybe the first half of the next sync
                if len(buf) - keep:
                    self._drop(len(buf) - keep, "no sync")
                break
            if i:
                self._drop(i, "no sync")
            c0 = buf[0]
            if c0 == SYNC[0]:
                r = self._try_ubx(out)
            elif c0 == 0x24:  # '$'
                r = self._try_nmea()
            else:
                r = self._try_rtcm()
            if r is None:  # need more bytes
                break
        return out

    # Each _try_* returns True when it consumed something, None when it needs more bytes; on a
    # mismatch it drops the first byte (so the scan restarts right behind it) and returns True.
    def _try_ubx(self, out: list[UbxFrame]):
        buf = self._buf
        if len(buf) < HEADER_LEN:
            if len(buf) >= 2 and buf[1] != SYNC[1]:
                self._drop(1, "no sync")
                return True
            return None
        if buf[1] != SYNC[1]:
            self._drop(1, "no sync")
            return True
        cls, mid = buf[2], buf[3]
        n = buf[4] | (buf[5] << 8)
        if cls not in KNOWN_CLASSES:
            self.stats.bad_headers += 1
            self._drop(1, f"unknown class 0x{cls:02x}")
            return True
        fixed = FIXED_LEN.get((cls, mid))
        if n > self.max_payload or (fixed is not None and n not in fixed):
            self.stats.oversize += 1
            self._drop(1, f"bad length {n} for 0x{cls:02x} 0x{mid:02x}")
            return True
        total = HEADER_LEN + n + 2
        if len(buf) < total:
            if self._complete_frame_inside(total):
                # a checksummed frame sits inside the span this header claims: the header
                # belongs to a frame cut short (a USB drop), so give up on it now instead of
                # holding the stream until the claimed length has arrived
                self.stats.cut_frames += 1
                self._drop(1, "cut frame")
                return True
            return None
        ck = ubx_checksum(memoryview(buf)[2 : total - 2])
        if ck != (buf[total - 2], buf[total - 1]):
            self.stats.checksum_errors += 1
            self._drop(1, "bad checksum")
            return True
        self._close_run()
        raw = bytes(buf[:total])
        out.append(UbxFrame(self._buf_offset, raw, cls, mid))
        self.stats.frames_ok += 1
        del buf[:total]
        self._buf_offset += total
        return True

    def _complete_frame_inside(self, claimed_total: int) -> bool:
        """Is there a complete UBX frame with a good checksum starting inside buf[2:claimed]?
        A real payload holds such a thing with odds of about 2^-32 per position (sync, plausible
        header and both checksum bytes). The scan resumes where the last call stopped."""
        buf = self._buf
        key = self._buf_offset
        start = self._scan_pos if self._scan_key == key else 2
        j = buf.find(SYNC, start)
        while 0 <= j < claimed_total and j + 8 <= len(buf):
            n = buf[j + 4] | (buf[j + 5] << 8)
            end = j + HEADER_LEN + n + 2
            if end > len(buf):
                break  # this candidate is not complete yet: look again when more bytes came
            fixed = FIXED_LEN.get((buf[j + 2], buf[j + 3]))
            if buf[j + 2] in KNOWN_CLASSES and n <= self.max_payload and (fixed is None or n in fixed) \
                    and ubx_checksum(memoryview(buf)[j + 2 : end - 2]) == (buf[end - 2], buf[end - 1]):
                return True
            j = buf.find(SYNC, j + 1)
        self._scan_key, self._scan_pos = key, (j if j >= 0 else max(2, len(buf) - 1))
        return False

    def _try_nmea(self):
        buf = self._buf
        m = _NMEA_RE.match(buf)
        if m:
            cs = 0
            for x in m.group(1):
                cs ^= x
            if cs == int(m.group(2), 16):
                self.stats.nmea_sentences += 1
                self._skip_other(m.end())
                return True
            self._drop(1, "bad NMEA checksum")
            return True
        # incomplete sentence so far (printable, no newline yet, short): wait for more
        if len(buf) < _NMEA_MAX and b"\n" not in buf and all(0x20 <= x < 0x7F or x == 0x0D for x in buf):
            return None
        self._drop(1, "no sync")
        return True

    def _try_rtcm(self):
        buf = self._buf
        if len(buf) < 5:
            return None
        if buf[1] & 0xFC:  # 6 reserved bits are zero
            self._drop(1, "no sync")
            return True
        n = ((buf[1] & 0x03) << 8) | buf[2]
        if n < 2:
            self._drop(1, "no sync")
            return True
        if len(buf) >= 5:
            # the 12-bit message number: 1001-1230 (RTCM 3.x messages), 4001-4095 (proprietary);
            # together with the 6 zero bits this rejects nearly every stray 0xD3 before it can
            # hold up the stream while a false length fills
            mtype = (buf[3] << 4) | (buf[4] >> 4)
            if not (1001 <= mtype <= 1230 or 4001 <= mtype <= 4095):
                self._drop(1, "no sync")
                return True
        total = 3 + n + 3
        if len(buf) < total:
            return None
        if crc24q(buf[: total - 3]) != int.from_bytes(buf[total - 3 : total], "big"):
            self._drop(1, "no sync")
            return True
        self.stats.rtcm_frames += 1
        self._skip_other(total)
        return True


def frame_bytes(data: bytes, start_offset: int = 0) -> tuple[list[UbxFrame], UbxFramer]:
    """Frame a whole buffer (a file's contents) at once; returns the frames and the framer
    (for its stats and discards)."""
    f = UbxFramer(start_offset=start_offset)
    frames = f.feed(data)
    f.flush()
    return frames, f
