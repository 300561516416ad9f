"""simulate(): sensor errors, GNSS fixes (noise, accuracies, lever arm, outages), truth, seeding."""
import numpy as np
import pytest

from gnss.geodesy import geodetic_to_ned
from gnss.gpstime import gps_s_to_week_tow
from ins import earth
from ins.config import noise_model, resolve_profile
from ins.sim.trajectory import DEFAULT_T0_S, Trajectory, simulate, simulate_drive
from ins.types import FLAG_NEW_DATA, FLAG_SATURATED


@pytest.fixture(scope="module")
def adis():
    return noise_model(resolve_profile("adis16354", "imu"))


def _fix_arrays(fixes):
    t = np.array([f.t_s for f in fixes])
    lat = np.array([f.lat_rad for f in fixes])
    lon = np.array([f.lon_rad for f in fixes])
    h = np.array([f.h_m for f in fixes])
    v = np.array([f.v_ned_mps for f in fixes])
    acc = np.array([[f.h_acc_m, f.v_acc_m, f.s_acc_mps] for f in fixes])
    return t, lat, lon, h, v, acc


def test_error_free_run_is_the_ideal_imu_and_truth():
    tr = Trajectory.figure_eight(120.0)
    r = simulate(tr, 50.0, 2.0, seed=4, gnss_sigma_h_m=0.0, gnss_sigma_v_m=0.0, gnss_sigma_vel_mps=0.0)
    assert np.array_equal(r.imu.omega_ib_b_rps, r.imu_ideal.omega_ib_b_rps)
    assert np.array_equal(r.imu.f_ib_b_mps2, r.imu_ideal.f_ib_b_mps2)
    assert np.all(r.imu.flags == FLAG_NEW_DATA) and r.imu.usable.all()
    assert np.all(r.truth.b_g_rps == 0) and np.all(r.truth.b_a_mps2 == 0)
    assert len(r.imu) == 6000 and np.array_equal(r.truth.t_s, r.imu.t_s)
    assert abs(r.imu.t_s[0] - (DEFAULT_T0_S + 0.02)) < 1e-6
    s = tr.sample(r.imu.t_s)
    assert np.array_equal(r.truth.lat_rad, s.lat_rad) and np.array_equal(r.truth.v_ned_mps, s.v_ned_mps)
    # fixes: 2 Hz from t0 (exclusive), GPS week/tow consistent, exact when σ = 0
    assert len(r.fixes) == 240
    f = r.fixes[10]
    assert (f.gps_week, f.tow_s) == gps_s_to_week_tow(f.t_s) and f.gps_week == 2374 and f.usable
    t, lat, lon, h, v, _ = _fix_arrays(r.fixes)
    st = tr.sample(t)
    assert np.abs(lat - st.lat_rad).max() < 1e-14 and np.abs(v - st.v_ned_mps).max() < 1e-12
    # the initial state is the truth at the start of the first interval
    assert r.initial_state.t_s == tr.t0_s


def test_imu_noise_has_the_profile_densities(adis):
    """Static 10 min at 100 Hz with ADIS16354 noise: measured − ideal − true bias is white with
    std N·√fs (ARW, VRW); N = 60 000 samples give the std to 0.3 %, 2 % is ~7σ."""
    tr = Trajectory.static(600.0)
    r = simulate(tr, 100.0, 0.0, seed=11, noise=adis)
    assert r.fixes == []
    wg = r.imu.omega_ib_b_rps - r.imu_ideal.omega_ib_b_rps - r.truth.b_g_rps
    wa = r.imu.f_ib_b_mps2 - r.imu_ideal.f_ib_b_mps2 - r.truth.b_a_mps2
    np.testing.assert_allclose(wg.std(0), adis.gyro_arw_rad_sqrt_s * 10.0, rtol=0.02)
    np.testing.assert_allclose(wa.std(0), adis.accel_vrw_mps_sqrt_s * 10.0, rtol=0.02)
    # the truth biases are the generator's (Gauss–Markov + turn-on): turn-on 300 °/h 1σ dominates
    assert np.array_equal(r.truth.b_g_rps, r.errors.gyro_bias_rps)
    assert np.abs(r.truth.b_g_rps).max() > np.radians(10.0 / 3600)


def test_seeding_is_reproducible_and_streams_are_independent(adis):
    tr = Trajectory.straight(60.0)
    a = simulate(tr, 100.0, 1.0, seed=5, noise=adis)
    b = simulate(tr, 100.0, 1.0, seed=5, noise=adis)
    c = simulate(tr, 100.0, 5.0, seed=5, noise=adis, gnss_sigma_h_m=3.0)  # other GNSS settings
    d = simulate(tr, 100.0, 1.0, seed=6, noise=adis)
    assert np.array_equal(a.imu.omega_ib_b_rps, b.imu.omega_ib_b_rps)
    assert [f.lat_rad for f in a.fixes] == [f.lat_rad for f in b.fixes]
    assert np.array_equal(a.imu.f_ib_b_mps2, c.imu.f_ib_b_mps2)  # IMU noise unchanged
    assert not np.array_equal(a.imu.f_ib_b_mps2, d.imu.f_ib_b_mps2)


def test_gnss_errors_match_reported_accuracies():
    """3000 static fixes: errors / the σ the filter reads from the reports (GnssFix.pos_cov: hAcc/√2
    per horizontal axis, vAcc down, sAcc per velocity axis) have unit std per axis (±6 %, ~4.6σ
    for N = 3000) and zero mean (±0.08, ~4.4σ): what a consistent filter needs."""
    tr = Trajectory.static(3000.0)
    r = simulate(tr, 1.0, 1.0, seed=2, gnss_sigma_h_m=1.5, gnss_sigma_v_m=2.5, gnss_sigma_vel_mps=0.1)
    t, lat, lon, h, v, acc = _fix_arrays(r.fixes)
    ned = geodetic_to_ned(lat, lon, h, tr.lat0_rad, tr.lon0_rad, tr.h0_m)
    sig = np.sqrt(np.array([np.diag(f.pos_cov()) for f in r.fixes]))
    z = np.column_stack([ned / sig, v / acc[:, 2:3]])
    np.testing.assert_allclose(z.std(0), 1.0, atol=0.06)
    assert np.abs(z.mean(0)).max() < 0.08
    # accuracies vary like a receiver's (satellite count 5..12), about the nominal σ
    sv = np.array([f.num_sv for f in r.fixes])
    assert sv.min() >= 5 and sv.max() <= 12 and len(np.unique(sv)) >= 3
    np.testing.assert_allclose(acc[:, 0], np.sqrt(2.0) * 1.5 * np.sqrt(8.0 / sv))  # hAcc: horizontal RMS


def test_gnss_correlated_noise_has_the_requested_time_constant():
    """Gauss–Markov position noise, τ = 10 s at 1 Hz: lag-1 autocorrelation e^(−0.1) = 0.905
    (±0.03 for 3000 samples of a τ = 10 s process), unit normalized variance (±15 %: only
    ~150 independent samples)."""
    tr = Trajectory.static(3000.0)
    r = simulate(tr, 1.0, 1.0, seed=3, gnss_corr_time_s=10.0)
    t, lat, lon, h, v, acc = _fix_arrays(r.fixes)
    sig_n = np.sqrt([f.pos_cov()[0, 0] for f in r.fixes])  # the σ the filter reads (hAcc/√2)
    n = geodetic_to_ned(lat, lon, h, tr.lat0_rad, tr.lon0_rad, tr.h0_m)[:, 0] / sig_n
    rho = np.corrcoef(n[:-1], n[1:])[0, 1]
    assert abs(rho - np.exp(-0.1)) < 0.03 and abs(n.std() - 1.0) < 0.15


def test_lever_arm_position_and_velocity():
    """Noise-free fixes of an antenna at l = (1.0, 0.5, −1.2) m on a figure-eight: position is
    r + C_bn·l (1 mm), and the reported velocity is the derivative of that position
    (central differences of 1 ms: error < 1e-4 m/s), which checks the ω×l term independently."""
    tr = Trajectory.figure_eight(120.0, accel_time_s=0.0)
    lever = np.array([1.0, 0.5, -1.2])
    r = simulate(tr, 10.0, 1.0, seed=0, lever_arm_b_m=lever, gnss_sigma_h_m=0.0, gnss_sigma_v_m=0.0,
                 gnss_sigma_vel_mps=0.0)
    t, lat, lon, h, v, _ = _fix_arrays(r.fixes)
    s = tr.sample(t)
    o = (tr.lat0_rad, tr.lon0_rad, tr.h0_m)
    d = geodetic_to_ned(lat, lon, h, *o) - geodetic_to_ned(s.lat_rad, s.lon_rad, s.h_m, *o)
    np.testing.assert_allclose(d, np.einsum("nij,j->ni", s.C_bn, lever), atol=1e-3)
    assert np.abs(v - s.v_ned_mps).max() > 0.1  # the yaw rate 0.2 rad/s moves a 1 m arm by 0.2 m/s

    def antenna(tt):
        ss = tr.sample(tt)
        return geodetic_to_ned(ss.lat_rad, ss.lon_rad, ss.h_m, *o) + np.einsum("nij,j->ni", ss.C_bn, lever)

    sel = t < tr.t1_s - 1.0
    dd = 2.0**-10
    v_fd = (antenna(t[sel] + dd) - antenna(t[sel] - dd)) / (2 * dd)
    # NED axes of the fixed origin vs the local NED: the 10 m/s × 100 s path spans < 1e-4 rad
    np.testing.assert_allclose(v[sel], v_fd, atol=2e-3)


def test_outages_drop_fixes_relative_or_absolute():
    tr = Trajectory.straight(100.0)
    r = simulate(tr, 10.0, 1.0, outages=[(20.0, 29.5), (tr.t0_s + 60.0, tr.t0_s + 70.0)])
    rel = np.array([f.t_s for f in r.fixes]) - tr.t0_s
    assert len(r.fixes) == 100 - 10 - 11
    assert not np.any((rel >= 20.0) & (rel <= 29.5)) and not np.any((rel >= 60.0) & (rel <= 70.0))
    assert 19.0 in np.round(rel) and 30.0 in np.round(rel)
    with pytest.raises(ValueError, match="ends before it starts"):
        simulate(tr, 10.0, 1.0, outages=[(30.0, 20.0)])
    with pytest.raises(ValueError, match="gnss_sigma_h_m"):
        simulate(tr, 10.0, 1.0, gnss_sigma_h_m=-1.0)


def test_saturation_is_clipped_and_flagged(adis):
    """±0.5 g accelerometers at rest (1 g down): every sample saturates, clipped to the range;
    ±5 °/s gyros on 50 m loops at 10 m/s (11.5 °/s yaw rate): the loops saturate, rest doesn't."""
    st = simulate(Trajectory.static(10.0), 100.0, 0.0, accel_range_g=0.5)
    assert np.all(st.imu.flags & FLAG_SATURATED) and not st.imu.usable.any()
    assert np.abs(st.imu.f_ib_b_mps2).max() <= 0.5 * earth.G0_MPS2
    f8 = simulate(Trajectory.figure_eight(120.0, static_s=20.0), 100.0, 0.0, noise=adis, gyro_range_dps=5.0)
    sat = (f8.imu.flags & FLAG_SATURATED) != 0
    rel = f8.imu.t_s - f8.imu.t_s[0]
    assert not sat[rel < 19.0].any() and sat[rel > 40.0].mean() > 0.9
    assert np.abs(f8.imu.omega_ib_b_rps).max() <= np.radians(5.0)


def test_simulate_drive_routes_keywords_and_takes_a_profile_name():
    r = simulate_drive(200.0, 50.0, 1.0, seed=8, noise="adis16354", static_s=60.0, lever_arm_b_m=(0.0, 0.0, -1.0))
    assert r.trajectory.name == "drive" and r.meta["noise"] == "adis16354"
    s = r.trajectory.sample(r.imu.t_s)
    moving = np.linalg.norm(s.v_ned_mps, axis=1) > 1e-6
    assert not moving[r.imu.t_s - r.trajectory.t0_s < 60.0].any() and moving.any()
    with pytest.raises(TypeError, match="noise must be"):
        simulate(Trajectory.static(1.0), 10.0, 0.0, noise=3.0)

