"""Builders of simulator trajectories: the class methods of :class:`ins.sim.trajectory.Trajectory`
(``Trajectory.static(...)``, ``Trajectory.drive(...)``, ...).

Each turns a few manoeuvre parameters into ramp lists for ``cls.from_profiles`` (or PPolys for
``cls(...)``); ``cls`` is the Trajectory class, bound when the class takes these as its class
methods.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ins.sim.profiles import (DEFAULT_H_M, DEFAULT_LAT_DEG, DEFAULT_LON_DEG, DEFAULT_T0_S, SMOOTHSTEP_PEAK,
                              const_profile, ramp_profile, with_offset)
from ins.types import GnssFix

if TYPE_CHECKING:
    from ins.sim.trajectory import Trajectory


def static(cls, duration_s: float = 600.0, lat_deg=DEFAULT_LAT_DEG, lon_deg=DEFAULT_LON_DEG, h_m=DEFAULT_H_M,
           rpy_deg=(0.0, 0.0, 0.0), t0_s=DEFAULT_T0_S) -> "Trajectory":
    """At rest on the ellipsoid with a fixed attitude: the IMU sees Earth rate and gravity only."""
    r, p, y = (float(x) for x in rpy_deg)
    return cls.from_profiles(duration_s, lat_deg=lat_deg, lon_deg=lon_deg, h_m=h_m, yaw0_deg=y, pitch0_deg=p,
                             roll0_deg=r, t0_s=t0_s, name="static",
                             description=f"static {duration_s:g} s at rpy {list(rpy_deg)} deg")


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
    yaw = with_offset(ramp_profile(T, 0.0, yaw_ramps).antiderivative(), heading[0])
    pitch = ramp_profile(T, grade[0], pitch_ramps)
    return cls(T, np.radians(pts[0, 0]), np.radians(pts[0, 1]), float(pts[0, 2]), speed, yaw, pitch,
               const_profile(T, 0.0), t0_s=float(t0_s), name="waypoints",
               description=f"{len(pts)} waypoints, {cum[-1]:.0f} m at {speed_mps:g} m/s")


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
