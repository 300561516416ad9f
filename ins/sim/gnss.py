"""Simulated GNSS fixes along a trajectory: antenna lever arm, receiver-like accuracies, noise,
outages. Seeded through the ``rng`` argument.

The antenna sits at ``lever_arm_b_m`` (body FRD) from the IMU, so its position is
r_a = r + C_bn·l^b and its Earth-referenced velocity v_a = v + C_bn (ω_eb^b × l^b), with
ω_eb^b = ω_ib^b − C_nb ω_ie^n (Groves 2013 eq. 14.110 written in body axes).

Accuracies: the number of satellites drifts between 5 and 12 as a slow random walk and the
σ's scale as √(8/num_sv) about the nominal ones (a geometry-like variation). The noise actually
added has exactly the reported σ — north and east each ``sigma_h_m``·√(8/num_sv), reported as
hAcc = √2 times that (the horizontal RMS :meth:`GnssFix.pos_cov` reads back per axis), down with
vAcc, every velocity axis with sAcc — so a consistent filter sees normalized innovations of unit
variance. With ``corr_time_s`` > 0
the position noise is a first-order Gauss–Markov process (multipath/atmosphere-like) of the
same σ; velocity noise stays white.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from gnss.gpstime import gps_s_to_week_tow
from ins import earth
from ins.types import CARRIER_NONE, FIX_3D, H_ACC_AXIS_VAR_RATIO, GnssFix

#: Outage windows below this are read as seconds from the trajectory start, not GPS seconds.
_RELATIVE_LIMIT_S = 1e8


def outage_windows(traj, outages) -> list[tuple[float, float]]:
    """Outage windows as GPS seconds (relative windows — values < 1e8 s — are offset by t0)."""
    out = []
    for w in outages or ():
        a, b = (float(x) for x in w)
        if b < a:
            raise ValueError(f"GNSS outage window ends before it starts: ({a}, {b})")
        if b < _RELATIVE_LIMIT_S:
            a, b = a + traj.t0_s, b + traj.t0_s
        out.append((a, b))
    return out


def fix_times(traj, rate_hz: float, outages=()) -> np.ndarray:
    """GPS times of the fixes: every 1/rate from t0 (exclusive) to the end, outages removed."""
    if not rate_hz or rate_hz <= 0:
        return np.zeros(0)
    n = int(np.floor(traj.duration_s * rate_hz + 1e-9))
    t = traj.t0_s + np.arange(1, n + 1) / float(rate_hz)
    keep = np.ones(n, dtype=bool)
    for a, b in outage_windows(traj, outages):
        keep &= ~((t >= a) & (t <= b))
    return t[keep]


def _num_sv(n: int, rng: np.random.Generator) -> np.ndarray:
    """A slowly drifting satellite count in 5..12 (a ±1 step about every 30 epochs)."""
    steps = rng.choice([-1, 0, 1], size=n, p=[1 / 60, 58 / 60, 1 / 60])
    sv = 8 + np.cumsum(steps)
    # reflect into [5, 12]
    span = 12 - 5
    x = np.mod(sv - 5, 2 * span)
    return (5 + np.where(x > span, 2 * span - x, x)).astype(int)


def simulate_fixes(traj, rate_hz: float, rng: np.random.Generator, *, sigma_h_m: float = 1.5,
                   sigma_v_m: float = 2.5, sigma_vel_mps: float = 0.1, corr_time_s: float = 0.0,
                   lever_arm_b_m=(0.0, 0.0, 0.0), outages=()) -> list[GnssFix]:
    """GNSS fixes of the antenna at ``rate_hz`` with receiver-like accuracies and noise.

    ``outages``: (t0, t1) windows without fixes (GPS seconds, or seconds from the trajectory
    start when below 1e8); the receiver outputs nothing there, as in a tunnel.
    """
    for nm, v in (("gnss_sigma_h_m", sigma_h_m), ("gnss_sigma_v_m", sigma_v_m), ("gnss_sigma_vel_mps", sigma_vel_mps)):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{nm} must be a finite non-negative number, got {v!r}")
    t = fix_times(traj, rate_hz, outages)
    n = len(t)
    if n == 0:
        return []
    s = traj.sample(t)
    lever = np.asarray(lever_arm_b_m, dtype=float).reshape(3)
    dr_n = np.einsum("nij,j->ni", s.C_bn, lever)
    w_ie_b = np.einsum("nji,nj->ni", s.C_bn, np.stack([np.cos(s.lat_rad), np.zeros(n), -np.sin(s.lat_rad)], -1)
                       * earth.OMEGA_IE_RPS)
    v_ant = s.v_ned_mps + np.einsum("nij,nj->ni", s.C_bn, np.cross(s.omega_ib_b_rps - w_ie_b, lever))

    sv = _num_sv(n, rng)
    q = np.sqrt(8.0 / sv)
    h_sig, v_acc, s_acc = sigma_h_m * q, sigma_v_m * q, sigma_vel_mps * q
    h_acc = h_sig / np.sqrt(H_ACC_AXIS_VAR_RATIO)  # hAcc reports the horizontal RMS (GnssFix.pos_cov)
    w_pos = rng.standard_normal((n, 3))
    if corr_time_s and corr_time_s > 0 and n > 1:
        # unit-variance first-order Gauss–Markov, exact discretization on the fix spacing
        dt = np.diff(t, prepend=t[0] - 1.0 / rate_hz)
        a = np.exp(-dt / corr_time_s)
        e = np.empty_like(w_pos)
        e[0] = w_pos[0]
        for k in range(1, n):  # n ≤ a few thousand fixes: a short loop
            e[k] = a[k] * e[k - 1] + np.sqrt(1.0 - a[k] ** 2) * w_pos[k]
        w_pos = e
    err_ned = w_pos * np.stack([h_sig, h_sig, v_acc], -1)
    err_vel = rng.standard_normal((n, 3)) * s_acc[:, None]

    d = dr_n + err_ned
    R_N, R_E = earth.radii(s.lat_rad)
    lat = s.lat_rad + d[:, 0] / (R_N + s.h_m)
    lon = s.lon_rad + d[:, 1] / ((R_E + s.h_m) * np.cos(s.lat_rad))
    h = s.h_m - d[:, 2]
    vel = v_ant + err_vel
    fixes = []
    for k in range(n):
        week, tow = gps_s_to_week_tow(float(t[k]))
        fixes.append(GnssFix(t_s=float(t[k]), lat_rad=float(lat[k]), lon_rad=float(lon[k]), h_m=float(h[k]),
                             v_ned_mps=vel[k].copy(), h_acc_m=float(h_acc[k]), v_acc_m=float(v_acc[k]),
                             s_acc_mps=float(s_acc[k]), fix_type=FIX_3D, num_sv=int(sv[k]), gps_week=week,
                             tow_s=tow, valid=True, carrier=CARRIER_NONE, device_time_s=float(t[k]), source="sim"))
    return fixes


def apply_outliers(traj, fixes: list[GnssFix], outliers) -> list[GnssFix]:
    """Copy of ``fixes`` with the fix nearest each outlier time displaced by (dN, dE, dD) m.

    ``outliers``: (t, offset_ned_m) pairs, t in GPS seconds or seconds from the start (< 1e8).
    The reported accuracy is left as it was: a blunder the receiver does not know about.
    """
    out = list(fixes)
    if not out:
        return out
    t = np.array([f.t_s for f in out])
    for when, off in outliers:
        when = float(when) + (traj.t0_s if float(when) < _RELATIVE_LIMIT_S else 0.0)
        k = int(np.argmin(np.abs(t - when)))
        if abs(t[k] - when) > 1.0:
            raise ValueError(f"GNSS outlier at {when - traj.t0_s:.3f} s from the start: no fix within 1 s "
                             "(an outage, or beyond the end)")
        d = np.asarray(off, dtype=float).reshape(3)
        f = out[k]
        R_N, R_E = earth.radii(f.lat_rad)
        out[k] = dataclasses.replace(f, lat_rad=f.lat_rad + d[0] / (R_N + f.h_m),
                                     lon_rad=f.lon_rad + d[1] / ((R_E + f.h_m) * np.cos(f.lat_rad)),
                                     h_m=f.h_m - d[2], v_ned_mps=f.v_ned_mps.copy())
    return out
