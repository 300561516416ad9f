"""Acceptance (issue 7): the strapdown on exact simulated increments stays on the truth.

An error-free 1 h car drive at 200 Hz through :func:`ins.strapdown.mechanize_batch` (two-sample
coning/sculling, KF-GINS style) must stay within 0.1 m of truth, the level KF-GINS reaches on
exact increments; at rest on the ellipsoid it must not move (< 1 mm in 10 min). The simulator's
own exactness is shown independently in test_sim_trajectory.py (RK4 reference: < 1 mm in 1 h),
so a failure here points at the mechanization.
"""
import numpy as np
import pytest

from gnss.geodesy import geodetic_to_ned
from ins.sim.trajectory import Trajectory, ideal_imu

strapdown = pytest.importorskip("ins.strapdown")


def _errors(tr, sol):
    sol = sol[9::10]  # every 10th epoch: the errors are smooth, and 720 k truth samples cost 1 GB
    s = tr.sample(sol.t_s)
    o = (s.lat_rad[0], s.lon_rad[0], s.h_m[0])
    d = geodetic_to_ned(sol.lat_rad, sol.lon_rad, sol.h_m, *o) - geodetic_to_ned(s.lat_rad, s.lon_rad, s.h_m, *o)
    dv = sol.v_ned_mps - s.v_ned_mps
    datt = np.angle(np.exp(1j * (sol.rpy_rad - s.rpy_rad)))
    return d, dv, datt


@pytest.fixture(scope="module")
def drive_1h():
    tr = Trajectory.drive(3600.0, seed=0)
    return tr, ideal_imu(tr, 200.0)


def test_reference_integration_of_the_1h_drive_is_exact(drive_1h):
    """The simulator's side: an independent RK4 integration of the same increments (splines of
    the cumulative increments, continuous equations) follows the truth within 1 mm over 1 h
    (observed ~0.05 mm), so the increments are exact to far below the 0.1 m acceptance."""
    from ins.sim.reference import attitude_error_rad, integrate_increments

    tr, imu = drive_1h
    t, lat, lon, h, v, q = (x[9::10] for x in integrate_increments(tr.nav_state(tr.t0_s), imu))
    s = tr.sample(t)
    o = (s.lat_rad[0], s.lon_rad[0], s.h_m[0])
    e = np.linalg.norm(geodetic_to_ned(lat, lon, h, *o) - geodetic_to_ned(s.lat_rad, s.lon_rad, s.h_m, *o), axis=1)
    print(f"RK4 reference, 1 h drive @200 Hz: max 3D {e.max():.2e} m")
    assert e.max() < 1e-3
    assert np.abs(v - s.v_ned_mps).max() < 1e-5 and attitude_error_rad(q, s.C_bn).max() < 1e-6


def test_error_free_1h_drive_stays_within_10cm(drive_1h):
    tr, imu = drive_1h
    sol = strapdown.mechanize_batch(tr.nav_state(tr.t0_s), imu, coning_sculling=True)
    assert np.array_equal(sol.t_s, imu.t_s)
    d, dv, datt = _errors(tr, sol)
    e = np.linalg.norm(d, axis=1)
    print(f"1 h drive @200 Hz: max 3D {e.max():.4f} m, horizontal at end {np.hypot(*d[-1, :2]):.4f} m, "
          f"vertical at end {d[-1, 2]:.4f} m, max |dv| {np.abs(dv).max():.2e} m/s, "
          f"max |datt| {np.abs(datt).max():.2e} rad")
    assert e.max() < 0.1  # the acceptance level (KF-GINS on exact increments)
    assert np.abs(dv).max() < 1e-3  # 1 mm/s
    assert np.abs(datt).max() < 1e-5  # 2″; roll/pitch/yaw of a correct mechanization agree to ~1e-7


def test_static_on_the_ellipsoid_stays_still():
    tr = Trajectory.static(600.0, lat_deg=52.2, lon_deg=21.0, h_m=130.0, rpy_deg=(1.5, -2.0, 75.0))
    imu = ideal_imu(tr, 100.0)
    sol = strapdown.mechanize_batch(tr.nav_state(tr.t0_s), imu)
    d, dv, datt = _errors(tr, sol)
    assert np.linalg.norm(d, axis=1).max() < 1e-3  # < 1 mm after 10 min
    assert np.abs(dv).max() < 1e-5 and np.abs(datt).max() < 1e-8
