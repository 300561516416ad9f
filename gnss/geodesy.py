"""Geodetic conversions, vectorized through pymap3d (its scalar calls cost about a thousand times
more a point than array calls: docs/drivers.md). Radians and metres in, radians and metres out.

This is the one place the project converts between geodetic, ECEF and local NED; the Earth model
(radii, gravity, rates) is in :mod:`ins.earth`.
"""
from __future__ import annotations

import numpy as np
import pymap3d as pm


def geodetic_to_ned(lat_rad, lon_rad, h_m, lat0_rad: float, lon0_rad: float, h0_m: float) -> np.ndarray:
    """Points (arrays) → NED (N,3) m about the origin (lat0, lon0, h0)."""
    n, e, d = pm.geodetic2ned(np.asarray(lat_rad, dtype=float), np.asarray(lon_rad, dtype=float), np.asarray(h_m, dtype=float),
                              lat0_rad, lon0_rad, h0_m, deg=False)
    return np.stack([np.atleast_1d(n), np.atleast_1d(e), np.atleast_1d(d)], -1)


def ned_to_geodetic(ned_m, lat0_rad: float, lon0_rad: float, h0_m: float):
    """NED (N,3) m about the origin → (lat_rad, lon_rad, h_m) arrays."""
    ned = np.atleast_2d(np.asarray(ned_m, dtype=float))
    lat, lon, h = pm.ned2geodetic(ned[:, 0], ned[:, 1], ned[:, 2], lat0_rad, lon0_rad, h0_m, deg=False)
    return np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(h)


def geodetic_to_ecef(lat_rad, lon_rad, h_m) -> np.ndarray:
    x, y, z = pm.geodetic2ecef(np.asarray(lat_rad, dtype=float), np.asarray(lon_rad, dtype=float), np.asarray(h_m, dtype=float), deg=False)
    return np.stack([np.atleast_1d(x), np.atleast_1d(y), np.atleast_1d(z)], -1)


def ecef_to_geodetic(xyz_m):
    xyz = np.atleast_2d(np.asarray(xyz_m, dtype=float))
    lat, lon, h = pm.ecef2geodetic(xyz[:, 0], xyz[:, 1], xyz[:, 2], deg=False)
    return np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(h)


def horizontal_distance_m(lat1_rad, lon1_rad, lat2_rad, lon2_rad, h_m=0.0):
    """Horizontal distance (m) between nearby points, through the local NED of the first."""
    lat1 = np.atleast_1d(np.asarray(lat1_rad, dtype=float))
    lon1 = np.atleast_1d(np.asarray(lon1_rad, dtype=float))
    n, e, _ = pm.geodetic2ned(np.asarray(lat2_rad, dtype=float), np.asarray(lon2_rad, dtype=float), h_m, lat1, lon1, h_m, deg=False)
    return np.hypot(n, e)
