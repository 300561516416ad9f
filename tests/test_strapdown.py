"""Strapdown mechanization: stationary on the ellipsoid, exact simulated increments, edge cases."""
import math

import numpy as np
import pytest

from gnss.geodesy import geodetic_to_ned
from ins.earth import gravity_ned, omega_ie_n
from ins.rotation import euler_to_dcm
from ins.strapdown import gravity_down, mechanize_batch
from ins.types import ImuBatch, NavState


def _static_batch(lat, h, C, n, dt):
    w = C.T @ omega_ie_n(lat)
    f = C.T @ (-gravity_ned(lat, h))
    return ImuBatch(t_s=np.arange(1, n + 1) * dt, dt_s=np.full(n, dt), omega_ib_b_rps=np.tile(w, (n, 1)),
                    f_ib_b_mps2=np.tile(f, (n, 1)))


def test_gravity_kernel_matches_earth_model():
    for lat in np.radians([0.0, 33.0, 60.0, 89.0]):
        for h in (0.0, 1600.0, 9000.0):
            assert gravity_down(lat, h) == pytest.approx(gravity_ned(lat, h)[2], rel=0, abs=1e-12)


@pytest.mark.parametrize("lat_deg,rpy_deg", [(40.0, (5.7, -2.9, 57.3)), (-33.9, (0.0, 0.0, -120.0)), (78.0, (-10.0, 20.0, 5.0))])
def test_static_on_ellipsoid_stays_still(lat_deg, rpy_deg):
    # 1 h at rest with exact Earth-rate and gravity readings. A correct mechanization holds
    # position to well under a millimetre (round-off only; the vertical channel's instability
    # grows a 1e-12 seed by e^(3600/570) ≈ 550, still < 1 mm).
    lat = math.radians(lat_deg)
    C = euler_to_dcm(*np.radians(rpy_deg))
    b = _static_batch(lat, 100.0, C, 360_000, 0.01)
    sol = mechanize_batch(NavState(0.0, lat, 0.3, 100.0, np.zeros(3), C), b)
    e = geodetic_to_ned(sol.lat_rad[-1:], sol.lon_rad[-1:], sol.h_m[-1:], lat, 0.3, 100.0)[0]
    assert np.all(np.abs(e) < 1e-3), e
    assert np.all(np.abs(sol.v_ned_mps[-1]) < 1e-6)
    assert np.allclose(sol.rpy_rad[-1], np.radians(rpy_deg), atol=1e-9)


def test_exact_increments_one_hour_drive_at_100hz_within_0p1_m():
    # Acceptance: an error-free simulated IMU over 1 h of driving stays within 0.1 m of truth
    # (what KF-GINS reaches on exact increments), here at the coarser 100 Hz where dt² residuals
    # are 4× those at 200 Hz. Without the ⅙Δθ×(Δθ×Δv) rotation term the specific force is
    # ~3e-9 m/s² too long on average, which the vertical channel (e-folding ~570 s) blew up to
    # 0.30 m down at 100 Hz (0.076 m at 200 Hz); with it, measured 3.2 mm max. The 2 cm bound
    # leaves 6× margin for round-off yet fails if the term is lost or has the wrong sign.
    from ins.sim.trajectory import simulate_drive

    sim = simulate_drive(3600.0, 100.0, 1.0, seed=1)
    sol = mechanize_batch(sim.initial_state, sim.imu)
    tr = sim.truth
    k = np.arange(0, len(tr), 1000)
    e = np.array([geodetic_to_ned(sol.lat_rad[i:i + 1], sol.lon_rad[i:i + 1], sol.h_m[i:i + 1],
                                  tr.lat_rad[i], tr.lon_rad[i], tr.h_m[i])[0] for i in np.r_[k, len(tr) - 1]])
    assert np.max(np.linalg.norm(e, axis=1)) < 0.02
    assert np.max(np.abs(e[:, 2])) < 0.02  # the vertical channel, where the bias showed
    assert np.max(np.abs(sol.v_ned_mps - tr.v_ned_mps)) < 1e-4  # m/s; measured ~4e-6
    dyaw = np.angle(np.exp(1j * (sol.rpy_rad[:, 2] - tr.rpy_rad[:, 2])))
    assert np.max(np.abs(dyaw)) < 1e-6  # rad: attitude integration is exact to ~1e-7 rad


def test_velocity_rotation_second_order_term_single_interval():
    # One interval of constant body rate and specific force, at rest on nothing (no Earth terms
    # matter at this size): the exact Δv in the start-body frame is ∫exp([ω×]τ)f dτ. A 0.05 rad
    # turn about x with f along z: the ½Δθ×Δv-only form overstates |Δv| by ⅙|Δθ|²|Δv| ≈ 4e-4
    # relative; the fixed step must agree with the closed form to O(|Δθ|³) ≈ 1e-5 relative.
    from ins.strapdown import MEM_LEN, NOM_LEN, mech_step

    dt = 0.01
    w = np.array([5.0, 0.0, 0.0])
    f = np.array([0.0, 0.0, -10.0])
    a = np.linalg.norm(w) * dt
    k = w / np.linalg.norm(w)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    # ∫₀^dt exp([ω×]τ) dτ = dt·I + (1 − cos a)/|ω| K + (dt − sin a/|ω|) K²
    W = dt * np.eye(3) + (1 - np.cos(a)) / np.linalg.norm(w) * K + (dt - np.sin(a) / np.linalg.norm(w)) * K @ K
    dv_exact = W @ f
    nom = np.zeros(NOM_LEN)
    nom[0] = 0.0
    nom[6] = 1.0
    mem = np.zeros(MEM_LEN)
    C = np.empty((3, 3))
    g = gravity_down(0.0, 0.0)
    mech_step(nom, mem, *(w * dt), *(f * dt), dt, True, C)
    dv = nom[3:6].copy()
    dv[2] -= g * dt  # remove gravity; the Earth-rate rotation ω_ie·dt ≈ 7e-7 rad is negligible here
    rel = np.linalg.norm(dv - dv_exact) / np.linalg.norm(dv_exact)
    assert rel < 3e-5, rel  # measured 4.8e-6; 4.4e-4 without the ⅙ term


def test_coning_sculling_terms_reduce_error():
    # Same drive at a coarse 50 Hz: the two-sample corrections must make the solution better,
    # not merely different (a sign error in them makes it worse).
    from ins.sim.trajectory import simulate_drive

    sim = simulate_drive(600.0, 50.0, 1.0, seed=3)
    tr = sim.truth
    errs = []
    for cs in (True, False):
        sol = mechanize_batch(sim.initial_state, sim.imu, coning_sculling=cs)
        errs.append(np.max(np.abs(sol.v_ned_mps - tr.v_ned_mps)))
    assert errs[0] < errs[1]


def test_bad_samples_are_skipped_not_integrated():
    lat = math.radians(45.0)
    C = np.eye(3)
    b = _static_batch(lat, 0.0, C, 1000, 0.01)
    b.f_ib_b_mps2[500] = np.nan
    b.dt_s[700] = -0.01
    sol = mechanize_batch(NavState(0.0, lat, 0.0, 0.0, np.zeros(3), C), b)
    assert np.all(np.isfinite(sol.lat_rad)) and np.all(np.isfinite(sol.v_ned_mps))
    # a skipped sample holds the state: the error stays at round-off level
    assert np.max(np.abs(sol.v_ned_mps)) < 1e-6
