"""tools/sim_drive.py: a simulated drive written as an MCAP log replays into the same body-frame IMU."""
import importlib.util
from pathlib import Path

import numpy as np

from ins.config import mounting
from ins.log import LogReader
from ins.sim.scenarios import scenario
from ins.sim.trajectory import simulate

_spec = importlib.util.spec_from_file_location("sim_drive", Path(__file__).resolve().parents[1] / "tools" / "sim_drive.py")
sim_drive = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sim_drive)


def test_log_round_trip_with_a_rotated_mounting(tmp_path):
    out = tmp_path / "sim.mcap"
    rc = sim_drive.main([str(out), "--scenario", "straight", "--duration", "60", "--seed", "3",
                         "--mounting", "drive-0708", "--outage", "10:20"])
    assert rc == 0
    r = LogReader(out)
    assert r.warning in (None, "")
    imu, fixes, truth = r.imu(), r.fixes(), r.truth()
    m = mounting(r.profiles["mounting"])
    assert m.imu_time_offset_s == 0.0 and np.allclose(m.lever_arm_b_m, [0.0, -0.05, 0.0])
    # the same simulation in memory, body axes: the log's IMU axes rotate back onto it (the
    # float32 or float64 CDR encoding bounds the difference; 1e-6 covers both)
    ref = simulate(scenario("straight", 60.0, 3), 100.0, 1.0, 3, "adis16354", lever_arm_b_m=m.lever_arm_b_m,
                   outages=[(10.0, 20.0)], gyro_range_dps=300, accel_range_g=1.7)
    assert len(imu) == len(ref.imu) == 6000
    np.testing.assert_allclose(imu.f_ib_b_mps2 @ m.C_b_imu.T, ref.imu.f_ib_b_mps2, atol=1e-6)
    np.testing.assert_allclose(imu.omega_ib_b_rps @ m.C_b_imu.T, ref.imu.omega_ib_b_rps, atol=1e-6)
    assert len(fixes) == 60 - 11 and abs(fixes[0].lat_rad - ref.fixes[0].lat_rad) < 1e-12
    assert len(truth) == 600 and np.allclose(np.diff(truth.t_s), 0.1, atol=1e-6)
    assert r.metadata["simulation"]["scenario"] == "straight"
    assert [e.kind for e in r.events()] == ["sim_outage"]


def test_bad_arguments_exit_2_with_a_message(tmp_path, capsys):
    rc = sim_drive.main([str(tmp_path / "x.mcap"), "--scenario", "straight", "--duration", "3"])
    assert rc == 2 and "too short" in capsys.readouterr().err
    rc = sim_drive.main([str(tmp_path / "x.mcap"), "--noise", "no-such-imu"])
    assert rc == 2 and "no-such-imu" in capsys.readouterr().err
