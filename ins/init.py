"""Filter initialization: attitude from levelling (+ gyrocompass or a heading source), position and
velocity from GNSS, initial covariance from the profiles.

- Levelling, its σ and the gyro bias at rest: :func:`ins.nav.alignment.level_static` (the one
  levelling ``ins-align`` uses too); :func:`static_attitude` is its thin wrapper for the navigator.
- Heading from course over ground: a wheeled vehicle moves along its vehicle x axis, so once the
  GNSS speed exceeds a threshold the yaw that puts the vehicle x axis on the course is known with
  σ_ψ² = (σ_v⊥/speed)² + σ_slip² (sideslip and mounting residual).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ins.config import NoiseModel, Profile
from ins.earth import gravity_magnitude, radii
from ins.nav import layout as L
from ins.nav.alignment import level, level_static  # noqa: F401 - ins.init.level stays importable
from ins.rotation import euler_to_dcm, rot_z, wrap_pi
from ins.types import GnssFix

#: Sideslip + IMU-to-vehicle yaw residual assumed when heading comes from the GNSS course
#: (a car's sideslip in normal driving ≲ 1°; the bundled drive's check is in docs/alignment.md).
COG_SLIP_SIGMA_RAD = math.radians(1.0)


@dataclass
class StaticAttitude:
    """What the navigator starts from after levelling (rad, rad/s, body FRD).

    ``roll_pitch_sigma_rad``: the larger roll/pitch σ including the accelerometer turn-on bias
    (:attr:`ins.nav.alignment.Levelling.tilt_sigma_rad`); ``tilt_noise_sigma_rad`` the same
    without it. ``yaw_sigma_rad`` is inf without a heading, 0 with a given one (the caller sets
    the heading source's σ).
    """

    roll_rad: float
    pitch_rad: float
    roll_pitch_sigma_rad: float
    yaw_rad: float | None
    yaw_sigma_rad: float
    b_g_rps: np.ndarray  # gyro bias estimate from the static mean (body, rad/s)
    b_g_sigma_rps: np.ndarray
    duration_s: float
    source: str
    tilt_noise_sigma_rad: float = float("nan")


def static_attitude(omega_b: np.ndarray, f_b: np.ndarray, duration_s: float, noise: NoiseModel,
                    lat_rad: float, heading_rad: float | None = None) -> StaticAttitude:
    """Levelling and gyro-bias estimate from a stationary stretch of body-frame samples
    (:func:`ins.nav.alignment.level_static`; no gyrocompass: the caller decides on yaw)."""
    lv = level_static(omega_b, f_b, duration_s, noise, lat_rad, heading_rad=heading_rad)
    return StaticAttitude(lv.roll_rad, lv.pitch_rad, lv.tilt_sigma_rad, heading_rad,
                          math.inf if heading_rad is None else 0.0, lv.b_g_rps, lv.b_g_sigma_rps,
                          lv.duration_s, "levelling" + ("" if heading_rad is None else " + given heading"),
                          tilt_noise_sigma_rad=lv.tilt_noise_sigma_rad)


def course_fix(fix: GnssFix, prev: GnssFix | None, max_baseline_s: float = 5.0) -> GnssFix | None:
    """The fix with a velocity: its own, else the mean velocity since an earlier usable position
    fix ``prev`` (Δp/Δt over ≤ ``max_baseline_s``; it refers to the chord's midpoint), its
    covariance (C₁ + C₂)/Δt² from the two fixes' own: independent errors, the conservative reading
    of a standalone receiver's slowly correlated ones. None when neither exists."""
    if fix.has_velocity or prev is None or not prev.usable:
        return fix if fix.has_velocity else None
    dt = float(fix.t_s - prev.t_s)
    if not (0.0 < dt <= max_baseline_s + 1e-6):
        return None
    RN, RE = radii(float(fix.lat_rad))
    d = np.array([(fix.lat_rad - prev.lat_rad) * (RN + fix.h_m),
                  (fix.lon_rad - prev.lon_rad) * (RE + fix.h_m) * math.cos(fix.lat_rad),
                  -(fix.h_m - prev.h_m)])
    cov = (np.asarray(fix.pos_cov()) + np.asarray(prev.pos_cov())) / dt**2
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(cov))):
        return None
    return replace(fix, v_ned_mps=d / dt, vel_cov_ned_m2ps2=cov, s_acc_mps=float(np.sqrt(np.max(np.diag(cov)))))


def moved_beyond_noise(fix: GnssFix, first: GnssFix, k_sigma: float = 5.0, min_m: float = 0.5) -> bool:
    """The position has left ``first``'s by ``k_sigma`` of the two fixes' difference (and at
    least ``min_m``): a displacement grows with time where a speed from a few seconds of noisy
    positions might not show."""
    cf = course_fix(fix, first, max_baseline_s=math.inf)
    if cf is None:
        return False
    T = float(fix.t_s - first.t_s)
    d_h = float(np.linalg.norm(cf.v_ned_mps[:2])) * T
    s_d = float(np.sqrt(np.max(np.diag(cf.vel_cov())[:2]))) * T
    return d_h > max(min_m, k_sigma * s_d)


def level_in_motion(omega_b: np.ndarray, f_b: np.ndarray, duration_s: float, noise: NoiseModel, lat_rad: float,
                    courses: list, default_accel_mps2: float) -> StaticAttitude:
    """Levelling from the mean specific force over a stretch of motion. Its tilt error is the
    mean horizontal acceleration over g, which the GNSS velocities over the stretch bound
    (``courses``: (t, v_NE, σ_v); |Δv|/T plus twice the noise of that difference), else
    ``default_accel_mps2``; the gyro bias is the profile's turn-on σ about zero."""
    st = static_attitude(omega_b, f_b, duration_s, noise, lat_rad, None)
    if len(courses) >= 2 and courses[-1][0] > courses[0][0]:
        dT = courses[-1][0] - courses[0][0]
        a_h = (float(np.linalg.norm(courses[-1][1] - courses[0][1])) / dT
               + 2.0 * math.hypot(courses[0][2], courses[-1][2]) / dT)
    else:
        a_h = default_accel_mps2
    g = float(np.linalg.norm(np.mean(f_b, axis=0)))
    st.roll_pitch_sigma_rad = math.hypot(a_h / max(g, 1.0), st.roll_pitch_sigma_rad)
    st.b_g_rps = np.zeros(3)
    st.b_g_sigma_rps = np.asarray(noise.gyro_bias_sigma0_rps, dtype=float).copy()
    st.source = "in-motion levelling"
    return st


def yaw_rotation_from_cog(C_bn: np.ndarray, C_v_b: np.ndarray, fix: GnssFix, min_speed_mps: float,
                          sigma_limit_rad: float = math.inf, dpsi_ref_rad: float = 0.0):
    """(C_corr, yaw_sigma_rad) rotating a yaw-unknown attitude so the vehicle x axis follows the
    GNSS course, or None below ``min_speed_mps`` or while the course's own σ (≈ σ_v⊥ / speed)
    exceeds ``sigma_limit_rad``: a walker's course at 1.3 m/s with 0.05 m/s velocity noise is
    as good as a car's at 3 m/s with 0.1 m/s. C_bn_true ≈ Rz(Δψ)ᵀ-active · C_bn."""
    r = _cog_rotation(C_bn, C_v_b, fix, min_speed_mps, dpsi_ref_rad)
    if r is None or r[1] > sigma_limit_rad:
        return None
    return r


def _cog_rotation(C_bn: np.ndarray, C_v_b: np.ndarray, fix: GnssFix, min_speed_mps: float,
                  dpsi_ref_rad: float = 0.0):
    """``dpsi_ref_rad``: how far the vehicle has turned since the instant the course refers to
    (a course from positions refers to its chord's midpoint)."""
    """(C_corr, yaw_sigma_rad) rotating a yaw-unknown attitude so the vehicle x axis follows the
    GNSS course, or None below ``min_speed_mps``. C_bn_true ≈ Rz(Δψ)ᵀ-active · C_bn."""
    if not fix.usable or not fix.has_velocity:
        return None
    vn, ve = float(fix.v_ned_mps[0]), float(fix.v_ned_mps[1])
    speed = math.hypot(vn, ve)
    if speed < min_speed_mps:
        return None
    x_v_n = C_bn @ np.asarray(C_v_b).T @ np.array([1.0, 0.0, 0.0])
    psi_now = math.atan2(x_v_n[1], x_v_n[0]) - dpsi_ref_rad
    d = float(wrap_pi(math.atan2(ve, vn) - psi_now))
    if fix.vel_cov_ned_m2ps2 is not None:
        u = np.array([-ve, vn]) / speed
        sperp = math.sqrt(max(float(u @ np.asarray(fix.vel_cov_ned_m2ps2)[:2, :2] @ u), 0.0))
    else:
        sperp = float(fix.s_acc_mps) if math.isfinite(fix.s_acc_mps) else 0.5
    sig = math.sqrt((sperp / speed) ** 2 + COG_SLIP_SIGMA_RAD**2)
    # active rotation about down by d: rot_z is passive, so its transpose
    return rot_z(d).T, sig


def initial_covariance(filter_profile: Profile | None, noise: NoiseModel, *, pos_cov: np.ndarray | None,
                       vel_cov: np.ndarray | None, roll_pitch_sigma_rad: float, yaw_sigma_rad: float,
                       b_g_sigma_rps: np.ndarray | None = None) -> np.ndarray:
    """P₀ (N_X × N_X, blocks of :mod:`ins.nav.layout`)."""
    fp = filter_profile
    get = (lambda k, d: fp.si(k, d)) if fp is not None else (lambda k, d: d)
    P = np.zeros((L.N_X, L.N_X))
    P[L.S_POS, L.S_POS] = pos_cov if pos_cov is not None else np.eye(3) * get("init.pos_sigma_m", 5.0) ** 2
    P[L.S_VEL, L.S_VEL] = vel_cov if vel_cov is not None else np.eye(3) * get("init.vel_sigma_mps", 0.5) ** 2
    P[L.X_ATT, L.X_ATT] = P[L.X_ATT + 1, L.X_ATT + 1] = roll_pitch_sigma_rad**2
    P[L.X_YAW, L.X_YAW] = yaw_sigma_rad**2
    ba = get("init.accel_bias_sigma_mg", None)
    P[L.S_BA, L.S_BA] = np.diag(np.full(3, ba) ** 2 if ba is not None else noise.accel_bias_sigma0_mps2**2)
    bg = get("init.gyro_bias_sigma_deg_h", None)
    if bg is not None:
        P[L.S_BG, L.S_BG] = np.eye(3) * bg**2
    elif b_g_sigma_rps is not None:
        P[L.S_BG, L.S_BG] = np.diag(np.asarray(b_g_sigma_rps) ** 2)
    else:
        P[L.S_BG, L.S_BG] = np.diag(noise.gyro_bias_sigma0_rps**2)
    # a σ of exactly zero would make P singular: floor every variance at a tiny positive value
    d = np.diag(P).copy()
    for i in np.nonzero(~(d > 1e-20))[0]:
        P[i, i] = 1e-20
    return P


def gravity_at(lat_rad: float, h_m: float) -> float:
    return float(gravity_magnitude(lat_rad, h_m))


def correlate_level_bias(P: np.ndarray, C_bn: np.ndarray, g_mps2: float, noise_sigma_rad: float) -> np.ndarray:
    """Make P₀'s tilt and accelerometer-bias blocks reflect that levelling reads the bias as tilt.

    Levelling gives roll − roll_true = δb_y/g and pitch − pitch_true = −δb_x/g (δb = b̂ − b, the
    bias estimate being what was removed before levelling), plus white-noise error. With
    Ĉ = (I − [φ×])C the tilt errors map to φ through J = ∂φ/∂(roll, pitch), taken numerically.
    Without this the filter would believe tilt and bias independent, and "learn" their
    combination as if it were each of them (error/σ ≈ 3 on roll in simulation).
    """
    from ins.rotation import dcm_to_euler

    r, p, y = dcm_to_euler(C_bn)
    J = np.zeros((3, 2))
    eps = 1e-6
    for k in range(2):
        d = [0.0, 0.0]
        d[k] = eps
        Ch = euler_to_dcm(r + d[0], p + d[1], y)
        M = np.eye(3) - Ch @ C_bn.T
        J[:, k] = np.array([M[2, 1], M[0, 2], M[1, 0]]) / eps
    tilt_per_bias = np.array([[0.0, 1.0 / g_mps2, 0.0], [-1.0 / g_mps2, 0.0, 0.0]])  # (δroll, δpitch) per δb_a
    A = J @ tilt_per_bias  # φ per δb_a
    Pbb = P[L.S_BA, L.S_BA]
    yaw_var = P[L.X_YAW, L.X_YAW]
    P = P.copy()
    P[L.S_ATT, :] = 0.0
    P[:, L.S_ATT] = 0.0
    P[L.S_ATT, L.S_ATT] = A @ Pbb @ A.T + J @ J.T * noise_sigma_rad**2
    # the yaw part stays as given (heading source)
    P[L.S_ATT, L.S_ATT] += np.outer([0.0, 0.0, 1.0], [0.0, 0.0, 1.0]) * yaw_var
    P[L.S_ATT, L.S_BA] = A @ Pbb
    P[L.S_BA, L.S_ATT] = (A @ Pbb).T
    return P
