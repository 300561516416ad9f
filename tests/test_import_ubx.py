"""`ins-import ubx`: raw u-blox logs beside an IMU CSV, and what the importers say they assumed."""
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from gnss.gpstime import GPS_UNIX_OFFSET_S
from gnss.ubx_encode import encode_epoch
from ins.cli.importer import main as ins_import
from ins.importers.ubx import read_ubx
from ins.log import LogReader
from ins.types import FIX_2D, FIX_3D, GnssFix

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ubx" / "pyubx2"
T0 = 1400 * 604800.0 + 3600.0  # a GPS time (s) inside week 1400


def _fixes(n=20):
    out = []
    for k in range(n):
        out.append(GnssFix(t_s=T0 + k, lat_rad=math.radians(40.0 + 1e-5 * k), lon_rad=math.radians(-105.0),
                           h_m=1600.0 + 0.1 * k, v_ned_mps=np.array([1.1, 0.0, 0.0]), h_acc_m=0.5 + 0.01 * k,
                           v_acc_m=0.9, s_acc_mps=0.12, fix_type=FIX_2D if k == 5 else FIX_3D,
                           valid=k != 7, num_sv=9))
    return out


def _imu_csv(path, n=2500):
    # The GNSS_IMU recorder layout ins-import rtklib reads: ax ay az g, gx gy gz °/s, t ms.
    rows = [f"0.0,0.0,-1.0,{0.001 * k:.3f},0.2,0.3,{5000 + 10 * k}" for k in range(n)]
    rows[100] = rows[99].rsplit(",", 1)[0] + ",6000"  # same six values as the row before: repeat
    path.write_text("\n".join(rows) + "\n")


def _write_tag(path, start_gps_s, records):
    hdr = b"TIMETAG RTKLIB test".ljust(60, b"\0")
    frac, whole = math.modf(start_gps_s + GPS_UNIX_OFFSET_S)
    body = struct.pack("<IId", 123456, int(whole), frac) + b"".join(struct.pack("<II", *r) for r in records)
    path.write_bytes(hdr + body)


def test_synthetic_lea6_log_decodes_accuracies_and_usability(tmp_path):
    truth = _fixes()
    data = b"".join(encode_epoch(f) for f in truth)
    p = tmp_path / "rx.ubx"
    p.write_bytes(data)
    fixes, _ = read_ubx(p)
    assert len(fixes) == len(truth)
    for f, t in zip(fixes, truth):
        # NAV-POSLLH carries lat/lon in 1e-7 °, height and hAcc/vAcc in mm; sAcc in cm/s:
        # tolerances are half those quanta.
        assert abs(math.degrees(f.lat_rad - t.lat_rad)) <= 0.6e-7
        assert abs(f.h_m - t.h_m) <= 0.6e-3
        assert abs(f.h_acc_m - t.h_acc_m) <= 0.6e-3 and abs(f.v_acc_m - t.v_acc_m) <= 0.6e-3
        assert abs(f.s_acc_mps - t.s_acc_mps) <= 0.006
        assert abs(f.t_s - t.t_s) <= 1e-3  # iTOW is in ms
    assert [f.usable for f in fixes] == [t.fix_type == FIX_3D and t.valid for t in truth]


def test_ubx_tag_gives_host_times(tmp_path):
    data = b"".join(encode_epoch(f) for f in _fixes(5))
    p = tmp_path / "rx.ubx"
    p.write_bytes(data)
    per = len(data) // 5
    # One tag record per epoch's bytes, received 0.2 s after the epoch: the first message of
    # epoch k ends inside record k, so its host time is that record's, to the ms tick.
    tag = tmp_path / "rx.ubx.tag"
    _write_tag(tag, T0, [(1000 * k + 200, per * (k + 1)) for k in range(5)])
    fixes, _ = read_ubx(p, tag)
    assert np.allclose([f.device_time_s - f.t_s for f in fixes], 0.2, atol=1e-6)


def test_cli_ubx_writes_log_and_reports_assumptions(tmp_path, capsys):
    truth = _fixes()
    (tmp_path / "rx.ubx").write_bytes(b"".join(encode_epoch(f) for f in truth))
    _imu_csv(tmp_path / "imu.csv")
    out = tmp_path / "log.mcap"
    rc = ins_import(["ubx", "--ubx", str(tmp_path / "rx.ubx"), "--imu", str(tmp_path / "imu.csv"), "--out", str(out)])
    assert rc == 0
    err = capsys.readouterr().err
    assert "1 of 2500 IMU rows repeat the previous row" in err
    assert "assumed: IMU profile adis16354 (no --imu-profile), identity IMU-to-body rotation" in err
    fixes = LogReader(out).fixes()
    assert len(fixes) == len(truth) and sum(f.usable for f in fixes) == len(truth) - 2


def test_cli_ubx_not_a_ubx_file(tmp_path, capsys):
    (tmp_path / "rx.ubx").write_bytes(b"hello, this is text\n" * 10)
    _imu_csv(tmp_path / "imu.csv")
    rc = ins_import(["ubx", "--ubx", str(tmp_path / "rx.ubx"), "--imu", str(tmp_path / "imu.csv"),
                     "--out", str(tmp_path / "o.mcap")])
    assert rc != 0
    err = capsys.readouterr().err
    assert "no UBX frame found" in err and "Traceback" not in err


@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/data/ubx not present beside the checkout")
@pytest.mark.parametrize("name,kinds", [("pygpsdata-MIXED.log", "lea6+pvt"), ("pygpsdata-NAV.log", "nav")])
def test_real_logs(name, kinds):
    fixes, stats = read_ubx(SHARED / name)
    assert len(fixes) > 0
    usable = [f for f in fixes if f.usable]
    assert usable, "a real static log should have 3D fixes"
    for f in usable:
        # Real receiver accuracies: finite and between 1 mm and 1 km (hAcc/vAcc in mm, u32).
        assert 1e-3 <= f.h_acc_m < 1e3 and 1e-3 <= f.v_acc_m < 1e3
        assert -90 <= math.degrees(f.lat_rad) <= 90
    if kinds == "lea6+pvt":
        # 38 s at 1 Hz: one fix per epoch, not one per message (±2 for a cut first/last epoch).
        assert 36 <= len(fixes) <= 40
