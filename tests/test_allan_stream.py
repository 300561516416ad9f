"""The compiled column extractor ins-allan reads MCAP logs with (ins.log.stream.stream_imu_columns)
must give exactly the numbers of the general stream (stream_imu), batch for batch, and the
spool built from it exactly the files built from ImuBatch chunks."""
import struct
import tempfile
from pathlib import Path

import numpy as np
import pytest

from ins.allan import spool_imu
from ins.errors import InputError
from ins.log import LogWriter
from ins.log.stream import ImuColumns, stream_imu, stream_imu_columns
from ins.types import ImuBatch

T0 = 1_400_000_000.0  # a GPS time in 2024


def _imu(n, seed):
    rng = np.random.default_rng(seed)
    return ImuBatch(t_s=T0 + np.arange(n) / 100.0, dt_s=np.full(n, 0.01), omega_ib_b_rps=rng.normal(0, 0.1, (n, 3)),
                    f_ib_b_mps2=rng.normal([0, 0, -9.8], 0.1, (n, 3)), device_time_s=np.arange(n) * 0.01 + 3.0,
                    seq=np.arange(n), temp_c=rng.normal(30, 1, (n, 3)), flags=np.zeros(n, np.uint16))


def _log(path, a, crash_safe=True, frame="imu"):
    with LogWriter(path, crash_safe=crash_safe, imu_frame_id=frame) as w:
        for i in range(0, len(a), 700):
            w.write_imu(a[i:i + 700])
    return path


def _same(rows, cols):
    assert [len(b) for b in rows] == [len(b) for b in cols]
    for b, c in zip(rows, cols):
        assert isinstance(c, ImuColumns)
        for k in ("t_s", "dt_s", "omega_ib_b_rps", "f_ib_b_mps2"):
            # bit-identical: the Allan outputs must not change with the reader
            assert np.array_equal(getattr(b, k), getattr(c, k)), k


@pytest.mark.parametrize("crash_safe,frame", [(True, "imu"), (False, "imu"), (True, "imu_link_with_a_long_name")])
def test_columns_equal_stream_imu(tmp_path, crash_safe, frame):
    """Unchunked and zstd-chunked logs, any frame_id length, small and large chunk sizes."""
    a = _imu(3000, seed=3)
    p = _log(tmp_path / "s.mcap", a, crash_safe, frame)
    for chunk in (512, 4096):
        _same(list(stream_imu(p, chunk)), list(stream_imu_columns(p, chunk)))
    got = list(stream_imu_columns(p, 512))
    assert max(len(b) for b in got) == 512  # really chunked
    assert np.array_equal(np.concatenate([b.y for b in got], axis=1)[3:].T, a.f_ib_b_mps2)


def test_columns_stop_at_damage_like_stream_imu(tmp_path):
    a = _imu(3000, seed=4)
    p = _log(tmp_path / "s.mcap", a)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(p.read_bytes()[: p.stat().st_size * 2 // 3])
    with pytest.warns(UserWarning, match=r"cut\.mcap: log damaged at byte \d+"):
        rows = list(stream_imu(cut, 512))
    with pytest.warns(UserWarning, match=r"cut\.mcap: log damaged at byte \d+"):
        cols = list(stream_imu_columns(cut, 512))
    _same(rows, cols)
    assert 0 < sum(len(b) for b in cols) < 3000


def _record(op, body):
    return bytes([op]) + struct.pack("<Q", len(body)) + body


def _s(x):
    return struct.pack("<I", len(x)) + x


def test_short_imu_message_is_a_clear_error(tmp_path):
    """A /imu message too short for sensor_msgs/Imu: an InputError naming its byte offset (the
    compiled extractor must never read past a record)."""
    chan = _record(0x04, struct.pack("<HH", 1, 1) + _s(b"/imu") + _s(b"cdr") + struct.pack("<I", 0))
    msg = _record(0x05, struct.pack("<HIQQ", 1, 0, 0, 0) + bytes(40))
    p = tmp_path / "short.mcap"
    magic = b"\x89MCAP0\r\n"
    p.write_bytes(magic + chan + msg + _record(0x0F, struct.pack("<I", 0)) + magic)
    offset = len(magic) + len(chan)
    for fn in (stream_imu, stream_imu_columns):
        with pytest.raises(InputError, match=rf"short\.mcap: log damaged at byte {offset}: an /imu"):
            list(fn(p, 512))


def test_record_walk_step():
    """The walk step both extractors inline (_message_at): a message's channel kind, payload
    span and next record; a Message record too short for its header is stepped over with kind 0;
    a cut-off record (length past ``end``) is status 0; a non-message record status 1."""
    from ins.log.stream import _message_at

    lut = np.zeros(1 << 16, np.uint8)
    lut[7] = 1
    msg = _record(0x05, struct.pack("<HIQQ", 7, 0, 0, 0) + bytes(5))  # header + 5 payload bytes
    tiny = _record(0x05, bytes(10))
    b = np.frombuffer(msg + tiny + _record(0x04, bytes(3)), np.uint8)
    end = len(b)
    assert _message_at(b, 0, end, lut) == (-1, 1, 9 + 22, 5, len(msg))
    assert _message_at(b, len(msg), end, lut) == (-1, 0, len(msg) + 9, 0, len(msg) + len(tiny))
    assert _message_at(b, len(msg) + len(tiny), end, lut)[0] == 1
    assert _message_at(b, 0, len(msg) - 1, lut)[0] == 0  # the message cut one byte short

def test_not_mcap_named(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"hello world, not a log")
    with pytest.raises(InputError, match=r"x\.mcap: not an MCAP file"):
        list(stream_imu_columns(p))


@pytest.mark.parametrize("gaps", ["split", "fill"])
def test_spool_from_columns_equals_spool_from_batches(tmp_path, gaps):
    """Gaps and a repeated stamp exercise every branch of the spool (cut, fill, drop)."""
    a = _imu(3000, seed=5)
    keep = np.ones(3000, bool)
    keep[1000:1004] = False  # a 4-sample gap
    keep[2500] = False  # and a 1-sample gap
    a = a[np.flatnonzero(keep)]
    a.t_s[1800] = a.t_s[1799]  # repeated timestamp (dropped), which leaves a 1-sample gap after it
    p = _log(tmp_path / "g.mcap", a)
    res = []
    for src in (stream_imu(p, 512), stream_imu_columns(p, 512)):
        w = tempfile.mkdtemp(dir=tmp_path)
        sp = spool_imu(src, w, "g", gaps)
        res.append((sp, [Path(f).read_bytes() for f in sp.files]))
    (s1, f1), (s2, f2) = res
    assert f1 == f2
    assert (s1.n, s1.segments, s1.filled, s1.dropped) == (s2.n, s2.segments, s2.filled, s2.dropped)
    assert s1.dropped == 1
    assert s1.filled == (4 + 1 + 1 if gaps == "fill" else 0)
    assert len(s1.segments) == (4 if gaps == "split" else 1)


@pytest.mark.parametrize("crash_safe", [True, False])
def test_tiny_windows(tmp_path, monkeypatch, crash_safe):
    """Windows of 4 KiB and a 512 B reserve: every /imu record (~400 B) is cut at some window end
    and moved to the reserve, and the zstd chunks (larger than both) are joined across windows;
    the samples must still come out exactly, for both readers."""
    import ins.log.stream as st

    a = _imu(1500, seed=6)
    p = _log(tmp_path / "w.mcap", a, crash_safe)
    ref_rows, ref_cols = list(stream_imu(p, 512)), list(stream_imu_columns(p, 512))
    monkeypatch.setattr(st, "_WINDOW", 4096)
    monkeypatch.setattr(st, "_RESERVE", 512)
    rows, cols = list(stream_imu(p, 512)), list(stream_imu_columns(p, 512))
    _same(rows, cols)
    _same(ref_rows, cols)
    _same(rows, ref_cols)
    assert np.array_equal(ImuBatch.concat(rows).seq, a.seq)


def test_chi2_quantile_equals_scipy_stats():
    """The interval's χ² quantile (scipy.special, to spare ins-allan the 1 s import of scipy.stats)
    is bit-identical to scipy.stats.chi2.ppf over the EDF range of a 24 h record."""
    from scipy.stats import chi2

    from ins.allan import ONE_SIGMA_CI, _chi2_ppf

    rng = np.random.default_rng(0)
    edf = np.concatenate([[1.0, 1.5, 2.0, 3.0, 8.64e6], rng.uniform(1, 50, 2000), 10 ** rng.uniform(0, 7, 2000)])
    for p in ((1 - ONE_SIGMA_CI) / 2, (1 + ONE_SIGMA_CI) / 2, 0.025, 0.975):
        assert np.array_equal(_chi2_ppf(p, edf), chi2.ppf(p, edf)), p
