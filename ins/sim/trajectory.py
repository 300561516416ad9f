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

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PPoly

from ins import earth
from ins.config import NoiseModel
from ins.sim import builders
from ins.sim.profiles import (DEFAULT_H_M, DEFAULT_LAT_DEG, DEFAULT_LON_DEG, DEFAULT_T0_S,  # noqa: F401 (re-exported)
                              SMOOTHSTEP_PEAK, const_profile, is_zero, ramp_profile, with_offset)
from ins.types import FLAG_NEW_DATA, FLAG_SATURATED, ImuBatch, NavState, SolutionBatch

_GRID_STEP_S = 0.02  # position-integration grid (see module docstring for the error bound)
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)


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
        if is_zero(self._d["speed"][0]):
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
        yaw = with_offset(yaw_rate.antiderivative(), yaw0_deg * deg)
        pitch = ramp_profile(T, pitch0_deg * deg, [(a, d, x * deg) for a, d, x in pitch_ramps])
        roll = ramp_profile(T, roll0_deg * deg, [(a, d, x * deg) for a, d, x in roll_ramps])
        return cls(T, lat_deg * deg, lon_deg * deg, float(h_m), speed, yaw, pitch, roll, t0_s=float(t0_s),
                   body_roll_rad_per_mps2=body_roll_deg_per_mps2 * deg, name=name, description=description)

    # Builders (ins.sim.builders): Trajectory.static(...), .straight(...), ...
    static = classmethod(builders.static)
    straight = classmethod(builders.straight)
    turns = classmethod(builders.turns)
    figure_eight = classmethod(builders.figure_eight)
    from_waypoints = classmethod(builders.from_waypoints)
    drive = classmethod(builders.drive)


# --- ideal IMU ------------------------------------------------------------------------------
def _is_static(traj: Trajectory) -> bool:
    d = traj._d
    return traj._grid is None and all(is_zero(d[k][1]) for k in ("yaw", "pitch", "roll"))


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
    (t_{k−1}, t_k], the first one from the trajectory start. For jittery IMUs (a logged
    IMU's dt varies from sample to sample, docs/simulator.md) and for resampling; :func:`ideal_imu` is the uniform case. GPS seconds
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
