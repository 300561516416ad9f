"""UBX framing: counts agree with pyubx2 on the clean shared logs; corruption loses only the
broken frame; NMEA/RTCM are skipped; offsets point at the bytes."""
import io
import random

import pytest
from pyubx2 import UBXReader

from gnss.ubx_framing import MAX_PAYLOAD, UbxFramer, crc24q, frame_bytes, ubx_checksum, ubx_frame
from conftest import SHARED_DATA, shared_file

CLEAN_PYUBX2 = ["pygpsdata-ALL.log", "pygpsdata-MIXED.log", "pygpsdata-MIXED3.log", "pygpsdata-NAV.log",
                "pygpsdata-NAV-ZED-X20P.log", "pygpsdata-SF-calibration.log"]
GPSD = sorted(p.name for p in (SHARED_DATA / "ubx" / "gpsd").glob("*.log")) if SHARED_DATA.exists() else []


def pyubx2_count(data: bytes, parse: bool = False) -> int:
    """Frames pyubx2's own reader finds. Without parsing it does not verify checksums (fast, for
    the clean files); with parsing it does, and skips the bad ones (quitonerror=0)."""
    r = UBXReader(io.BytesIO(data), protfilter=2, quitonerror=0, parsing=1 if parse else 0)
    return sum(1 for _ in r)


@pytest.mark.parametrize("name", CLEAN_PYUBX2 + ["gpsd/" + g for g in GPSD])
def test_counts_equal_pyubx2_on_clean_logs(name):
    p = shared_file(f"ubx/{name}" if name.startswith("gpsd/") else f"ubx/pyubx2/{name}")
    data = p.read_bytes()
    frames, fr = frame_bytes(data)
    assert len(frames) == pyubx2_count(data) > 0
    assert fr.stats.checksum_errors == 0
    for f in frames:
        assert data[f.offset : f.offset + len(f.raw)] == f.raw
        assert f.raw[2] == f.msg_class and f.raw[3] == f.msg_id


def _mixed():
    data = shared_file("ubx/pyubx2/pygpsdata-MIXED.log").read_bytes()
    frames, _ = frame_bytes(data)
    return data, frames


@pytest.mark.parametrize("seed", range(6))
def test_one_flipped_byte_loses_only_that_frame(seed):
    data, frames = _mixed()
    rnd = random.Random(seed)
    victim = frames[rnd.randrange(1, len(frames) - 1)]
    k = victim.offset + rnd.randrange(2, len(victim.raw))  # keep the sync so it is a frame fault
    bad = bytearray(data)
    bad[k] ^= 1 << rnd.randrange(8)
    got, fr = frame_bytes(bytes(bad))
    want = [f.offset for f in frames if f.offset != victim.offset]
    assert [f.offset for f in got] == want
    assert fr.stats.checksum_errors + fr.stats.oversize + fr.stats.bad_headers >= 1


@pytest.mark.parametrize("cut_at", [3, 6, 20, -1])
def test_cut_frame_loses_only_that_frame(cut_at):
    """A frame cut short (USB drop): pyubx2 alone would read the next header as its tail."""
    data, frames = _mixed()
    victim = frames[len(frames) // 2]
    n = len(victim.raw) + cut_at if cut_at < 0 else cut_at
    bad = data[: victim.offset + n] + data[victim.offset + len(victim.raw):]
    got, _ = frame_bytes(bad)
    assert len(got) == len(frames) - 1
    assert [f.raw for f in got] == [f.raw for f in frames if f is not victim]


def test_garbage_between_frames_is_counted_with_offsets():
    a, b = ubx_frame(0x01, 0x03, bytes(16)), ubx_frame(0x05, 0x01, b"\x06\x01")
    junk = bytes(range(0x10, 0x30))
    got, fr = frame_bytes(a + junk + b)
    assert [g.raw for g in got] == [a, b]
    assert got[1].offset == len(a) + len(junk)
    (d,) = fr.discards
    assert (d.offset, d.length) == (len(a), len(junk)) and fr.stats.garbage_bytes == len(junk)


def test_oversize_and_wrong_fixed_length_rejected_at_once():
    good = ubx_frame(0x01, 0x06, bytes(52))
    fake_big = b"\xb5\x62\x02\x15" + (MAX_PAYLOAD + 1).to_bytes(2, "little")
    fake_sol = b"\xb5\x62\x01\x06" + (53).to_bytes(2, "little")  # NAV-SOL is always 52
    f = UbxFramer()
    # the good frame comes out at once: neither fake header makes the framer wait for its length
    assert [x.raw for x in f.feed(fake_big + fake_sol + good)] == [good]
    assert f.stats.oversize == 2


def test_nmea_and_rtcm_are_skipped_not_garbage():
    nmea = b"$GPGGA,203540.00,5333.7953760,N,11326.3726912,W,1,08,,654.41,M,-18.954,M,,*44\r\n"
    body = b"\xd3\x00\x04" + b"\x3e\xd0\x00\x03"
    rtcm = body + crc24q(body).to_bytes(3, "big")
    a = ubx_frame(0x01, 0x02, bytes(28))
    got, fr = frame_bytes(nmea + a + rtcm + a + nmea)
    assert len(got) == 2 and fr.stats.garbage_bytes == 0
    assert fr.stats.nmea_sentences == 2 and fr.stats.rtcm_frames == 1
    assert fr.stats.other_protocol_bytes == 2 * len(nmea) + len(rtcm)


def test_crc24q_check_value():
    # RTCM3 CRC-24Q of "123456789" is 0xCDE703 (catalogue check value)
    assert crc24q(b"123456789") == 0xCDE703


def test_checksum_long_and_short_agree():
    rnd = random.Random(1)
    for n in (0, 1, 63, 64, 65, 500, 4000):
        body = bytes(rnd.randrange(256) for _ in range(n))
        a = b = 0
        for x in body:
            a, b = (a + x) & 0xFF, (b + a + x) & 0xFF
        assert ubx_checksum(body) == (a, b)


@pytest.mark.parametrize("piece", [1, 5, 97, 4096])
def test_feeding_in_pieces_gives_the_same_frames(piece):
    data, frames = _mixed()
    f = UbxFramer()
    got = []
    for k in range(0, len(data), piece):
        got += f.feed(data[k : k + piece])
    assert [(g.offset, g.raw) for g in got] == [(x.offset, x.raw) for x in frames]


def test_corrupt_pyubx2_files_keep_every_intact_frame():
    """BADCK2 (a bad checksum), BADHDR (a damaged header), MIXED3BADCK, BADEOF1-3 (cut at the
    end): every frame pyubx2 can read there is kept, and the damage is counted."""
    for name, min_lost in (("BADCK2", 1), ("BADHDR", 1), ("MIXED3BADCK", 1), ("BADEOF1", 1), ("BADEOF2", 1), ("BADEOF3", 1)):
        data = shared_file(f"ubx/pyubx2/pygpsdata-{name}.log").read_bytes()
        frames, fr = frame_bytes(data)
        assert len(frames) >= pyubx2_count(data, parse=True), name
        assert fr.stats.garbage_bytes > 0 and len(fr.discards) >= min_lost, name


def test_stray_rtcm_preamble_does_not_hold_up_the_stream():
    """A garbage 0xD3 whose next bytes read as an RTCM length of 255 must not make a live
    stream wait 261 bytes for a frame that is already complete behind it."""
    a = ubx_frame(0x01, 0x03, bytes(16))
    f = UbxFramer()
    assert [x.raw for x in f.feed(b"\xd3\x00\xff" + a)] == [a]
    assert f.stats.garbage_bytes == 3 and f.stats.rtcm_frames == 0


def test_cut_long_frame_does_not_hold_up_what_follows():
    """A 1 KiB MON/RXM-style frame cut after its header (USB drop): the NAV frame that follows is
    returned at once, not after 1 KiB of later traffic has filled the claimed length."""
    long_frame = ubx_frame(0x02, 0x15, bytes(range(256)) * 4)
    nav = ubx_frame(0x01, 0x03, bytes(16))
    f = UbxFramer()
    got = f.feed(long_frame[:40] + nav)
    assert [x.raw for x in got] == [nav] and f.stats.cut_frames == 1
    assert got[0].offset == 40 and f.discards[0].length == 40
    # an intact long frame arriving in small pieces is still assembled whole
    f2 = UbxFramer()
    out = []
    for k in range(0, len(long_frame + nav), 7):
        out += f2.feed((long_frame + nav)[k : k + 7])
    assert [x.raw for x in out] == [long_frame, nav] and f2.stats.cut_frames == 0


@pytest.mark.parametrize("name,runs", [
    ("BADCK2", [(758, 532)]),  # one NAV frame (532 bytes as its header claims) with a bad checksum
    ("BADHDR", [(352, 100)]),  # one 100-byte NAV-PVT whose sync reads B5 77
    ("MIXED3BADCK", [(230, 100), (404, 10)]),  # a bad-checksum NAV-PVT, then a headless tail at EOF
])
def test_corrupt_files_lose_exactly_the_broken_frame(name, runs):
    data = shared_file(f"ubx/pyubx2/pygpsdata-{name}.log").read_bytes()
    frames, fr = frame_bytes(data)
    assert [(d.offset, d.length) for d in fr.discards] == runs
    # and everything else is a frame: no byte lost beyond the broken ones and NMEA skipped
    assert sum(len(f.raw) for f in frames) + fr.stats.other_protocol_bytes + sum(n for _, n in runs) == len(data)
