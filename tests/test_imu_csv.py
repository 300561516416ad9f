"""IMU CSV reader: round trip, and every defect named by file and line."""
import numpy as np
import pytest

from ins.errors import InputError
from ins.imu_csv import iter_imu_csv, load_imu_input, read_imu_csv, write_imu_csv
from ins.types import ImuBatch

HEADER = "t,gx,gy,gz,ax,ay,az\n"


def _write(tmp_path, text, name="imu.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_round_trip_is_lossless(tmp_path):
    rng = np.random.default_rng(1)
    t = 100.0 + np.arange(50) * 0.01
    b = ImuBatch.from_rates(t, rng.normal(size=(50, 3)), rng.normal(size=(50, 3)))
    p = tmp_path / "x.csv"
    write_imu_csv(p, b)
    r = read_imu_csv(p)
    # %.17g round-trips float64 exactly
    assert np.array_equal(r.t_s, b.t_s)
    assert np.array_equal(r.omega_ib_b_rps, b.omega_ib_b_rps)
    assert np.array_equal(r.f_ib_b_mps2, b.f_ib_b_mps2)
    assert np.allclose(r.dt_s, 0.01, rtol=1e-9)


def test_column_order_free_and_comments(tmp_path):
    p = _write(tmp_path, "# comment\n" "ax,ay,az,gx,gy,gz,t\n" "1,2,3,4,5,6,0.0\n\n" "7,8,9,10,11,12,0.5\n")
    r = read_imu_csv(p)
    assert r.t_s.tolist() == [0.0, 0.5]
    assert r.omega_ib_b_rps[1].tolist() == [10, 11, 12]
    assert r.f_ib_b_mps2[0].tolist() == [1, 2, 3]


#: Each defect, the file that has it, and what the error must say (file name, line, field).
DEFECTS = {
    "nan": (HEADER + "0,0,0,0,0,0,9.8\n" "0.01,nan,0,0,0,0,9.8\n", r"imu\.csv: line 3: NaN.*gx"),
    "unknown column": ("t,gx,gy,gz,ax,ay,az,mx\n0,0,0,0,0,0,0,0\n", r"imu\.csv: line 1: unknown column.*'mx'"),
    "missing column": ("t,gx,gy,gz,ax,ay\n0,0,0,0,0,0\n", r"line 1: missing column.*az"),
    "time backwards": (HEADER + "0,0,0,0,0,0,0\n0.01,0,0,0,0,0,0\n0.005,0,0,0,0,0,0\n",
                       r"line 4: time t=0.005 s goes backwards"),
    "time repeated": (HEADER + "0,0,0,0,0,0,0\n0,0,0,0,0,0,0\n", r"line 3: .*repeats"),
    "field count": (HEADER + "0,0,0,0,0,0,0\n0.01,0,0,0,0,0\n", r"line 3: 6 fields, expected 7"),
    "text field": (HEADER + "0,0,0,0,0,0,0\n0.01,0,abc,0,0,0,0\n", r"imu\.csv: line 3: field 3 is not a number: 'abc'"),
}


@pytest.mark.parametrize("text,message", DEFECTS.values(), ids=DEFECTS.keys())
def test_defect_named(tmp_path, text, message):
    p = _write(tmp_path, text)
    with pytest.raises(InputError, match=message):
        read_imu_csv(p)


def test_empty_and_headerless(tmp_path):
    with pytest.raises(InputError, match="empty file"):
        read_imu_csv(_write(tmp_path, ""))
    with pytest.raises(InputError, match="no data rows"):
        read_imu_csv(_write(tmp_path, HEADER, "h.csv"))
    with pytest.raises(InputError, match="cannot read"):
        load_imu_input(tmp_path / "absent.csv")


def test_load_imu_input_csv(tmp_path):
    p = _write(tmp_path, HEADER + "0,1,2,3,4,5,6\n0.01,1,2,3,4,5,6\n")
    assert len(load_imu_input(p)) == 2


def test_streaming_chunks_equal_whole_file(tmp_path):
    rng = np.random.default_rng(2)
    t = np.arange(1000) * 0.01
    b = ImuBatch.from_rates(t, rng.normal(size=(1000, 3)), rng.normal(size=(1000, 3)))
    p = tmp_path / "x.csv"
    write_imu_csv(p, b)
    chunks = list(iter_imu_csv(p, chunk_rows=333))
    assert len(chunks) == 4 and sum(len(c) for c in chunks) == 1000  # blocks of 333 file lines
    whole = ImuBatch.concat(chunks)
    assert np.array_equal(whole.t_s, t) and np.array_equal(whole.omega_ib_b_rps, b.omega_ib_b_rps)
    assert np.allclose(whole.dt_s, 0.01)  # dt continues across chunk boundaries


def test_streaming_names_the_line_across_a_chunk_boundary(tmp_path):
    rows = [f"{i * 0.01},0,0,0,0,0,0" for i in range(10)]
    rows[5] = "0.035,0,0,0,0,0,0"  # line 7 (header is line 1) goes back from line 6
    p = _write(tmp_path, HEADER + "\n".join(rows) + "\n")
    with pytest.raises(InputError, match=r"line 7: time t=0.035 s goes backwards .*t=0.04 s \(line 6\)"):
        list(iter_imu_csv(p, chunk_rows=5))  # first chunk ends at line 6
    with pytest.raises(InputError, match=r"line 7: time t=0.035 s goes backwards"):
        list(iter_imu_csv(p, chunk_rows=3))


def test_streaming_with_comments_and_bad_rows_in_later_blocks(tmp_path):
    rows = [f"{i * 0.01},0,0,0,0,0,-9.8" for i in range(50)]
    rows.insert(20, "# operator note")
    rows.insert(21, "")
    text = "# recorded on the bench\n" + HEADER + "\n".join(rows) + "\n"
    p = _write(tmp_path, text)
    b = ImuBatch.concat(list(iter_imu_csv(p, chunk_rows=7)))
    assert len(b) == 50 and np.allclose(np.diff(b.t_s), 0.01)
    rows[40] = "0.39,0,0,0,nan,0,-9.8"  # file line: 2 header lines + 2 note lines + 41
    p = _write(tmp_path, "# recorded on the bench\n" + HEADER + "\n".join(rows) + "\n", "n.csv")
    with pytest.raises(InputError, match=r"n\.csv: line 43: NaN or infinite value in ax"):
        list(iter_imu_csv(p, chunk_rows=7))
    rows[40] = "0.39,0,0,0,0,0,-9.8,1"
    p = _write(tmp_path, "# recorded on the bench\n" + HEADER + "\n".join(rows) + "\n", "f.csv")
    with pytest.raises(InputError, match=r"f\.csv: line 43: 8 fields, expected 7"):
        list(iter_imu_csv(p, chunk_rows=7))
