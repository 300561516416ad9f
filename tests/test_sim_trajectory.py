"""Trajectory kinematics and the exactness of the ideal IMU (ins.sim.trajectory, ins.sim.reference)."""
import numpy as np
import pytest

from gnss.geodesy import geodetic_to_ned
from ins import earth
from ins.rotation import skew
from ins.sim.reference import attitude_error_rad, integrate_increments
from ins.sim.scenarios import SCENARIOS, scenario
from ins.sim.trajectory import Trajectory, body_to_imu_axes, ideal_imu, iter_ideal_imu
from ins.rotation import mounting_dcm
from ins.types import ImuBatch
from ins.types import GnssFix


@pytest.fixture(scope="module")
def drive600():
    return Trajectory.drive(600.0, seed=1)


def _ned_error(lat, lon, h, s):
    """NED (N,3) of (lat, lon, h) relative to the trajectory sample s, m."""
    o = (s.lat_rad[0], s.lon_rad[0], s.h_m[0])
    return geodetic_to_ned(lat, lon, h, *o) - geodetic_to_ned(s.lat_rad, s.lon_rad, s.h_m, *o)


def test_derivatives_match_finite_differences(drive600):
    """Position, velocity and attitude are mutually consistent: central differences (δ ≈ 1 ms)
    of lat/lon/h, v^n and C_bn agree with the analytic rates."""
    tr = drive600
    rng = np.random.default_rng(0)
    t = tr.t0_s + np.round(rng.uniform(31.0, 589.0, 300) * 1024) / 1024
    d = 2.0**-10  # ≈ 1 ms, exactly representable next to GPS seconds (ulp 2.4e-7 s there)
    s, sp, sm = tr.sample(t), tr.sample(t + d), tr.sample(t - d)
    R_N, R_E = earth.radii(s.lat_rad)
    # position rates, expressed in m/s: the central difference has error δ²/6·|r‴| < 1e-5 m/s
    # (jerk ≤ ~30 m/s³) and cubic Hermite adds < 1e-6 m/s; a swapped radius or a missing cos L
    # would be off by ≥ 0.1 m/s at these speeds.
    vn = (sp.lat_rad - sm.lat_rad) / (2 * d) * (R_N + s.h_m)
    ve = (sp.lon_rad - sm.lon_rad) / (2 * d) * (R_E + s.h_m) * np.cos(s.lat_rad)
    vd = -(sp.h_m - sm.h_m) / (2 * d)
    np.testing.assert_allclose(np.stack([vn, ve, vd], -1), s.v_ned_mps, atol=1e-4)
    # acceleration: δ²/6·|v‴| < 1e-5 m/s²
    np.testing.assert_allclose((sp.v_ned_mps - sm.v_ned_mps) / (2 * d), s.a_ned_mps2, atol=2e-5)
    # attitude kinematics Ċ_bn = C_bn [ω_nb^b×]: δ²/6·|C‴| < 1e-7 rad/s
    Cdot = (sp.C_bn - sm.C_bn) / (2 * d)
    expect = np.einsum("nij,njk->nik", s.C_bn, np.array([skew(w) for w in s.omega_nb_b_rps]))
    np.testing.assert_allclose(Cdot, expect, atol=1e-6)
    # no side slip: the velocity lies along body x (what the NHC assumes)
    v_b = np.einsum("nji,nj->ni", s.C_bn, s.v_ned_mps)
    assert np.abs(v_b[:, 1:]).max() < 1e-12


def test_static_sees_earth_rate_and_gravity():
    """At rest: |ω_ib| is Earth rate, f_b = −C_nb g, and leveling recovers the set roll/pitch."""
    tr = Trajectory.static(60.0, lat_deg=45.0, lon_deg=10.0, h_m=500.0, rpy_deg=(3.0, -7.0, 123.0))
    imu = ideal_imu(tr, 100.0)
    assert len(imu) == 6000 and np.allclose(imu.dt_s, 0.01)
    assert np.allclose(np.linalg.norm(imu.omega_ib_b_rps, axis=1), earth.OMEGA_IE_RPS, rtol=1e-12)
    g = earth.gravity_magnitude(np.radians(45.0), 500.0)
    f = imu.f_ib_b_mps2
    assert np.allclose(np.linalg.norm(f, axis=1), g, rtol=1e-12)
    # FRD: roll = atan2(−f_y, −f_z), pitch = atan2(f_x, √(f_y²+f_z²)) (docs/paper.md errata)
    roll = np.degrees(np.arctan2(-f[:, 1], -f[:, 2]))
    pitch = np.degrees(np.arctan2(f[:, 0], np.hypot(f[:, 1], f[:, 2])))
    assert np.allclose(roll, 3.0, atol=1e-10) and np.allclose(pitch, -7.0, atol=1e-10)
    lat, lon, h = tr.position(imu.t_s)
    assert np.all(lat == np.radians(45.0)) and np.all(h == 500.0)


def test_eastward_cruise_matches_hand_derived_coriolis_and_transport_rate():
    """Level, due east at 20 m/s: specific force and body rate from the textbook expressions
    (derived by hand in body axes x = east, y = south, z = down). Catches any sign slip of
    Coriolis, transport rate or Earth rate (each ≥ 1e-4 in these units; tolerance 1e-9)."""
    v, L, h = 20.0, np.radians(52.0), 130.0
    tr = Trajectory.straight(30.0, v, 90.0, 52.0, 21.0, h, accel_time_s=0.0)
    imu = ideal_imu(tr, 10.0)
    _, R_E = earth.radii(L)
    W = earth.OMEGA_IE_RPS
    g = earth.gravity_magnitude(L, h)
    f_expect = [0.0, -v * (2 * W * np.sin(L) + v * np.tan(L) / (R_E + h)), v * (2 * W * np.cos(L) + v / (R_E + h)) - g]
    w_expect = [0.0, -(W * np.cos(L) + v / (R_E + h)), -W * np.sin(L) - v * np.tan(L) / (R_E + h)]
    # the latitude stays put heading east to ~1e-9 rad over 30 s (meridian convergence)
    np.testing.assert_allclose(imu.f_ib_b_mps2[0], f_expect, atol=1e-9)
    np.testing.assert_allclose(imu.omega_ib_b_rps[0], w_expect, atol=1e-12)


def test_increments_are_converged_quadrature(drive600):
    """3-node Gauss–Legendre increments equal 8-node ones: the integrals are exact to < 1e-10
    (rad/s, m/s² as mean rates; the largest term is from ramp knots inside an interval)."""
    a = ideal_imu(drive600, 100.0, gl_points=3)
    b = ideal_imu(drive600, 100.0, gl_points=8)
    assert np.abs(a.omega_ib_b_rps - b.omega_ib_b_rps).max() < 1e-10
    assert np.abs(a.f_ib_b_mps2 - b.f_ib_b_mps2).max() < 1e-9


def test_reference_integration_of_a_drive_stays_on_truth(drive600):
    """An independent RK4 integration of the ideal increments of a 10 min drive at 100 Hz
    follows the truth within 0.1 mm (observed ~4 µm: RK4 O(dt⁴) and the spline
    reconstruction; a missing Coriolis term gives metres). The 1 h case is in
    test_sim_mechanization.py, sharing the increments with the strapdown acceptance test."""
    tr = drive600
    imu = ideal_imu(tr, 100.0)
    t, lat, lon, h, v, q = integrate_increments(tr.nav_state(tr.t0_s), imu)
    s = tr.sample(t)
    e = np.linalg.norm(_ned_error(lat, lon, h, s), axis=1)
    assert e.max() < 1e-4, e.max()
    assert np.abs(v - s.v_ned_mps).max() < 1e-5
    assert attitude_error_rad(q, s.C_bn).max() < 1e-6  # 1 µrad = 0.2″


def test_reference_integration_static_stays_still():
    """Static on the ellipsoid, 10 min at 100 Hz: the reference integration moves < 1 mm."""
    tr = Trajectory.static(600.0, lat_deg=-33.9, lon_deg=151.2, h_m=40.0, rpy_deg=(2.0, -3.0, 40.0))
    imu = ideal_imu(tr, 100.0)
    t, lat, lon, h, v, q = integrate_increments(tr.nav_state(tr.t0_s), imu)
    s = tr.sample(t)
    assert np.linalg.norm(_ned_error(lat, lon, h, s), axis=1).max() < 1e-3
    assert np.abs(v).max() < 1e-6


def test_drive_is_car_like_and_seeded(drive600):
    tr = drive600
    t = tr.t0_s + np.arange(0.0, tr.duration_s, 0.05)
    s = tr.sample(t)
    speed = np.linalg.norm(s.v_ned_mps, axis=1)
    assert speed.min() > -1e-9 and speed.max() <= 20.0 + 1e-9 and speed.max() > 8.0
    assert np.degrees(np.abs(s.rpy_rad[:, :2])).max() < 5.0  # small body roll and pitch
    a_lat = speed * (s.omega_nb_b_rps[:, 2])  # v·yaw rate ≈ lateral acceleration
    assert np.abs(a_lat).max() < 3.0 * 1.05  # the requested limit (roll/pitch couple ≤ 5 %)
    still = tr.stationary(t)
    assert still[t - tr.t0_s < 29.9].all() and still[t - tr.t0_s > 590.1].all()  # rest at both ends
    moving = ~still
    # stops between: at least one rest period after the start and before the end
    inner = (t - tr.t0_s > 40) & (t - tr.t0_s < 580)
    assert (still & inner).any() and moving.mean() > 0.6
    # turns and hills happened
    assert np.ptp(np.unwrap(s.rpy_rad[:, 2])) > np.radians(90) and np.ptp(s.h_m) > 5.0
    # seeded: same seed same drive, another seed another drive
    again = Trajectory.drive(600.0, seed=1).sample(t[::50])
    assert np.array_equal(again.lat_rad, s.lat_rad[::50])
    other = Trajectory.drive(600.0, seed=2).sample(t[::50])
    assert not np.allclose(other.lat_rad, s.lat_rad[::50])


def test_straight_covers_the_expected_distance():
    """Rest 10 s, smooth 5 s acceleration to 10 m/s, cruise, 5 s braking: the ramps cover half
    their length at full speed each, so the distance is v·(T − rest − ramp) = 10·(120 − 15) m."""
    tr = Trajectory.straight(120.0, 10.0, 30.0, static_s=10.0, accel_time_s=5.0)
    s = tr.sample([tr.t0_s, tr.t1_s])
    ned = geodetic_to_ned(s.lat_rad, s.lon_rad, s.h_m, s.lat_rad[0], s.lon_rad[0], s.h_m[0])[1]
    assert abs(np.hypot(ned[0], ned[1]) - 1050.0) < 0.01  # 1 cm: Earth curvature at 1 km is < 1 mm
    # constant heading is a rhumb line; its chord in the start's tangent plane turns by half the
    # meridian convergence Δλ·sin L ≈ 0.006° over this kilometre
    assert abs(np.degrees(np.arctan2(ned[1], ned[0])) - 30.0) < 0.01
    assert np.allclose(s.v_ned_mps, 0.0, atol=1e-12)


def test_turns_and_figure_eight_geometry():
    sq = Trajectory.turns(4 * 28.0 + 5.0 + 20.0, 10.0, 90.0, 8.0, 20.0)
    yaw = np.degrees(np.unwrap(sq.sample(sq.t0_s + np.arange(0, sq.duration_s, 0.1)).rpy_rad[:, 2]))
    assert abs(yaw[-1] - 360.0) < 1e-6  # four 90° turns, exactly
    f8 = Trajectory.figure_eight(300.0, 10.0, 50.0, accel_time_s=0.0)
    loop = 2 * np.pi * 50.0 / 10.0
    t = f8.t0_s + 2.0 + 2 * loop * np.arange(4)  # one full figure apart
    s = f8.sample(t)
    ned = geodetic_to_ned(s.lat_rad, s.lon_rad, s.h_m, s.lat_rad[0], s.lon_rad[0], s.h_m[0])
    assert np.linalg.norm(ned, axis=1).max() < 3.0  # the figure repeats within 3 m
    assert np.allclose(np.degrees(s.rpy_rad[1:, 2]), np.degrees(s.rpy_rad[1, 2]), atol=0.5)
    w = np.abs(f8.sample(f8.t0_s + np.arange(10, 290, 0.5)).omega_nb_b_rps[:, 2])
    assert abs(np.median(w) - 10.0 / 50.0) < 1e-6  # yaw rate v/R on the loops


def test_from_waypoints_follows_the_polyline():
    pts = [(52.0, 21.0, 100.0), (52.002, 21.0, 102.0), (52.002, 21.003, 104.0), (52.0, 21.003, 100.0)]
    tr = Trajectory.from_waypoints(pts, 10.0, static_s=5.0, lat_accel_mps2=3.0)
    t = tr.t0_s + np.arange(0.0, tr.duration_s, 0.1)
    s = tr.sample(t)
    lat0, lon0 = np.radians(52.0), np.radians(21.0)
    ned = geodetic_to_ned(s.lat_rad, s.lon_rad, s.h_m, lat0, lon0, 100.0)
    wp = geodetic_to_ned(np.radians([p[0] for p in pts]), np.radians([p[1] for p in pts]),
                         [p[2] for p in pts], lat0, lon0, 100.0)
    # every corner passed within 16 m: an arc of radius R = v²/a = 33 m cuts a 90° corner by
    # R(√2 − 1) = 13.8 m, plus the 1 s rate ramps
    for p in wp:
        assert np.min(np.linalg.norm(ned[:, :2] - p[:2], axis=1)) < 16.0
    end = tr.sample([tr.t1_s])
    end_ned = geodetic_to_ned(end.lat_rad, end.lon_rad, end.h_m, lat0, lon0, 100.0)[0]
    # stops at the last point: the arc shortening is accounted for (1 m: the ramps' share)
    assert np.linalg.norm(end_ned[:2] - wp[-1, :2]) < 1.0
    assert np.linalg.norm(tr.sample([tr.t1_s]).v_ned_mps[0]) < 1e-9
    # a GNSS track works too (radians inside the fixes)
    fixes = [GnssFix(t_s=float(i), lat_rad=np.radians(p[0]), lon_rad=np.radians(p[1]), h_m=p[2])
             for i, p in enumerate(pts)]
    tr2 = Trajectory.from_waypoints(fixes, 10.0, static_s=5.0, lat_accel_mps2=3.0)
    assert abs(tr2.duration_s - tr.duration_s) < 1e-9


def test_scenarios_build():
    for name in SCENARIOS:
        tr = scenario(name, 120.0 if name != "static" else 10.0)
        assert tr.duration_s > 0 and len(ideal_imu(tr, 10.0)) == int(tr.duration_s * 10)
    with pytest.raises(ValueError, match="unknown simulation scenario 'bogus'"):
        scenario("bogus")


def test_bad_input_is_a_clear_error():
    tr = Trajectory.static(10.0)
    with pytest.raises(ValueError, match="times outside the trajectory"):
        tr.sample([tr.t0_s + 11.0])
    with pytest.raises(ValueError, match="IMU rate must be positive"):
        ideal_imu(tr, 0.0)
    with pytest.raises(ValueError, match="duration must be positive"):
        Trajectory.static(0.0)
    with pytest.raises(ValueError, match="at least two distinct points"):
        Trajectory.from_waypoints([(52.0, 21.0), (52.0, 21.0)])
    with pytest.raises(ValueError, match="lat_deg, lon_deg"):
        Trajectory.from_waypoints([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="too short"):
        Trajectory.straight(5.0, 10.0, static_s=2.0, accel_time_s=5.0)


def test_streamed_ideal_imu_equals_one_call(drive600):
    """iter_ideal_imu (bounded memory for long emulations) gives the very same samples."""
    whole = ideal_imu(drive600, 50.0)
    parts = ImuBatch.concat(list(iter_ideal_imu(drive600, 50.0, chunk=7_001)))
    assert np.array_equal(parts.t_s, whole.t_s) and np.array_equal(parts.seq, whole.seq)
    assert np.array_equal(parts.f_ib_b_mps2, whole.f_ib_b_mps2)
    # the static fast path (constant IMU) equals the quadrature
    st = Trajectory.static(5.0, rpy_deg=(1.0, 2.0, 3.0))
    fast = ideal_imu(st, 100.0)
    slow = ideal_imu(Trajectory.from_profiles(5.0, roll0_deg=1.0, pitch0_deg=2.0, yaw0_deg=3.0,
                                              roll_ramps=[(1.0, 1.0, 1e-300)]), 100.0)
    np.testing.assert_allclose(fast.f_ib_b_mps2, slow.f_ib_b_mps2, atol=1e-12)


def test_body_to_imu_axes_inverts_the_mounting():
    """f_imu = C_b_imuᵀ f_b: rotating back with the mounting DCM recovers the body values."""
    imu = ideal_imu(Trajectory.figure_eight(20.0, accel_time_s=0.0), 10.0)
    C = mounting_dcm([180.0, -6.79, 185.35])
    axes = body_to_imu_axes(imu, C)
    np.testing.assert_allclose(axes.f_ib_b_mps2 @ C.T, imu.f_ib_b_mps2, atol=1e-12)
    assert not np.allclose(axes.f_ib_b_mps2, imu.f_ib_b_mps2)


def test_every_drive_seed_fits_its_duration():
    """Manoeuvres are planned to leave room for braking: for 25 seeds of a short (150 s) drive
    none fails and every one is at rest over its last 10 s (the first version failed on seed 0
    and did not stop in time on seed 21)."""
    for seed in range(25):
        tr = Trajectory.drive(150.0, seed)
        t = tr.t0_s + np.arange(140.0, 150.0, 0.5)
        assert tr.stationary(t).all(), seed


def test_from_a_recorded_rtk_track():
    """drive-0708's 4 Hz RTK track (2 197 fixes, 4 km) as a path at 8 m/s: the simulated car
    stays near the track — median 1.3 m, 95 % within 5 m, corners cut by ≤ 11 m (observed;
    bounds 2 m / 6 m / 15 m) — and stops within 5 m of where the track ends."""
    from conftest import shared_file
    from scipy.spatial import cKDTree

    from ins.importers.rtklib import read_pos

    fixes = read_pos(shared_file("drive-0708/gnss_1934_sf.pos"))
    tr = Trajectory.from_waypoints(fixes, 8.0, static_s=30.0, lat_accel_mps2=3.0)
    o = (fixes[0].lat_rad, fixes[0].lon_rad, fixes[0].h_m)
    trk = geodetic_to_ned(np.array([f.lat_rad for f in fixes]), np.array([f.lon_rad for f in fixes]),
                          np.array([f.h_m for f in fixes]), *o)
    s = tr.sample(tr.t0_s + np.arange(0.0, tr.duration_s, 0.1))
    path = geodetic_to_ned(s.lat_rad, s.lon_rad, s.h_m, *o)
    dist, _ = cKDTree(path[:, :2]).query(trk[:, :2])
    assert np.median(dist) < 2.0 and np.percentile(dist, 95) < 6.0 and dist.max() < 15.0
    end = tr.sample([tr.t1_s])
    assert np.hypot(*(geodetic_to_ned(end.lat_rad, end.lon_rad, end.h_m, *o)[0, :2] - trk[-1, :2])) < 5.0
