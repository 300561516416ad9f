"""Aiding measurements: every aid is one compiled model that fills (δz, H, R).

Convention (:mod:`ins.nav.kernels`): δz = ŷ − z, predicted minus measured, so that δz = H x + v
with x the 15-state error (computed − true, :mod:`ins.nav.layout`) and v ~ N(0, R). An H with
N_X_AUG columns (the augmented filter) also gets the GNSS models' columns on the installation
states: the lever arm and the residual time offset Δ. Logged
innovations use the opposite sign (measured − predicted), as :class:`ins.types.Innovation` says.

The models (``*_model``) are what the compiled loop runs: GNSS position and velocity per event,
ZUPT/ZARU at rest, the non-holonomic constraint while driving, a heading when one is pushed. The
Python functions at the end (``gnss_position`` …) are the same models called from Python, for
callers that want the matrices (tests hold them against numeric Jacobians and numpy oracles).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ins.earth import OMEGA_IE_RPS
from ins.nav.layout import (
    N_BG0, N_H, N_LAT, N_LON, N_PAR, N_Q, N_Q0, N_VEL0, N_X, P_C_VB, P_NHC_PITCH_GRAD, P_NHC_SIG_LAT,
    N_X_AUG, P_NHC_POINT, P_NHC_SIG_VERT, P_QC_ARW, P_ZARU_SIG_FLOOR, P_ZUPT_SIG, X_ATT, X_BA, X_BG, X_DTAU, X_GNSS,
    X_LEVER, X_POS, X_VEL,
)
from ins.strapdown import gravity_down, quat_dcm, radii_nb
from ins.types import GnssFix


@njit(nogil=True, cache=True)
def _time_offset_terms(nom, C, a_n, c, dz, H):
    """The prediction's term c·â^n (c = −Δ for the velocity, ½Δ² for the position: a fix of GPS
    time t is the filter's state at t − Δ, :func:`pos_model`) and its H on the navigation states:
    from â^n = Ĉ(f̃ − b̂_a) + g^n = a^n + [f^n×]φ − C δb_a, c·[f^n×] on φ and −c·C on δb_a.
    ``a_n`` is the kinematic acceleration NED (m/s²), ``C`` = Ĉ_bn."""
    f0 = a_n[0]
    f1 = a_n[1]
    f2 = a_n[2] - gravity_down(nom[N_LAT], nom[N_H])  # f^n = a^n − g^n
    for i in range(3):
        dz[i] += c * a_n[i]
    # c·[f^n×], [f×] = [[0, −f2, f1], [f2, 0, −f0], [−f1, f0, 0]]
    H[0, X_ATT + 1] += -c * f2
    H[0, X_ATT + 2] += c * f1
    H[1, X_ATT] += c * f2
    H[1, X_ATT + 2] += -c * f0
    H[2, X_ATT] += -c * f1
    H[2, X_ATT + 1] += c * f0
    for i in range(3):
        for j in range(3):
            H[i, X_BA + j] += -c * C[i, j]


#: the GNSS velocity's lever-arm term ω × l uses the mean body rate over this span (s):
#: ins.nav.kernels._lever_rate takes it, :func:`lever_rate_variance` adds its noise to R
LEVER_RATE_WINDOW_S = 0.05


@njit(nogil=True, cache=True)
def floor_cov(R, sigma_floor):
    """In place: variance i raised to sigma_floor[i]² (per axis, N E D); a non-finite one is
    replaced (its row and column cleared) where that axis has a floor, else left for the update
    to refuse."""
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


@njit(nogil=True, cache=True)
def pos_model(nom, lat_f, lon_f, h_f, l, dtau, a_n, b_n, dz, H):
    """GNSS antenna position (NED metres about the fix) with the IMU-to-antenna lever arm ``l``
    (body, m): ŷ = D⁻¹(p̂ − p_fix) + Ĉ_bn l (Groves eq. 14.108, D⁻¹ turning (Δφ, Δλ, Δh) into NED
    metres); ∂ŷ/∂δr = I, ∂ŷ/∂φ = [(Ĉ l)×] (from Ĉ = (I − [φ×])C).

    Time offset: the filter's state at time t is the vehicle's at GPS time t + Δ (Δ the residual
    offset on top of the profile's, t_gps = t_imu + τ), so a fix of GPS time t is the filter's
    state at t − Δ: ŷ gains −v̂Δ + ½â^nΔ² (Taylor to second order, ``a_n`` the kinematic
    acceleration NED): ∂ŷ/∂δv = −Δ·I, the acceleration's own terms (:func:`_time_offset_terms`)
    and, with N_X_AUG columns, ∂ŷ/∂δl = Ĉ, ∂ŷ/∂δΔ = −v̂ + â^nΔ.

    Receiver error: a standalone fix is the antenna plus a slow error b (NED, m), so ŷ gains b̂
    (``b_n``) and, with N_X_GNSS columns, ∂ŷ/∂δb = I."""
    lat, lon, h = nom[N_LAT], nom[N_LON], nom[N_H]
    RN, RE = radii_nb(lat)
    C = np.empty((3, 3))
    quat_dcm(nom[N_Q0:N_Q0 + 4], C)
    ln0 = C[0, 0] * l[0] + C[0, 1] * l[1] + C[0, 2] * l[2]
    ln1 = C[1, 0] * l[0] + C[1, 1] * l[1] + C[1, 2] * l[2]
    ln2 = C[2, 0] * l[0] + C[2, 1] * l[1] + C[2, 2] * l[2]
    dz[0] = (lat - lat_f) * (RN + h) + ln0
    dz[1] = (lon - lon_f) * (RE + h) * math.cos(lat) + ln1
    dz[2] = -(h - h_f) + ln2
    for i in range(3):
        dz[i] += b_n[i]
    H[:, :] = 0.0
    for i in range(3):
        H[i, X_POS + i] = 1.0
    # [(Ĉl)×]
    H[0, X_ATT + 1], H[0, X_ATT + 2] = -ln2, ln1
    H[1, X_ATT], H[1, X_ATT + 2] = ln2, -ln0
    H[2, X_ATT], H[2, X_ATT + 1] = -ln1, ln0
    if dtau != 0.0:
        for i in range(3):
            dz[i] -= nom[N_VEL0 + i] * dtau
            H[i, X_VEL + i] = -dtau
        _time_offset_terms(nom, C, a_n, 0.5 * dtau * dtau, dz, H)
    if H.shape[1] > N_X:
        for i in range(3):
            for j in range(3):
                H[i, X_LEVER + j] = C[i, j]
            H[i, X_DTAU] = -nom[N_VEL0 + i] + a_n[i] * dtau
    if H.shape[1] > N_X_AUG:
        for i in range(3):
            H[i, X_GNSS + i] = 1.0


@njit(nogil=True, cache=True)
def vel_model(nom, v_f, l, w, dtau, a_n, dz, H):
    """GNSS antenna velocity (NED) with the lever-arm rotation term: ŷ = v̂ + Ĉ (ω̂_ib × l) −
    ω_ie^n × (Ĉ l) (Groves eq. 14.109 in NED; ``w`` the bias-corrected body rate).
    ∂ŷ/∂δv = I, ∂ŷ/∂φ = [(Ĉ(ω×l))×], ∂ŷ/∂δb_g = Ĉ[l×] (ω̂ = ω − δb_g).

    Time offset Δ (:func:`pos_model`): ŷ gains −â^nΔ; with N_X_AUG columns
    ∂ŷ/∂δl = Ĉ[ω×] − [ω_ie×]Ĉ and ∂ŷ/∂δΔ = −â^n."""
    C = np.empty((3, 3))
    quat_dcm(nom[N_Q0:N_Q0 + 4], C)
    # ω×l (body), Ĉ(ω×l), Ĉl
    wl0 = w[1] * l[2] - w[2] * l[1]
    wl1 = w[2] * l[0] - w[0] * l[2]
    wl2 = w[0] * l[1] - w[1] * l[0]
    r = np.empty(3)
    ln = np.empty(3)
    for i in range(3):
        r[i] = C[i, 0] * wl0 + C[i, 1] * wl1 + C[i, 2] * wl2
        ln[i] = C[i, 0] * l[0] + C[i, 1] * l[1] + C[i, 2] * l[2]
    we0 = OMEGA_IE_RPS * math.cos(nom[N_LAT])
    we2 = -OMEGA_IE_RPS * math.sin(nom[N_LAT])
    # ω_ie × (Ĉl), ω_ie = [we0, 0, we2]
    c0 = -we2 * ln[1]
    c1 = we2 * ln[0] - we0 * ln[2]
    c2 = we0 * ln[1]
    dz[0] = nom[N_VEL0] + r[0] - c0 - v_f[0]
    dz[1] = nom[N_VEL0 + 1] + r[1] - c1 - v_f[1]
    dz[2] = nom[N_VEL0 + 2] + r[2] - c2 - v_f[2]
    H[:, :] = 0.0
    for i in range(3):
        H[i, X_VEL + i] = 1.0
    H[0, X_ATT + 1], H[0, X_ATT + 2] = -r[2], r[1]
    H[1, X_ATT], H[1, X_ATT + 2] = r[2], -r[0]
    H[2, X_ATT], H[2, X_ATT + 1] = -r[1], r[0]
    # Ĉ[l×]
    for i in range(3):
        H[i, X_BG] = C[i, 1] * l[2] - C[i, 2] * l[1]
        H[i, X_BG + 1] = -C[i, 0] * l[2] + C[i, 2] * l[0]
        H[i, X_BG + 2] = C[i, 0] * l[1] - C[i, 1] * l[0]
    if dtau != 0.0:
        _time_offset_terms(nom, C, a_n, -dtau, dz, H)
    if H.shape[1] > N_X:
        # Ĉ[ω×] − [ω_ie×]Ĉ, [ω×] = [[0, −w2, w1], [w2, 0, −w0], [−w1, w0, 0]], ω_ie = (we0, 0, we2)
        for i in range(3):
            H[i, X_LEVER] = C[i, 1] * w[2] - C[i, 2] * w[1]
            H[i, X_LEVER + 1] = -C[i, 0] * w[2] + C[i, 2] * w[0]
            H[i, X_LEVER + 2] = C[i, 0] * w[1] - C[i, 1] * w[0]
        for j in range(3):
            H[0, X_LEVER + j] -= -we2 * C[1, j]
            H[1, X_LEVER + j] -= we2 * C[0, j] - we0 * C[2, j]
            H[2, X_LEVER + j] -= we0 * C[1, j]
        for i in range(3):
            H[i, X_DTAU] = -a_n[i]


@njit(nogil=True, cache=True)
def gnss_model(nom, kind_is_vel, z, R_fix, lever, omega_b, dtau, a_n, b_n, floor, dz, H, R):
    """One GNSS event as (δz, H, R): position (``z`` = lat, lon, h) or velocity (``z`` = v NED);
    R is the receiver's own covariance ``R_fix`` with the per-axis σ floor; ``dtau`` the residual
    time offset (s) and ``a_n`` the kinematic acceleration NED (m/s²) its terms need; ``b_n`` the
    receiver's position error NED (m) of the receiver-error filter (zeros otherwise)."""
    for a in range(3):
        for b in range(3):
            R[a, b] = R_fix[a, b]
    floor_cov(R, floor)
    if kind_is_vel:
        vel_model(nom, z, lever, omega_b, dtau, a_n, dz, H)
    else:
        pos_model(nom, z[0], z[1], z[2], lever, dtau, a_n, b_n, dz, H)


@njit(nogil=True, cache=True)
def nhc_model(nom, C, par, ax, w, w_var, dz, H, R):
    """Non-holonomic constraint: the lateral and vertical velocity of the vehicle's NHC point
    (the rear-axle centre of a car, ``P_NHC_POINT`` = l from the IMU, body FRD) are zero.

    ŷ = rows 1,2 of B (Ĉ_bnᵀ v^n + ω̂ × l), B = C_θ C_vb; ∂ŷ/∂δv = B Ĉᵀ, ∂ŷ/∂φ = −B Ĉᵀ [v×]
    (from Ĉᵀ = Cᵀ(I + [φ×])), ∂ŷ/∂δb_g = B [l×] (ω̂ = ω − δb_g). C_θ is the suspension pitch
    θ_s = P_NHC_PITCH_GRAD·ax (``ax`` the low-passed longitudinal acceleration, m/s²): a car's
    body pitches nose-up when it accelerates and dives when it brakes (pitch gradient, °/g), so
    its velocity is then not along the body-fixed vehicle x axis; θ_s is a known input (its
    attitude dependence through ax is second order). ``C`` is Ĉ_bn of ``nom``; ``w`` the
    bias-corrected body rate (rad/s, ω_ib ≈ ω_nb: Earth and transport rate × l is ~1e-4 m/s)
    and ``w_var`` its per-axis white-noise variance (rad²/s²), which reaches R through the
    point's arm: Cov(ω × l) = σ_ω² (|l|² I − l lᵀ). An IMU 1.5 m ahead of the rear axle in a
    20 °/s turn sees 0.5 m/s of lateral velocity that is not slip.
    """
    vn, ve, vd = nom[N_VEL0], nom[N_VEL0 + 1], nom[N_VEL0 + 2]
    B = np.empty((3, 3))  # C_θ C_vb
    for i in range(3):
        for k in range(3):
            B[i, k] = par[P_C_VB + 3 * i + k]
    th = par[P_NHC_PITCH_GRAD] * ax
    if th != 0.0:
        # v_vehicle = C_y(θ_s)ᵀ v_body with C_y the passive pitch rotation: rows x and z mix
        cs, sn = math.cos(th), math.sin(th)
        for k in range(3):
            b0, b2 = B[0, k], B[2, k]
            B[0, k] = cs * b0 + sn * b2
            B[2, k] = -sn * b0 + cs * b2
    A = np.empty((3, 3))  # B Ĉᵀ
    for i in range(3):
        for j in range(3):
            A[i, j] = B[i, 0] * C[j, 0] + B[i, 1] * C[j, 1] + B[i, 2] * C[j, 2]
    l0, l1, l2 = par[P_NHC_POINT], par[P_NHC_POINT + 1], par[P_NHC_POINT + 2]
    wl0 = w[1] * l2 - w[2] * l1
    wl1 = w[2] * l0 - w[0] * l2
    wl2 = w[0] * l1 - w[1] * l0
    H[:, :] = 0.0
    for r in range(2):
        i = r + 1
        dz[r] = A[i, 0] * vn + A[i, 1] * ve + A[i, 2] * vd + B[i, 0] * wl0 + B[i, 1] * wl1 + B[i, 2] * wl2
        for j in range(3):
            H[r, X_VEL + j] = A[i, j]
        # −A[v×]: [v×] = [[0,−vd,ve],[vd,0,−vn],[−ve,vn,0]]
        H[r, X_ATT] = -(A[i, 1] * vd - A[i, 2] * ve)
        H[r, X_ATT + 1] = -(-A[i, 0] * vd + A[i, 2] * vn)
        H[r, X_ATT + 2] = -(A[i, 0] * ve - A[i, 1] * vn)
        # B[l×]
        H[r, X_BG] = B[i, 1] * l2 - B[i, 2] * l1
        H[r, X_BG + 1] = -B[i, 0] * l2 + B[i, 2] * l0
        H[r, X_BG + 2] = B[i, 0] * l1 - B[i, 1] * l0
    R[:, :] = 0.0
    R[0, 0] = par[P_NHC_SIG_LAT] ** 2
    R[1, 1] = par[P_NHC_SIG_VERT] ** 2
    ll = l0 * l0 + l1 * l1 + l2 * l2
    if ll > 0.0 and w_var > 0.0:
        lv = (l0, l1, l2)
        for r in range(2):
            for q in range(2):
                s = 0.0
                for k in range(3):
                    for m in range(3):
                        c = (ll if k == m else 0.0) - lv[k] * lv[m]
                        s += B[r + 1, k] * c * B[q + 1, m]
                R[r, q] += w_var * s


@njit(nogil=True, cache=True)
def zupt_model(nom, par, dz, H, R):
    """Zero velocity: ŷ = v̂^n, z = 0, σ = ``zupt.sigma_mps``."""
    H[:, :] = 0.0
    R[:, :] = 0.0
    for i in range(3):
        H[i, X_VEL + i] = 1.0
        dz[i] = nom[N_VEL0 + i]
        R[i, i] = par[P_ZUPT_SIG] ** 2


@njit(nogil=True, cache=True)
def zaru_model(nom, C, par, sum_dtheta_b, T, dz, H, R):
    """Zero angular rate: the mean raw gyro output over a rest of T seconds (``sum_dtheta_b``/T)
    equals b̂_g + Ĉ_bnᵀ ω_ie^n. R: the white rate noise averaged over T (ARW²/T) plus a floor for
    vibration and Earth-rate leakage. ``C`` is Ĉ_bn of ``nom``."""
    wie0 = OMEGA_IE_RPS * math.cos(nom[N_LAT])
    wie2 = -OMEGA_IE_RPS * math.sin(nom[N_LAT])
    H[:, :] = 0.0
    R[:, :] = 0.0
    for i in range(3):
        H[i, X_BG + i] = 1.0
        dz[i] = nom[N_BG0 + i] + C[0, i] * wie0 + C[2, i] * wie2 - sum_dtheta_b[i] / T
        R[i, i] = par[P_QC_ARW + i] / T + par[P_ZARU_SIG_FLOOR] ** 2


@njit(nogil=True, cache=True)
def heading_model(nom, yaw_rad, sigma_rad, dz, H, R):
    """A heading (yaw of the body x axis from north, rad: magnetometer, dual antenna, the user).

    ψ̂ = atan2(Ĉ₁₀, Ĉ₀₀); with Ĉ = (I − [φ×])C, δψ = ψ̂ − ψ = −φ_d + (Ĉ₀₀φ_n + Ĉ₁₀φ_e)Ĉ₂₀/(Ĉ₀₀² + Ĉ₁₀²)
    to first order, so H = [Ĉ₀₀Ĉ₂₀/d, Ĉ₁₀Ĉ₂₀/d, −1] on φ (d = Ĉ₀₀² + Ĉ₁₀²). δz is wrapped to (−π, π].
    """
    C = np.empty((3, 3))
    quat_dcm(nom[N_Q0:N_Q0 + 4], C)
    d = C[0, 0] ** 2 + C[1, 0] ** 2
    e = math.atan2(C[1, 0], C[0, 0]) - yaw_rad
    dz[0] = math.atan2(math.sin(e), math.cos(e))
    H[:, :] = 0.0
    H[0, X_ATT] = C[0, 0] * C[2, 0] / d
    H[0, X_ATT + 1] = C[1, 0] * C[2, 0] / d
    H[0, X_ATT + 2] = -1.0
    R[0, 0] = sigma_rad * sigma_rad


# --- the same models from Python -------------------------------------------------------------------
def _nom(nom) -> np.ndarray:
    return np.ascontiguousarray(nom, dtype=float)


def _floor(R: np.ndarray, sigma_floor) -> np.ndarray:
    """A floored copy of R (:func:`floor_cov`); a scalar floor applies to every axis."""
    R = np.array(R, dtype=float)
    floor_cov(R, np.ascontiguousarray(np.broadcast_to(np.asarray(sigma_floor, dtype=float), (3,))))
    return R


def gnss_position(nom: np.ndarray, fix: GnssFix, lever_arm_b_m: np.ndarray, sigma_floor_m=0.0,
                  scale: float = 1.0, dtau_s: float = 0.0, a_n_mps2=(0.0, 0.0, 0.0), n_states: int = N_X,
                  gnss_err_n_m=(0.0, 0.0, 0.0)):
    """(δz, H, R) of a GNSS position (:func:`pos_model`); R is the fix's own covariance (scaled by
    ``scale``) with a σ floor (scalar or per NED axis). ``n_states`` = N_X_AUG: H of the augmented
    filter, at residual time offset ``dtau_s`` and kinematic acceleration ``a_n_mps2``; N_X_GNSS:
    that of the receiver-error filter, at receiver error ``gnss_err_n_m``."""
    dz, H = np.empty(3), np.empty((3, n_states))
    pos_model(_nom(nom), float(fix.lat_rad), float(fix.lon_rad), float(fix.h_m),
              np.asarray(lever_arm_b_m, dtype=float), float(dtau_s), np.asarray(a_n_mps2, dtype=float),
              np.asarray(gnss_err_n_m, dtype=float), dz, H)
    return dz, H, _floor(np.asarray(fix.pos_cov(), dtype=float) * scale, sigma_floor_m)


def gnss_velocity(nom: np.ndarray, fix: GnssFix, lever_arm_b_m: np.ndarray, omega_ib_b_rps: np.ndarray,
                  sigma_floor_mps=0.0, dtau_s: float = 0.0, a_n_mps2=(0.0, 0.0, 0.0), n_states: int = N_X):
    """(δz, H, R) of a GNSS velocity (:func:`vel_model`), R the fix's own with a σ floor; the
    augmented filter's H as :func:`gnss_position` says."""
    dz, H = np.empty(3), np.empty((3, n_states))
    vel_model(_nom(nom), np.asarray(fix.v_ned_mps, dtype=float), np.asarray(lever_arm_b_m, dtype=float),
              np.asarray(omega_ib_b_rps, dtype=float), float(dtau_s), np.asarray(a_n_mps2, dtype=float), dz, H)
    return dz, H, _floor(np.asarray(fix.vel_cov(), dtype=float), sigma_floor_mps)


def lever_rate_variance(gyro_arw_rad_sqrt_s, lever_arm_b_m, window_s: float) -> float:
    """Variance (m²/s², per NED axis) that the rate noise adds to the predicted antenna velocity
    v + Ĉ(ω × l): ω is the mean over ``window_s`` (the kernels' LEVER_RATE_WINDOW_S) of white
    rate noise N (rad/√s), so σ_ω² = N²/T per axis, and |δω × l| ≤ |δω|·|l|: the bound
    max(N)²/T·|l|² on every axis (isotropic: the direction of l in NED is not known here)."""
    n = float(np.max(np.asarray(gyro_arw_rad_sqrt_s, dtype=float)))
    ll = float(np.dot(lever_arm_b_m, lever_arm_b_m))
    return n * n / float(window_s) * ll if window_s > 0 else 0.0


def _par(values: dict) -> np.ndarray:
    """A kernel parameter vector holding just ``values`` ({offset: value or values})."""
    par = np.zeros(N_PAR)
    for idx, v in values.items():
        par[idx:idx + np.size(v)] = v
    return par


def _C(nom) -> np.ndarray:
    C = np.empty((3, 3))
    quat_dcm(_nom(nom)[N_Q], C)
    return C


def zupt(nom: np.ndarray, sigma_mps: float):
    """(δz, H, R) of a zero-velocity update (:func:`zupt_model`)."""
    dz, H, R = np.empty(3), np.empty((3, N_X)), np.empty((3, 3))
    zupt_model(_nom(nom), _par({P_ZUPT_SIG: sigma_mps}), dz, H, R)
    return dz, H, R


def zaru(nom: np.ndarray, mean_raw_omega_b_rps: np.ndarray, sigma_rps):
    """(δz, H, R) of a zero-angular-rate update (:func:`zaru_model`) with the given per-axis σ of
    the mean rate (as ARW²/T = σ², T = 1 s and no floor)."""
    dz, H, R = np.empty(3), np.empty((3, N_X)), np.empty((3, 3))
    s2 = np.broadcast_to(np.asarray(sigma_rps, dtype=float) ** 2, (3,))
    zaru_model(_nom(nom), _C(nom), _par({P_QC_ARW: s2}), np.asarray(mean_raw_omega_b_rps, dtype=float), 1.0,
               dz, H, R)
    return dz, H, R


def nhc(nom: np.ndarray, C_vb: np.ndarray, lateral_sigma_mps: float, vertical_sigma_mps: float,
        suspension_pitch_rad: float = 0.0, nhc_point_b_m=(0.0, 0.0, 0.0), omega_b_rps=(0.0, 0.0, 0.0),
        omega_var_rps2: float = 0.0):
    """(δz, H, R) of the non-holonomic constraint (:func:`nhc_model`) at suspension pitch θ_s, for
    the NHC point l (body FRD from the IMU) at body rate ω (its noise variance per axis)."""
    dz, H, R = np.empty(2), np.empty((2, N_X)), np.empty((2, 2))
    par = _par({P_C_VB: np.asarray(C_vb, dtype=float).ravel(), P_NHC_SIG_LAT: lateral_sigma_mps,
                P_NHC_SIG_VERT: vertical_sigma_mps, P_NHC_PITCH_GRAD: 1.0,
                P_NHC_POINT: np.asarray(nhc_point_b_m, dtype=float)})
    nhc_model(_nom(nom), _C(nom), par, float(suspension_pitch_rad), np.asarray(omega_b_rps, dtype=float),
              float(omega_var_rps2), dz, H, R)
    return dz, H, R


def heading(nom: np.ndarray, yaw_rad: float, sigma_rad: float):
    """(δz, H, R) of a heading measurement (:func:`heading_model`)."""
    dz, H, R = np.empty(1), np.empty((1, N_X)), np.empty((1, 1))
    heading_model(_nom(nom), float(yaw_rad), float(sigma_rad), dz, H, R)
    return dz, H, R


def gnss_sigma_floors(filter_profile, gnss_profile=None) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis σ floors (N, E, D) of GNSS position (m) and velocity (m/s) updates.

    The receiver's profile knows its own accuracy: its ``[accuracy]`` ``h_acc_floor_m``,
    ``v_acc_floor_m`` and ``s_acc_floor_mps``, where given, replace the filter profile's receiver-
    agnostic defaults ``gnss.pos_sigma_floor_m`` / ``gnss.vel_sigma_floor_mps`` (a standalone
    receiver is never better than ~0.5 m whatever its hAcc says; an RTK-fixed solution is good to
    ~1 cm, which a 2 cm default would throw away).
    """
    pf = float(filter_profile.si("gnss.pos_sigma_floor_m", 0.0)) if filter_profile is not None else 0.0
    vf = float(filter_profile.si("gnss.vel_sigma_floor_mps", 0.0)) if filter_profile is not None else 0.0
    g = (lambda k, d: float(gnss_profile.si(k, d))) if gnss_profile is not None else (lambda k, d: d)
    h = g("accuracy.h_acc_floor_m", pf)
    v = g("accuracy.v_acc_floor_m", h)  # a receiver that states only a horizontal floor: the same
    s = g("accuracy.s_acc_floor_mps", vf)
    return np.array([h, h, v]), np.array([s, s, s])

