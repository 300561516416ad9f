"""Aiding measurements for the error-state filter: each returns (δz, H, R).

Convention (see :mod:`ins.eskf`): δz = ŷ − z, predicted minus measured, so that δz = H x + v with
x the 15-state error (computed − true) and v ~ N(0, R). Logged innovations use the opposite sign
(measured − predicted), as :class:`ins.types.Innovation` documents.

The GNSS and body-frame constraints here run at ≤ 10 Hz from Python; the per-sample constraints
inside the numba loop (:func:`ins.eskf._nhc_update`, :func:`ins.eskf._zupt_update`) implement the
same H, and tests check the two agree.
"""
from __future__ import annotations

import numpy as np

from ins.earth import OMEGA_IE_RPS, radii
from ins.rotation import skew
from ins.rotation import quat_to_dcm as quat_to_dcm_np
from ins.types import GnssFix


def gnss_position(nom: np.ndarray, fix: GnssFix, lever_arm_b_m: np.ndarray, sigma_floor_m: float = 0.0,
                  scale: float = 1.0):
    """GNSS antenna position (NED metres about the fix) with the IMU-to-antenna lever arm.

    ŷ = D⁻¹(p̂ − p_fix) + Ĉ_bn l^b, where D⁻¹ turns (Δφ, Δλ, Δh) into NED metres
    (Groves eq. 14.108). ∂ŷ/∂δr = I, ∂ŷ/∂φ = [(Ĉ l)×] (from Ĉ = (I − [φ×])C).
    R is the fix's own covariance (scaled by ``scale``) with a per-axis σ floor.
    """
    lat, lon, h = nom[0], nom[1], nom[2]
    RN, RE = radii(lat)
    C = quat_to_dcm_np(nom[6:10])
    l_n = C @ np.asarray(lever_arm_b_m, dtype=float)
    dz = np.array([(lat - fix.lat_rad) * (RN + h), (lon - fix.lon_rad) * (RE + h) * np.cos(lat), -(h - fix.h_m)]) + l_n
    H = np.zeros((3, 15))
    H[:, 0:3] = np.eye(3)
    H[:, 6:9] = skew(l_n)
    R = np.asarray(fix.pos_cov(), dtype=float) * scale
    R = _floor(R, sigma_floor_m)
    return dz, H, R


def gnss_velocity(nom: np.ndarray, fix: GnssFix, lever_arm_b_m: np.ndarray, omega_ib_b_rps: np.ndarray,
                  sigma_floor_mps: float = 0.0):
    """GNSS antenna velocity (NED) with the lever-arm rotation term.

    ŷ = v̂ + Ĉ (ω̂_ib × l) − ω_ie^n × (Ĉ l) (Groves eq. 14.109 in NED; ω̂_ib already bias-corrected).
    ∂ŷ/∂δv = I, ∂ŷ/∂φ = [(Ĉ(ω×l))×], ∂ŷ/∂δb_g = Ĉ[l×] (ω̂ = ω − δb_g).
    """
    l = np.asarray(lever_arm_b_m, dtype=float)
    C = quat_to_dcm_np(nom[6:10])
    w_ie = OMEGA_IE_RPS * np.array([np.cos(nom[0]), 0.0, -np.sin(nom[0])])
    rot = C @ (skew(omega_ib_b_rps) @ l)
    dz = nom[3:6] + rot - skew(w_ie) @ (C @ l) - np.asarray(fix.v_ned_mps, dtype=float)
    H = np.zeros((3, 15))
    H[:, 3:6] = np.eye(3)
    H[:, 6:9] = skew(rot)
    H[:, 12:15] = C @ skew(l)
    R = _floor(np.asarray(fix.vel_cov(), dtype=float), sigma_floor_mps)
    return dz, H, R


def zupt(nom: np.ndarray, sigma_mps: float):
    """Zero velocity: ŷ = v̂^n, z = 0."""
    H = np.zeros((3, 15))
    H[:, 3:6] = np.eye(3)
    return nom[3:6].copy(), H, np.eye(3) * sigma_mps**2


def zaru(nom: np.ndarray, mean_raw_omega_b_rps: np.ndarray, sigma_rps: np.ndarray):
    """Zero angular rate: the mean raw gyro output while stationary is b_g + C_bnᵀ ω_ie^n."""
    C = quat_to_dcm_np(nom[6:10])
    w_ie = OMEGA_IE_RPS * np.array([np.cos(nom[0]), 0.0, -np.sin(nom[0])])
    H = np.zeros((3, 15))
    H[:, 12:15] = np.eye(3)
    dz = nom[13:16] + C.T @ w_ie - mean_raw_omega_b_rps
    return dz, H, np.diag(np.broadcast_to(np.asarray(sigma_rps, dtype=float) ** 2, (3,)))


def nhc(nom: np.ndarray, C_vb: np.ndarray, lateral_sigma_mps: float, vertical_sigma_mps: float):
    """Non-holonomic constraint: vehicle-frame lateral and vertical velocity are zero.

    ŷ = rows 1, 2 of C_vb Ĉ_bnᵀ v̂^n. With Ĉᵀ = Cᵀ(I + [φ×]): ∂ŷ/∂δv = C_vb Ĉᵀ,
    ∂ŷ/∂φ = −C_vb Ĉᵀ [v×].
    """
    C = quat_to_dcm_np(nom[6:10])
    A = np.asarray(C_vb) @ C.T
    v = nom[3:6]
    H = np.zeros((2, 15))
    H[:, 3:6] = A[1:3]
    H[:, 6:9] = -(A @ skew(v))[1:3]
    dz = (A @ v)[1:3]
    return dz, H, np.diag([lateral_sigma_mps**2, vertical_sigma_mps**2])


def _floor(R: np.ndarray, sigma_floor: float) -> np.ndarray:
    R = np.array(R, dtype=float)
    d = np.diag(R)
    if sigma_floor > 0 and not (np.all(np.isfinite(d)) and d.min() >= sigma_floor**2):
        d = np.diag(R).copy()
        bad = ~np.isfinite(d) | (d < sigma_floor**2)
        for i in np.nonzero(bad)[0]:
            R[i, :] = 0.0 if not np.isfinite(d[i]) else R[i, :]
            R[:, i] = 0.0 if not np.isfinite(d[i]) else R[:, i]
            R[i, i] = sigma_floor**2
    return R
