"""Fuzz: 10^5 random and mutated byte streams through the ADIS decoder and the UBX framer +
epoch assembler. No exception may escape, nothing may hang, and every byte must be accounted
for (frames + discarded + skipped + still buffered = bytes fed), with each frame's bytes equal
to the input at its offset. Seeded: a failure reproduces with its stream index."""
import functools
import random
import signal
import struct

import pytest

from drivers import adis16354 as adis
from gnss import ubx_decode
from gnss.ubx_encode import ack, encode_epoch, mon_ver
from gnss.ubx_framing import UbxFramer, crc24q, ubx_checksum
from ins.config import resolve_profile
from test_ubx_decode import T0, make_fix

N_STREAMS = 100_000
SEED = 20261213


def _adis_template(rnd):
    frames = [adis.encode_frame(100 + i, 1221 * i, [rnd.randrange(65536) for _ in range(11)], rnd.choice((0, 0x12)))
              for i in range(4)]
    frames.insert(rnd.randrange(5), adis.encode_read_reply(0x38, 0x0404))
    return b"".join(frames)


def _ubx_template(rnd):
    nmea = b"$GPGGA,203540.00,5333.7953760,N,11326.3726912,W,1,08,,654.41,M,-18.954,M,,*44\r\n"
    body = b"\xd3\x00\x04\x3e\xd0\x00\x03"
    rtcm = body + crc24q(body).to_bytes(3, "big")
    parts = [encode_epoch(make_fix(T0 + rnd.randrange(3))), ack(6, 1)]
    if rnd.random() < 0.3:
        parts.append(nmea)
    if rnd.random() < 0.2:
        parts.append(rtcm)
    if rnd.random() < 0.1:
        parts.append(mon_ver())
    rnd.shuffle(parts)
    return b"".join(parts)


def _refit_ubx_checksums(b: bytearray) -> None:
    """Make every UBX-looking frame's checksum right again after a mutation, so the payload
    mutations reach pyubx2's parser (otherwise the framer stops them all)."""
    i = b.find(b"\xb5\x62")
    while 0 <= i and i + 8 <= len(b):
        n = b[i + 4] | (b[i + 5] << 8)
        end = i + 6 + n + 2
        if end <= len(b):
            b[end - 2], b[end - 1] = ubx_checksum(bytes(b[i + 2 : end - 2]))
        i = b.find(b"\xb5\x62", i + 2)


def _refit_adis_crcs(b: bytearray) -> None:
    i = b.find(adis.SYNC)
    while 0 <= i and i + 6 <= len(b):
        end = i + 4 + b[i + 3] + 2
        if end <= len(b):
            struct.pack_into("<H", b, end - 2, adis.crc16_ccitt_false(bytes(b[i + 2 : end - 2])))
        i = b.find(adis.SYNC, i + 2)


def mutate(rnd, data: bytes, syncs: tuple[bytes, ...], refit) -> bytes:
    b = bytearray(data)
    for _ in range(rnd.randrange(1, 5)):
        op = rnd.randrange(9)
        if not b:
            b += rnd.randbytes(rnd.randrange(1, 20))
            continue
        k = rnd.randrange(len(b))
        if op == 0:  # bit flip
            b[k] ^= 1 << rnd.randrange(8)
        elif op == 1:  # byte replace
            b[k] = rnd.randrange(256)
        elif op == 2:  # insert garbage
            b[k:k] = rnd.randbytes(rnd.randrange(1, 40))
        elif op == 3:  # delete a run (a cut frame)
            del b[k : k + rnd.randrange(1, 40)]
        elif op == 4:  # duplicate a run
            b[k:k] = b[k : k + rnd.randrange(1, 60)]
        elif op == 5:  # a stray sync, maybe with a header
            b[k:k] = rnd.choice(syncs) + rnd.randbytes(rnd.randrange(0, 5))
        elif op == 6:  # extreme length bytes after some sync
            j = max(b.find(rnd.choice(syncs), k), 0)
            if j + 6 <= len(b):
                b[j + rnd.choice((3, 4, 5))] = rnd.choice((0, 1, 0x1E, 0x7F, 0xFF))
        elif op == 7:  # truncate
            del b[k:]
        else:  # a payload mutation with the checksums made right again: reaches the parsers
            b[k] = rnd.randrange(256)
            refit(b)
    return bytes(b)


def random_stream(rnd, syncs) -> bytes:
    n = rnd.randrange(0, 160)
    b = bytearray(rnd.randbytes(n))
    for _ in range(rnd.randrange(0, 4)):  # random data rarely holds a sync: plant some
        k = rnd.randrange(len(b) + 1)
        b[k:k] = rnd.choice(syncs)
    return bytes(b)


def feed_in_pieces(rnd, data, fn):
    """Feed in pieces of one random size per stream: byte by byte for 1 stream in 64 (slow;
    the stream-vector tests split every way too), else 5, 17, 64 or everything at once."""
    n = 1 if rnd.random() < 1 / 64 else rnd.choice((5, 17, 64, 1 << 20))
    out = []
    for k in range(0, len(data), n):
        out += fn(data[k : k + n])
    return out


def check_adis(rnd, data, prof):
    dec = adis.AdisDecoder(prof)
    frames = feed_in_pieces(rnd, data, lambda d: dec.feed(d, 0.0))
    batch = adis.frames_to_batch(frames, prof)
    assert len(batch) == len(frames)
    for f in frames:
        assert data[f.offset : f.offset + len(f.raw)] == f.raw
    st = dec.stats
    accounted = sum(len(f.raw) for f in frames) + 9 * st.replies + st.garbage_bytes + len(dec._buf)
    assert accounted == st.bytes_in == len(data)


def check_ubx(rnd, data):
    fr = UbxFramer()
    asm = ubx_decode.UbxEpochAssembler()
    frames = feed_in_pieces(rnd, data, fr.feed)
    fr.flush()
    fixes = asm.feed_many(frames) + asm.finish()
    for f in frames:
        assert data[f.offset : f.offset + len(f.raw)] == f.raw
    st = fr.stats
    assert sum(len(f.raw) for f in frames) + st.garbage_bytes + st.other_protocol_bytes == st.bytes_in == len(data)
    for x in fixes:
        assert isinstance(x.valid, bool)
    return len(frames), len(fixes)


@pytest.fixture
def watchdog():
    """A hang fails the test instead of stalling the suite."""

    def boom(*_):
        raise TimeoutError("fuzz stream hung")

    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(120)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def test_fuzz_both_decoders(watchdog, monkeypatch):
    prof = resolve_profile("adis16354", "imu")
    # pyubx2 costs 0.1-0.5 ms a message: memoize on the raw bytes so the unchanged frames that
    # recur in most streams are parsed once; every distinct frame still goes through pyubx2
    monkeypatch.setattr(ubx_decode, "parse_frame", functools.lru_cache(maxsize=50_000)(ubx_decode.parse_frame))
    rnd = random.Random(SEED)
    adis_syncs = (adis.SYNC, adis.SYNC + b"\x01\x1e", adis.SYNC + b"\x02\x03")
    ubx_syncs = (b"\xb5\x62", b"\xb5\x62\x01\x06", b"\xb5\x62\x01\x07\x5c\x00", b"$GP", b"\xd3\x00")
    adis_t = [_adis_template(rnd) for _ in range(8)]
    ubx_t = [_ubx_template(rnd) for _ in range(8)]
    n_frames = n_fixes = 0
    for i in range(N_STREAMS):
        kind = i % 4  # random, mutated ADIS, mutated UBX, a mutated mix of both protocols
        try:
            if kind == 0:
                data = random_stream(rnd, adis_syncs + ubx_syncs)
            elif kind == 1:
                data = mutate(rnd, rnd.choice(adis_t), adis_syncs, _refit_adis_crcs)
            elif kind == 2:
                data = mutate(rnd, rnd.choice(ubx_t), ubx_syncs, _refit_ubx_checksums)
            else:
                data = mutate(rnd, rnd.choice(adis_t) + rnd.choice(ubx_t), adis_syncs + ubx_syncs, _refit_ubx_checksums)
            check_adis(rnd, data, prof)
            a, b = check_ubx(rnd, data)
            n_frames += a
            n_fixes += b
        except Exception as e:  # pragma: no cover - the report names the stream to replay
            raise AssertionError(f"stream {i} (kind {kind}, seed {SEED}): {type(e).__name__}: {e}") from e
    # the mutated streams must still be mostly decodable, or the fuzzer only tests rejection
    assert n_frames > N_STREAMS and n_fixes > N_STREAMS // 10, (n_frames, n_fixes)


def test_adversarial_headers_are_linear_enough():
    """A stream made only of UBX headers claiming long payloads: the framer must not stall
    (120 KB in well under the 10 s it would take a 115200-baud port to deliver it)."""
    import time

    data = b"\xb5\x62\x02\x15\x00\x20" * 20000
    t = time.perf_counter()
    fr = UbxFramer()
    assert fr.feed(data) == []
    fr.flush()
    assert fr.stats.garbage_bytes == len(data)
    assert time.perf_counter() - t < 10.0
