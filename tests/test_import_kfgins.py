"""KF-GINS and CSV readers on small hand-made files in the exact formats, and ins-import end to end."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from gnss.gpstime import SECONDS_PER_WEEK
from ins.cli.importer import main as import_main
from ins.errors import InputError
from ins.importers import csv as csvimp
from ins.importers import kfgins
from ins.importers.table import DataWarning

WEEK = 2374


def _kf_files(tmp_path, n=200, rate=100.0, sep=" "):
    """A level, stationary FRD IMU at 100 Hz: Δv_z = −g·dt, Δθ = Earth rate share (tiny)."""
    sow0 = 243258.0
    imu = ["% KF-GINS IMU file", "# comment line"]
    for k in range(n):
        t = sow0 + k / rate
        row = [t, 1e-7, -2e-7, 3e-7, 0.001, -0.002, -9.80 / rate]
        imu.append(sep.join(f"{x:.9f}" for x in row))
    gnss = ["# sow lat lon h sN sE sD"]
    for k in range(0, n, 100):
        t = sow0 + k / rate
        gnss.append(sep.join(str(x) for x in (t, 30.5, 114.3, 20.0, 0.02, 0.03, 0.05)))
    truth = []
    for k in range(0, n, 10):
        t = sow0 + k / rate
        truth.append(sep.join(str(x) for x in (WEEK, t, 30.5, 114.3, 20.0, 0.0, 0.0, 0.0, 1.0, -2.0, 270.0)))
    (tmp_path / "imu.txt").write_text("\n".join(imu) + "\n")
    (tmp_path / "gnss.txt").write_text("\n".join(gnss) + "\n")
    (tmp_path / "truth.nav").write_text("\n".join(truth) + "\n")
    return sow0


@pytest.mark.parametrize("sep", [" ", ",", "\t"])
def test_kfgins_readers_exact_format(tmp_path, sep):
    sow0 = _kf_files(tmp_path, sep=sep)
    imu = kfgins.read_imu(tmp_path / "imu.txt", gps_week=WEEK, rate_hz=100)
    assert len(imu) == 200
    assert imu.t_s[0] == pytest.approx(WEEK * SECONDS_PER_WEEK + sow0, abs=1e-6)
    assert imu.dt_s == pytest.approx(np.full(200, 0.01), abs=1e-6)
    # increments are stored as rate = Δ/dt and give the increments back exactly (to float rounding)
    assert imu.dv_b_mps[5] == pytest.approx([0.001, -0.002, -0.098], abs=1e-9)
    assert imu.f_ib_b_mps2[5, 2] == pytest.approx(-9.80, rel=1e-6)
    assert imu.dtheta_b_rad[5] == pytest.approx([1e-7, -2e-7, 3e-7], abs=1e-12)
    fx = kfgins.read_gnss(tmp_path / "gnss.txt", gps_week=WEEK)
    assert len(fx) == 2 and fx[0].lat_rad == pytest.approx(math.radians(30.5), abs=1e-15)
    assert np.diag(fx[0].pos_cov()) == pytest.approx([0.02**2, 0.03**2, 0.05**2])
    assert not fx[0].has_velocity and fx[0].usable
    tr = kfgins.read_truth(tmp_path / "truth.nav")
    assert len(tr) == 20 and tr.rpy_rad[0] == pytest.approx(np.radians([1.0, -2.0, 270.0]))
    assert tr.t_s[0] == pytest.approx(imu.t_s[0], abs=1e-6)


def test_kfgins_week_rollover_and_cut_last_line(tmp_path):
    p = tmp_path / "imu.txt"
    rows = [f"{604799.98 + 0.01 * k:.6f} 0 0 0 0 0 -0.098" if k < 2 else
            f"{0.01 * (k - 2):.6f} 0 0 0 0 0 -0.098" for k in range(5)]
    p.write_text("\n".join(rows) + "\n0.03 0 0 0 0")  # the recorder stopped mid-line
    with pytest.warns(DataWarning, match="line 6: cut last line"):
        imu = kfgins.read_imu(p, gps_week=10, rate_hz=100)
    assert len(imu) == 5
    assert np.diff(imu.t_s) == pytest.approx(np.full(4, 0.01), abs=1e-6)


@pytest.mark.parametrize("content,msg", [
    ("1 0 0 0 0 0 0\n2 0 0 0 0 0\n3 0 0 0 0 0 0\n", "line 2: 6 columns, expected 7"),
    ("1 0 0 0 0 0 0\n2 0 0 x 0 0 0\n3 0 0 0 0 0 0\n", "line 2: field 4 = 'x' is not a number"),
    ("1 0 0 0 0 0 0\n0.5 0 0 0 0 0 0\n3 0 0 0 0 0 0\n", "line 2: time 0.5 s does not increase"),
    ("1 0 0 0 0 0\n", "line 1: 6 columns, expected 7"),
])
def test_kfgins_errors_name_file_and_line(tmp_path, content, msg):
    p = tmp_path / "imu.txt"
    p.write_text(content)
    with pytest.raises(InputError, match=msg) as e:
        kfgins.read_imu(p, rate_hz=100)
    assert str(p) in str(e.value)


def test_kfgins_gnss_sigma_must_be_positive(tmp_path):
    p = tmp_path / "g.txt"
    p.write_text("100 30 114 20 0.02 0 0.05\n")
    with pytest.raises(InputError, match="line 1: position σ must be > 0"):
        kfgins.read_gnss(p)


def test_csv_gnss_reader(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("# my receiver\nt,lat_deg,lon_deg,h_m,vn_mps,ve_mps,vd_mps,sigma_n_m,sigma_e_m,sigma_d_m,num_sv\n"
                 "1436038458.5,40.1,-105.1,1580,1,2,3,0.5,0.6,0.9,12\n"
                 "1436038459.5,40.1,-105.1,1580,1,2,3,0.5,0.6,0.9,12\n")
    fx = csvimp.read_gnss(p)
    assert len(fx) == 2 and fx[0].v_ned_mps == pytest.approx([1, 2, 3])
    assert np.diag(fx[0].pos_cov()) == pytest.approx([0.25, 0.36, 0.81]) and fx[0].num_sv == 12
    p.write_text("t,lat_deg,lon_deg,height\n1,2,3,4\n")
    with pytest.raises(InputError, match=r"line 1: unknown column\(s\) height"):
        csvimp.read_gnss(p)
    p.write_text("t,lat_deg,lon_deg,h_m,h_acc_m,v_acc_m\n1,2,3,4,1,1\n2,2,3,x,1,1\n")
    with pytest.raises(InputError, match="line 3: column 'h_m' = 'x'"):
        csvimp.read_gnss(p)


def test_ins_import_kfgins_writes_log_with_mounting(tmp_path, capsys):
    from ins.log import LogReader

    _kf_files(tmp_path)
    out = tmp_path / "k.mcap"
    rc = import_main(["kfgins", "--imu", str(tmp_path / "imu.txt"), "--gnss", str(tmp_path / "gnss.txt"),
                      "--truth", str(tmp_path / "truth.nav"), "--rate", "100", "--out", str(out),
                      "--imu-rotation-rpy-deg", "0,0,90", "--lever-arm-m", "0.1,-0.2,-0.5",
                      "--time-offset-s", "0.01", "--imu-profile", "tactical"])
    assert rc == 0, capsys.readouterr().err
    r = LogReader(out)
    assert r.count("/imu") == 200 and r.count("/gnss/solution") == 2 and r.count("/truth/state") == 20
    m = r.profiles["mounting"]
    assert m.get("imu.imu_to_body_rpy_deg") == [0.0, 0.0, 90.0]
    assert m.get("antenna.lever_arm_b_m") == [0.1, -0.2, -0.5]
    assert m.get("imu.time_offset_s") == 0.01
    assert r.profiles["imu"].name == "tactical"
    imu = r.imu()
    # stored unrotated and unshifted: the log keeps the file's own axes and times
    assert imu.dv_b_mps[5] == pytest.approx([0.001, -0.002, -0.098], abs=1e-9)
    assert imu.t_s[0] == pytest.approx(WEEK * SECONDS_PER_WEEK + 243258.0, abs=1e-6)


def test_ins_import_bad_input_is_one_line_error(tmp_path, capsys):
    (tmp_path / "imu.txt").write_text("1 0 0 0 0 0 0\n2 0 0 0 0 0\n3 0 0 0 0 0 0\n")
    (tmp_path / "g.txt").write_text("1 30 114 20 1 1 1\n")
    rc = import_main(["kfgins", "--imu", str(tmp_path / "imu.txt"), "--gnss", str(tmp_path / "g.txt"),
                      "--out", str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err
    assert rc == 2 and "line 2: 6 columns" in err and "Traceback" not in err
    rc = import_main(["kfgins", "--imu", str(tmp_path / "nope.txt"), "--gnss", str(tmp_path / "g.txt"),
                      "--out", str(tmp_path / "x.mcap")])
    assert rc == 2 and "no such file" in capsys.readouterr().err
    rc = import_main(["kfgins", "--imu", str(tmp_path / "imu.txt"), "--gnss", str(tmp_path / "g.txt"),
                      "--lever-arm-m", "1,2", "--out", str(tmp_path / "x.mcap")])
    assert rc == 2 and "--lever-arm-m" in capsys.readouterr().err


def test_ins_import_rtklib_shared_drive(tmp_path, shared, capsys):
    from ins.log import LogReader

    d = shared("drive-0708")
    out = tmp_path / "d.mcap"
    rc = import_main(["rtklib", "--imu", str(d / "imu_1934.csv"), "--imu-tag", str(d / "imu_1934.csv.tag"),
                      "--pos", str(d / "gnss_1934_sf.pos"), "--geoid-separation", "-21.39",
                      "--mounting", "drive-0708", "--compress", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    r = LogReader(out)
    assert r.count("/imu") == 54860 and r.count("/gnss/solution") == 2197
    assert r.metadata["config"]["tag_clock_drift_ppm"].startswith("12.")
    out2 = tmp_path / "t.mcap"
    rc = import_main(["rtklib", "--imu", str(d / "imu_1934.csv"), "--imu-tag", str(d / "imu_1934.csv.tag"),
                      "--pos", str(d / "gnss_1934_sf.pos"), "--geoid-separation", "-21.39", "--as-truth",
                      "--compress", "--out", str(out2)])
    assert rc == 0
    r2 = LogReader(out2)
    assert r2.count("/gnss/solution") == 0 and r2.count("/truth/state") == 2197
    tr = r2.truth()
    assert tr.h_m[0] == pytest.approx(1601.474 - 21.39, abs=1e-6)


def test_ins_import_csv_end_to_end(tmp_path, capsys):
    from ins.log import LogReader

    imu = tmp_path / "imu.csv"
    rows = ["t,gx,gy,gz,ax,ay,az"] + [f"{1000 + 0.01 * k:.2f},0.001,0,0,0,0,-9.8" for k in range(300)]
    imu.write_text("\n".join(rows) + "\n")
    g = tmp_path / "g.csv"
    g.write_text("t,lat_deg,lon_deg,h_m,h_acc_m,v_acc_m\n1000.5,40,-105,1500,0.5,0.8\n1001.5,40,-105,1500,0.5,0.8\n")
    out = tmp_path / "c.mcap"
    assert import_main(["csv", "--imu", str(imu), "--gnss", str(g), "--out", str(out), "--lever-arm-m", "0,0,-1"]) == 0
    r = LogReader(out)
    assert r.count("/imu") == 300 and r.count("/gnss/solution") == 2
    assert r.profiles["mounting"].get("antenna.lever_arm_b_m") == [0.0, 0.0, -1.0]
    f = r.fixes()[0]
    assert f.h_acc_m == 0.5 and f.lat_rad == pytest.approx(math.radians(40))


def test_simulated_kfgins_drive_drill_against_truth(tmp_path, capsys):
    """A seeded simulated drive written in the KF-GINS formats, imported, drilled: the drill
    compares with /truth (IMU point, no lever arm) and its error is that of the solution."""
    from gnss.gpstime import SECONDS_PER_WEEK
    from ins.cli.outage import main as outage_main
    from ins.sim.trajectory import simulate_drive

    sim = simulate_drive(150.0, imu_rate_hz=100.0, gnss_rate_hz=1.0, seed=11, noise="adis16354", static_s=40.0)
    week = int(sim.imu.t_s[0] // SECONDS_PER_WEEK)
    sow = lambda t: t - week * SECONDS_PER_WEEK  # noqa: E731
    I = np.column_stack([sow(sim.imu.t_s), sim.imu.dtheta_b_rad, sim.imu.dv_b_mps])
    np.savetxt(tmp_path / "imu.txt", I, fmt="%.9f")
    # the 13-column variant (with NED velocity): the pipeline takes its heading from the GNSS
    # course, which 7-column position-only files do not give it
    G = np.array([[sow(f.t_s), math.degrees(f.lat_rad), math.degrees(f.lon_rad), f.h_m,
                   *np.sqrt(np.diag(f.pos_cov())), *f.v_ned_mps, *np.sqrt(np.diag(f.vel_cov()))]
                  for f in sim.fixes])
    np.savetxt(tmp_path / "gnss.txt", G, fmt="%.10f", delimiter=",")
    tr = sim.truth[::10]
    T = np.column_stack([np.full(len(tr), week), sow(tr.t_s), np.degrees(tr.lat_rad), np.degrees(tr.lon_rad),
                         tr.h_m, tr.v_ned_mps, np.degrees(tr.rpy_rad)])
    np.savetxt(tmp_path / "truth.nav", T, fmt="%.10f")
    log = tmp_path / "sim.mcap"
    assert import_main(["kfgins", "--imu", str(tmp_path / "imu.txt"), "--gnss", str(tmp_path / "gnss.txt"),
                        "--truth", str(tmp_path / "truth.nav"), "--rate", "100", "--out", str(log)]) == 0
    out = tmp_path / "o"
    assert outage_main([str(log), "--length", "10", "--start", "90", "--out", str(out), "--jobs", "1"]) == 0
    assert "reference: /truth" in capsys.readouterr().out
    row = json.loads((out / "outages.json").read_text())["outages"][0]
    # 10 s of ADIS16354-level noise after a 1.5 m GNSS-aided start: metres, not tens of metres
    assert 0.01 < row["horizontal_error_m"] < 20
    assert row["predicted_horizontal_sigma_m"] > 0.3  # at least the 1.5 m fixes' σ shrunk by the filter


def test_kfgins_round_trip_of_the_real_drive(tmp_path):
    """drive-0708 (bundled log) written in the KF-GINS formats and read back: the same samples."""
    from ins.config import mounting
    from ins.log import LogReader

    r = LogReader(Path(__file__).resolve().parents[1] / "examples" / "drive-0708.mcap")
    imu, fixes = r.imu(), r.fixes()
    C = mounting(r.profiles["mounting"]).C_b_imu
    kfgins.write_imu(tmp_path / "imu.txt", imu, C)
    kfgins.write_gnss(tmp_path / "gnss.txt", fixes, with_velocity=True)
    week = int(imu.t_s[0] // SECONDS_PER_WEEK)
    back = kfgins.read_imu(tmp_path / "imu.txt", gps_week=week, rate_hz=100)
    assert len(back) == len(imu)
    # 1 µs stamps (the text's 6 decimals); body-axis increments to 13 significant digits
    assert np.max(np.abs(back.t_s - imu.t_s)) < 1e-6
    assert np.allclose(back.dv_b_mps, imu.dv_b_mps @ C.T, rtol=1e-11, atol=1e-15)
    assert np.allclose(back.dtheta_b_rad, imu.dtheta_b_rad @ C.T, rtol=1e-11, atol=1e-15)
    g = kfgins.read_gnss(tmp_path / "gnss.txt", gps_week=week)
    assert len(g) == 2197
    # 1e-10° of latitude ≈ 11 µm (the text's 10 decimals); heights to 0.1 mm
    assert max(abs(a.lat_rad - b.lat_rad) for a, b in zip(g, fixes)) < math.radians(1e-10)
    assert max(abs(a.h_m - b.h_m) for a, b in zip(g, fixes)) < 1e-4
    assert np.allclose([a.v_ned_mps for a in g], [b.v_ned_mps for b in fixes], atol=1e-4)


def test_ins_import_warns_when_imu_and_gnss_times_do_not_overlap(tmp_path, capsys):
    _kf_files(tmp_path)
    rc = import_main(["kfgins", "--imu", str(tmp_path / "imu.txt"), "--gnss", str(tmp_path / "gnss.txt"),
                      "--rate", "100", "--out", str(tmp_path / "k.mcap")])
    assert rc == 0 and "do not overlap" not in capsys.readouterr().err  # same week for both: fine
    (tmp_path / "g2.txt").write_text("500000 30.5 114.3 20 0.02 0.03 0.05\n")
    rc = import_main(["kfgins", "--imu", str(tmp_path / "imu.txt"), "--gnss", str(tmp_path / "g2.txt"),
                      "--rate", "100", "--out", str(tmp_path / "k2.mcap")])
    assert rc == 0 and "do not overlap" in capsys.readouterr().err
