"""`ins-align` end to end: CSV and MCAP input, alignment.json contract, report.md, refusals and
bad input (exit 2 with a message, never a traceback)."""
import json
import math

import numpy as np
import pytest

from ins.cli.align import main
from ins.config import config_path, load_profile, noise_model
from ins.earth import gravity_ned, omega_ie_n
from ins.imu_csv import write_imu_csv
from ins.rotation import euler_to_dcm
from ins.sim.imu_errors import apply_imu_errors
from ins.types import GnssFix, ImuBatch

D = math.radians
KEYS = ["roll_deg", "pitch_deg", "yaw_deg", "roll_sigma_deg", "pitch_sigma_deg", "yaw_sigma_deg",
        "gyrocompass_feasible", "heading_source", "verdict", "blocks", "stats"]


def sim(profile, r, p, y, lat, T, fs, seed, t0=1.4e9):
    nm = noise_model(load_profile(config_path(f"imu/{profile}.toml")))
    n = int(T * fs)
    C = euler_to_dcm(D(r), D(p), D(y))
    w = np.tile(C.T @ omega_ie_n(D(lat)), (n, 1))
    f = np.tile(C.T @ -gravity_ned(D(lat), 0.0), (n, 1))
    g, a, _ = apply_imu_errors(w, f, fs, nm, np.random.default_rng(seed), turn_on_bias=False)
    return ImuBatch.from_rates(t0 + np.arange(1, n + 1) / fs, g, a)


def test_csv_adis_tilted_table(tmp_path, capsys):
    csv = tmp_path / "imu.csv"
    write_imu_csv(csv, sim("adis16354", -20.0, 0.0, 33.0, 52.0, 120.0, 100.0, 1))
    rc = main([str(csv), "--out", str(tmp_path / "o"), "--lat", "52", "--expected-roll", "-20",
               "--expected-pitch", "0"])
    assert rc == 0
    d = json.loads((tmp_path / "o" / "alignment.json").read_text())
    assert list(d)[:len(KEYS)] == KEYS  # the keys, spelled exactly
    assert abs(d["roll_deg"] + 20.0) < 0.01 and abs(d["pitch_deg"]) < 0.01  # 120 s of ADIS noise: σ 0.012°
    assert d["yaw_deg"] is None and d["yaw_sigma_deg"] is None and d["gyrocompass_feasible"] is False
    assert d["heading_source"] == "gnss_cog" and "infeasible" in d["verdict"]
    assert len(d["blocks"]) == 12 and set(d["blocks"][0]) == {"t0_s", "roll_deg", "pitch_deg", "yaw_deg"}
    assert abs(d["stats"]["roll_error_deg"]) < 0.01
    rep = (tmp_path / "o" / "report.md").read_text()
    assert "| angle | set / expected (°) | mean (°) | min (°) | max (°) | variance (°²) | std (°)" in rep
    assert "| roll | -20.00000 |" in rep
    assert "infeasible" in capsys.readouterr().out


def test_csv_window_start_duration(tmp_path):
    csv = tmp_path / "imu.csv"
    write_imu_csv(csv, sim("adis16354", 0.0, 5.0, 0.0, 10.0, 60.0, 50.0, 2))
    assert main([str(csv), "--out", str(tmp_path / "o"), "--start", "10", "--duration", "30", "--block", "5"]) == 0
    d = json.loads((tmp_path / "o" / "alignment.json").read_text())
    assert abs(d["stats"]["window_s"] - 30.0) < 0.05 and len(d["blocks"]) == 6
    assert "latitude unknown" in d["verdict"] and d["stats"]["lat_deg"] is None


def test_mcap_log_tactical_gyrocompass_with_latitude_from_fixes(tmp_path):
    from ins.log import LogWriter

    b = sim("tactical", 3.0, -2.0, 123.0, 45.0, 300.0, 5.0, 3)
    path = tmp_path / "static.mcap"
    profs = {"imu": load_profile(config_path("imu/tactical.toml")),
             "mounting": load_profile(config_path("mounting/default.toml")),
             "filter": load_profile(config_path("filter.toml"))}
    with LogWriter(path, profiles=profs) as w:
        w.write_imu(b)
        for k in range(0, 300, 10):
            w.write_fix(GnssFix(t_s=b.t_s[0] + k, lat_rad=D(45.0), lon_rad=D(7.0), h_m=300.0,
                                v_ned_mps=np.zeros(3), h_acc_m=2.0, v_acc_m=3.0, s_acc_mps=0.1, num_sv=9))
    rc = main([str(path), "--out", str(tmp_path / "o")])
    assert rc == 0
    d = json.loads((tmp_path / "o" / "alignment.json").read_text())
    assert d["latitude_source"].startswith("GNSS fix") and abs(d["stats"]["lat_deg"] - 45.0) < 1e-9
    assert d["gyrocompass_feasible"] is True and d["heading_source"] == "gyrocompass"
    # No turn-on bias in this simulation; the budget still carries the profile's 0.3 °/h → σ ≈ 2.3°
    # over 300 s; the error stays within 3σ.
    assert abs((d["yaw_deg"] - 123.0 + 180) % 360 - 180) < 3 * d["yaw_sigma_deg"]
    assert all(bk["yaw_deg"] is not None for bk in d["blocks"])
    assert "## Gyrocompassing budget" in (tmp_path / "o" / "report.md").read_text()


def test_moving_window_refused_outputs_written(tmp_path, capsys):
    b = sim("adis16354", 0.0, 0.0, 0.0, 45.0, 40.0, 100.0, 4)
    t = b.t_s - b.t_s[0]
    m = t > 25.0
    b.omega_ib_b_rps[m, 2] += D(10.0) * np.sin(2 * np.pi * 0.5 * t[m])  # turning back and forth
    b.f_ib_b_mps2[m, 0] += 1.0 * np.sin(2 * np.pi * 1.0 * t[m])
    csv = tmp_path / "imu.csv"
    write_imu_csv(csv, b)
    rc = main([str(csv), "--out", str(tmp_path / "o"), "--lat", "45"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "not stationary" in err and "try --start 0.0" in err and "Traceback" not in err
    d = json.loads((tmp_path / "o" / "alignment.json").read_text())
    assert d["stationary"] is False and d["yaw_deg"] is None
    assert 24.5 < d["motion_s"][0][0] < 25.5
    assert d["stationary_segments_s"][0][0] == pytest.approx(0.0, abs=0.02)


@pytest.mark.parametrize("args, msg", [
    (["--lat", "100"], "--lat must be a finite number in [-90, 90]"),
    (["--start", "500"], "holds 0 IMU samples; the input spans"),
    (["--imu", "nosuch"], "no such profile"),
])
def test_bad_arguments_are_messages(tmp_path, capsys, args, msg):
    csv = tmp_path / "imu.csv"
    write_imu_csv(csv, sim("adis16354", 0.0, 0.0, 0.0, 45.0, 5.0, 100.0, 5))
    assert main([str(csv), "--out", str(tmp_path / "o")] + args) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err


def test_missing_and_malformed_input(tmp_path, capsys):
    assert main([str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")]) == 2
    assert "none.csv: cannot read" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("t,gx,gy,gz,ax,ay,az\n0.01,0,0,0,0,0,-9.8\n0.02,0,0,zero,0,0,-9.8\n")
    assert main([str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "bad.csv: line 3" in capsys.readouterr().err


def test_drive0708_cli_static_start_and_platform_hint(tmp_path, capsys):
    from ins.importers.rtklib import read_imu_csv
    from tests.conftest import shared_file

    src = shared_file("drive-0708/imu_1934.csv")
    imu = read_imu_csv(src, str(src) + ".tag")
    csv = tmp_path / "drive45.csv"
    write_imu_csv(csv, imu[np.flatnonzero(imu.t_s < imu.t_s[0] + 45.0)])
    base = [str(csv), "--mounting", "drive-0708", "--lat", "40.0966", "--imu", "adis16354"]
    assert main(base + ["--out", str(tmp_path / "a"), "--duration", "30"]) == 0
    d = json.loads((tmp_path / "a" / "alignment.json").read_text())
    assert d["stationary"] and d["platform"] == "wheeled" and abs(d["pitch_deg"] + 0.04) < 0.02
    assert d["stats"]["pitch"]["std_deg"] < 0.05 and len(d["blocks"]) == 3
    capsys.readouterr()
    assert main(base + ["--out", str(tmp_path / "b"), "--start", "25", "--duration", "20"]) == 2
    assert "not stationary" in capsys.readouterr().err
    # The same idle car judged as a bench: refused, and the message says why.
    assert main(base + ["--out", str(tmp_path / "c"), "--duration", "30", "--platform", "other"]) == 2
    assert "--platform wheeled" in capsys.readouterr().err
