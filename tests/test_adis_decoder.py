"""ADIS16354 bridge decoder: shared vectors, resync, sequence gaps, clock unwrap, scaling, flags."""
import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from drivers import adis16354 as adis
from drivers.adis16354 import AdisDecoder, counts_from_si, encode_frame, frames_to_batch
from ins.config import resolve_profile
from ins.errors import InputError
from ins.types import FLAG_ALARM, FLAG_GAP_BEFORE, FLAG_NEW_DATA, FLAG_REPEATED, FLAG_SATURATED

VECTORS = json.loads((Path(__file__).parent / "vectors" / "adis_frames.json").read_text())["vectors"]
FLAG_BITS = {"NEW_DATA": FLAG_NEW_DATA, "ALARM": FLAG_ALARM, "SATURATED": FLAG_SATURATED,
             "REPEATED": FLAG_REPEATED, "GAP_BEFORE": FLAG_GAP_BEFORE}
G0 = 9.80665


@pytest.fixture(scope="module")
def prof():
    return resolve_profile("adis16354", "imu")


def by_kind(kind):
    return [v for v in VECTORS if v["kind"] == kind]


def test_crc_vectors():
    for v in by_kind("crc"):
        assert adis.crc16_ccitt_false(bytes.fromhex(v["data_hex"])) == v["crc"]
    assert adis.crc16_ccitt_false(b"123456789") == 0x29B1  # the catalogued check value


@pytest.mark.parametrize("v", by_kind("data"), ids=lambda v: v["name"])
def test_data_vectors_decode(v, prof):
    raw = bytes.fromhex(v["hex"])
    assert encode_frame(v["seq"], v["clock_us"], v["words"], v["diag_stat"]) == raw
    dec = AdisDecoder(prof)
    (fr,) = dec.feed(raw, 0.0)
    assert fr.offset == 0 and fr.raw == raw and fr.seq == v["seq"] and fr.clock_us_unwrapped == v["clock_us"]
    assert list(fr.words) == v["words"] and fr.diag_stat == v["diag_stat"]
    b = frames_to_batch([fr], prof, range_dps=v["range_dps"])
    # scale factors are exact decimal products: agree to float rounding (1e-9 relative)
    np.testing.assert_allclose(np.degrees(b.omega_ib_b_rps[0]), v["gyro_dps"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.f_ib_b_mps2[0] / G0, v["accel_g"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.temp_c[0], v["temp_c"], rtol=1e-9)
    want = 0
    for name in v["flags"]:
        want |= FLAG_BITS[name]
    assert int(b.flags[0]) == want, (v["name"], int(b.flags[0]), v["flags"])


def test_accel_scale_is_the_354s_not_the_350s(prof):
    # 1 g at rest must read about 1 g, not the 5.4x the Linux driver's ADIS16350 factor gives
    w = counts_from_si(np.zeros(3), [0.0, 0.0, -G0], 25.0, prof)
    code = adis.twos(int(w[6]), 14)
    assert code == round(-1000 / 0.4672)  # -2140 LSB at 0.4672 mg/LSB
    dec = AdisDecoder(prof)
    b = frames_to_batch(dec.feed(encode_frame(0, 0, w), 0.0), prof)
    assert abs(b.f_ib_b_mps2[0, 2] + G0) < 0.4672e-3 * G0  # within one LSB


@pytest.mark.parametrize("v", by_kind("stream"), ids=lambda v: v["name"])
@pytest.mark.parametrize("piece", [1, 7, 36, 10000])
def test_stream_vectors_resync(v, piece, prof):
    """The same stream, fed in pieces of any size, gives the same frames and counters as the C
    parser (test_firmware runs the same vectors through adis_frame.c)."""
    data = bytes.fromhex(v["hex"])
    dec = AdisDecoder(prof)
    frames = []
    for k in range(0, len(data), piece):
        frames += dec.feed(data[k : k + piece], float(k))
    replies = list(dec.replies)
    # data frames and replies interleave in the vector; compare each kind in order
    want_data = [i for i, t in zip(v["frame_ids"], v["frame_types"]) if t == 1]
    want_replies = [i for i, t in zip(v["frame_ids"], v["frame_types"]) if t == 2]
    assert [f.seq for f in frames] == want_data
    assert [r[0] for r in replies] == want_replies
    assert dec.stats.crc_errors == v["crc_errors"]
    assert dec.stats.length_errors == v["length_errors"]
    assert dec.stats.garbage_bytes == v["garbage_bytes"]
    assert dec.stats.samples_lost == v["samples_lost"]
    # every frame's offset points at its bytes in the stream
    for f in frames:
        assert data[f.offset : f.offset + len(f.raw)] == f.raw


def test_discarded_runs_have_offsets(prof):
    good = [encode_frame(i, 1221 * i, [0x8000] * 11) for i in range(3)]
    junk = b"\x01\x02\x03\x04\x05"
    data = good[0] + junk + good[1] + good[2]
    dec = AdisDecoder(prof)
    assert len(dec.feed(data)) == 3
    (d,) = dec.discards
    assert (d.offset, d.length) == (36, 5) and dec.stats.resyncs == 1


def test_sequence_and_clock_wrap(prof):
    """Sequence wraps at 65536 and the u32 µs clock at 2^32 (71.6 min): unwrapped time is
    continuous and no sample counts as lost across either wrap."""
    period_us = 1221  # 819.2 samples/s, rounded to the µs the bridge clock counts
    start_seq, start_clock = 65530, (1 << 32) - 5 * period_us
    frames_b = b"".join(encode_frame(start_seq + i, start_clock + i * period_us, [0x8000] * 11) for i in range(12))
    dec = AdisDecoder(prof)
    fr = dec.feed(frames_b, 0.0)
    t = np.array([f.clock_us_unwrapped for f in fr])
    assert np.all(np.diff(t) == period_us)
    assert t[-1] - t[0] == 11 * period_us and t[-1] > (1 << 32)
    assert dec.stats.samples_lost == 0 and [f.seq for f in fr][5:7] == [65535, 0]


def test_sequence_gaps_counted_and_flagged(prof):
    seqs = [10, 11, 15, 16, 16, 20]  # lost 3, lost 0, duplicate, lost 3
    data = b"".join(encode_frame(s, s * 1221, [0x8000] * 11) for s in seqs)
    dec = AdisDecoder(prof)
    fr = dec.feed(data, 0.0)
    assert [f.lost_before for f in fr] == [0, 0, 3, 0, 0, 3]
    assert dec.stats.samples_lost == 6 and dec.stats.duplicates == 1
    b = frames_to_batch(fr, prof)
    assert list((b.flags & FLAG_GAP_BEFORE) != 0) == [False, False, True, False, False, True]
    assert (b.flags[4] & FLAG_REPEATED) and not b.usable[4]
    # dt spans the gap (integrating it bridges the lost samples); first frame gets the nominal period
    np.testing.assert_allclose(b.dt_s, [1 / 819.2, 1221e-6, 4 * 1221e-6, 1221e-6, 0.0, 4 * 1221e-6], rtol=1e-3)


def test_gap_longer_than_sequence_wrap_uses_the_clock(prof):
    """A 100 s silence at 819.2 /s loses 81 920 samples: more than one sequence wrap, which only
    the bridge clock can tell."""
    period = 1 / 819.2
    lost = 81920 - 1
    s1 = (5 + lost + 1) % 65536
    c1 = int(round((5 + lost + 1) * period * 1e6))
    data = encode_frame(5, int(round(5 * period * 1e6)), [0x8000] * 11) + encode_frame(s1, c1, [0x8000] * 11)
    dec = AdisDecoder(prof)
    fr = dec.feed(data, 0.0)
    assert fr[1].lost_before == lost


def test_clock_gap_longer_than_a_wrap_uses_host_time(prof):
    """Unplugged for 80 min (more than the 71.6 min clock wrap): the host clock supplies the
    missing wrap, so bridge time stays continuous within the host's ~ms accuracy."""
    dec = AdisDecoder(prof)
    gap_us = 80 * 60 * 1_000_000
    a = dec.feed(encode_frame(0, 1000, [0x8000] * 11), 100.0)
    b = dec.feed(encode_frame(1, (1000 + gap_us) % (1 << 32), [0x8000] * 11), 100.0 + gap_us * 1e-6)
    assert b[0].clock_us_unwrapped - a[0].clock_us_unwrapped == gap_us


def test_counts_round_trip_within_half_lsb(prof):
    rng = np.random.default_rng(7)
    om = np.radians(rng.uniform(-290, 290, (200, 3)))
    f = rng.uniform(-1.6, 1.6, (200, 3)) * G0
    temp = rng.uniform(-20, 70, (200, 3))
    w = counts_from_si(om, f, temp, prof)
    d = adis.decode_words(w, prof)
    sc = adis.scaling(prof)
    # quantization: the round trip is off by at most half an LSB (plus float noise)
    assert np.max(np.abs(d["omega_rps"] - om)) <= 0.5 * sc.gyro_rps_per_lsb * (1 + 1e-9)
    assert np.max(np.abs(d["f_mps2"] - f)) <= 0.5 * sc.accel_mps2_per_lsb * (1 + 1e-9)
    assert np.max(np.abs(d["temp_c"] - temp)) <= 0.5 * 0.1453 * (1 + 1e-9)
    assert d["nd"].all() and not d["ea"].any() and not d["saturated"].any()


def test_saturation_limits(prof):
    sc = adis.scaling(prof)
    # ±300 °/s at 0.07326 °/s/LSB is 4095 LSB; margin 2 LSB → 4093 and above saturate
    assert sc.gyro_sat_lsb == pytest.approx(300 / 0.07326 - 2)
    assert sc.accel_sat_lsb == pytest.approx(1700 / 0.4672 - 2)
    below = counts_from_si(np.radians([299.5, 0, 0]), [0, 0, -G0], 25.0, prof)
    at = counts_from_si(np.radians([299.9, 0, 0]), [0, 0, -G0], 25.0, prof)
    assert not adis.decode_words(below, prof)["saturated"][0]
    assert adis.decode_words(at, prof)["saturated"][0]
    # at ±75 °/s range the same 100 °/s is far beyond full scale
    w = counts_from_si(np.radians([100.0, 0, 0]), [0, 0, -G0], 25.0, prof, range_dps=75)
    assert adis.decode_words(w, prof, range_dps=75)["saturated"][0]


def test_diag_overrange_sets_saturated_and_alarm(prof):
    w = counts_from_si(np.zeros(3), [0, 0, -G0], 25.0, prof, ea=True)
    dec = AdisDecoder(prof)
    b = frames_to_batch(dec.feed(encode_frame(0, 0, w, diag_stat=adis.DIAG_OVERRANGE)), prof)
    assert b.flags[0] & FLAG_SATURATED and b.flags[0] & FLAG_ALARM and not b.usable[0]


def test_unknown_range_is_a_clear_error(prof):
    with pytest.raises(InputError, match="200"):
        adis.scaling(prof, range_dps=200)


def test_smpl_prd_rates(prof):
    # datasheet: t_s = t_b (N_s + 1); factory 0x01 → 819.2 samples/s
    assert adis.smpl_prd_rate_hz(0x01, prof) == pytest.approx(819.2, rel=1e-4)
    assert adis.smpl_prd_rate_hz(0x80, prof) == pytest.approx(1 / 18.921e-3, rel=1e-9)
    assert adis.smpl_prd_for_rate(819.2, prof) == 0x01
    assert adis.smpl_prd_rate_hz(adis.smpl_prd_for_rate(100.0, prof), prof) == pytest.approx(100.0, rel=0.05)
    assert adis.sens_avg_value(300, 16, prof) == 0x0404
    assert adis.sens_avg_value(75, 1, prof) == 0x0100
    with pytest.raises(InputError, match="power of two"):
        adis.sens_avg_value(300, 12, prof)


# --- the bridge's configure(), against a fake bridge that answers like the firmware ---------
class FakeBridge:
    """In-memory port: parses host commands like adis_bridge.ino and answers read commands.
    ``stick=False`` makes writes to SENS_AVG ignored (a read-back mismatch); ``mute`` no answer."""

    def __init__(self, stick=True, mute=False):
        self.regs = {adis.REG_SMPL_PRD: 0x0001, adis.REG_SENS_AVG: 0x0402}
        self.out = bytearray()
        self.stick, self.mute = stick, mute
        self.streaming = True
        self.seq = 0
        self.port = "fake-bridge"

    @property
    def in_waiting(self):
        return len(self.out)

    def write(self, data):
        i = 0
        while i + 4 <= len(data):
            assert data[i : i + 2] == adis.SYNC
            t, n = data[i + 2], data[i + 3]
            body = data[i + 2 : i + 4 + n]
            assert struct.unpack_from("<H", data, i + 4 + n)[0] == adis.crc16_ccitt_false(body)
            pl = data[i + 4 : i + 4 + n]
            if t == adis.CMD_WRITE:
                addr, val = struct.unpack("<BH", pl)
                if self.stick or addr != adis.REG_SENS_AVG:
                    self.regs[addr] = val
            elif t == adis.CMD_READ and not self.mute:
                # a data frame in front of the reply: the decoder must keep both apart
                self.out += encode_frame(self.seq, self.seq * 1221, [0x8000] * 11)
                self.seq += 1
                self.out += adis.encode_read_reply(pl[0], self.regs.get(pl[0], 0))
            elif t == adis.CMD_STOP:
                self.streaming = False
            elif t == adis.CMD_START:
                self.streaming = True
            i += 6 + n
        return len(data)

    def read(self, n=1):
        b = bytes(self.out[:n])
        del self.out[:n]
        return b


def test_bridge_configure_reads_back(prof):
    port = FakeBridge()
    br = adis.AdisBridge(port, prof)
    cfg = br.configure(range_dps=150, smpl_prd=0x03, sens_avg=4, timeout_s=0.2)
    assert port.regs[adis.REG_SMPL_PRD] == 0x03 and port.regs[adis.REG_SENS_AVG] == 0x0202
    assert cfg["range_dps"] == 150 and cfg["rate_hz"] == pytest.approx(1 / (0.61035e-3 * 4))
    assert not port.streaming
    br.start()
    assert port.streaming
    # data frames that came in while configuring are kept, not lost
    assert [f.seq for f in br.read_frames()] == [0, 1]
    assert br.to_batch([]).t_s.size == 0 and br.range_dps == 150


def test_bridge_configure_mismatch_raises(prof):
    from ins.errors import DeviceError

    br = adis.AdisBridge(FakeBridge(stick=False), prof)
    with pytest.raises(DeviceError, match="did not stick"):
        br.configure(range_dps=75, timeout_s=0.2)


def test_bridge_silent_raises(prof):
    from ins.errors import DeviceError

    br = adis.AdisBridge(FakeBridge(mute=True), prof)
    with pytest.raises(DeviceError, match="no answer"):
        br.configure(timeout_s=0.05)


def test_bridge_restart_keeps_device_time_continuous(prof):
    """The bridge reboots 2 s into a gap (seq and µs clock start over): detected, flagged as a
    gap, device time continues by the host clock; the samples lost are only estimated (gap ×
    nominal rate) and kept apart from the sequence-counted samples_lost."""
    dec = AdisDecoder(prof)
    before = dec.feed(b"".join(encode_frame(5000 + i, 600_000_000 + 1221 * i, [0x8000] * 11) for i in range(3)), 50.0)
    after = dec.feed(encode_frame(0, 1_500, [0x8000] * 11) + encode_frame(1, 2_721, [0x8000] * 11), 53.0)
    assert after[0].restarted and not after[1].restarted and dec.stats.restarts == 1
    assert after[0].clock_us_unwrapped - before[-1].clock_us_unwrapped == 3_000_000
    assert after[0].lost_before == 0 and dec.stats.samples_lost == 0
    # the host reads in bursts: this estimate is good to the USB latency (a few samples)
    assert dec.stats.samples_lost_estimated == round(3 * 819.2) - 1
    assert after[1].clock_us_unwrapped - after[0].clock_us_unwrapped == 1221
    b = frames_to_batch(before + after, prof)
    assert np.all(np.diff(b.device_time_s) > 0) and b.flags[3] & FLAG_GAP_BEFORE and not b.flags[4] & FLAG_GAP_BEFORE



def test_reopen_discards_once_and_names_stay_importable(prof):
    """The run bookkeeping shared with the UBX framer (ins.framing): a reopen with an empty
    buffer records nothing; one with a half frame records one run at its stream offset and
    the next good frame's offset counts those bytes. Discard stays importable from both
    decoders' modules (tests and tools import it there)."""
    from gnss import ubx_framing
    from ins.framing import Discard

    assert adis.Discard is Discard and ubx_framing.Discard is Discard
    dec = AdisDecoder(prof)
    dec.reset_sequence()  # nothing buffered: no run, no garbage
    assert (len(dec.discards), dec.stats.resyncs, dec.stats.garbage_bytes) == (0, 0, 0)
    dec.feed(encode_frame(1, 1000, [0x8000] * 11) + encode_frame(2, 2221, [0x8000] * 11)[:20])
    dec.reset_sequence()
    assert list(dec.discards) == [Discard(36, 20, "port reopened")] and dec.stats.resyncs == 1
    (f,) = dec.feed(encode_frame(0, 5000, [0x8000] * 11))
    assert f.offset == 56 and dec.stats.resyncs == 1

@pytest.mark.parametrize("rebooted", [False, True])
def test_reset_sequence_after_reopen(prof, rebooted):
    """After reset_sequence() (port reopened, or a stop/start): a bridge clock that ran on with
    the host's is kept exactly; one that started over is bridged by the host clock."""
    dec = AdisDecoder(prof)
    dec.feed(encode_frame(10, 1000, [0x8000] * 11) + encode_frame(11, 2221, [0x8000] * 11)[:20], 10.0)
    dec.reset_sequence()  # the half frame is discarded and counted
    assert dec.stats.garbage_bytes == 20
    clock = 1_500 if rebooted else 1000 + 500_123  # 0.5 s later by the host, 123 µs of USB latency
    (f,) = dec.feed(encode_frame(0 if rebooted else 12, clock, [0x8000] * 11), 10.5)
    assert f.restarted and f.lost_before == 0 and dec.stats.samples_lost == 0
    assert f.clock_us_unwrapped == (1000 + 500_000 if rebooted else clock)
    assert dec.stats.samples_lost_estimated == round(0.5 * 819.2) - 1


def test_sequence_jump_without_clock_jump_is_a_restart(prof):
    dec = AdisDecoder(prof)
    dec.feed(encode_frame(100, 10_000, [0x8000] * 11), math.nan)
    (f,) = dec.feed(encode_frame(40_000, 11_221, [0x8000] * 11), math.nan)
    # 39 899 samples claimed in 1.2 ms of bridge clock: not a gap but a restart (or a bad frame)
    assert f.restarted and dec.stats.samples_lost == 0


def test_frames_dropped_while_configuring_do_not_hide_the_gap(prof):
    """A replug: the old session's last frame at host 50 s, the rebooted bridge's frames read
    while configuring (dropped by the caller) at 53 s, the first frame after START at 53.1 s.
    Its interval spans the 3.1 s from the last frame kept, as the navigator must see the gap."""
    dec = AdisDecoder(prof)
    before = dec.feed(b"".join(encode_frame(5000 + i, 600_000_000 + 1221 * i, [0x8000] * 11) for i in range(3)), 50.0)
    dec.reset_sequence()  # the port reopened
    kept = dec.mark()
    dec.feed(encode_frame(0, 500_000, [0x8000] * 11) + encode_frame(1, 501_221, [0x8000] * 11), 53.0)
    dec.forget_since(kept)
    dec.reset_sequence()  # START
    (f,) = dec.feed(encode_frame(80, 600_000, [0x8000] * 11), 53.1)
    assert f.restarted and f.dt_us == pytest.approx(3.1e6, abs=1.0)
    assert f.clock_us_unwrapped - before[-1].clock_us_unwrapped == pytest.approx(3.1e6, abs=1.0)
