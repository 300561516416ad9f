"""Acceptance: the strapdown on exact simulated increments stays on the truth.

An error-free 1 h car drive at 200 Hz through :func:`ins.strapdown.mechanize_batch` (two-sample
coning/sculling, KF-GINS style) must stay on the truth to the level the correct code measures
(0.36 mm), well inside the 0.1 m KF-GINS reaches on exact increments; at rest on the ellipsoid it
must not move. The simulator's own exactness is shown independently in test_sim_trajectory.py
(RK4 reference: < 1 mm in 1 h), so a failure here points at the mechanization.
"""
import numpy as np
import pytest

from gnss.geodesy import geodetic_to_ned
from ins import strapdown
from ins.sim.trajectory import Trajectory, ideal_imu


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


def test_error_free_1h_drive_stays_on_the_truth(drive_1h):
    """Bounds from the correct code's own figures (max 3D 0.36 mm, max |dv| 4.2e-7 m/s, max |datt|
    4.1e-8 rad) with 10-14× margin for round-off on another platform or numba version; the run
    is deterministic, so only a change to the mechanization moves them.

    Bugs these bounds catch (each checked by editing ins/strapdown.py and running this test):
    - the ⅙Δθ×(Δθ×Δv) velocity-rotation term dropped: max 3D 75.8 mm (vertical channel),
      max |dv| 1.3e-4 m/s, i.e. 15× the position bound and 13× the velocity bound (the former
      0.1 m / 1 mm/s acceptance bounds let it pass);
    - the two-sample coning term Δθ_{k−1}×Δθ/12 of the attitude update dropped: max 3D 1.6 m.
    """
    tr, imu = drive_1h
    sol = strapdown.mechanize_batch(tr.nav_state(tr.t0_s), imu, coning_sculling=True)
    assert np.array_equal(sol.t_s, imu.t_s)
    d, dv, datt = _errors(tr, sol)
    e = np.linalg.norm(d, axis=1)
    print(f"1 h drive @200 Hz: max 3D {e.max():.2e} m, horizontal at end {np.hypot(*d[-1, :2]):.2e} m, "
          f"vertical at end {d[-1, 2]:.2e} m, max |dv| {np.abs(dv).max():.2e} m/s, "
          f"max |datt| {np.abs(datt).max():.2e} rad")
    assert e.max() < 5e-3  # m; measured 3.6e-4, the lost ⅙ term gives 7.6e-2
    assert np.abs(dv).max() < 1e-5  # m/s; measured 4.2e-7, the lost ⅙ term gives 1.3e-4
    assert np.abs(datt).max() < 4e-7  # rad; measured 4.1e-8, the lost coning term gives 1.9e-7


def test_static_on_the_ellipsoid_stays_still():
    tr = Trajectory.static(600.0, lat_deg=52.2, lon_deg=21.0, h_m=130.0, rpy_deg=(1.5, -2.0, 75.0))
    imu = ideal_imu(tr, 100.0)
    sol = strapdown.mechanize_batch(tr.nav_state(tr.t0_s), imu)
    d, dv, datt = _errors(tr, sol)
    print(f"static 10 min @100 Hz: max 3D {np.linalg.norm(d, axis=1).max():.2e} m, "
          f"max |dv| {np.abs(dv).max():.2e} m/s, max |datt| {np.abs(datt).max():.2e} rad")
    # measured 2.8e-8 m, 1.4e-9 m/s, 2.1e-11 rad (round-off only); bounds 35-70× that, still far
    # below what an Earth-rate or gravity slip leaves (1 ppm of g is 1e-5 m/s²: metres in 10 min)
    assert np.linalg.norm(d, axis=1).max() < 1e-6  # m, after 10 min
    assert np.abs(dv).max() < 1e-7  # m/s
    assert np.abs(datt).max() < 1e-9  # rad
