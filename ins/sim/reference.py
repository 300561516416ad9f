"""An independent, very accurate integrator of IMU increments: the simulator's exactness oracle.

It does not share the strapdown module's algorithm (no coning/sculling series): the cumulative
increments Θ(t_k) = Σ Δθ and V(t_k) = Σ Δv are interpolated by cubic splines, whose derivatives
give ω_ib^b(t) and f_ib^b(t) at any time (error O(dt³·ω‴), ~1e-8 rad/s here), and the
continuous navigation equations (Groves 2013 eqs. 5.39–5.54, NED, Earth and transport rate,
Coriolis, Somigliana gravity) are integrated with classical RK4 at the IMU step, midpoints
taken from the splines. Global error O(dt⁴). If the increments are the exact integrals of the
rates the trajectory implies, this reproduces the trajectory's truth; any error in the
inverse-strapdown formulas or the quadrature shows up as a drift.
"""
from __future__ import annotations

import math

import numba
import numpy as np
from scipy.interpolate import CubicSpline

from ins import earth
from ins.rotation import dcm_to_quat
from ins.types import ImuBatch, NavState

_A, _E2, _OM = earth.A_M, earth.E2, earth.OMEGA_IE_RPS
_GE, _K, _F, _M = earth.G_EQUATOR_MPS2, earth.K_SOMIGLIANA, earth.F, earth.M_GRAV

# Layout of the integrator's own 10-element state y = [q_nb (4, scalar first), v_ned (3), lat, lon, h]
# (not the filter's nominal state: ins.nav.layout).
Y_Q, Y_V, Y_LAT, Y_LON, Y_H = 0, 4, 7, 8, 9
Y_LEN = 10


@numba.njit(cache=True)
def _rhs(q, v, lat, h, w_b, f_b, out):
    w, x, y, z = q[0], q[1], q[2], q[3]
    C00 = w * w + x * x - y * y - z * z
    C01 = 2 * (x * y - w * z)
    C02 = 2 * (x * z + w * y)
    C10 = 2 * (x * y + w * z)
    C11 = w * w - x * x + y * y - z * z
    C12 = 2 * (y * z - w * x)
    C20 = 2 * (x * z - w * y)
    C21 = 2 * (y * z + w * x)
    C22 = w * w - x * x - y * y + z * z
    sL, cL = math.sin(lat), math.cos(lat)
    d = 1.0 - _E2 * sL * sL
    RN = _A * (1.0 - _E2) / d ** 1.5
    RE = _A / math.sqrt(d)
    g0 = _GE * (1.0 + _K * sL * sL) / math.sqrt(d)
    g = g0 * (1.0 - 2.0 / _A * (1.0 + _F + _M - 2.0 * _F * sL * sL) * h + 3.0 / (_A * _A) * h * h)
    wie0, wie2 = _OM * cL, -_OM * sL
    wen0 = v[1] / (RE + h)
    wen1 = -v[0] / (RN + h)
    wen2 = -v[1] * sL / cL / (RE + h)
    wi0, wi1, wi2 = wie0 + wen0, wen1, wie2 + wen2
    # q̇ = ½ q⊗[0, ω_ib^b] − ½ [0, ω_in^n]⊗q
    a0, a1, a2 = w_b[0], w_b[1], w_b[2]
    out[Y_Q] = 0.5 * (-x * a0 - y * a1 - z * a2) - 0.5 * (-wi0 * x - wi1 * y - wi2 * z)
    out[Y_Q + 1] = 0.5 * (w * a0 + y * a2 - z * a1) - 0.5 * (wi0 * w + wi1 * z - wi2 * y)
    out[Y_Q + 2] = 0.5 * (w * a1 - x * a2 + z * a0) - 0.5 * (-wi0 * z + wi1 * w + wi2 * x)
    out[Y_Q + 3] = 0.5 * (w * a2 + x * a1 - y * a0) - 0.5 * (wi0 * y - wi1 * x + wi2 * w)
    fn0 = C00 * f_b[0] + C01 * f_b[1] + C02 * f_b[2]
    fn1 = C10 * f_b[0] + C11 * f_b[1] + C12 * f_b[2]
    fn2 = C20 * f_b[0] + C21 * f_b[1] + C22 * f_b[2]
    c0, c1, c2 = 2 * wie0 + wen0, wen1, 2 * wie2 + wen2
    out[Y_V] = fn0 - (c1 * v[2] - c2 * v[1])
    out[Y_V + 1] = fn1 - (c2 * v[0] - c0 * v[2])
    out[Y_V + 2] = fn2 - (c0 * v[1] - c1 * v[0]) + g
    out[Y_LAT] = v[0] / (RN + h)
    out[Y_LON] = v[1] / ((RE + h) * cL)
    out[Y_H] = -v[2]


@numba.njit(cache=True)
def _rk4(y0, dt, w3, f3):
    """y = [q(4), v(3), lat, lon, h]; w3/f3: (N, 3, 3) rates at step start, middle, end."""
    n = w3.shape[0]
    out = np.empty((n + 1, Y_LEN))
    out[0] = y0
    y = y0.copy()
    k1 = np.empty(Y_LEN)
    k2 = np.empty(Y_LEN)
    k3 = np.empty(Y_LEN)
    k4 = np.empty(Y_LEN)
    yt = np.empty(Y_LEN)
    for i in range(n):
        _rhs(y[Y_Q:Y_Q + 4], y[Y_V:Y_V + 3], y[Y_LAT], y[Y_H], w3[i, 0], f3[i, 0], k1)
        for j in range(Y_LEN):
            yt[j] = y[j] + 0.5 * dt * k1[j]
        _rhs(yt[Y_Q:Y_Q + 4], yt[Y_V:Y_V + 3], yt[Y_LAT], yt[Y_H], w3[i, 1], f3[i, 1], k2)
        for j in range(Y_LEN):
            yt[j] = y[j] + 0.5 * dt * k2[j]
        _rhs(yt[Y_Q:Y_Q + 4], yt[Y_V:Y_V + 3], yt[Y_LAT], yt[Y_H], w3[i, 1], f3[i, 1], k3)
        for j in range(Y_LEN):
            yt[j] = y[j] + dt * k3[j]
        _rhs(yt[Y_Q:Y_Q + 4], yt[Y_V:Y_V + 3], yt[Y_LAT], yt[Y_H], w3[i, 2], f3[i, 2], k4)
        for j in range(Y_LEN):
            y[j] += dt / 6.0 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j])
        nq = math.sqrt(y[Y_Q] ** 2 + y[Y_Q + 1] ** 2 + y[Y_Q + 2] ** 2 + y[Y_Q + 3] ** 2)
        for j in range(Y_Q, Y_Q + 4):
            y[j] /= nq
        out[i + 1] = y
    return out


def integrate_increments(state0: NavState, imu: ImuBatch):
    """Integrate a uniform-rate ImuBatch (body axes) from ``state0`` at its first interval's start.

    Returns (t_s (N,), lat (N,), lon (N,), h (N,), v_ned (N,3), q_nb (N,4)) at the IMU epochs.
    """
    dt = float(imu.dt_s[0])
    if not np.allclose(imu.dt_s, dt, rtol=0, atol=1e-9 * dt):
        raise ValueError("integrate_increments() needs a uniform sample interval")
    n = len(imu)
    tau = np.arange(n + 1) * dt
    cum_th = np.vstack([np.zeros(3), np.cumsum(imu.dtheta_b_rad, axis=0)])
    cum_v = np.vstack([np.zeros(3), np.cumsum(imu.dv_b_mps, axis=0)])
    sw = CubicSpline(tau, cum_th, axis=0).derivative()
    sf = CubicSpline(tau, cum_v, axis=0).derivative()
    t3 = (tau[:-1, None] + dt * np.array([0.0, 0.5, 1.0])[None, :])
    w3 = sw(t3.ravel()).reshape(n, 3, 3)
    f3 = sf(t3.ravel()).reshape(n, 3, 3)
    y0 = np.concatenate([dcm_to_quat(state0.C_bn), state0.v_ned_mps,
                         [state0.lat_rad, state0.lon_rad, state0.h_m]])
    y = _rk4(y0, dt, np.ascontiguousarray(w3), np.ascontiguousarray(f3))[1:]
    return imu.t_s, y[:, Y_LAT], y[:, Y_LON], y[:, Y_H], y[:, Y_V:Y_V + 3], y[:, Y_Q:Y_Q + 4]


def attitude_error_rad(q_nb: np.ndarray, C_bn_true: np.ndarray) -> np.ndarray:
    """(N,) rotation angle between quaternions q_nb (N,4) and true DCMs (N,3,3), rad."""
    w, x, y, z = (q_nb / np.linalg.norm(q_nb, axis=1, keepdims=True)).T
    C = np.stack([w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y),
                  2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x),
                  2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z], -1).reshape(-1, 3, 3)
    tr = np.einsum("nij,nij->n", C, C_bn_true)  # trace(C · C_trueᵀ)
    return np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))
