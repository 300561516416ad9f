"""Start in every case: a navigation solution within 30 s of the first fix, heading within 3σ, from
profiles that know nothing of the case (the stock filter profile, no --heading).

- a car with 1 Hz position-only fixes (no GNSS velocity): heading from the course between
  successive positions (a chord up to 5 s long, referred to its midpoint);
- a car whose log starts in motion (no rest to level at): levelled in motion from the mean
  specific force, tilt σ from the mean acceleration GNSS sees, heading from the course;
- the same with position-only fixes;
- a walker at 1.3 m/s with a hand-held start (no rest, low-frequency sway): the course at walking
  pace is good enough because its σ (σ_v/speed) decides, not a fixed speed.
"""
import copy
import math

import numpy as np
import pytest

from ins.config import loads_profile, resolve_profile
from ins.pipeline import PipelineConfig, run

IMU = resolve_profile("adis16354", "imu")
FILT = resolve_profile("filter", "filter")
CAR = loads_profile('kind = "mounting"\nname = "car"\n[platform]\ntype = "wheeled"\n', "car.toml", "mounting")


def _position_only(fixes):
    out = []
    for f in fixes:
        g = copy.copy(f)
        g.v_ned_mps, g.s_acc_mps, g.vel_cov_ned_m2ps2 = np.full(3, np.nan), math.nan, None
        out.append(g)
    return out


@pytest.fixture(scope="module")
def car():
    from ins.sim.trajectory import simulate_drive

    return simulate_drive(240.0, 100.0, 1.0, seed=11, noise="adis16354", static_s=20.0,
                          vib_accel_rms_mps2=0.8, vib_gyro_rms_dps=1.0, vib_idle_ratio=0.05)


@pytest.fixture(scope="module")
def walker():
    from ins.sim.trajectory import Trajectory, simulate

    tw = Trajectory.straight(150.0, speed_mps=1.3, heading_deg=40.0, static_s=0.0, accel_time_s=2.0, stop=False)
    # RTK-grade fixes, body sway as low-frequency rate noise (0.5 °/s rms, 0.5-3 Hz) at all times
    return simulate(tw, 100.0, 1.0, 4, "adis16354", gnss_sigma_h_m=0.02, gnss_sigma_v_m=0.03,
                    gnss_sigma_vel_mps=0.03, vib_accel_rms_mps2=0.3, vib_gyro_rms_dps=0.5,
                    vib_band_hz=(0.5, 3.0), vib_idle_ratio=1.0)


def _moving_for(truth, after_s, span_s):
    """The first time after ``after_s`` from which the vehicle moves faster than 2 m/s for ``span_s``."""
    t, fast = truth.t_s, np.linalg.norm(truth.v_ned_mps, axis=1) > 2.0
    for i in range(int(np.searchsorted(t, t[0] + after_s)), len(t)):
        j = int(np.searchsorted(t, t[i] + span_s))
        if j < len(t) and fast[i:j].all():
            return float(t[i])
    raise AssertionError("no stretch of motion to start in")


def _check(sim, imu, fixes, mounting, source_word):
    out = run(PipelineConfig(IMU, FILT, mounting), imu, fixes)
    s, tr = out.solution, sim.truth
    assert len(s), [e.text for e in out.events][-3:]
    started = s.t_s[0] - fixes[0].t_s
    assert started <= 30.0, started  # navigating within 30 s of the first fix
    assert any(e.kind == "heading" and source_word in e.text for e in out.events)
    k = np.clip(np.searchsorted(tr.t_s, s.t_s), 0, len(tr.t_s) - 1)
    dyaw = np.degrees(np.angle(np.exp(1j * (s.rpy_rad[:, 2] - tr.rpy_rad[k, 2]))))
    sig = np.degrees(s.sigma[:, 8])
    # heading within 3σ from the start on (the σ a user reads is honest)
    assert np.max(np.abs(dyaw) / sig) < 3.0, np.max(np.abs(dyaw) / sig)
    return started


def test_car_position_only_fixes_from_rest(car):
    _check(car, car.imu, _position_only(car.fixes), CAR, "successive positions")


@pytest.mark.parametrize("position_only", [False, True])
def test_car_starting_in_motion(car, position_only):
    t0 = _moving_for(car.truth, 40.0, 40.0)  # the log starts in motion, no stop for 40 s
    fixes = [f for f in car.fixes if f.t_s >= t0]
    _check(car, car.imu[car.imu.t_s >= t0], _position_only(fixes) if position_only else fixes, CAR,
           "successive positions" if position_only else "course over ground")


def test_walker_hand_held_start(walker):
    started = _check(walker, walker.imu, walker.fixes, None, "course over ground")
    assert started > 5.0  # it did wait for the in-motion levelling, not start from nothing
