"""ins-calibrate: the coarse stage on simulated installations with known truth (fast), and the
whole calibration on the bundled real drive through the CLI (one run, ~80 CPU-s)."""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from ins.calib import coarse
from ins.calib.calibrate import rpy_of
from ins.calib.signals import ImuIntegrals, gnss_kinematics, velocity_samples
from ins.rotation import dcm_to_rotvec, euler_to_dcm, mounting_dcm, rot_z
from ins.sim.installation import Installation, simulate_installed

RTK = dict(gnss_sigma_h_m=0.02, gnss_sigma_v_m=0.03, gnss_sigma_vel_mps=0.05)
TRUTH = Installation(imu_at_b_m=(1.5, 0.0, 0.0), imu_to_body_rpy_deg=(0.0, 2.0, 3.0), time_offset_s=0.10,
                     lever_arm_b_m=(1.0, -0.3, -0.8))


@pytest.mark.parametrize("rpy", [(0, 0, 0), (180, -6.79, 185.35), (90, 30, -120), (-170, 5, 45)])
def test_levelling_dcm_puts_the_specific_force_at_rest_on_minus_z(rpy):
    # any orientation, upside-down included: C_l_imu·f = (0, 0, −|f|) exactly (to round-off)
    C_b_imu = mounting_dcm(rpy)
    f_imu = C_b_imu.T @ np.array([0.0, 0.0, -9.8])
    f_l = coarse.levelling_dcm(f_imu) @ f_imu
    assert np.allclose(f_l, [0.0, 0.0, -9.8], atol=1e-12)


def test_chord_velocities_stand_in_for_missing_receiver_velocities():
    from ins.sim.trajectory import Trajectory

    traj = Trajectory.drive(120, 3)
    sim = simulate_installed(traj, Installation(), imu_rate_hz=100.0, gnss_rate_hz=5.0, seed=3, noise=None, **RTK)
    no_v = [replace(f, v_ned_mps=np.full(3, np.nan)) for f in sim.fixes]
    t, v, s, chords = velocity_samples(no_v)
    assert chords and len(t) == len(no_v) - 1
    v_true = traj.velocity_ned(t)
    # a chord is the mean velocity over 0.2 s: error ≤ a·Δt²/… plus √2·2 cm/0.2 s noise; 3σ bound
    assert np.sqrt(np.mean((v - v_true) ** 2)) < 3 * float(np.median(s)) / math.sqrt(2) + 0.02


@pytest.fixture(scope="module")
def installed():
    from ins.sim.trajectory import Trajectory

    out = []
    for seed in (0, 1):
        traj = Trajectory.drive(400, seed)
        out.append(simulate_installed(traj, TRUTH, imu_rate_hz=100.0, gnss_rate_hz=5.0, seed=seed,
                                      noise="adis16354", **RTK))
    return out


def test_coarse_stage_finds_the_mounting_from_nothing(installed):
    # identity prior: the down axis at rest and the Procrustes yaw give the IMU's rotation in the
    # vehicle. Roll and pitch: within 1° (the levelling error is the accelerometer's turn-on bias,
    # ≤ ~12 mg on this IMU = 0.7°); yaw within 3σ of its own σ; the time offset within 0.08 s
    # (coarse: the antenna 2.5 m ahead of the rear axle biases it by x/v). A sign or axis error
    # is tens of degrees.
    for sim in installed:
        da = coarse.down_axis(sim.imu, sim.fixes)
        sp = gnss_kinematics(sim.fixes)
        ints = ImuIntegrals.of(sim.imu)
        tau = coarse.time_offset_accel(ints, da.C_l_imu, sp)
        psi = coarse.yaw_about_down(ints, da.C_l_imu, sp, tau.value)
        d = rpy_of(rot_z(psi.value) @ da.C_l_imu) - np.array(TRUTH.imu_to_body_rpy_deg)
        assert abs(d[0]) < 1.0 and abs(d[1]) < 1.0, d
        assert abs(d[2]) < 3 * math.degrees(psi.sigma), (d, math.degrees(psi.sigma))
        assert abs(tau.value - TRUTH.time_offset_s) < 0.08, tau


def test_a_log_without_motion_cannot_calibrate_and_says_why():
    from ins.calib.calibrate import calibrate
    from ins.config import resolve_profile
    from ins.sim.trajectory import Trajectory

    sim = simulate_installed(Trajectory.static(60.0), Installation(), imu_rate_hz=100.0, gnss_rate_hz=5.0, seed=0,
                             noise=None, **RTK)
    with pytest.raises(ValueError, match="GNSS spans in motion"):
        calibrate(sim.imu, sim.fixes, imu_profile=resolve_profile("adis16354", "imu"),
                  filter_profile=resolve_profile("filter", "filter"))


@pytest.mark.slow
def test_ins_calibrate_on_the_real_drive(tmp_path, capsys):
    """From identity mounting and zero offset: τ within 0.03 s of −0.25 s, pitch and yaw of the
    IMU-to-vehicle rotation within 0.5° of the hand-made profile's (recorder config, verified in
    ../shared/data/README.md), roll within 3σ (not observable from motion), and a mounting.toml
    that replays."""
    from pathlib import Path

    from ins.cli.calibrate import main
    from ins.config import load_profile, mounting

    log = Path(__file__).resolve().parents[1] / "examples" / "drive-0708.mcap"
    assert main([str(log), "--out", str(tmp_path / "cal"), "-q"]) == 0
    cal = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    for k in ("time_offset_s", "mounting_rpy_deg", "lever_arm_b_m", "nhc_point_b_m"):
        assert k in cal and k + "_sigma" in cal
    assert abs(cal["time_offset_s"] + 0.25) < 0.03
    ref = mounting(load_profile(Path(__file__).resolve().parents[1] / "config" / "mounting" / "drive-0708.toml"))
    C_ref = ref.C_v_b @ ref.C_b_imu  # IMU → vehicle
    d_rpy = np.array(rpy_of(mounting_dcm(cal["mounting_rpy_deg"]) @ C_ref.T))
    d_rpy = (d_rpy + 180) % 360 - 180
    assert abs(d_rpy[1]) < 0.5 and abs(d_rpy[2]) < 0.5, d_rpy
    assert abs(d_rpy[0]) < 3 * cal["mounting_rpy_deg_sigma"][0], d_rpy
    prof = load_profile(tmp_path / "cal" / "mounting.toml", "mounting")
    assert prof.get("imu.time_offset_s") == pytest.approx(cal["time_offset_s"], abs=1e-4)
    out = capsys.readouterr().out
    assert "time offset" in out and "roll" in out


def test_ins_calibrate_bad_input_is_one_sentence(tmp_path, capsys):
    from ins.cli.calibrate import main

    assert main([str(tmp_path / "missing.mcap"), "--out", str(tmp_path / "o" / "cal")]) == 2
    err = capsys.readouterr().err
    assert "missing.mcap" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # the directories created for the failed run are gone
    f = tmp_path / "afile"
    f.write_text("x")
    assert main([str(tmp_path / "missing.mcap"), "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err


@pytest.mark.slow
def test_ins_calibrate_recovers_a_simulated_installation():
    """Seed 0 of tools/calibration_study.py (400 s car drive, ADIS16354 errors, RTK-grade 5 Hz
    fixes; the IMU 1.5 m ahead of the rear axle, yaw 3°, pitch 2°, clock 0.10 s behind, antenna at
    (1.0, −0.3, −0.8) m) from identity mounting and zero offset, the vertical lever arm held at 0
    (not fitted by default). Bounds: the issue's (τ 10 ms, mounting 0.3°, lever arm 0.1 m, NHC
    point 0.3 m) and each error inside 3σ. Over seeds 0–3 the study finds τ within 1.4σ (|err| ≤
    10.1 ms), lever x within 0.08 m, y within 0.18 m (2.2σ), pitch and yaw within 0.15°."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tools.calibration_study import one

    cal, err, sig = one(0, 400.0)
    assert abs(err["time_offset_s"]) < 0.010 and abs(err["time_offset_s"]) < 3 * sig["time_offset_s"], err
    for k in ("pitch_deg", "yaw_deg"):
        assert abs(err[k]) < 0.3 and abs(err[k]) < 3 * sig[k], (k, err[k], sig[k])
    for k in ("lever_x_m", "lever_y_m"):
        assert abs(err[k]) < 0.1 and abs(err[k]) < 3 * sig[k], (k, err[k], sig[k])
    assert abs(err["nhc_x_m"]) < 0.3 and abs(err["nhc_x_m"]) < 3 * sig["nhc_x_m"], err
    assert not math.isfinite(sig["lever_z_m"])  # held, said so
    assert "lever_arm_z" in cal.observability


@pytest.mark.slow
def test_ins_calibrate_from_positions_only():
    """The same installation (seed 0) from fixes without velocity: chord velocities for the
    coarse stage, positions for the fit. Each error inside 3σ; τ within 10 ms."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tools.calibration_study import one

    cal, err, sig = one(0, 400.0, no_velocity=True)
    assert abs(err["time_offset_s"]) < 0.010, err
    for k in ("time_offset_s", "pitch_deg", "yaw_deg", "lever_x_m", "lever_y_m", "nhc_x_m"):
        assert abs(err[k]) < 3 * sig[k], (k, err[k], sig[k])


def test_a_straight_walk_cannot_calibrate_and_says_why():
    # 1.3 m/s in a straight line with hand-held sway: no turn, no braking the 1 Hz GNSS resolves.
    # Before the dynamics check the coarse stage returned τ −0.835 ± 0.024 s and a yaw 124° off
    # ±3.8°: a confident answer from noise.
    from ins.calib.calibrate import calibrate
    from ins.config import resolve_profile
    from ins.sim.trajectory import Trajectory, simulate

    tw = Trajectory.straight(150.0, speed_mps=1.3, heading_deg=40.0, static_s=0.0, accel_time_s=2.0, stop=False)
    sim = simulate(tw, 100.0, 1.0, 4, "adis16354", gnss_sigma_h_m=0.02, gnss_sigma_v_m=0.03, gnss_sigma_vel_mps=0.03,
                   vib_accel_rms_mps2=0.3, vib_gyro_rms_dps=0.5, vib_band_hz=(0.5, 3.0), vib_idle_ratio=1.0)
    with pytest.raises(ValueError, match="turns, brakings or accelerations"):
        calibrate(sim.imu, sim.fixes, imu_profile=resolve_profile("adis16354", "imu"),
                  filter_profile=resolve_profile("filter", "filter"), platform="other")


def test_lateral_fit_tells_the_nhc_point_from_tyre_side_slip():
    # A car's rear tyres slip out of a turn by an angle proportional to the lateral acceleration
    # (linear tyre model): at the rear-axle centre v_y = c·a_y·v_x = c·ω_z·v_x². Taken as a
    # fixed point, that slip reads as l_x = −c·v_x² (decimetres at highway speed), which the NHC
    # then applies at every speed. Synthetic lateral velocities: the point 1.5 m behind the IMU,
    # vehicle yaw 0.2°, c = −0.23 °/(m/s²) (≈ 2.3°/g, a passenger car's rear-axle cornering
    # compliance is 1–3°/g), turns at 3–18 m/s with |a_y| ≤ 3 m/s², 2 cm/s noise.
    from ins.calib.vehicle import _lstsq, lateral_fit

    rng = np.random.default_rng(7)
    n = 4000
    vx = 3.0 + 15.0 * rng.random(n)
    wz = rng.uniform(-3.0, 3.0, n) / vx * (rng.random(n) < 0.5)  # half the epochs on straights
    psi, lx, c = math.radians(0.2), -1.5, math.radians(-0.23)
    vy = psi * vx - wz * lx + c * wz * vx ** 2 + 0.02 * rng.standard_normal(n)
    (psi1, lx1), (s_psi1, s_lx1) = _lstsq(np.stack([vx, -wz], 1), vy)  # without the slip term
    assert abs(lx1 - lx) > 10 * s_lx1, (lx1, s_lx1)  # the slip read as a point: biased
    (psi2, lx2, c2), (s_psi2, s_lx2, s_c2) = lateral_fit(vx, vy, wz)
    # with it: each within 3σ (white noise here, so σ is the textbook one), the point within 5 cm
    assert abs(lx2 - lx) < 3 * s_lx2 and abs(lx2 - lx) < 0.05, (lx2, s_lx2)
    assert abs(c2 - c) < 3 * s_c2 and abs(psi2 - psi) < 3 * s_psi2, (c2, s_c2, psi2, s_psi2)
