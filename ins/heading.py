"""Heading sources for when gyrocompassing cannot serve: GNSS course over ground, magnetometer.

Frames: NED navigation, FRD body. Yaw ψ is the ZYX Euler yaw of C_bn (0 = north, +90° = east).
"Level frame" l: the body frame rotated back by roll and pitch only, C_bl = euler_to_dcm(φ, θ, 0);
a horizontal vector pointing north at yaw ψ reads [cos ψ, −sin ψ, 0] in it, so any sensed
north-pointing horizontal vector h^l gives ψ = atan2(−h_y^l, h_x^l).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ins.rotation import euler_to_dcm, wrap_pi
from ins.types import GnssFix


def heading_from_cog(fix: GnssFix, min_speed_mps: float) -> tuple[float, float] | None:
    """Yaw from the GNSS course over ground: (ψ rad in (−π, π], σ_ψ rad), or None.

    ψ = atan2(v_E, v_N). A velocity error δv_⊥ across the track turns the course by δv_⊥/speed,
    so σ_ψ = atan(σ_⊥ / speed) with σ_⊥ from the fix's velocity covariance when it has one,
    else from the receiver's speed accuracy sAcc (u-blox reports one σ for every axis).
    None when the fix has no usable velocity or its horizontal speed is below ``min_speed_mps``
    (course is noise at walking pace). Yaw equals course only for a vehicle without sideslip
    whose body x axis points along the track (the mounting profile's job).
    """
    if not fix.usable or not fix.has_velocity:
        return None
    vn, ve = float(fix.v_ned_mps[0]), float(fix.v_ned_mps[1])
    speed = math.hypot(vn, ve)
    if not (speed >= min_speed_mps) or speed <= 0.0:
        return None
    yaw = math.atan2(ve, vn)
    if fix.vel_cov_ned_m2ps2 is not None:
        u = np.array([-math.sin(yaw), math.cos(yaw)])  # across-track unit vector (N, E)
        var = float(u @ np.asarray(fix.vel_cov_ned_m2ps2, dtype=float)[:2, :2] @ u)
        sig_perp = math.sqrt(max(var, 0.0))
    else:
        sig_perp = float(fix.s_acc_mps)
    if not math.isfinite(sig_perp):
        return None
    return float(wrap_pi(yaw)), math.atan2(sig_perp, speed)


@dataclass
class Magnetometer:
    """A magnetometer reading for alignment: mean field in body FRD axes (any unit: only its
    direction is used), the local declination (east positive, rad) and the heading σ (rad) the
    profile claims after calibration (``[magnetometer] heading_sigma_deg``)."""

    m_b: np.ndarray
    declination_rad: float = 0.0
    heading_sigma_rad: float = math.radians(2.0)


def heading_from_magnetometer(m_b: np.ndarray, roll_rad: float, pitch_rad: float,
                              declination_rad: float = 0.0) -> float:
    """True yaw (rad) from a body-frame magnetic field, tilt-compensated with roll and pitch.

    The horizontal part of the field points to magnetic north; true yaw = magnetic yaw +
    declination (declination east of true north is positive).
    """
    m_l = euler_to_dcm(roll_rad, pitch_rad, 0.0) @ np.asarray(m_b, dtype=float)
    if math.hypot(m_l[0], m_l[1]) == 0.0:
        raise ValueError("magnetic field has no horizontal component: heading undefined")
    return float(wrap_pi(math.atan2(-m_l[1], m_l[0]) + declination_rad))


def magnetometer_from_profile(profile, m_b: np.ndarray) -> Magnetometer | None:
    """A :class:`Magnetometer` from an IMU profile's ``[magnetometer]`` section, or None if absent."""
    if profile is None or not profile.get("magnetometer.present", False):
        return None
    return Magnetometer(m_b=np.asarray(m_b, dtype=float),
                        declination_rad=float(profile.si("magnetometer.declination_deg", 0.0)),
                        heading_sigma_rad=float(profile.si("magnetometer.heading_sigma_deg", math.radians(2.0))))
