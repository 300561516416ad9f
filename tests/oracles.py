"""Independent numpy statements of the aids' models (ins.nav.aids), for tests only: written from the
equations, not from the compiled code, so that a slip in one is caught by the other."""
import math

import numpy as np

from ins.earth import OMEGA_IE_RPS
from ins.nav import layout as L
from ins.rotation import quat_to_dcm, skew


def zupt(nom, sigma_mps):
    H = np.zeros((3, L.N_X))
    H[:, L.S_VEL] = np.eye(3)
    return nom[L.N_VEL].copy(), H, np.eye(3) * sigma_mps**2


def zaru(nom, mean_raw_omega_b_rps, sigma_rps):
    """The mean raw gyro output at rest is b_g + C_bnᵀ ω_ie^n."""
    C = quat_to_dcm(nom[L.N_Q])
    w_ie = OMEGA_IE_RPS * np.array([np.cos(nom[L.N_LAT]), 0.0, -np.sin(nom[L.N_LAT])])
    H = np.zeros((3, L.N_X))
    H[:, L.S_BG] = np.eye(3)
    dz = nom[L.N_BG] + C.T @ w_ie - mean_raw_omega_b_rps
    return dz, H, np.diag(np.broadcast_to(np.asarray(sigma_rps, dtype=float) ** 2, (3,)))


def nhc(nom, C_vb, lateral_sigma_mps, vertical_sigma_mps, suspension_pitch_rad=0.0,
        nhc_point_b_m=(0.0, 0.0, 0.0), omega_b_rps=(0.0, 0.0, 0.0), omega_var_rps2=0.0):
    """ŷ = rows 1, 2 of B (Ĉ_bnᵀ v̂^n + ω × l), B = C_θ C_vb; ∂ŷ/∂δv = B Ĉᵀ,
    ∂ŷ/∂φ = −B Ĉᵀ [v×], ∂ŷ/∂δb_g = B [l×]; R + B σ_ω²(|l|²I − llᵀ) Bᵀ."""
    C = quat_to_dcm(nom[L.N_Q])
    B = np.asarray(C_vb, dtype=float)
    if suspension_pitch_rad:
        c, s = math.cos(suspension_pitch_rad), math.sin(suspension_pitch_rad)
        B = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]) @ B
    A = B @ C.T
    v = nom[L.N_VEL]
    l = np.asarray(nhc_point_b_m, dtype=float)
    H = np.zeros((2, L.N_X))
    H[:, L.S_VEL] = A[1:3]
    H[:, L.S_ATT] = -(A @ skew(v))[1:3]
    H[:, L.S_BG] = (B @ skew(l))[1:3]
    R = np.diag([lateral_sigma_mps**2, vertical_sigma_mps**2])
    R = R + (omega_var_rps2 * B @ (l @ l * np.eye(3) - np.outer(l, l)) @ B.T)[1:3, 1:3]
    return (A @ v + B @ np.cross(omega_b_rps, l))[1:3], H, R


def heading(nom, yaw_rad, sigma_rad):
    """ψ̂ − ψ with H from a central difference of ψ(Ĉ) over φ (Ĉ = (I − [φ×])C)."""
    C = quat_to_dcm(nom[L.N_Q])
    psi = lambda M: math.atan2(M[1, 0], M[0, 0])  # noqa: E731
    H = np.zeros((1, L.N_X))
    for j in range(3):
        e = np.zeros(3)
        e[j] = 1e-6
        H[0, L.X_ATT + j] = (psi((np.eye(3) - skew(e)) @ C) - psi((np.eye(3) + skew(e)) @ C)) / 2e-6
    d = psi(C) - yaw_rad
    return np.array([math.atan2(math.sin(d), math.cos(d))]), H, np.array([[sigma_rad**2]])
