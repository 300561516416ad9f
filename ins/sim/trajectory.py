"""Analytic trajectories on the WGS-84 ellipsoid and their exact ideal IMU (inverse strapdown).

A :class:`Trajectory` is four smooth scalar profiles of time — speed v (m/s), yaw ψ, pitch θ and
roll φ (rad, ZYX Euler angles of C_bn) — plus a start point. The velocity lies along body x
(no side slip, no angle of attack, what a non-holonomic constraint assumes):

    v^n = C_bn·[v, 0, 0] = v·[cθ cψ, cθ sψ, −sθ]

Each profile is a scipy ``PPoly`` built from septic smoothstep ramps S(u) = 35u⁴ − 84u⁵ + 70u⁶
− 20u⁷ (S', S'', S''' vanish at both ends, so every profile is C³ and the specific force and
body rate are C² with bounded jerk), so values and time derivatives are analytic. Roll may
also carry a body-roll term proportional to the lateral acceleration v·ψ̇ (a car leaning out of
a turn), differentiated analytically too.

Position (lat, lon, h) is the integral of the curvilinear rates (Groves 2013 eq. 2.111):
lȧt = v_N/(R_N+h), lȯn = v_E/((R_E+h) cos L), ḣ = −v_D. These are integrated once, at
construction, on a fine internal grid (4-point Gauss–Legendre per cell, fixed-point iterated
for the weak dependence of R_N, R_E on the position) and evaluated anywhere by cubic Hermite
interpolation with the analytic rates at the nodes: error ≈ H⁴/384·|r⁗| < 1e-7 m for H = 20 ms.

The ideal IMU follows from the kinematics (Groves eqs. 5.20 and 5.54, rearranged):

    ω_ib^b = ω_nb^b + C_nb (ω_ie^n + ω_en^n)
    f_ib^b = C_nb (v̇^n + (2 ω_ie^n + ω_en^n) × v^n − g^n)

with ω_nb^b from the Euler rates, and :func:`ideal_imu` returns their exact integrals over each
sample interval (Gauss–Legendre quadrature, stored as increment/dt as :class:`ImuBatch` wants).

All times inside a trajectory are relative (τ = t − t0_s, seconds) so the polynomials keep full
precision; the public API takes and returns GPS seconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PPoly

from gnss.gpstime import week_tow_to_gps_s
from ins import earth
from ins.config import NoiseModel
from ins.types import FLAG_NEW_DATA, FLAG_SATURATED, GnssFix, ImuBatch, NavState, SolutionBatch

#: Default start: GPS week 2374 (2025-07-06), Wednesday 10:00:00 GPST.
DEFAULT_T0_S = week_tow_to_gps_s(2374, 3 * 86400 + 10 * 3600)
#: A default site: Warsaw (the paper's authors' region), ellipsoidal height 130 m.
DEFAULT_LAT_DEG, DEFAULT_LON_DEG, DEFAULT_H_M = 52.2297, 21.0122, 130.0

_GRID_STEP_S = 0.02  # position-integration grid (see module docstring for the error bound)
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)

# Septic smoothstep, ascending coefficients: S(u) = 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷.
_SMOOTHSTEP = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])
# S_j·C(j, m) for the expansion of S(c + a·s) in powers of s (zero for j < m)
_SMOOTHSTEP_BINOM = _SMOOTHSTEP[:, None] * np.array([[float(math.comb(j, m)) for m in range(8)] for j in range(8)])
#: Peak of S'(u) = 140u³(1−u)³ (at u = ½): a ramp's peak rate is 35/16 × its mean rate.
SMOOTHSTEP_PEAK = 35.0 / 16.0


# --- smooth profiles ------------------------------------------------------------------------
def ramp_profile(duration_s: float, x0: float, ramps) -> PPoly:
    """PPoly on [0, duration_s]: x0 plus a sum of smoothstep ramps.

    ``ramps`` is a sequence of (start_s, length_s, delta): the profile changes by ``delta``
    between ``start_s`` and ``start_s + length_s`` (relative times; ramps may overlap).
    """
    ramps = [(float(a), float(d), float(dx)) for a, d, dx in ramps if d > 0 and dx != 0.0]
    bps = {0.0, float(duration_s)}
    for a, d, _ in ramps:
        bps.update(x for x in (a, a + d) if 0.0 < x < duration_s)
    b = np.array(sorted(bps))
    m = len(b) - 1
    coef = np.zeros((m, 8))  # ascending powers of s = τ − b_i
    coef[:, 0] = x0
    if ramps:
        A, Dur, DX = (np.array(x) for x in zip(*ramps))
        E = A + Dur  # computed as when the breakpoints were made: exact matches
        # ramps already complete at an interval's start: a step of dx from there on
        done0 = np.searchsorted(b[:-1], E, side="left")
        steps = np.zeros(m + 1)
        np.add.at(steps, done0, DX)
        coef[:, 0] += np.cumsum(steps)[:m]
        # intervals a ramp covers (b_i ≥ a and b_{i+1} ≤ a + d): Δx·S(u), u = (s + b_i − a)/d
        i0 = np.searchsorted(b[:-1], A, side="left")
        i1 = np.searchsorted(b[1:], E, side="right")
        cnt = np.maximum(i1 - i0, 0)
        r = np.repeat(np.arange(len(A)), cnt)
        i = np.repeat(i0, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        c = (b[i] - A[r]) / Dur[r]
        inv = 1.0 / Dur[r]
        # S(c + inv·s) = Σ_m s^m inv^m Σ_{j≥m} S_j·C(j, m)·c^(j−m)
        j = np.arange(8)
        cp = c[:, None, None] ** np.clip(j[:, None] - j[None, :], 0, None)[None, :, :]  # [p, j, m]
        pair = np.einsum("jm,pjm->pm", _SMOOTHSTEP_BINOM, cp) * (inv[:, None] ** j[None, :]) * DX[r][:, None]
        np.add.at(coef, i, pair)
    coef = coef.T
    return PPoly(coef[::-1].copy(), b, extrapolate=True)


def _const(duration_s: float, x0: float) -> PPoly:
    return PPoly(np.array([[float(x0)]]), np.array([0.0, float(duration_s)]))


def _with_offset(p: PPoly, x0: float) -> PPoly:
    c = p.c.copy()
    c[-1] += x0
    return PPoly(c, p.x, extrapolate=True)


def _is_zero(p: PPoly) -> bool:
    return bool(np.all(p.c == 0.0))


# --- vectorized Earth terms (ins.earth takes scalars for the rates) ---------------------------
def omega_ie_n_stack(lat_rad) -> np.ndarray:
    """(N,3) Earth rate in NED, ω_e·[cos L, 0, −sin L] (as :func:`ins.earth.omega_ie_n`)."""
    lat = np.asarray(lat_rad, dtype=float)
    return earth.OMEGA_IE_RPS * np.stack([np.cos(lat), np.zeros_like(lat), -np.sin(lat)], -1)


def omega_en_n_stack(lat_rad, h_m, v_ned_mps) -> np.ndarray:
    """(N,3) transport rate (as :func:`ins.earth.omega_en_n`, Groves eq. 5.44)."""
    R_N, R_E = earth.radii(lat_rad)
    vn, ve = v_ned_mps[..., 0], v_ned_mps[..., 1]
    return np.stack([ve / (R_E + h_m), -vn / (R_N + h_m), -ve * np.tan(lat_rad) / (R_E + h_m)], -1)


def euler_to_dcm_stack(roll, pitch, yaw) -> np.ndarray:
    """(N,3,3) C_bn of ZYX Euler angles (the matrix of :func:`ins.rotation.euler_to_dcm`)."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    C = np.empty(np.shape(roll) + (3, 3))
    C[..., 0, 0] = cp * cy
    C[..., 0, 1] = -cr * sy + sr * sp * cy
    C[..., 0, 2] = sr * sy + cr * sp * cy
    C[..., 1, 0] = cp * sy
    C[..., 1, 1] = cr * cy + sr * sp * sy
    C[..., 1, 2] = -sr * cy + cr * sp * sy
    C[..., 2, 0] = -sp
    C[..., 2, 1] = sr * cp
    C[..., 2, 2] = cr * cp
    return C


def _hermite(tau, grid_h, y, ydot):
    """Cubic Hermite interpolation of node values y and rates ydot on a uniform grid of step grid_h."""
    m = len(y) - 1
    s = tau / grid_h
    i = np.clip(np.floor(s).astype(np.int64), 0, m - 1)
    u = s - i
    u2, u3 = u * u, u * u * u
    return ((2 * u3 - 3 * u2 + 1) * y[i] + (u3 - 2 * u2 + u) * grid_h * ydot[i]
            + (-2 * u3 + 3 * u2) * y[i + 1] + (u3 - u2) * grid_h * ydot[i + 1])


@dataclass
class TrajectorySample:
    """Everything about the trajectory at N times (SI, NED/FRD)."""

    t_s: np.ndarray
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    h_m: np.ndarray
    v_ned_mps: np.ndarray  # (N,3)
    a_ned_mps2: np.ndarray  # (N,3) dv^n/dt
    C_bn: np.ndarray  # (N,3,3)
    rpy_rad: np.ndarray  # (N,3)
    omega_nb_b_rps: np.ndarray  # (N,3)
    omega_ib_b_rps: np.ndarray  # (N,3)
    f_ib_b_mps2: np.ndarray  # (N,3)


@dataclass
class Trajectory:
    """A smooth path: speed/yaw/pitch/roll profiles (relative time) from a start point.

    Build with the class-method builders (:meth:`static`, :meth:`straight`, :meth:`turns`,
    :meth:`figure_eight`, :meth:`from_waypoints`, :meth:`drive`) or directly from PPolys.
    ``body_roll_rad_per_mps2`` adds roll = −k·v·ψ̇ (outward lean in a turn, FRD roll sign).
    """

    duration_s: float
    lat0_rad: float
    lon0_rad: float
    h0_m: float
    speed: PPoly
    yaw: PPoly
    pitch: PPoly
    roll: PPoly
    t0_s: float = DEFAULT_T0_S
    body_roll_rad_per_mps2: float = 0.0
    name: str = "trajectory"
    description: str = ""
    _d: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if not (self.duration_s > 0 and np.isfinite(self.duration_s)):
            raise ValueError(f"trajectory duration must be positive, got {self.duration_s!r}")
        d = self._d
        for nm in ("speed", "yaw", "pitch", "roll"):
            p = getattr(self, nm)
            d[nm] = (p, p.derivative(1), p.derivative(2))
        self._integrate_position()

    # -- time ---------------------------------------------------------------------------------
    @property
    def t1_s(self) -> float:
        return self.t0_s + self.duration_s

    def _tau(self, t_s) -> np.ndarray:
        tau = np.atleast_1d(np.asarray(t_s, dtype=float)) - self.t0_s
        tol = 1e-6 + 1e-12 * self.duration_s
        if tau.size and (tau.min() < -tol or tau.max() > self.duration_s + tol):
            raise ValueError(f"times outside the trajectory [{self.t0_s:.3f}, {self.t1_s:.3f}] s "
                             f"(GPS seconds): got {self.t0_s + tau.min():.3f} … {self.t0_s + tau.max():.3f}")
        return np.clip(tau, 0.0, self.duration_s)

    # -- kinematics in relative time ----------------------------------------------------------
    def _profiles(self, tau):
        """(v, v̇, ψ, ψ̇, θ, θ̇, φ, φ̇) at relative times tau."""
        d = self._d
        v, vd = d["speed"][0](tau), d["speed"][1](tau)
        psi, psid, psidd = d["yaw"][0](tau), d["yaw"][1](tau), d["yaw"][2](tau)
        th, thd = d["pitch"][0](tau), d["pitch"][1](tau)
        ph, phd = d["roll"][0](tau), d["roll"][1](tau)
        k = self.body_roll_rad_per_mps2
        if k:
            ph = ph - k * v * psid
            phd = phd - k * (vd * psid + v * psidd)
        return v, vd, psi, psid, th, thd, ph, phd

    def _vel_acc(self, tau):
        v, vd, psi, psid, th, thd, _, _ = self._profiles(tau)
        cth, sth, cps, sps = np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
        vel = np.stack([v * cth * cps, v * cth * sps, -v * sth], -1)
        acc = np.stack([vd * cth * cps - v * (sth * thd * cps + cth * sps * psid),
                        vd * cth * sps - v * (sth * thd * sps - cth * cps * psid),
                        -vd * sth - v * cth * thd], -1)
        return vel, acc

    def _integrate_position(self) -> None:
        """lat/lon/h on the internal grid (see module docstring)."""
        T = self.duration_s
        if _is_zero(self._d["speed"][0]):
            self._grid = None  # stationary: position is the start point
            return
        m = max(1, int(np.ceil(T / _GRID_STEP_S)))
        H = T / m
        tg = np.arange(m + 1) * H
        nodes = (tg[:-1, None] + 0.5 * H * (_GL_X[None, :] + 1.0)).ravel()
        w = 0.5 * H * _GL_W
        v_g, _ = self._vel_acc(tg)
        v_q, _ = self._vel_acc(nodes)

        def cum(rate_q):  # cumulative integral over the grid from per-node rates
            return np.concatenate([[0.0], np.cumsum((rate_q.reshape(m, 4) * w).sum(1))])

        dh_g = cum(-v_q[:, 2])
        hdot_g = -v_g[:, 2]
        h_q = self.h0_m + _hermite(nodes, H, dh_g, hdot_g)
        h_g = self.h0_m + dh_g
        # Fixed point for latitude: R_N depends on latitude only weakly (d ln R_N/dL ≈ 0.01),
        # so each pass shrinks the error by ~1e-5 × the latitude span; three passes are exact.
        lat_q = np.full_like(nodes, self.lat0_rad)
        for _ in range(3):
            R_N, _ = earth.radii(lat_q)
            dlat_g = cum(v_q[:, 0] / (R_N + h_q))
            R_Ng, _ = earth.radii(self.lat0_rad + dlat_g)
            latdot_g = v_g[:, 0] / (R_Ng + h_g)
            lat_q = self.lat0_rad + _hermite(nodes, H, dlat_g, latdot_g)
        _, R_E = earth.radii(lat_q)
        dlon_g = cum(v_q[:, 1] / ((R_E + h_q) * np.cos(lat_q)))
        lat_g = self.lat0_rad + dlat_g
        _, R_Eg = earth.radii(lat_g)
        londot_g = v_g[:, 1] / ((R_Eg + h_g) * np.cos(lat_g))
        self._grid = (H, dlat_g, latdot_g, dlon_g, londot_g, dh_g, hdot_g)

    def _position(self, tau):
        if self._grid is None:
            n = len(tau)
            return np.full(n, self.lat0_rad), np.full(n, self.lon0_rad), np.full(n, self.h0_m)
        H, dlat, latdot, dlon, londot, dh, hdot = self._grid
        return (self.lat0_rad + _hermite(tau, H, dlat, latdot), self.lon0_rad + _hermite(tau, H, dlon, londot),
                self.h0_m + _hermite(tau, H, dh, hdot))

    def _sample_tau(self, tau) -> TrajectorySample:
        v, vd, psi, psid, th, thd, ph, phd = self._profiles(tau)
        vel, acc = self._vel_acc(tau)
        lat, lon, h = self._position(tau)
        C_bn = euler_to_dcm_stack(ph, th, psi)
        sph, cph, sth, cth = np.sin(ph), np.cos(ph), np.sin(th), np.cos(th)
        # Body rates from ZYX Euler-angle rates (Groves eq. 2.58 inverted / Titterton 3.57)
        w_nb = np.stack([phd - psid * sth, thd * cph + psid * sph * cth, -thd * sph + psid * cph * cth], -1)
        w_ie = omega_ie_n_stack(lat)
        w_en = omega_en_n_stack(lat, h, vel)
        g = earth.gravity_ned(lat, h)
        w_ib = w_nb + np.einsum("nji,nj->ni", C_bn, w_ie + w_en)
        f_n = acc + np.cross(2.0 * w_ie + w_en, vel) - g
        f_b = np.einsum("nji,nj->ni", C_bn, f_n)
        rpy = np.stack([ph, th, np.pi - np.mod(np.pi - psi, 2 * np.pi)], -1)
        return TrajectorySample(self.t0_s + tau, lat, lon, h, vel, acc, C_bn, rpy, w_nb, w_ib, f_b)

    # -- public sampling ----------------------------------------------------------------------
    def sample(self, t_s) -> TrajectorySample:
        """Position, velocity, acceleration, attitude and the ideal IMU rates at GPS times t_s."""
        return self._sample_tau(self._tau(t_s))

    def position(self, t_s):
        """(lat_rad, lon_rad, h_m) arrays at GPS times t_s."""
        return self._position(self._tau(t_s))

    def velocity_ned(self, t_s) -> np.ndarray:
        return self._vel_acc(self._tau(t_s))[0]

    def nav_state(self, t_s: float) -> NavState:
        """True NavState at one time (to start a mechanization or a filter from truth)."""
        s = self.sample([t_s])
        return NavState(t_s=float(t_s), lat_rad=float(s.lat_rad[0]), lon_rad=float(s.lon_rad[0]), h_m=float(s.h_m[0]),
                        v_ned_mps=s.v_ned_mps[0].copy(), C_bn=s.C_bn[0].copy())

    def truth(self, t_s, b_a_mps2=None, b_g_rps=None) -> SolutionBatch:
        """Truth as a SolutionBatch at GPS times t_s (σ NaN; biases if given). Sampled in chunks
        so that 1 h at 200 Hz does not hold every intermediate (C_bn, rates) at once."""
        tau = self._tau(t_s)
        n = len(tau)
        lat, lon, h, rpy, v = np.empty(n), np.empty(n), np.empty(n), np.empty((n, 3)), np.empty((n, 3))
        for a in range(0, n, 100_000):
            b = min(n, a + 100_000)
            _, _, psi, _, th, _, ph, _ = self._profiles(tau[a:b])
            lat[a:b], lon[a:b], h[a:b] = self._position(tau[a:b])
            v[a:b] = self._vel_acc(tau[a:b])[0]
            rpy[a:b] = np.stack([ph, th, np.pi - np.mod(np.pi - psi, 2 * np.pi)], -1)
        t_out = np.atleast_1d(np.asarray(t_s, dtype=float)).copy()  # the caller's stamps, bit for bit
        return SolutionBatch(t_s=t_out, lat_rad=lat, lon_rad=lon, h_m=h, v_ned_mps=v, rpy_rad=rpy,
                             b_a_mps2=b_a_mps2, b_g_rps=b_g_rps)

    def stationary(self, t_s, speed_mps: float = 1e-6, rate_rps: float = 1e-9) -> np.ndarray:
        """True where the vehicle is at rest (speed and attitude rates ~0) at t_s."""
        tau = self._tau(t_s)
        v, vd, _, psid, _, thd, _, phd = self._profiles(tau)
        return (np.abs(v) < speed_mps) & (np.abs(vd) < 1e-6) & (np.abs(psid) + np.abs(thd) + np.abs(phd) < rate_rps)

    # -- builders -----------------------------------------------------------------------------
    @classmethod
    def from_profiles(cls, duration_s: float, *, lat_deg=DEFAULT_LAT_DEG, lon_deg=DEFAULT_LON_DEG, h_m=DEFAULT_H_M,
                      speed0_mps=0.0, speed_ramps=(), yaw0_deg=0.0, yaw_rate_ramps=(), pitch0_deg=0.0,
                      pitch_ramps=(), roll0_deg=0.0, roll_ramps=(), t0_s=DEFAULT_T0_S,
                      body_roll_deg_per_mps2=0.0, name="trajectory", description="") -> "Trajectory":
        """Trajectory from ramp lists (relative start s, length s, delta). Speed ramps in m/s,
        yaw-rate ramps in °/s (yaw is their integral), pitch and roll ramps in degrees."""
        T = float(duration_s)
        if not (T > 0 and np.isfinite(T)):
            raise ValueError(f"trajectory duration must be positive, got {duration_s!r}")
        deg = np.pi / 180.0
        speed = ramp_profile(T, speed0_mps, speed_ramps)
        yaw_rate = ramp_profile(T, 0.0, [(a, d, x * deg) for a, d, x in yaw_rate_ramps])
        yaw = _with_offset(yaw_rate.antiderivative(), yaw0_deg * deg)
        pitch = ramp_profile(T, pitch0_deg * deg, [(a, d, x * deg) for a, d, x in pitch_ramps])
        roll = ramp_profile(T, roll0_deg * deg, [(a, d, x * deg) for a, d, x in roll_ramps])
        return cls(T, lat_deg * deg, lon_deg * deg, float(h_m), speed, yaw, pitch, roll, t0_s=float(t0_s),
                   body_roll_rad_per_mps2=body_roll_deg_per_mps2 * deg, name=name, description=description)

    @classmethod
    def static(cls, duration_s: float = 600.0, lat_deg=DEFAULT_LAT_DEG, lon_deg=DEFAULT_LON_DEG, h_m=DEFAULT_H_M,
               rpy_deg=(0.0, 0.0, 0.0), t0_s=DEFAULT_T0_S) -> "Trajectory":
        """At rest on the ellipsoid with a fixed attitude: the IMU sees Earth rate and gravity only."""
        r, p, y = (float(x) for x in rpy_deg)
        return cls.from_profiles(duration_s, lat_deg=lat_deg, lon_deg=lon_deg, h_m=h_m, yaw0_deg=y, pitch0_deg=p,
                                 roll0_deg=r, t0_s=t0_s, name="static",
                                 description=f"static {duration_s:g} s at rpy {list(rpy_deg)} deg")

    @classmethod
    def straight(cls, duration_s: float = 120.0, speed_mps: float = 10.0, heading_deg: float = 0.0,
                 lat_deg=DEFAULT_LAT_DEG, lon_deg=DEFAULT_LON_DEG, h_m=DEFAULT_H_M, *, static_s: float = 0.0,
                 accel_time_s: float = 5.0, stop: bool = True, pitch_deg: float = 0.0,
                 t0_s=DEFAULT_T0_S) -> "Trajectory":
        """A straight line: optional rest, accelerate from 0 over ``accel_time_s`` (0: move at
        ``speed_mps`` from the start), cruise, and brake to rest at the end if ``stop``."""
        T = float(duration_s)
        ramps = []
        v0 = 0.0
        if accel_time_s > 0:
            ramps.append((static_s, accel_time_s, speed_mps))
            if stop:
                ramps.append((T - accel_time_s, accel_time_s, -speed_mps))
            if static_s + (2 if stop else 1) * accel_time_s > T:
                raise ValueError("straight(): duration too short for the rest and acceleration phases")
        else:
            v0 = speed_mps
        return cls.from_profiles(T, lat_deg=lat_deg, lon_deg=lon_deg, h_m=h_m, speed0_mps=v0, speed_ramps=ramps,
                                 yaw0_deg=heading_deg, pitch0_deg=pitch_deg, t0_s=t0_s, name="straight",
                                 description=f"straight {T:g} s at {speed_mps:g} m/s, heading {heading_deg:g} deg")

    @classmethod
    def turns(cls, duration_s: float = 300.0, speed_mps: float = 10.0, turn_deg: float = 90.0,
              turn_time_s: float = 8.0, straight_s: float = 20.0, lat_deg=DEFAULT_LAT_DEG, lon_deg=DEFAULT_LON_DEG,
              h_m=DEFAULT_H_M, *, heading_deg: float = 0.0, static_s: float = 0.0, accel_time_s: float = 5.0,
              alternate: bool = False, t0_s=DEFAULT_T0_S) -> "Trajectory":
        """Accelerate, then straight legs of ``straight_s`` and turns of ``turn_deg`` over
        ``turn_time_s`` (all the same way: squares; ``alternate``: left/right zig-zag)."""
        T = float(duration_s)
        speed_ramps = [(static_s, accel_time_s, speed_mps)] if accel_time_s > 0 else []
        v0 = 0.0 if accel_time_s > 0 else speed_mps
        half = 0.25 * turn_time_s  # ramp up/down length; constant-rate core of half the turn
        yr = []
        t = static_s + accel_time_s + straight_s
        sign = 1.0
        while t + turn_time_s <= T:
            # rate ramps of length `half`, hold: ∫ = r·(half + hold) = r·(turn_time − half) = turn_deg
            r = sign * turn_deg / (turn_time_s - half)
            yr += [(t, half, r), (t + turn_time_s - half, half, -r)]
            t += turn_time_s + straight_s
            if alternate:
                sign = -sign
        return cls.from_profiles(T, lat_deg=lat_deg, lon_deg=lon_deg, h_m=h_m, speed0_mps=v0, speed_ramps=speed_ramps,
                                 yaw0_deg=heading_deg, yaw_rate_ramps=yr, t0_s=t0_s, name="turns",
                                 description=f"{turn_deg:g} deg turns every {straight_s + turn_time_s:g} s at {speed_mps:g} m/s")

    @classmethod
    def figure_eight(cls, duration_s: float = 300.0, speed_mps: float = 10.0, radius_m: float = 50.0,
                     lat_deg=DEFAULT_LAT_DEG, lon_deg=DEFAULT_LON_DEG, h_m=DEFAULT_H_M, *, heading_deg: float = 0.0,
                     static_s: float = 0.0, accel_time_s: float = 5.0, reverse_s: float = 4.0,
                     t0_s=DEFAULT_T0_S) -> "Trajectory":
        """Loops of radius ``radius_m``, alternately right and left (yaw rate ±v/R, reversed
        smoothly over ``reverse_s``): the classic observability manoeuvre."""
        T = float(duration_s)
        w = np.degrees(speed_mps / radius_m)  # °/s
        loop_s = 360.0 / w
        speed_ramps = [(static_s, accel_time_s, speed_mps)] if accel_time_s > 0 else []
        v0 = 0.0 if accel_time_s > 0 else speed_mps
        t = static_s + accel_time_s
        yr = [(t, reverse_s, w)]
        # A smoothstep ramp turns like a step at its midpoint, and a symmetric reversal like a
        # switch at its centre: reversal centres loop_s after the first ramp's midpoint make
        # every loop turn exactly 360°.
        t += loop_s
        sign = -1.0
        while t + reverse_s <= T:
            yr.append((t, reverse_s, sign * 2 * w))
            t += loop_s
            sign = -sign
        return cls.from_profiles(T, lat_deg=lat_deg, lon_deg=lon_deg, h_m=h_m, speed0_mps=v0, speed_ramps=speed_ramps,
                                 yaw0_deg=heading_deg, yaw_rate_ramps=yr, t0_s=t0_s, name="figure-eight",
                                 description=f"figure-eight, R = {radius_m:g} m at {speed_mps:g} m/s")

    @classmethod
    def from_waypoints(cls, points, speed_mps: float = 10.0, *, static_s: float = 0.0, accel_time_s: float = 5.0,
                       lat_accel_mps2: float = 2.0, stop: bool = True, min_spacing_m: float | None = None,
                       t0_s=DEFAULT_T0_S) -> "Trajectory":
        """Follow a polyline: (lat_deg, lon_deg[, h_m]) tuples, an (N,2|3) array in degrees, or a
        list of :class:`GnssFix` (a recorded track; radians inside). Legs are driven at
        ``speed_mps`` with smooth turns (peak lateral acceleration ``lat_accel_mps2``) centred
        on each corner, so the path cuts corners by a few metres, as a car does. Points closer
        than ``min_spacing_m`` to the last kept one are skipped (default 0.5 m for waypoints,
        15 m for a GNSS track, whose dense, noisy points would otherwise be a zig-zag)."""
        from gnss.geodesy import geodetic_to_ned

        is_track = bool(len(points)) and isinstance(points[0], GnssFix)
        if is_track:
            pts = np.array([[np.degrees(f.lat_rad), np.degrees(f.lon_rad), f.h_m] for f in points if np.isfinite(f.lat_rad)])
        else:
            pts = np.asarray(points, dtype=float)
            if pts.ndim != 2 or pts.shape[1] not in (2, 3):
                raise ValueError(f"from_waypoints(): points must be (lat_deg, lon_deg[, h_m]) rows, got shape {pts.shape}")
            if pts.shape[1] == 2:
                pts = np.column_stack([pts, np.full(len(pts), DEFAULT_H_M)])
        ned = geodetic_to_ned(np.radians(pts[:, 0]), np.radians(pts[:, 1]), pts[:, 2], np.radians(pts[0, 0]),
                              np.radians(pts[0, 1]), pts[0, 2])
        spacing = (15.0 if is_track else 0.5) if min_spacing_m is None else float(min_spacing_m)
        kept = [0]
        for i in range(1, len(ned)):  # greedy: a few thousand points at most
            if np.hypot(*(ned[i, :2] - ned[kept[-1], :2])) >= spacing:
                kept.append(i)
        if is_track and kept[-1] != len(ned) - 1 and len(kept) > 1:
            kept[-1] = len(ned) - 1  # end where the track ends
        ned = ned[kept]
        d = np.diff(ned, axis=0)
        L = np.hypot(d[:, 0], d[:, 1])
        keep = L > 0.0
        d, L = d[keep], L[keep]
        if len(L) == 0:
            raise ValueError("from_waypoints(): need at least two distinct points (> 0.5 m apart)")
        heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        grade = np.arctan2(-d[:, 2], L)
        cum = np.concatenate([[0.0], np.cumsum(L)])
        # Each corner is an arc of radius R = v²/a_lat; it replaces 2R·tan(|Δψ|/2) of the two legs
        # by R·|Δψ| of arc, so the driven path is shorter and the corners come earlier.
        dpsi_c = np.diff(heading)
        R = speed_mps**2 / lat_accel_mps2
        half = np.minimum(np.abs(dpsi_c), np.radians(170.0)) / 2.0
        short = 2.0 * R * np.tan(half) - 2.0 * R * half
        s_corner = cum[1:-1] - np.concatenate([[0.0], np.cumsum(short)[:-1]]) - 0.5 * short
        s_total = cum[-1] - short.sum()
        # Rest, then a smooth acceleration over D (covers v·D/2), cruise, braking over D.
        D = accel_time_s if accel_time_s > 0 else 0.0
        T = static_s + s_total / speed_mps + (D if stop else 0.5 * D)
        speed_ramps = []
        v0 = speed_mps
        if accel_time_s > 0:
            v0 = 0.0
            speed_ramps.append((static_s, accel_time_s, speed_mps))
            if stop:
                speed_ramps.append((T - accel_time_s, accel_time_s, -speed_mps))
        speed = ramp_profile(T, v0, speed_ramps)
        dist = speed.antiderivative()
        tt = np.linspace(0.0, T, max(2, int(T * 20)))
        corner_t = np.interp(s_corner, dist(tt), tt)
        r_max, ramp = lat_accel_mps2 / speed_mps, 1.0
        dpsi_all = np.diff(heading)
        gaps = np.diff(corner_t)
        # spacing of each corner to its nearer neighbour (∞ for a lone corner)
        h_near = np.minimum(np.concatenate([[np.inf], gaps]), np.concatenate([gaps, [np.inf]]))
        yaw_ramps, pitch_ramps = [], []
        for tc, dpsi, hk in zip(corner_t, dpsi_all, h_near):
            if abs(dpsi) <= 1e-6:
                continue
            arc = ramp + max(ramp, abs(dpsi) / r_max)  # duration of an a_lat-limited arc
            if arc <= hk:
                # an isolated corner: near-circular arc, yaw rate ramps up over 1 s to
                # r = a_lat/v, holds, ramps down (∫ψ̇ = r·(ramp + hold) = Δψ)
                up, hold = ramp, abs(dpsi) / r_max - ramp
                if hold < 0:
                    hold = 0.0
                r = abs(dpsi) / (up + hold)
            else:
                # dense corners (a recorded track): a rate bump of width 2h about each point —
                # bumps of width 2h spaced h sum to a near-constant rate, the track's own
                # curvature — widened where its peak 2Δψ/width would exceed a_lat/v
                width = max(2.0 * hk, 2.0 * abs(dpsi) / r_max)
                up, hold = 0.5 * width, 0.0
                r = abs(dpsi) / up
            a = max(0.0, tc - up - 0.5 * hold)
            r = float(np.sign(dpsi) * r)
            yaw_ramps += [(a, up, r), (a + up + hold, up, -r)]
        for tc, dg in zip(corner_t, np.diff(grade)):
            if abs(dg) > 1e-7:
                pitch_ramps.append((max(0.0, tc - 1.0), 2.0, dg))
        yaw = _with_offset(ramp_profile(T, 0.0, yaw_ramps).antiderivative(), heading[0])
        pitch = ramp_profile(T, grade[0], pitch_ramps)
        return cls(T, np.radians(pts[0, 0]), np.radians(pts[0, 1]), float(pts[0, 2]), speed, yaw, pitch,
                   _const(T, 0.0), t0_s=float(t0_s), name="waypoints",
                   description=f"{len(pts)} waypoints, {cum[-1]:.0f} m at {speed_mps:g} m/s")

    @classmethod
    def drive(cls, duration_s: float = 600.0, seed: int = 0, *, lat_deg=DEFAULT_LAT_DEG, lon_deg=DEFAULT_LON_DEG,
              h_m=DEFAULT_H_M, static_s: float = 30.0, final_static_s: float = 10.0, max_speed_mps: float = 20.0,
              max_lat_accel_mps2: float = 3.0, max_grade_deg: float = 4.0, body_roll_deg_per_mps2: float = 0.5,
              t0_s=DEFAULT_T0_S) -> "Trajectory":
        """A seeded car-like drive: rest for ``static_s`` (alignment), then accelerations, cruise,
        turns (only while moving, lateral acceleration ≤ ``max_lat_accel_mps2``), stops of 5–20 s,
        hills (grade ≤ ``max_grade_deg``) and outward body roll in turns; brakes to rest for the
        last ``final_static_s``. No side slip: velocity along body x."""
        rng = np.random.default_rng(seed)
        T = float(duration_s)
        t_end = T - final_static_s
        speed_ramps, yaw_ramps, pitch_ramps = [], [], []
        t, v = float(static_s), 0.0

        def ramp_s(dv, a):  # smoothstep ramp length for a peak acceleration a
            return max(1.0, SMOOTHSTEP_PEAK * abs(dv) / a)

        brake_a = 2.0  # m/s², the final stop

        def latest(v_after):  # a manoeuvre must end by then to leave room for the final braking
            return t_end - (ramp_s(v_after, brake_a) if v_after > 0 else 0.0)

        def accel_to(v_new, D):
            nonlocal t, v
            speed_ramps.append((t, D, v_new - v))
            t += D
            v = v_new

        def pause(gap):  # cruise or wait, never into the final braking
            nonlocal t
            t = max(t, min(t + gap, latest(v)))

        # Every manoeuvre is drawn, then committed only if it and the final braking fit before
        # the final rest; the first that does not fit ends the drive (then brake and rest).
        while True:
            if v == 0.0:
                v_new = rng.uniform(0.4, 1.0) * max_speed_mps
                D = ramp_s(v_new, rng.uniform(1.0, 2.5))
                if t + D + 10.0 > latest(v_new):
                    break
                accel_to(v_new, D)
                continue
            u = rng.uniform()
            if u < 0.45:  # turn at constant speed
                dpsi = np.radians(rng.uniform(20.0, 120.0)) * rng.choice([-1.0, 1.0])
                a_lat = rng.uniform(0.3, 1.0) * max_lat_accel_mps2
                r_peak = a_lat / v  # rad/s; rate ramps of 2 s up and down with a hold
                ramp = 2.0
                hold = abs(dpsi) / r_peak - ramp  # ∫ψ̇ = r_peak·(ramp + hold) = |Δψ|
                if hold < 0:  # short turn: lower the rate so ∫ = Δψ with no hold
                    hold, r_peak = 0.0, abs(dpsi) / ramp
                gap = rng.uniform(3.0, 20.0)
                if t + 2 * ramp + hold > latest(v):
                    break
                r = np.sign(dpsi) * r_peak
                yaw_ramps += [(t, ramp, np.degrees(r)), (t + ramp + hold, ramp, -np.degrees(r))]
                t += 2 * ramp + hold
                pause(gap)
            elif u < 0.75:  # change speed
                v_new = float(np.clip(v + rng.uniform(-8.0, 8.0), 4.0, max_speed_mps))
                D = ramp_s(v_new - v, rng.uniform(0.5, 2.0))
                gap = rng.uniform(3.0, 15.0)
                if t + D > latest(v_new):
                    break
                accel_to(v_new, D)
                pause(gap)
            elif u < 0.9:  # stop, wait, (restart next loop)
                D = ramp_s(v, rng.uniform(1.5, 3.0))
                wait = rng.uniform(5.0, 20.0)
                if t + D > t_end:
                    break
                accel_to(0.0, D)
                pause(wait)
            else:
                pause(rng.uniform(5.0, 30.0))  # cruise
                if t >= latest(v):
                    break
        if v != 0.0:
            accel_to(0.0, ramp_s(v, brake_a))
        if t > T:
            raise ValueError(f"drive(): duration {T:g} s too short for the rest phases")
        # Hills: independent grade changes over the moving part (a parked car may stand on one).
        tp, grade = float(static_s), 0.0
        while tp < t_end - 20.0:
            tp += rng.uniform(20.0, 60.0)
            new = 0.0 if tp > t_end - 60.0 else rng.uniform(-max_grade_deg, max_grade_deg)
            D = rng.uniform(5.0, 10.0)
            if tp + D < t_end:
                pitch_ramps.append((tp, D, new - grade))
                grade = new
            tp += D
        return cls.from_profiles(T, lat_deg=lat_deg, lon_deg=lon_deg, h_m=h_m, speed_ramps=speed_ramps,
                                 yaw0_deg=float(rng.uniform(-180.0, 180.0)), yaw_rate_ramps=yaw_ramps,
                                 pitch_ramps=pitch_ramps, body_roll_deg_per_mps2=body_roll_deg_per_mps2, t0_s=t0_s,
                                 name="drive", description=f"car-like drive, {T:g} s, seed {seed}")


# --- ideal IMU ------------------------------------------------------------------------------
def _is_static(traj: Trajectory) -> bool:
    d = traj._d
    return traj._grid is None and all(_is_zero(d[k][1]) for k in ("yaw", "pitch", "roll"))


def ideal_imu(traj: Trajectory, rate_hz: float, *, gl_points: int = 3, chunk: int = 50_000,
              k0: int = 0, k1: int | None = None) -> ImuBatch:
    """Exact ideal IMU in body FRD axes at ``rate_hz`` over the whole trajectory.

    Sample k covers (τ_{k−1}, τ_k] with τ_k = k/rate_hz, k = 1 … ⌊T·rate⌋; its Δθ and Δv are the
    Gauss–Legendre integrals of ω_ib^b and f_ib^b over the interval (``gl_points`` nodes: exact
    for polynomials of degree 2n−1; the integrands are smooth on 10 ms scales, so 3 nodes leave
    < 1e-12 relative error), stored as mean rates (increment/dt). ``k0``/``k1`` select samples
    k0+1 … k1 only (for streaming long runs, see :func:`iter_ideal_imu`). A static trajectory's
    IMU is constant and is not integrated sample by sample.
    """
    if not rate_hz > 0:
        raise ValueError(f"IMU rate must be positive, got {rate_hz!r}")
    dt = 1.0 / float(rate_hz)
    n_all = imu_sample_count(traj, rate_hz)
    if n_all < 1:
        raise ValueError(f"trajectory of {traj.duration_s:g} s has no sample at {rate_hz:g} Hz")
    k1 = n_all if k1 is None else min(int(k1), n_all)
    k0 = max(0, int(k0))
    n = max(0, k1 - k0)
    k = np.arange(k0 + 1, k1 + 1)
    omega, force = _mean_rates(traj, (k - 1) * dt, np.full(n, dt), gl_points, chunk)
    return ImuBatch(t_s=traj.t0_s + k * dt, dt_s=np.full(n, dt), omega_ib_b_rps=omega, f_ib_b_mps2=force,
                    seq=k.astype(np.int64), flags=np.full(n, FLAG_NEW_DATA, dtype=np.uint16))


def _mean_rates(traj: Trajectory, tau_start, dt, gl_points: int = 3, chunk: int = 50_000):
    """Mean ω_ib^b and f_ib^b over the intervals [tau_start, tau_start + dt] (relative time)."""
    n = len(tau_start)
    if _is_static(traj):
        s = traj._sample_tau(np.array([0.0]))
        return np.repeat(s.omega_ib_b_rps, n, axis=0), np.repeat(s.f_ib_b_mps2, n, axis=0)
    x, w = np.polynomial.legendre.leggauss(gl_points)
    w = 0.5 * w  # mean over the interval
    omega = np.empty((n, 3))
    force = np.empty((n, 3))
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        nodes = (tau_start[a:b, None] + 0.5 * dt[a:b, None] * (x[None, :] + 1.0)).ravel()
        s = traj._sample_tau(nodes)
        omega[a:b] = np.einsum("nqi,q->ni", s.omega_ib_b_rps.reshape(-1, gl_points, 3), w)
        force[a:b] = np.einsum("nqi,q->ni", s.f_ib_b_mps2.reshape(-1, gl_points, 3), w)
    return omega, force


def ideal_imu_at(traj: Trajectory, t_s, *, gl_points: int = 3) -> ImuBatch:
    """Exact ideal IMU for arbitrary increasing sample end times ``t_s`` (GPS s): sample k covers
    (t_{k−1}, t_k], the first one from the trajectory start. For jittery IMUs (drive-0708's
    dt is 8–11 ms) and for resampling; :func:`ideal_imu` is the uniform case. GPS seconds
    resolve 2.4e-7 s near 1.4e9 s, which bounds how exactly interval ends can be given here;
    ``simulate`` passes relative times (``tau_s``) and is not limited by it."""
    return _ideal_imu_tau(traj, traj._tau(t_s), gl_points)


def _ideal_imu_tau(traj: Trajectory, tau, gl_points: int = 3) -> ImuBatch:
    start = np.concatenate([[0.0], tau[:-1]])
    dt = tau - start
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise ValueError(f"ideal_imu_at(): sample times must increase (sample {k}, {tau[k]:.6f} s from the start)")
    omega, force = _mean_rates(traj, start, dt, gl_points)
    n = len(tau)
    return ImuBatch(t_s=traj.t0_s + tau, dt_s=dt, omega_ib_b_rps=omega, f_ib_b_mps2=force,
                    seq=np.arange(1, n + 1, dtype=np.int64), flags=np.full(n, FLAG_NEW_DATA, dtype=np.uint16))


def imu_sample_count(traj: Trajectory, rate_hz: float) -> int:
    """Number of IMU samples :func:`ideal_imu` makes: ⌊T·rate⌋."""
    return int(np.floor(traj.duration_s * rate_hz + 1e-9))


def iter_ideal_imu(traj: Trajectory, rate_hz: float, chunk: int = 100_000):
    """The ideal IMU of :func:`ideal_imu` in consecutive batches of ``chunk`` samples (bounded
    memory for long emulations; concatenated, identical to one call)."""
    n = imu_sample_count(traj, rate_hz)
    for k0 in range(0, n, chunk):
        yield ideal_imu(traj, rate_hz, k0=k0, k1=k0 + chunk)


def body_to_imu_axes(batch: ImuBatch, C_b_imu: np.ndarray) -> ImuBatch:
    """The batch resolved in the IMU's own axes: x_imu = C_b_imuᵀ x_b (what a sensor mounted
    with ``mounting(profile).C_b_imu`` reports, and what /imu in a log holds)."""
    C = np.asarray(C_b_imu, dtype=float)
    return ImuBatch(t_s=batch.t_s, dt_s=batch.dt_s, omega_ib_b_rps=batch.omega_ib_b_rps @ C,
                    f_ib_b_mps2=batch.f_ib_b_mps2 @ C, device_time_s=batch.device_time_s, seq=batch.seq,
                    temp_c=batch.temp_c, flags=batch.flags)


# --- full simulation ------------------------------------------------------------------------
@dataclass
class SimResult:
    """A simulated run: measured IMU, its ideal version, GNSS fixes and truth at IMU epochs."""

    imu: ImuBatch  # body axes, with sensor errors and flags
    imu_ideal: ImuBatch
    fixes: list  # list[GnssFix]
    truth: SolutionBatch  # at imu.t_s, true sensor biases in b_a_mps2 / b_g_rps
    errors: object  # ins.sim.imu_errors.SensorErrors (zeros when error-free)
    trajectory: Trajectory | None = None
    meta: dict = field(default_factory=dict)

    @property
    def initial_state(self) -> NavState:
        """True state at the start of the first IMU interval (what a mechanization starts from)."""
        return self.trajectory.nav_state(self.trajectory.t0_s)


def _noise_arg(noise):
    if noise is None or isinstance(noise, NoiseModel):
        return noise
    if isinstance(noise, str):
        from ins.config import noise_model, resolve_profile

        return noise_model(resolve_profile(noise, "imu"))
    from ins.config import Profile, noise_model

    if isinstance(noise, Profile):
        return noise_model(noise)
    raise TypeError(f"noise must be a NoiseModel, an IMU profile or its name, got {type(noise).__name__}")


def simulate(traj: Trajectory, imu_rate_hz: float = 100.0, gnss_rate_hz: float = 1.0, seed: int = 0,
             noise: NoiseModel | str | None = None, *, bias_model: str = "gauss_markov",
             gnss_sigma_h_m: float = 1.5, gnss_sigma_v_m: float = 2.5, gnss_sigma_vel_mps: float = 0.1,
             gnss_corr_time_s: float = 0.0, lever_arm_b_m=(0.0, 0.0, 0.0), outages=(),
             gyro_range_dps: float | None = None, accel_range_g: float | None = None,
             turn_on_bias: bool = True, imu_jitter_s: float = 0.0, gnss_outliers=(),
             vib_accel_rms_mps2: float = 0.0, vib_gyro_rms_dps: float = 0.0, vib_band_hz=(10.0, 30.0),
             vib_idle_ratio: float = 0.0) -> SimResult:
    """Simulate IMU (exact ideal + seeded sensor errors) and GNSS (noise, lever arm, outages).

    ``noise`` None gives an error-free IMU; a NoiseModel, an IMU Profile or a profile name
    ("adis16354") gives errors through :func:`ins.sim.imu_errors.apply_imu_errors` with
    ``bias_model`` ("gauss_markov": the filter's own bias model; "flicker": IEEE-952). Random
    streams for IMU and GNSS are independent children of ``seed`` (changing the GNSS settings
    leaves the IMU noise unchanged). See :func:`ins.sim.gnss.simulate_fixes` for the GNSS part.

    ``imu_jitter_s``: sample end times scattered uniformly by ±jitter about the nominal grid
    (< half a period; dt then varies, exact increments over each true interval; the noise is
    generated at the nominal rate). ``gnss_outliers``: (t, (dN, dE, dD) m) — the fix nearest t
    (GPS s, or s from the start below 1e8) is displaced, its reported accuracy unchanged: a
    multipath blunder for gate tests. ``vib_*``: band-limited vibration while moving (RMS per
    axis at ≥ 10 m/s, ``vib_idle_ratio`` of it at rest), see :mod:`ins.sim.vibration`; it is
    added before the range clipping and is not part of the truth.
    """
    from ins.sim.gnss import apply_outliers, simulate_fixes
    from ins.sim.imu_errors import SensorErrors, apply_imu_errors

    ss_imu, ss_gnss, ss_time, ss_vib = np.random.SeedSequence(seed).spawn(4)
    if imu_jitter_s:
        if not 0.0 < imu_jitter_s < 0.5 / imu_rate_hz:
            raise ValueError(f"imu_jitter_s must be in (0, half the sample period {0.5 / imu_rate_hz:g} s), "
                             f"got {imu_jitter_s!r}")
        n0 = imu_sample_count(traj, imu_rate_hz)
        tau = np.arange(1, n0 + 1) / float(imu_rate_hz)
        tau[:-1] += np.random.default_rng(ss_time).uniform(-imu_jitter_s, imu_jitter_s, n0 - 1)
        ideal = _ideal_imu_tau(traj, tau)
    else:
        ideal = ideal_imu(traj, imu_rate_hz)
    n = len(ideal)
    nm = _noise_arg(noise)
    flags = np.full(n, FLAG_NEW_DATA, dtype=np.uint16)
    w_in, f_in = ideal.omega_ib_b_rps, ideal.f_ib_b_mps2
    if vib_accel_rms_mps2 > 0 or vib_gyro_rms_dps > 0:
        from ins.sim.vibration import vibration

        speed = np.linalg.norm(traj.velocity_ned(ideal.t_s), axis=1)
        vg, va = vibration(speed, float(imu_rate_hz), np.random.default_rng(ss_vib), accel_rms_mps2=vib_accel_rms_mps2,
                           gyro_rms_rps=np.radians(vib_gyro_rms_dps), band_hz=vib_band_hz, idle_ratio=vib_idle_ratio)
        w_in, f_in = w_in + vg, f_in + va
    if nm is None:
        gyro, acc = w_in.copy(), f_in.copy()
        sat = np.zeros(n, dtype=bool)
        if gyro_range_dps is not None:
            r = np.radians(gyro_range_dps)
            sat |= np.any(np.abs(gyro) >= r, axis=1)
            gyro = np.clip(gyro, -r, r)
        if accel_range_g is not None:
            r = accel_range_g * earth.G0_MPS2
            sat |= np.any(np.abs(acc) >= r, axis=1)
            acc = np.clip(acc, -r, r)
        errors = SensorErrors(np.zeros((n, 3)), np.zeros((n, 3)), sat)
    else:
        gyro, acc, errors = apply_imu_errors(
            w_in, f_in, float(imu_rate_hz), nm, np.random.default_rng(ss_imu),
            bias_model=bias_model, turn_on_bias=turn_on_bias,
            gyro_range_rps=None if gyro_range_dps is None else np.radians(gyro_range_dps),
            accel_range_mps2=None if accel_range_g is None else accel_range_g * earth.G0_MPS2)
    flags[errors.saturated] |= FLAG_SATURATED
    imu = ImuBatch(t_s=ideal.t_s.copy(), dt_s=ideal.dt_s.copy(), omega_ib_b_rps=gyro, f_ib_b_mps2=acc,
                   seq=ideal.seq.copy(), flags=flags)
    fixes = simulate_fixes(traj, gnss_rate_hz, np.random.default_rng(ss_gnss), sigma_h_m=gnss_sigma_h_m,
                           sigma_v_m=gnss_sigma_v_m, sigma_vel_mps=gnss_sigma_vel_mps, corr_time_s=gnss_corr_time_s,
                           lever_arm_b_m=lever_arm_b_m, outages=outages)
    if gnss_outliers:
        fixes = apply_outliers(traj, fixes, gnss_outliers)
    truth = traj.truth(imu.t_s, b_a_mps2=errors.accel_bias_mps2, b_g_rps=errors.gyro_bias_rps)
    meta = {"trajectory": traj.name, "description": traj.description, "seed": str(seed),
            "imu_rate_hz": repr(float(imu_rate_hz)), "gnss_rate_hz": repr(float(gnss_rate_hz)),
            "noise": "none" if nm is None else (noise if isinstance(noise, str) else "custom"),
            "bias_model": bias_model, "lever_arm_b_m": repr([float(x) for x in lever_arm_b_m]),
            "outages_s": repr([(float(a), float(b)) for a, b in outages]),
            "imu_jitter_s": repr(float(imu_jitter_s)), "gnss_outliers": repr(list(gnss_outliers)),
            "vibration": repr({"accel_rms_mps2": vib_accel_rms_mps2, "gyro_rms_dps": vib_gyro_rms_dps,
                               "band_hz": list(vib_band_hz), "idle_ratio": vib_idle_ratio})}
    return SimResult(imu=imu, imu_ideal=ideal, fixes=fixes, truth=truth, errors=errors, trajectory=traj, meta=meta)


_DRIVE_KEYS = ("lat_deg", "lon_deg", "h_m", "static_s", "final_static_s", "max_speed_mps", "max_lat_accel_mps2",
               "max_grade_deg", "body_roll_deg_per_mps2", "t0_s")


def simulate_drive(duration_s: float = 600.0, imu_rate_hz: float = 100.0, gnss_rate_hz: float = 1.0, seed: int = 0,
                   noise: NoiseModel | str | None = None, **kw) -> SimResult:
    """:meth:`Trajectory.drive` (seeded by ``seed``) through :func:`simulate`; keyword arguments
    go to the drive builder when they are its own (static_s, max_speed_mps, …), else to simulate."""
    dkw = {k: kw.pop(k) for k in list(kw) if k in _DRIVE_KEYS}
    traj = Trajectory.drive(duration_s, seed, **dkw)
    return simulate(traj, imu_rate_hz, gnss_rate_hz, seed, noise, **kw)


__all__ = ["Trajectory", "TrajectorySample", "SimResult", "ideal_imu", "ideal_imu_at", "iter_ideal_imu", "imu_sample_count",
           "body_to_imu_axes", "simulate", "simulate_drive", "ramp_profile", "DEFAULT_T0_S"]
