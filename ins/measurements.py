"""Aiding measurements for the error-state filter: each returns (δz, H, R).

Convention (see :mod:`ins.eskf`): δz = ŷ − z, predicted minus measured, so that δz = H x + v with
x the 15-state error (computed − true) and v ~ N(0, R). Logged innovations use the opposite sign
(measured − predicted), as :class:`ins.types.Innovation` documents.

The Python wrappers here serve the pipeline's event-by-event path; the compiled models
(``_pos_model``, ``_vel_model``) also run inside :func:`ins.eskf.gnss_batch`. The per-sample constraints
inside the numba loop (:func:`ins.eskf._nhc_update`, :func:`ins.eskf._zupt_update`) implement the
same H, and tests check the two agree.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ins.earth import OMEGA_IE_RPS, radii
from ins.strapdown import quat_dcm, radii_nb
from ins.rotation import skew
from ins.rotation import quat_to_dcm as quat_to_dcm_np
from ins.types import GnssFix


@njit(nogil=True, cache=True)
def _pos_model(nom, lat_f, lon_f, h_f, l, dz, H):
    """ŷ − z and H of :func:`gnss_position` (compiled: it runs at the GNSS rate from Python)."""
    lat, lon, h = nom[0], nom[1], nom[2]
    RN, RE = radii_nb(lat)
    C = np.empty((3, 3))
    quat_dcm(nom[6:10], C)
    ln0 = C[0, 0] * l[0] + C[0, 1] * l[1] + C[0, 2] * l[2]
    ln1 = C[1, 0] * l[0] + C[1, 1] * l[1] + C[1, 2] * l[2]
    ln2 = C[2, 0] * l[0] + C[2, 1] * l[1] + C[2, 2] * l[2]
    dz[0] = (lat - lat_f) * (RN + h) + ln0
    dz[1] = (lon - lon_f) * (RE + h) * math.cos(lat) + ln1
    dz[2] = -(h - h_f) + ln2
    H[:, :] = 0.0
    for i in range(3):
        H[i, i] = 1.0
    # [(Ĉl)×]
    H[0, 7], H[0, 8] = -ln2, ln1
    H[1, 6], H[1, 8] = ln2, -ln0
    H[2, 6], H[2, 7] = -ln1, ln0


def gnss_position(nom: np.ndarray, fix: GnssFix, lever_arm_b_m: np.ndarray, sigma_floor_m=0.0,
                  scale: float = 1.0):
    """GNSS antenna position (NED metres about the fix) with the IMU-to-antenna lever arm.

    ŷ = D⁻¹(p̂ − p_fix) + Ĉ_bn l^b, where D⁻¹ turns (Δφ, Δλ, Δh) into NED metres
    (Groves eq. 14.108). ∂ŷ/∂δr = I, ∂ŷ/∂φ = [(Ĉ l)×] (from Ĉ = (I − [φ×])C).
    R is the fix's own covariance (scaled by ``scale``) with a σ floor (scalar or per NED axis).
    """
    dz = np.empty(3)
    H = np.empty((3, 15))
    _pos_model(nom, float(fix.lat_rad), float(fix.lon_rad), float(fix.h_m), np.asarray(lever_arm_b_m, dtype=float), dz, H)
    R = np.asarray(fix.pos_cov(), dtype=float) * scale
    R = _floor(R, sigma_floor_m)
    return dz, H, R


@njit(nogil=True, cache=True)
def _vel_model(nom, v_f, l, w, dz, H):
    """ŷ − z and H of :func:`gnss_velocity` (compiled)."""
    C = np.empty((3, 3))
    quat_dcm(nom[6:10], C)
    # ω×l (body), Ĉ(ω×l), Ĉl
    wl0 = w[1] * l[2] - w[2] * l[1]
    wl1 = w[2] * l[0] - w[0] * l[2]
    wl2 = w[0] * l[1] - w[1] * l[0]
    r = np.empty(3)
    ln = np.empty(3)
    for i in range(3):
        r[i] = C[i, 0] * wl0 + C[i, 1] * wl1 + C[i, 2] * wl2
        ln[i] = C[i, 0] * l[0] + C[i, 1] * l[1] + C[i, 2] * l[2]
    we0 = OMEGA_IE_RPS * math.cos(nom[0])
    we2 = -OMEGA_IE_RPS * math.sin(nom[0])
    # ω_ie × (Ĉl), ω_ie = [we0, 0, we2]
    c0 = -we2 * ln[1]
    c1 = we2 * ln[0] - we0 * ln[2]
    c2 = we0 * ln[1]
    dz[0] = nom[3] + r[0] - c0 - v_f[0]
    dz[1] = nom[4] + r[1] - c1 - v_f[1]
    dz[2] = nom[5] + r[2] - c2 - v_f[2]
    H[:, :] = 0.0
    for i in range(3):
        H[i, 3 + i] = 1.0
    H[0, 7], H[0, 8] = -r[2], r[1]
    H[1, 6], H[1, 8] = r[2], -r[0]
    H[2, 6], H[2, 7] = -r[1], r[0]
    # Ĉ[l×]
    for i in range(3):
        H[i, 12] = C[i, 1] * l[2] - C[i, 2] * l[1]
        H[i, 13] = -C[i, 0] * l[2] + C[i, 2] * l[0]
        H[i, 14] = C[i, 0] * l[1] - C[i, 1] * l[0]


def gnss_velocity(nom: np.ndarray, fix: GnssFix, lever_arm_b_m: np.ndarray, omega_ib_b_rps: np.ndarray,
                  sigma_floor_mps=0.0):
    """GNSS antenna velocity (NED) with the lever-arm rotation term.

    ŷ = v̂ + Ĉ (ω̂_ib × l) − ω_ie^n × (Ĉ l) (Groves eq. 14.109 in NED; ω̂_ib already bias-corrected).
    ∂ŷ/∂δv = I, ∂ŷ/∂φ = [(Ĉ(ω×l))×], ∂ŷ/∂δb_g = Ĉ[l×] (ω̂ = ω − δb_g).
    """
    dz = np.empty(3)
    H = np.empty((3, 15))
    _vel_model(nom, np.asarray(fix.v_ned_mps, dtype=float), np.asarray(lever_arm_b_m, dtype=float),
               np.asarray(omega_ib_b_rps, dtype=float), dz, H)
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


def nhc(nom: np.ndarray, C_vb: np.ndarray, lateral_sigma_mps: float, vertical_sigma_mps: float,
        suspension_pitch_rad: float = 0.0):
    """Non-holonomic constraint: vehicle-frame lateral and vertical velocity are zero.

    ŷ = rows 1, 2 of C_θ C_vb Ĉ_bnᵀ v̂^n. With Ĉᵀ = Cᵀ(I + [φ×]): ∂ŷ/∂δv = C_θ C_vb Ĉᵀ,
    ∂ŷ/∂φ = −C_θ C_vb Ĉᵀ [v×]. C_θ = C_y(θ_s)ᵀ un-pitches the body by the suspension pitch θ_s
    (nose up > 0; the kernel sets θ_s = pitch gradient × low-passed longitudinal acceleration).
    """
    C = quat_to_dcm_np(nom[6:10])
    A = np.asarray(C_vb) @ C.T
    if suspension_pitch_rad:
        c, s = math.cos(suspension_pitch_rad), math.sin(suspension_pitch_rad)
        A = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]) @ A
    v = nom[3:6]
    H = np.zeros((2, 15))
    H[:, 3:6] = A[1:3]
    H[:, 6:9] = -(A @ skew(v))[1:3]
    dz = (A @ v)[1:3]
    return dz, H, np.diag([lateral_sigma_mps**2, vertical_sigma_mps**2])


@njit(nogil=True, cache=True)
def _floor_cov(R, sigma_floor):
    """In place: variance i raised to sigma_floor[i]² (per axis, N E D); a non-finite one is
    replaced (its row and column cleared) where that axis has a floor, else left for the update
    to refuse. Compiled: :func:`ins.eskf.gnss_batch` calls it per event."""
    for i in range(3):
        f2 = sigma_floor[i] * sigma_floor[i]
        d = R[i, i]
        if not math.isfinite(d):
            if f2 <= 0.0:
                continue
            for j in range(3):
                R[i, j] = 0.0
                R[j, i] = 0.0
            R[i, i] = f2
        elif d < f2:
            R[i, i] = f2


def _floor(R: np.ndarray, sigma_floor) -> np.ndarray:
    """A floored copy of R (:func:`_floor_cov`); a scalar floor applies to every axis."""
    R = np.array(R, dtype=float)
    _floor_cov(R, np.ascontiguousarray(np.broadcast_to(np.asarray(sigma_floor, dtype=float), (3,))))
    return R


def gnss_sigma_floors(filter_profile, gnss_profile=None) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis σ floors (N, E, D) of GNSS position (m) and velocity (m/s) updates.

    The receiver's profile knows its own accuracy: its ``[accuracy]`` ``h_acc_floor_m``,
    ``v_acc_floor_m`` and ``s_acc_floor_mps``, where given, replace the filter profile's receiver-
    agnostic defaults ``gnss.pos_sigma_floor_m`` / ``gnss.vel_sigma_floor_mps`` (a standalone LEA-6T
    is never better than ~0.5 m whatever its hAcc says; an RTK-fixed solution is good to ~1 cm,
    which a 2 cm default would throw away).
    """
    pf = float(filter_profile.si("gnss.pos_sigma_floor_m", 0.0)) if filter_profile is not None else 0.0
    vf = float(filter_profile.si("gnss.vel_sigma_floor_mps", 0.0)) if filter_profile is not None else 0.0
    g = (lambda k, d: float(gnss_profile.si(k, d))) if gnss_profile is not None else (lambda k, d: d)
    h = g("accuracy.h_acc_floor_m", pf)
    v = g("accuracy.v_acc_floor_m", h)  # a receiver that states only a horizontal floor: the same
    s = g("accuracy.s_acc_floor_mps", vf)
    return np.array([h, h, v]), np.array([s, s, s])
