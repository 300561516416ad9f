"""Irregular IMU timing, GNSS blunders and IMU fault injection (ins.sim.trajectory, gnss, faults)."""
import numpy as np
import pytest

from gnss.geodesy import geodetic_to_ned
from ins.sim import faults
from ins.sim.trajectory import Trajectory, ideal_imu, ideal_imu_at, simulate
from ins.types import FLAG_GAP_BEFORE, FLAG_INVALID, FLAG_REPEATED, FLAG_SATURATED


@pytest.fixture(scope="module")
def drive():
    return Trajectory.drive(120.0, seed=4, static_s=10.0)


def test_irregular_intervals_are_exact_integrals(drive):
    """Increments over arbitrary intervals are additive: (a, c] = (a, b] + (b, c] to 1e-12
    (increments, rad and m/s), so the jittered IMU is as exact as the uniform one."""
    rng = np.random.default_rng(1)
    t = drive.t0_s + np.cumsum(rng.uniform(0.008, 0.011, 10_000))
    t = t[t <= drive.t1_s]
    mid = np.sort(np.concatenate([t, 0.5 * (t + np.concatenate([[drive.t0_s], t[:-1]]))]))
    coarse, fine = ideal_imu_at(drive, t), ideal_imu_at(drive, mid)
    np.testing.assert_allclose(fine.dtheta_b_rad.reshape(-1, 2, 3).sum(1), coarse.dtheta_b_rad, atol=1e-12)
    np.testing.assert_allclose(fine.dv_b_mps.reshape(-1, 2, 3).sum(1), coarse.dv_b_mps, atol=1e-12)
    # a uniform grid through ideal_imu_at is ideal_imu, up to GPS-second resolution of the
    # interval ends (2.4e-7 s × jerk ≤ 2 m/s³ → 5e-7 m/s²)
    u = ideal_imu(drive, 50.0)
    np.testing.assert_allclose(ideal_imu_at(drive, u.t_s).f_ib_b_mps2, u.f_ib_b_mps2, atol=1e-6)
    with pytest.raises(ValueError, match="must increase"):
        ideal_imu_at(drive, t[[0, 2, 1]])


def test_simulate_with_jitter(drive):
    r = simulate(drive, 100.0, 1.0, seed=2, imu_jitter_s=0.0015)
    dt = r.imu.dt_s
    assert len(r.imu) == 12_000 and abs(r.imu.t_s[-1] - drive.t1_s) < 1e-6
    assert dt.min() >= 0.007 - 1e-9 and dt.max() <= 0.013 + 1e-9 and dt.std() > 5e-4
    assert abs(dt.mean() - 0.01) < 1e-6  # the grid is kept: jitter does not accumulate
    with pytest.raises(ValueError, match="imu_jitter_s"):
        simulate(drive, 100.0, 1.0, imu_jitter_s=0.006)


def test_gnss_outlier_displaces_one_fix_exactly(drive):
    clean = simulate(drive, 10.0, 1.0, seed=3)
    bad = simulate(drive, 10.0, 1.0, seed=3, gnss_outliers=[(60.2, (100.0, -30.0, 5.0))])
    k = [i for i, f in enumerate(clean.fixes) if abs(f.t_s - drive.t0_s - 60.0) < 1e-6][0]
    a, b = clean.fixes[k], bad.fixes[k]
    d = geodetic_to_ned(b.lat_rad, b.lon_rad, b.h_m, a.lat_rad, a.lon_rad, a.h_m)[0]
    np.testing.assert_allclose(d, [100.0, -30.0, 5.0], atol=2e-3)  # 1st-order geodetic step: mm
    assert b.h_acc_m == a.h_acc_m  # the receiver does not know
    assert all(f.lat_rad == g.lat_rad for i, (f, g) in enumerate(zip(clean.fixes, bad.fixes)) if i != k)
    with pytest.raises(ValueError, match="no fix within 1 s"):
        simulate(drive, 10.0, 1.0, outages=[(50.0, 70.0)], gnss_outliers=[(60.0, (100.0, 0.0, 0.0))])


def test_imu_fault_injectors(drive):
    b = ideal_imu(drive, 100.0)[:1000]
    n = faults.with_nan(b, [3, 7], flag=True)
    assert np.isnan(n.f_ib_b_mps2[[3, 7]]).all() and np.isfinite(n.f_ib_b_mps2[[0, 4]]).all()
    assert n.flags[3] & FLAG_INVALID and np.isfinite(b.f_ib_b_mps2).all()  # input untouched
    s = faults.with_saturation(b, [10], gyro_range_rps=5.2, accel_range_mps2=16.7, flag=True)
    assert np.all(np.abs(s.f_ib_b_mps2[10]) == 16.7) and s.flags[10] & FLAG_SATURATED
    r = faults.with_repeats(b, [5, 6, 500], flag=True)
    assert len(r) == 1003 and r.t_s[6] == r.t_s[5] and np.array_equal(r.f_ib_b_mps2[6], r.f_ib_b_mps2[5])
    assert np.count_nonzero(r.flags & FLAG_REPEATED) == 3
    k = faults.with_backward_time(b, [20])
    assert k.t_s[20] < k.t_s[19] and k.dt_s[20] < 0 and k.dt_s[21] > 0.01
    g = faults.with_gap(b, 100, 50, flag=True)
    assert len(g) == 950 and abs(g.t_s[100] - g.t_s[99] - 0.51) < 1e-6 and g.flags[100] & FLAG_GAP_BEFORE
    with pytest.raises(IndexError, match="out of range"):
        faults.with_nan(b, [1000])
    with pytest.raises(IndexError, match="no predecessor"):
        faults.with_backward_time(b, [0])


def test_vibration_while_moving_only():
    """0.5 m/s² and 0.5 °/s RMS in 10–30 Hz at ≥ 10 m/s, nothing at rest (idle ratio 0): the
    per-axis RMS of (measured − ideal) at 15 m/s is within 5 % (the record is normalized to its
    own RMS over the whole run; the fast part is 80 % of it), exactly 0 at rest, and > 90 % of the
    power lies in the band."""
    tr = Trajectory.straight(120.0, 15.0, static_s=20.0, accel_time_s=5.0)
    r = simulate(tr, 200.0, 0.0, seed=1, vib_accel_rms_mps2=0.5, vib_gyro_rms_dps=0.5)
    da = r.imu.f_ib_b_mps2 - r.imu_ideal.f_ib_b_mps2
    dg = r.imu.omega_ib_b_rps - r.imu_ideal.omega_ib_b_rps
    speed = np.linalg.norm(tr.velocity_ned(r.imu.t_s), axis=1)
    rest, fast = speed == 0.0, speed > 10.0
    assert rest.sum() > 3000 and np.all(da[rest] == 0) and np.all(dg[rest] == 0)
    np.testing.assert_allclose(np.sqrt(np.mean(da[fast] ** 2, axis=0)), 0.5, rtol=0.05)
    np.testing.assert_allclose(np.degrees(np.sqrt(np.mean(dg[fast] ** 2, axis=0))), 0.5, rtol=0.05)
    f = np.fft.rfftfreq(fast.sum(), 1 / 200.0)
    p = np.abs(np.fft.rfft(da[fast, 0])) ** 2
    assert p[(f >= 9.0) & (f <= 31.0)].sum() / p.sum() > 0.9
    with pytest.raises(ValueError, match="Nyquist"):
        simulate(tr, 40.0, 0.0, vib_accel_rms_mps2=0.5)
