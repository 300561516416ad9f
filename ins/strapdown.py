"""WGS-84 strapdown mechanization in the local NED frame, on angle/velocity increments.

One step takes the body increments over (t−dt, t] — Δθ = ∫ω_ib^b dt (rad), Δv = ∫f_ib^b dt (m/s) —
and moves latitude, longitude, ellipsoidal height, NED velocity and the attitude quaternion q_nb
forward. The algorithm is the two-sample (previous + current increment) form of Savage (1998),
"Strapdown inertial navigation integration algorithm design", Parts 1–2, as also used by Shin
(2005, ch. 2) and KF-GINS:

- velocity: Δv_f^n = (I − ½[ζ×]) C_bn(k−1) (Δv + ½ Δθ×Δv + ⅙ Δθ×(Δθ×Δv)
  + (Δθ_{k−1}×Δv + Δv_{k−1}×Δθ)/12) (rotation + sculling compensation, Savage eq. 7.2.2.2-22),
  plus gravity/Coriolis
  (g^n − (2ω_ie^n + ω_en^n)×v^n)·dt evaluated at the interval midpoint (extrapolated);
- position: trapezoidal in velocity, curvilinear (φ, λ, h) with R_N, R_E at the midpoint;
- attitude: q_nb(k) = q_{n(k)n(k−1)} ⊗ q_nb(k−1) ⊗ q_{b(k−1)b(k)}, body rotation vector
  φ_b = Δθ + Δθ_{k−1}×Δθ/12 (coning, Savage eq. 7.1.1.1-11), navigation rotation ζ = ω_in^n·dt.

The kernels are numba-compiled (``cache=True``) because the filter calls them once per IMU
sample; :func:`mechanize_batch` is the pure-INS entry point used by tests and the simulator.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ins.earth import A_M, E2, F, G_EQUATOR_MPS2, K_SOMIGLIANA, M_GRAV, OMEGA_IE_RPS
from ins.nav.layout import (
    M_DTH_PREV, M_DV_PREV, M_PREV_OK, M_SCRATCH, M_V_PREV, N_BA, N_BG, N_H, N_LAT, N_LON, N_MEM, N_NOM, N_Q,
    N_Q0, N_VEL, N_VEL0,
)
from ins.rotation import dcm_to_euler, dcm_to_quat, quat_to_dcm
from ins.types import ImuBatch, NavState, SolutionBatch

# The nominal state and the step memory are laid out in ins.nav.layout (N_*, M_*)
NOM_LEN = N_NOM
MEM_LEN = N_MEM


@njit(nogil=True, cache=True, fastmath=False)
def gravity_down(lat: float, h: float) -> float:
    """Somigliana normal gravity with the height term (same formula as :func:`ins.earth.gravity_ned`)."""
    s2 = math.sin(lat) ** 2
    g0 = G_EQUATOR_MPS2 * (1.0 + K_SOMIGLIANA * s2) / math.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A_M * (1.0 + F + M_GRAV - 2.0 * F * s2) * h + 3.0 / (A_M * A_M) * h * h)


@njit(nogil=True, cache=True)
def radii_nb(lat: float):
    s2 = math.sin(lat) ** 2
    d = 1.0 - E2 * s2
    return A_M * (1.0 - E2) / (d * math.sqrt(d)), A_M / math.sqrt(d)


@njit(nogil=True, cache=True)
def quat_mul(p, q, out):
    pw, px, py, pz = p[0], p[1], p[2], p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy - px * qz + py * qw + pz * qx
    out[3] = pw * qz + px * qy - py * qx + pz * qw


@njit(nogil=True, cache=True)
def rotvec_quat(r0: float, r1: float, r2: float, out):
    """Quaternion of a rotation vector; series below 1e-4 rad keeps full precision."""
    a2 = r0 * r0 + r1 * r1 + r2 * r2
    if a2 < 1e-8:
        c = 1.0 - a2 / 8.0
        s = 0.5 - a2 / 48.0
    else:
        a = math.sqrt(a2)
        c = math.cos(0.5 * a)
        s = math.sin(0.5 * a) / a
    out[0] = c
    out[1] = s * r0
    out[2] = s * r1
    out[3] = s * r2


@njit(nogil=True, cache=True)
def quat_dcm(q, C):
    """C_bn (3,3) from q_nb."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    C[0, 0] = w * w + x * x - y * y - z * z
    C[0, 1] = 2.0 * (x * y - w * z)
    C[0, 2] = 2.0 * (x * z + w * y)
    C[1, 0] = 2.0 * (x * y + w * z)
    C[1, 1] = w * w - x * x + y * y - z * z
    C[1, 2] = 2.0 * (y * z - w * x)
    C[2, 0] = 2.0 * (x * z - w * y)
    C[2, 1] = 2.0 * (y * z + w * x)
    C[2, 2] = w * w - x * x - y * y + z * z


@njit(nogil=True, cache=True)
def omega_in(lat: float, h: float, vn: float, ve: float, out):
    """ω_in^n = ω_ie^n + ω_en^n (NED, rad/s) into ``out``."""
    w0, w1, w2 = omega_in3(lat, h, vn, ve)
    out[0] = w0
    out[1] = w1
    out[2] = w2


@njit(nogil=True, cache=True)
def omega_in3(lat: float, h: float, vn: float, ve: float):
    RN, RE = radii_nb(lat)
    cl = math.cos(lat)
    sl = math.sin(lat)
    return (OMEGA_IE_RPS * cl + ve / (RE + h), -vn / (RN + h), -OMEGA_IE_RPS * sl - ve * sl / cl / (RE + h))


@njit(nogil=True, cache=True)
def mech_step(nom, mem, dth0: float, dth1: float, dth2: float, dv0: float, dv1: float, dv2: float,
              dt: float, coning: bool, C):
    """Advance ``nom`` (NOM_LEN) by one increment pair (already bias-corrected, body FRD).

    ``mem`` holds the previous increments for the two-sample coning/sculling terms; ``C`` is a
    (3,3) scratch that holds C_bn at the start of the step on return (the filter's F uses it).
    """
    lat = nom[N_LAT]
    h = nom[N_H]
    vn, ve, vd = nom[N_VEL0], nom[N_VEL0 + 1], nom[N_VEL0 + 2]
    have_prev = coning and mem[M_PREV_OK] > 0.5
    # midpoint extrapolation of velocity and position for the Earth/transport/gravity terms
    if mem[M_PREV_OK] > 0.5:
        vmn = 1.5 * vn - 0.5 * mem[M_V_PREV]
        vme = 1.5 * ve - 0.5 * mem[M_V_PREV + 1]
        vmd = 1.5 * vd - 0.5 * mem[M_V_PREV + 2]
    else:
        vmn, vme, vmd = vn, ve, vd
    RN, RE = radii_nb(lat)
    lat_m = lat + 0.5 * dt * vmn / (RN + h)
    h_m = h - 0.5 * dt * vmd
    w0, w1, w2 = omega_in3(lat_m, h_m, vmn, vme)
    z0, z1, z2 = w0 * dt, w1 * dt, w2 * dt
    wie_n = OMEGA_IE_RPS * math.cos(lat_m)
    wie_d = -OMEGA_IE_RPS * math.sin(lat_m)
    # Coriolis: (2ω_ie + ω_en) = ω_in + ω_ie
    c0, c1, c2 = w0 + wie_n, w1, w2 + wie_d
    g = gravity_down(lat_m, h_m)

    # --- velocity (Savage rotation + sculling) ---
    a0 = dv0 + 0.5 * (dth1 * dv2 - dth2 * dv1)
    a1 = dv1 + 0.5 * (dth2 * dv0 - dth0 * dv2)
    a2 = dv2 + 0.5 * (dth0 * dv1 - dth1 * dv0)
    # Rotation compensation to second order in Δθ. For a constant rate over the interval the exact
    # body-frame integral is ∫exp([ω×]τ)f dτ = Δv + ½Δθ×Δv + ⅙Δθ×(Δθ×Δv) + O(Δθ³) (the series of
    # Savage's exact form (1−cos α)/α²·α×υ + (1 − sin α/α)/α²·α×(α×υ), Strapdown Analytics
    # §7.2.2.2). The two-sample form of Savage/Shin/KF-GINS stops at ½Δθ×Δv; the dropped term
    # shortens |Δv| by ⅙|Δθ⊥|²|Δv|, a small but biased excess of upward specific force, which the
    # unstable vertical channel (e-folding √(R/2g) ≈ 570 s) amplifies over an hour
    # (tests/test_strapdown.py holds a simulated hour with and without it).
    x0 = dth1 * dv2 - dth2 * dv1
    x1 = dth2 * dv0 - dth0 * dv2
    x2 = dth0 * dv1 - dth1 * dv0
    a0 += (dth1 * x2 - dth2 * x1) / 6.0
    a1 += (dth2 * x0 - dth0 * x2) / 6.0
    a2 += (dth0 * x1 - dth1 * x0) / 6.0
    if have_prev:
        p0, p1, p2 = mem[M_DTH_PREV], mem[M_DTH_PREV + 1], mem[M_DTH_PREV + 2]
        u0, u1, u2 = mem[M_DV_PREV], mem[M_DV_PREV + 1], mem[M_DV_PREV + 2]
        a0 += ((p1 * dv2 - p2 * dv1) + (u1 * dth2 - u2 * dth1)) / 12.0
        a1 += ((p2 * dv0 - p0 * dv2) + (u2 * dth0 - u0 * dth2)) / 12.0
        a2 += ((p0 * dv1 - p1 * dv0) + (u0 * dth1 - u1 * dth0)) / 12.0
    q = nom[N_Q0:N_Q0 + 4]
    quat_dcm(q, C)
    b0 = C[0, 0] * a0 + C[0, 1] * a1 + C[0, 2] * a2
    b1 = C[1, 0] * a0 + C[1, 1] * a1 + C[1, 2] * a2
    b2 = C[2, 0] * a0 + C[2, 1] * a1 + C[2, 2] * a2
    # (I − ½[ζ×]) b
    f0 = b0 - 0.5 * (z1 * b2 - z2 * b1)
    f1 = b1 - 0.5 * (z2 * b0 - z0 * b2)
    f2 = b2 - 0.5 * (z0 * b1 - z1 * b0)
    nvn = vn + f0 - (c1 * vmd - c2 * vme) * dt
    nve = ve + f1 - (c2 * vmn - c0 * vmd) * dt
    nvd = vd + f2 - (c0 * vme - c1 * vmn) * dt + g * dt

    # --- position (trapezoidal velocity) ---
    avn = 0.5 * (vn + nvn)
    ave = 0.5 * (ve + nve)
    avd = 0.5 * (vd + nvd)
    nh = h - avd * dt
    hm = 0.5 * (h + nh)
    RNm, _ = radii_nb(lat)
    nlat = lat + avn * dt / (RNm + hm)
    latm = 0.5 * (lat + nlat)
    RNm, REm = radii_nb(latm)
    nlat = lat + avn * dt / (RNm + hm)
    latm = 0.5 * (lat + nlat)
    nlon = nom[N_LON] + ave * dt / ((REm + hm) * math.cos(latm))

    # --- attitude ---
    r0, r1, r2 = dth0, dth1, dth2
    if have_prev:
        p0, p1, p2 = mem[M_DTH_PREV], mem[M_DTH_PREV + 1], mem[M_DTH_PREV + 2]
        r0 += (p1 * dth2 - p2 * dth1) / 12.0
        r1 += (p2 * dth0 - p0 * dth2) / 12.0
        r2 += (p0 * dth1 - p1 * dth0) / 12.0
    # navigation-frame rotation re-evaluated at the updated midpoint
    w0, w1, w2 = omega_in3(latm, hm, avn, ave)
    qb = mem[M_SCRATCH:M_SCRATCH + 4]
    qn = mem[M_SCRATCH + 4:M_SCRATCH + 8]
    tmp = mem[M_SCRATCH + 8:M_SCRATCH + 12]
    rotvec_quat(r0, r1, r2, qb)
    rotvec_quat(-w0 * dt, -w1 * dt, -w2 * dt, qn)
    quat_mul(q, qb, tmp)
    quat_mul(qn, tmp, q)
    nrm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for i in range(4):
        q[i] /= nrm
    if q[0] < 0.0:
        for i in range(4):
            q[i] = -q[i]

    mem[M_DTH_PREV], mem[M_DTH_PREV + 1], mem[M_DTH_PREV + 2] = dth0, dth1, dth2
    mem[M_DV_PREV], mem[M_DV_PREV + 1], mem[M_DV_PREV + 2] = dv0, dv1, dv2
    mem[M_V_PREV], mem[M_V_PREV + 1], mem[M_V_PREV + 2] = vn, ve, vd
    mem[M_PREV_OK] = 1.0
    nom[N_LAT], nom[N_LON], nom[N_H] = nlat, nlon, nh
    nom[N_VEL0], nom[N_VEL0 + 1], nom[N_VEL0 + 2] = nvn, nve, nvd


@njit(nogil=True, cache=True)
def mechanize_loop(nom, mem, dtheta, dv, dt, coning, out_nom):
    """Pure INS over N increments; ``out_nom[k]`` is the nominal state after sample k."""
    C = np.empty((3, 3))
    for k in range(dt.shape[0]):
        mech_step(nom, mem, dtheta[k, 0], dtheta[k, 1], dtheta[k, 2], dv[k, 0], dv[k, 1], dv[k, 2],
                  dt[k], coning, C)
        out_nom[k, :] = nom


# --- Python side --------------------------------------------------------------------------
def state_to_nom(state: NavState) -> np.ndarray:
    nom = np.zeros(NOM_LEN)
    nom[N_LAT], nom[N_LON], nom[N_H] = state.lat_rad, state.lon_rad, state.h_m
    nom[N_VEL] = state.v_ned_mps
    nom[N_Q] = dcm_to_quat(np.asarray(state.C_bn, dtype=float))
    nom[N_BA] = state.b_a_mps2
    nom[N_BG] = state.b_g_rps
    return nom


def nom_to_state(t_s: float, nom: np.ndarray, P: np.ndarray | None = None) -> NavState:
    return NavState(t_s=float(t_s), lat_rad=float(nom[N_LAT]), lon_rad=float(nom[N_LON]), h_m=float(nom[N_H]),
                    v_ned_mps=nom[N_VEL].copy(), C_bn=quat_to_dcm(nom[N_Q]), b_a_mps2=nom[N_BA].copy(),
                    b_g_rps=nom[N_BG].copy(), P=None if P is None else P.copy())


def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    """ZYX roll/pitch/yaw (N,3) from a stack of q_nb (N,4), vectorized."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2 * (y * z + w * x), w * w - x * x - y * y + z * z)
    pitch = -np.arcsin(np.clip(2 * (x * z - w * y), -1.0, 1.0))
    yaw = np.arctan2(2 * (x * y + w * z), w * w + x * x - y * y - z * z)
    return np.stack([roll, pitch, yaw], -1)


def nom_to_solution(t_s: np.ndarray, noms: np.ndarray, sigma: np.ndarray | None = None) -> SolutionBatch:
    return SolutionBatch(t_s=np.asarray(t_s, dtype=float), lat_rad=noms[:, N_LAT].copy(),
                         lon_rad=noms[:, N_LON].copy(), h_m=noms[:, N_H].copy(), v_ned_mps=noms[:, N_VEL].copy(),
                         rpy_rad=quat_to_rpy(noms[:, N_Q]), b_a_mps2=noms[:, N_BA].copy(),
                         b_g_rps=noms[:, N_BG].copy(), sigma=sigma)


def mechanize_batch(state0: NavState, batch_body: ImuBatch, *, coning_sculling: bool = True) -> SolutionBatch:
    """Pure strapdown INS from ``state0`` (valid at ``t_s[0] − dt_s[0]``) over a body-frame batch.

    Increments are Δθ = ω·dt, Δv = f·dt over (t−dt, t]; ``state0``'s biases are subtracted from
    every sample. Returns the solution at each sample's ``t_s``. Samples with dt ≤ 0 or
    non-finite values are skipped (the state is held), never integrated.
    """
    n = len(batch_body)
    if n == 0:
        return SolutionBatch.empty()
    nom = state_to_nom(state0)
    mem = np.zeros(MEM_LEN)
    dt = batch_body.dt_s.astype(float).copy()
    dth = batch_body.omega_ib_b_rps * dt[:, None] - state0.b_g_rps * dt[:, None]
    dvb = batch_body.f_ib_b_mps2 * dt[:, None] - state0.b_a_mps2 * dt[:, None]
    bad = ~(np.isfinite(dt) & (dt > 0) & np.all(np.isfinite(dth), 1) & np.all(np.isfinite(dvb), 1))
    dt[bad] = 0.0
    dth[bad] = 0.0
    dvb[bad] = 0.0
    out = np.empty((n, NOM_LEN))
    mechanize_loop(nom, mem, np.ascontiguousarray(dth), np.ascontiguousarray(dvb), dt, bool(coning_sculling), out)
    return nom_to_solution(batch_body.t_s, out)


__all__ = ["mechanize_batch", "mech_step", "mechanize_loop", "state_to_nom", "nom_to_state", "nom_to_solution",
           "quat_to_rpy", "gravity_down", "NOM_LEN", "MEM_LEN", "dcm_to_euler"]
