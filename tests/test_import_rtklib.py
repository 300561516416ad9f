"""RTKLIB readers: IMU CSV + .tag clock fit, .pos fixes; hand-made files and the shared drive."""
import math
import struct
import warnings

import numpy as np
import pytest

from gnss.gpstime import GPS_UNIX_OFFSET_S, gpst_datetime_to_gps_s
from ins.errors import InputError
from ins.importers.rtklib import (DataWarning, load_drive0708, read_imu_csv, read_pos, read_tag)
from ins.types import CARRIER_FIXED, CARRIER_FLOAT, FLAG_REPEATED

import datetime as dt


def _write_tag(path, start_unix, frac, records, tick_f=123456):
    hdr = b"TIMETAG RTKLIB demo5".ljust(60, b"\0")
    body = b"".join(struct.pack("<II", int(a), int(b)) for a, b in records)
    path.write_bytes(hdr + struct.pack("<IId", tick_f, start_unix, frac) + body)


def _imu_lines(n, t0_ms=5000, step_ms=10):
    rng = np.random.default_rng(7)
    lines = []
    for k in range(n):
        a = rng.normal([0.0, 0.0, 1.0], 0.01)
        g = rng.normal(0.0, 0.5, 3)
        lines.append(",".join(f"{x:.3f}" for x in (*a, *g)) + f",{t0_ms + step_ms * k}")
    return lines


def test_tag_clock_fit_recovers_drift_and_offset(tmp_path):
    n = 6000  # 60 s at 100 Hz
    lines = _imu_lines(n)
    csv = tmp_path / "imu.csv"
    csv.write_bytes(("\n".join(lines) + "\n").encode())  # LF now, CRLF when the tags were written
    ends = np.cumsum([len(l) + 2 for l in lines])
    dev_s = 5.0 + 0.01 * np.arange(n)
    start_unix, frac = 1752003261, 0.25
    drift = 20e-6
    gps0 = start_unix - GPS_UNIX_OFFSET_S + frac
    # true GPST of each sample: 3 s after the tag start at device time 5 s, 20 ppm fast
    t_true = gps0 + 3.0 + (1 + drift) * (dev_s - 5.0)
    rng = np.random.default_rng(1)
    latency = 0.002 + rng.exponential(0.004, n)  # USB + OS latency, never below 2 ms
    t_rx = t_true + latency
    # the PC sees the data in chunks of 1-4 lines
    recs, k = [], 0
    while k < n:
        k = min(n - 1, k + int(rng.integers(1, 5)))
        recs.append((round((t_rx[k] - gps0) * 1000), ends[k]))
        k += 1
    tag = tmp_path / "imu.csv.tag"
    _write_tag(tag, start_unix, frac, recs)
    info = {}
    imu = read_imu_csv(csv, tag, fit=info)
    fit = info["clock"]
    assert fit.line_end_bytes == 2
    # drift: 60 s of envelope points with ms tick rounding (±0.5 ms) → ≲ 1 ppm
    assert fit.drift == pytest.approx(drift, abs=1.5e-6)
    # the envelope sits at the 2 ms latency floor (+ rounding and bin-minimum bias < 1 ms)
    err = imu.t_s - t_true - 0.002
    assert np.max(np.abs(err)) < 1.0e-3
    assert len(imu) == n
    assert np.allclose(imu.device_time_s, dev_s)
    t = read_tag(tag)
    assert t["start_gps_s"] == pytest.approx(gps0) and len(t["records"]) == len(recs)


def test_imu_csv_units_cut_lines_repeats_comments(tmp_path):
    lines = ["19,0.027,1.013,-0.6",  # cut first line
             "# comment",
             "0.100,0.000,1.000,1.000,-2.000,90.000,1000",
             "0.100,0.000,1.000,1.000,-2.000,90.000,1009",  # stale re-read: same values, new t
             "0.200,-0.500,0.990,0.000,0.000,0.000,1019",
             "0.100,0.000,1.0"]  # cut last line
    p = tmp_path / "imu.csv"
    p.write_text("\r\n".join(lines))
    with pytest.warns(DataWarning) as rec:
        imu = read_imu_csv(p)
    msgs = [str(w.message) for w in rec]
    assert any("line 1" in m and "first" in m for m in msgs)
    assert any("line 6" in m and "last" in m for m in msgs)
    assert len(imu) == 3
    # g = 9.80665 m/s² exactly; 90 °/s = π/2 rad/s
    assert imu.f_ib_b_mps2[0] == pytest.approx([0.980665, 0.0, 9.80665], abs=1e-12)
    assert imu.omega_ib_b_rps[0, 2] == pytest.approx(math.pi / 2, abs=1e-12)
    assert list(imu.flags & FLAG_REPEATED) == [0, FLAG_REPEATED, 0]
    assert imu.device_time_s == pytest.approx([1.0, 1.009, 1.019])
    assert imu.dt_s[1:] == pytest.approx([0.009, 0.010])


def test_imu_csv_last_line_cut_inside_time(tmp_path):
    p = tmp_path / "imu.csv"
    p.write_text("0.1,0,1,0,0,0,810480\n0.1,0,1,0,0,0,810490\n0.1,0,1,0,0,0,8104")
    with pytest.warns(DataWarning, match="line 3"):
        imu = read_imu_csv(p)
    assert len(imu) == 2


@pytest.mark.parametrize("bad,msg", [("0.1,0,1,0,0,0", "line 2: 6 fields"),
                                     ("0.1,0,x,0,0,0,1010", "line 2: a field is not a number"),
                                     ("0.1,0,1,0,0,0,900", "line 2: time 900 ms goes back")])
def test_imu_csv_bad_middle_line_names_file_and_line(tmp_path, bad, msg):
    p = tmp_path / "imu.csv"
    p.write_text(f"0.1,0,1,0,0,0,1000\n{bad}\n0.1,0,1,0,0,0,1020\n0.1,0,1,0,0,0,1030\n")
    with pytest.raises(InputError, match=msg) as e:
        read_imu_csv(p)
    assert str(p) in str(e.value)


def test_tag_errors(tmp_path):
    p = tmp_path / "x.tag"
    p.write_bytes(b"TIMETAG")
    with pytest.raises(InputError, match="shorter than"):
        read_tag(p)
    p.write_bytes(b"NOTATAG".ljust(76, b"\0"))
    with pytest.raises(InputError, match="not an RTKLIB time-tag"):
        read_tag(p)
    with pytest.raises(InputError, match="cannot read"):
        read_tag(tmp_path / "missing.tag")


POS_HEAD = ("% program   : RTKLIB\n"
            "%  GPST            latitude(deg) longitude(deg) height(m) Q  ns  sdn(m) sde(m) sdu(m) "
            "sdne(m) sdeu(m) sdun(m) age(s) ratio vn(m/s) ve(m/s) vu(m/s) sdvn sdve sdvu sdvne sdveu sdvun\n")


def test_pos_reader_heights_velocity_covariance_snap(tmp_path):
    p = tmp_path / "s.pos"
    p.write_text(POS_HEAD +
                 "2025/07/08 19:34:18.499 40.0 -105.0 1600.0 1 21 0.03 0.04 0.05 0.02 -0.01 0.01 0 0 "
                 "1.0 2.0 0.5 0.1 0.1 0.2 0 0 0\n"
                 "2025/07/08 19:34:18.749 40.0 -105.0 1600.0 2 9 0.3 0.3 0.5 0 0 0 0 0 0 0 0 0.1 0.1 0.1 0 0 0\n"
                 "2025/07/08 19:34:18.900 40.0 -105.0 1600.0 5 5 3 3 5 0 0 0 0 0 0 0 0 0.1 0.1 0.1 0 0 0\n")
    fx = read_pos(p, geoid_separation_m=-21.39)
    t0 = gpst_datetime_to_gps_s(dt.datetime(2025, 7, 8, 19, 34, 18, 500000))
    # .499/.749 (truncated ms) land on the 0.25 s grid; .900 is not truncation and stays
    # (1e-6 s: float64 GPS seconds near 1.4e9 resolve 0.24 µs)
    assert [f.t_s - t0 for f in fx] == pytest.approx([0.0, 0.25, 0.4], abs=1e-6)
    assert fx[0].h_m == pytest.approx(1600.0 - 21.39, abs=1e-9)  # h = H + N
    assert fx[0].lat_rad == pytest.approx(math.radians(40.0), abs=1e-15)
    assert fx[0].v_ned_mps == pytest.approx([1.0, 2.0, -0.5])  # up 0.5 → down −0.5
    C = fx[0].pos_cov_ned_m2
    # sdne = +0.02 → +4e-4; sdeu = −0.01 → cov_eu −1e-4 → cov_ed +1e-4; sdun 0.01 → cov_nd −1e-4
    assert C[0, 0] == pytest.approx(0.03**2) and C[2, 2] == pytest.approx(0.05**2)
    assert C[0, 1] == pytest.approx(4e-4) and C[1, 2] == pytest.approx(1e-4) and C[0, 2] == pytest.approx(-1e-4)
    assert np.allclose(C, C.T)
    assert fx[0].carrier == CARRIER_FIXED and fx[1].carrier == CARRIER_FLOAT and fx[2].carrier == 0
    assert fx[0].num_sv == 21 and fx[0].gps_week == 2374
    assert all(f.usable for f in fx)


def test_pos_errors(tmp_path):
    p = tmp_path / "s.pos"
    p.write_text(POS_HEAD + "2025/07/08 19:34:18.499 40.0 -105.0 abc 1 21\n")
    with pytest.raises(InputError, match=r"line 3: field 'height\(m\)' = 'abc'"):
        read_pos(p)
    p.write_text(POS_HEAD + "2025/07/08 19:3x:18.499 40.0 -105.0 1 1 21\n")
    with pytest.raises(InputError, match="line 3: time"):
        read_pos(p)
    p.write_text("% (lat/lon/height=WGS84/geodetic,Q=1:fix)\n" + POS_HEAD +
                 "2025/07/08 19:34:18.499 40.0 -105.0 1600 1 21\n")
    with pytest.raises(InputError, match="geoid separation"):
        read_pos(p)


def test_drive0708_real_files(shared):
    d = shared("drive-0708")
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataWarning)  # this file's first and last lines are whole
        info = {}
        imu = read_imu_csv(d / "imu_1934.csv", d / "imu_1934.csv.tag", fit=info)
    fit = info["clock"]
    assert len(imu) == 54860
    assert int(np.count_nonzero(imu.flags & FLAG_REPEATED)) == 1138  # README: 1 138 repeats
    # README: slope about +12.6 ppm, residual 0.36 ms; 10 s envelope bins give 12.57 ppm, 0.36 ms
    assert fit.drift * 1e6 == pytest.approx(12.6, abs=0.3)
    assert fit.residual_s < 0.45e-3
    assert fit.line_end_bytes == 2  # the tags count CRLF, as the README says
    dt_ms = np.diff(imu.device_time_s) * 1e3
    assert dt_ms.min() == pytest.approx(8.0) and dt_ms.max() == pytest.approx(11.0)
    # the static start reads 1 g on the IMU's z axis (±2 %)
    assert np.linalg.norm(imu.f_ib_b_mps2[:1000].mean(0)) == pytest.approx(9.80, rel=0.02)
    imu2, fixes = load_drive0708(d)
    assert len(fixes) == 2197
    assert sum(f.carrier == CARRIER_FIXED for f in fixes) == 2189
    assert sum(f.carrier == CARRIER_FLOAT for f in fixes) == 8
    assert np.all(np.diff([f.t_s for f in fixes]) == pytest.approx(0.25))
    # ellipsoidal = MSL 1601.474 m + N (−21.39 m)
    assert fixes[0].h_m == pytest.approx(1601.474 - 21.39, abs=1e-6)
    # the IMU log spans the GNSS log within a few seconds (both about 9 min)
    assert abs(imu2.t_s[0] - fixes[0].t_s) < 10 and abs(imu2.t_s[-1] - fixes[-1].t_s) < 10


def test_imu_csv_first_line_cut_inside_its_first_field(tmp_path):
    p = tmp_path / "imu.csv"
    # "0.119,…" cut to "19,…": still 7 numbers, but 19 g would wreck the levelling
    p.write_text("19,0.027,1.013,-0.671,3.082,0.198,261906\n"
                 "0.116,0.031,0.985,-0.359,0.946,0.168,261916\n0.114,0.032,1.009,0.999,-3.815,0.191,261926\n")
    with pytest.warns(DataWarning, match="line 1: cut first line skipped"):
        imu = read_imu_csv(p)
    assert len(imu) == 2 and imu.f_ib_b_mps2[0, 0] == pytest.approx(0.116 * 9.80665)


def test_platform_option_lands_in_the_mounting(tmp_path):
    """--platform wheeled is stored in the log's mounting profile (alignment and NHC read it)."""
    from ins.cli.importer import build_mounting

    m = build_mounting(None, "0,0,90", None, None, "wheeled")
    assert m.get("platform.type") == "wheeled" and m.get("imu.imu_to_body_rpy_deg") == [0.0, 0.0, 90.0]
    assert build_mounting(None, None, None, None).get("platform.type") == "other"
