"""Heading fallbacks: GNSS course over ground (σ from sAcc or the velocity covariance) and a
tilt-compensated magnetometer with declination."""
import math

import numpy as np
import pytest

from ins.config import loads_profile
from ins.heading import heading_from_cog, heading_from_magnetometer, magnetometer_from_profile
from ins.rotation import euler_to_dcm, wrap_pi
from ins.types import FIX_NONE, GnssFix

D = math.radians


def fix(vn, ve, s_acc=0.2, **kw):
    return GnssFix(t_s=0.0, lat_rad=D(45), lon_rad=0.0, h_m=0.0, v_ned_mps=np.array([vn, ve, 0.0]),
                   s_acc_mps=s_acc, **kw)


@pytest.mark.parametrize("course_deg", [0.0, 45.0, 90.0, 179.0, -135.0, -90.0])
def test_cog_yaw_and_sigma(course_deg):
    v = 10.0
    yaw, sig = heading_from_cog(fix(v * math.cos(D(course_deg)), v * math.sin(D(course_deg))), 3.0)
    assert abs(wrap_pi(yaw - D(course_deg))) < 1e-12
    assert sig == pytest.approx(math.atan(0.2 / 10.0), rel=1e-12)  # σ_ψ ≈ sAcc / speed = 1.15°


def test_cog_below_threshold_or_without_velocity_is_none():
    assert heading_from_cog(fix(2.0, 1.0), 3.0) is None  # 2.24 m/s < 3 m/s
    assert heading_from_cog(fix(np.nan, np.nan), 3.0) is None
    assert heading_from_cog(fix(10.0, 0.0, fix_type=FIX_NONE), 3.0) is None
    assert heading_from_cog(fix(10.0, 0.0, s_acc=np.nan), 3.0) is None


def test_cog_sigma_uses_across_track_velocity_covariance():
    # Eastbound at 8 m/s: only the north (across-track) velocity variance turns the course.
    cov = np.diag([0.3**2, 0.05**2, 0.1**2])
    yaw, sig = heading_from_cog(fix(0.0, 8.0, vel_cov_ned_m2ps2=cov), 3.0)
    assert yaw == pytest.approx(D(90)) and sig == pytest.approx(math.atan(0.3 / 8.0), rel=1e-9)


def test_magnetometer_tilt_compensated_with_declination():
    dip, dec = D(65), D(-12)  # field 65° down, declination 12° W
    m_n = np.array([math.cos(dip) * math.cos(dec), math.cos(dip) * math.sin(dec), math.sin(dip)])
    for r, p, y in [(0, 0, 0), (20, -15, 100), (-30, 25, -170), (5, 5, 250)]:
        m_b = euler_to_dcm(D(r), D(p), D(y)).T @ m_n * 48.0  # µT: only the direction counts
        yaw = heading_from_magnetometer(m_b, D(r), D(p), dec)
        assert abs(wrap_pi(yaw - D(y))) < 1e-12
    with pytest.raises(ValueError, match="horizontal"):
        heading_from_magnetometer(np.array([0.0, 0.0, 1.0]), 0.0, 0.0)


def test_magnetometer_from_profile():
    base = 'kind = "imu"\nname = "x"\n'
    assert magnetometer_from_profile(loads_profile(base), np.ones(3)) is None
    p = loads_profile(base + "[magnetometer]\npresent = true\ndeclination_deg = 8.5\nheading_sigma_deg = 1.5\n")
    mag = magnetometer_from_profile(p, np.array([1.0, 0.0, 0.5]))
    assert mag.declination_rad == pytest.approx(D(8.5)) and mag.heading_sigma_rad == pytest.approx(D(1.5))
