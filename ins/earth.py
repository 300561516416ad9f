"""WGS-84 Earth model: radii of curvature, normal gravity, Earth and transport rates.

All in the local NED frame, SI units, latitude/longitude in radians. Equations: Groves (2013)
eqs. 2.105–2.106 (radii), 2.139 (Somigliana gravity with the height term of eq. 2.140),
5.44 (transport rate). Geodetic ↔ ECEF/NED conversions go through :mod:`gnss.geodesy`
(pymap3d, vectorized), never hand-rolled twice.
"""
from __future__ import annotations

import numpy as np

# WGS-84 defining constants (NIMA TR8350.2)
A_M = 6378137.0  # semi-major axis
F = 1.0 / 298.257223563  # flattening
E2 = F * (2.0 - F)  # first eccentricity squared
B_M = A_M * (1.0 - F)
OMEGA_IE_RPS = 7.292115e-5  # Earth rotation rate
GM_M3PS2 = 3.986004418e14
# Somigliana normal gravity: equatorial and polar gravity, and the normal-gravity constant k.
G_EQUATOR_MPS2 = 9.7803253359
G_POLE_MPS2 = 9.8321849378
K_SOMIGLIANA = (B_M * G_POLE_MPS2) / (A_M * G_EQUATOR_MPS2) - 1.0
M_GRAV = OMEGA_IE_RPS**2 * A_M**2 * B_M / GM_M3PS2
G0_MPS2 = 9.80665  # standard gravity: for g and mg units only, never as local gravity


def radii(lat_rad):
    """(R_N, R_E): meridian and transverse (prime vertical) radii of curvature, m."""
    s2 = np.sin(lat_rad) ** 2
    d = 1.0 - E2 * s2
    R_N = A_M * (1.0 - E2) / d**1.5
    R_E = A_M / np.sqrt(d)
    return R_N, R_E


def gravity_ned(lat_rad, h_m):
    """Normal gravity vector g^n (NED, m/s²), down component positive.

    Somigliana on the ellipsoid with the second-order free-air height correction
    (Groves eq. 2.140); the small north component from the plumb-line curvature is neglected
    (< 1e-5 g below 10 km).
    """
    s2 = np.sin(lat_rad) ** 2
    g0 = G_EQUATOR_MPS2 * (1.0 + K_SOMIGLIANA * s2) / np.sqrt(1.0 - E2 * s2)
    g = g0 * (1.0 - 2.0 / A_M * (1.0 + F + M_GRAV - 2.0 * F * s2) * h_m + 3.0 / A_M**2 * h_m**2)
    return np.array([0.0, 0.0, g]) if np.ndim(g) == 0 else np.stack([np.zeros_like(g), np.zeros_like(g), g], -1)


def gravity_magnitude(lat_rad, h_m):
    return gravity_ned(lat_rad, h_m)[..., 2]


def omega_ie_n(lat_rad) -> np.ndarray:
    """Earth rate in NED: ω_ie^n = ω_e·[cos L, 0, −sin L]."""
    return OMEGA_IE_RPS * np.array([np.cos(lat_rad), 0.0, -np.sin(lat_rad)])


def omega_en_n(lat_rad, h_m, v_ned_mps) -> np.ndarray:
    """Transport rate ω_en^n = [v_E/(R_E+h), −v_N/(R_N+h), −v_E tan L/(R_E+h)]."""
    R_N, R_E = radii(lat_rad)
    vn, ve, _ = v_ned_mps
    return np.array([ve / (R_E + h_m), -vn / (R_N + h_m), -ve * np.tan(lat_rad) / (R_E + h_m)])


def ned_to_geodetic_rate(lat_rad, h_m, v_ned_mps) -> np.ndarray:
    """(dlat/dt, dlon/dt, dh/dt) from NED velocity (curvilinear position rates)."""
    R_N, R_E = radii(lat_rad)
    vn, ve, vd = v_ned_mps
    return np.array([vn / (R_N + h_m), ve / ((R_E + h_m) * np.cos(lat_rad)), -vd])


def dpos_ned_to_dllh(lat_rad, h_m, dr_ned_m) -> np.ndarray:
    """Small NED displacement (m) → (Δlat, Δlon, Δh) (rad, rad, m), first order."""
    R_N, R_E = radii(lat_rad)
    dn, de, dd = dr_ned_m
    return np.array([dn / (R_N + h_m), de / ((R_E + h_m) * np.cos(lat_rad)), -dd])


def dllh_to_dpos_ned(lat_rad, h_m, dllh) -> np.ndarray:
    """(Δlat, Δlon, Δh) → small NED displacement, m (inverse of :func:`dpos_ned_to_dllh`)."""
    R_N, R_E = radii(lat_rad)
    dlat, dlon, dh = np.moveaxis(np.asarray(dllh, dtype=float), -1, 0)
    return np.stack([dlat * (R_N + h_m), dlon * (R_E + h_m) * np.cos(lat_rad), -dh], -1)
