"""The importers' bulk /imu writer must produce the very file the per-message writer does."""
import numpy as np

from ins.log import LogReader, LogWriter
from ins.types import ImuBatch


def _batch(n, seed=0):
    rng = np.random.default_rng(seed)
    t = 1.4e9 + np.arange(n) * 0.005 + rng.uniform(0, 1e-4, n)
    return ImuBatch(t_s=t, dt_s=np.full(n, 0.005), omega_ib_b_rps=rng.normal(size=(n, 3)),
                    f_ib_b_mps2=rng.normal(size=(n, 3)), seq=np.arange(n) - 3,
                    temp_c=rng.normal(25, 1, (n, 3)), flags=(rng.random(n) < 0.1).astype(np.uint16))


def _write(path, batches, method, block=None):
    w = LogWriter(path, source="test", config={"k": "v"})
    w.set_imu_noise(np.array([1e-6, 2e-6, 3e-6]), np.array([1e-3, 2e-3, 3e-3]))
    for b in batches:
        getattr(w, method)(b) if block is None else getattr(w, method)(b, block=block)
    w.close()
    return path.read_bytes()


def test_bulk_imu_bytes_equal_per_message(tmp_path):
    # Two batches (sequence numbers continue) and a block size that splits them unevenly:
    # the files must be identical byte for byte, so every MCAP/ROS reader sees the same log.
    bs = [_batch(1001, 1), _batch(517, 2)]
    bs[1].t_s += 10.0
    a = _write(tmp_path / "a.mcap", bs, "write_imu")
    b = _write(tmp_path / "b.mcap", bs, "write_imu_bulk", block=300)
    assert a == b


def test_bulk_imu_reads_back(tmp_path):
    b = _batch(2000)
    _write(tmp_path / "b.mcap", [b], "write_imu_bulk")
    r = LogReader(tmp_path / "b.mcap").imu()
    # Lossless float64 CDR fields: exact equality; the stamp is rounded to 1 ns (2^-30 s of
    # float64 resolution near 1.4e9 s is 0.2 µs, so 1 µs tolerance is the stored precision).
    assert np.array_equal(r.omega_ib_b_rps, b.omega_ib_b_rps)
    assert np.array_equal(r.f_ib_b_mps2, b.f_ib_b_mps2)
    assert np.array_equal(r.flags, b.flags)
    assert np.max(np.abs(r.t_s - b.t_s)) < 1e-6
