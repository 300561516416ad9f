"""What the calibration compares: GNSS kinematics between epochs and IMU integrals over the same spans.

GNSS side (:func:`gnss_kinematics`): velocity samples from the receiver's velocity, or, when
the fixes carry none, chord velocities (p₂ − p₁)/Δt referred to the chord's midpoint with
σ = √2·σ_pos/Δt; from consecutive samples the course increment Δψ and the mean NED acceleration
over the span, each with its σ (σ_ψ = σ_v/speed).

IMU side (:class:`ImuIntegrals`): cumulative integrals of the body rate and specific force on
the IMU's own clock, so the increment over any span [a, b] of GPS time, for a candidate offset
τ (t_gps = t_imu + τ), is a difference of two interpolations: continuous in τ, so offsets are
found to a fraction of the sample period.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gnss.geodesy import geodetic_to_ned
from ins.rotation import wrap_pi
from ins.types import GnssFix, ImuBatch

#: velocity σ (m/s) for fixes whose receiver reports no speed accuracy (a u-blox 6 in motion)
DEFAULT_SIGMA_VEL_MPS = 0.1
#: position σ (m) for fixes without an accuracy figure
DEFAULT_SIGMA_POS_M = 2.0


@dataclass
class Spans:
    """GNSS kinematics over the spans between consecutive velocity samples (N spans).

    ``t0_s``/``t1_s`` span ends (GPS s); ``dpsi_rad`` course increment and ``sigma_dpsi_rad``;
    ``a_ned_mps2`` mean acceleration (N,3) and ``sigma_a_mps2`` its per-axis σ; ``course_rad``
    mean course, ``speed_mps`` mean horizontal speed, ``v_down_mps`` mean down velocity;
    ``from_positions`` when the velocities are chords of the positions."""

    t0_s: np.ndarray
    t1_s: np.ndarray
    dpsi_rad: np.ndarray
    sigma_dpsi_rad: np.ndarray
    a_ned_mps2: np.ndarray
    sigma_a_mps2: np.ndarray
    course_rad: np.ndarray
    speed_mps: np.ndarray
    v_down_mps: np.ndarray
    sigma_v_mps: np.ndarray
    from_positions: bool

    def __len__(self) -> int:
        return len(self.t0_s)

    def select(self, m: np.ndarray) -> "Spans":
        return Spans(*(getattr(self, k)[m] for k in ("t0_s", "t1_s", "dpsi_rad", "sigma_dpsi_rad", "a_ned_mps2",
                                                     "sigma_a_mps2", "course_rad", "speed_mps", "v_down_mps",
                                                     "sigma_v_mps")),
                     self.from_positions)

    @property
    def dt_s(self) -> np.ndarray:
        return self.t1_s - self.t0_s


def _finite_or(x: np.ndarray, default: float) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.where(np.isfinite(x) & (x > 0), x, default)


def velocity_samples(fixes: list[GnssFix]):
    """(t_s, v_ned (N,3), σ_v (N,), from_positions): the receiver's velocities when most valid
    fixes carry one, else chords of consecutive positions at their midpoints."""
    fx = [f for f in fixes if f.valid and np.isfinite(f.lat_rad) and np.isfinite(f.h_m)]
    if len(fx) < 3:
        return np.empty(0), np.empty((0, 3)), np.empty(0), False
    has_v = np.array([f.has_velocity for f in fx])
    if has_v.mean() >= 0.5:
        fv = [f for f, h in zip(fx, has_v) if h]
        t = np.array([f.t_s for f in fv])
        v = np.array([f.v_ned_mps for f in fv], dtype=float)
        s = _finite_or([f.s_acc_mps for f in fv], DEFAULT_SIGMA_VEL_MPS)
        return t, v, s, False
    t = np.array([f.t_s for f in fx])
    p = geodetic_to_ned([f.lat_rad for f in fx], [f.lon_rad for f in fx], [f.h_m for f in fx],
                        fx[0].lat_rad, fx[0].lon_rad, fx[0].h_m)
    sp = _finite_or([np.sqrt(np.mean(np.diag(f.pos_cov())[:2])) for f in fx], DEFAULT_SIGMA_POS_M)  # per axis
    dt = np.diff(t)
    ok = dt > 0
    v = np.diff(p, axis=0)[ok] / dt[ok, None]
    s = np.sqrt(sp[:-1] ** 2 + sp[1:] ** 2)[ok] / dt[ok]
    return 0.5 * (t[:-1] + t[1:])[ok], v, s, True


def gnss_kinematics(fixes: list[GnssFix], min_speed_mps: float = 0.5, max_course_sigma_rad: float = np.radians(5.0),
                    max_gap_s: float = 2.5) -> Spans:
    """Spans between consecutive velocity samples where both are moving with a usable course
    (speed ≥ ``min_speed_mps`` and σ_v/speed ≤ ``max_course_sigma_rad``) and no gap."""
    t, v, s, chords = velocity_samples(fixes)
    if len(t) < 3:
        return Spans(*(np.empty(0),) * 4, np.empty((0, 3)), *(np.empty(0),) * 5, chords)
    speed = np.hypot(v[:, 0], v[:, 1])
    course = np.arctan2(v[:, 1], v[:, 0])
    sig_psi = s / np.maximum(speed, 1e-9)
    good = (speed >= min_speed_mps) & (sig_psi <= max_course_sigma_rad)
    dt = np.diff(t)
    med = float(np.median(dt)) if len(dt) else 1.0
    m = good[:-1] & good[1:] & (dt > 0) & (dt <= max(max_gap_s, 1.5 * med))
    i = np.flatnonzero(m)
    dpsi = wrap_pi(course[i + 1] - course[i])
    a = (v[i + 1] - v[i]) / dt[i, None]
    return Spans(t0_s=t[i], t1_s=t[i + 1], dpsi_rad=dpsi, sigma_dpsi_rad=np.hypot(sig_psi[i], sig_psi[i + 1]),
                 a_ned_mps2=a, sigma_a_mps2=np.hypot(s[i], s[i + 1]) / dt[i], course_rad=course[i] + 0.5 * dpsi,
                 speed_mps=0.5 * (speed[i] + speed[i + 1]), v_down_mps=0.5 * (v[i, 2] + v[i + 1, 2]),
                 sigma_v_mps=0.5 * np.hypot(s[i], s[i + 1]), from_positions=chords)


@dataclass
class ImuIntegrals:
    """Cumulative ∫ω dt (rad) and ∫f dt (m/s) of an IMU batch in IMU axes, at sample boundaries."""

    t_s: np.ndarray  # (N+1,) boundaries on the IMU clock
    theta_rad: np.ndarray  # (N+1, 3)
    dv_mps: np.ndarray  # (N+1, 3)

    @classmethod
    def of(cls, imu: ImuBatch) -> "ImuIntegrals":
        ok = np.isfinite(imu.omega_ib_b_rps).all(1) & np.isfinite(imu.f_ib_b_mps2).all(1) & (imu.dt_s > 0)
        t_end, dt = imu.t_s[ok], imu.dt_s[ok]
        w = imu.omega_ib_b_rps[ok] * dt[:, None]
        f = imu.f_ib_b_mps2[ok] * dt[:, None]
        # boundaries: each sample covers (t − dt, t]; a gap between samples integrates nothing
        t = np.concatenate([[t_end[0] - dt[0]], t_end])
        z = np.zeros((1, 3))
        return cls(t, np.concatenate([z, np.cumsum(w, 0)]), np.concatenate([z, np.cumsum(f, 0)]))

    def mean_over(self, which: str, t0_s: np.ndarray, t1_s: np.ndarray, offset_s: float = 0.0) -> np.ndarray:
        """Mean rate (rad/s) or specific force (m/s²) over GPS spans [t0, t1] for t_gps = t_imu + offset."""
        c = self.theta_rad if which == "omega" else self.dv_mps
        a, b = t0_s - offset_s, t1_s - offset_s
        out = np.empty((len(a), 3))
        for k in range(3):
            out[:, k] = np.interp(b, self.t_s, c[:, k]) - np.interp(a, self.t_s, c[:, k])
        return out / (t1_s - t0_s)[:, None]

    def covers(self, t0_s: np.ndarray, t1_s: np.ndarray, offset_s: float, margin_s: float) -> np.ndarray:
        return (t0_s - offset_s - margin_s >= self.t_s[0]) & (t1_s - offset_s + margin_s <= self.t_s[-1])
