"""From the first sample to the first navigating state: level at rest, then wait for a heading.

1. Level over the first stationary stretch (``alignment.window_s``, or ≥ 5 s of rest ended by
   motion): roll, pitch and the gyro bias from :func:`ins.init.static_attitude`; heading from the
   user, from gyrocompassing where :func:`ins.align.align_static` finds it feasible, else later.
2. Until a heading is known, attitude-only strapdown (velocity and height held at zero) carries
   the levelled attitude through any motion; each position fix only gives the latest position.
3. The first fix with a heading (the user's or gyrocompassing's), or the first fix whose GNSS
   course over ground is good enough, gives position, velocity and the start covariance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ins.earth import dpos_ned_to_dllh
from ins.errors import InsError
from ins.init import (
    correlate_level_bias, course_fix, initial_covariance, level_in_motion, moved_beyond_noise, static_attitude,
    yaw_rotation_from_cog,
)
from ins.nav import layout as L
from ins.nav.buffer import SampleBuffer
from ins.nav.queue import POS, MeasurementQueue
from ins.rotation import dcm_to_quat, euler_to_dcm, quat_to_dcm, wrap_pi
from ins.strapdown import mech_step
from ins.types import GnssFix, ImuBatch, NavState


@dataclass
class Start:
    """The first navigating state, its covariance and what gave it."""
    state: NavState
    P: np.ndarray
    source: str


class Startup:
    def __init__(self, cfg, noise, mount, pos_floor, vel_floor, emit) -> None:
        fp = cfg.filter_profile
        self.cfg, self.noise, self.mount = cfg, noise, mount
        self.pos_floor, self.vel_floor = pos_floor, vel_floor
        self.emit = emit  # emit(t, kind, text, level="info")
        self.window_s = float(fp.si("alignment.window_s", 30.0))
        self.cog_min_mps = float(fp.si("alignment.cog_min_speed_mps", 0.5))
        self.cog_sigma_limit_rad = math.radians(float(fp.get("alignment.cog_sigma_limit_deg", 10.0)))
        # no rest this long after the first fix: level in motion from the mean specific force
        self.in_motion_after_s = float(fp.si("alignment.in_motion_after_s", 10.0))
        self.motion_window_s = float(fp.si("alignment.in_motion_window_s", 5.0))
        self.motion_accel_mps2 = float(fp.si("alignment.in_motion_accel_mps2", 0.5))
        self.lat_guess = math.radians(cfg.lat_deg) if cfg.lat_deg is not None else None
        self.omega_last = np.zeros(3)
        self.reset()

    def reset(self) -> None:
        self._in_motion = False  # levelled in motion (its tilt σ is the start's)
        self._t_first_fix = math.nan
        self._pos_hist: list = []  # (t, fix, attitude yaw) of the last 5 s of position fixes
        self._lvl_pos: list = []  # position fixes of the last 5 s while levelling
        self._moving_t = -math.inf  # the last time GNSS said the vehicle moves
        self._t_start = math.inf  # start of the stationary stretch being accumulated
        self._stretch_fix = None  # the first position fix inside that stretch
        self._courses: list[tuple[float, np.ndarray, float]] = []  # (t, v_NE, σ_v) while levelling
        self._tail: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # the last samples (w, f, dt)
        self._tail_T = 0.0
        self._w: list[np.ndarray] = []  # the stationary stretch's samples (body)
        self._f: list[np.ndarray] = []
        self._T = 0.0
        self._t_end = math.nan
        self.level = None  # the levelling result, once levelled
        self._lvl_f = None
        self._att_nom = None  # attitude-only propagation while waiting for a heading
        self._att_mem = None

    def step(self, buf: SampleBuffer, q: MeasurementQueue, until: float, final: bool) -> Start | bool:
        """Consume held samples; a :class:`Start` when navigation can begin, True when levelling
        just finished (call again), False when more samples are needed."""
        n = min(buf.n_ready, len(buf))
        k_lim = int(np.searchsorted(buf.t[:n], until, side="right")) if not final else n
        if k_lim == 0:
            return False
        if self.level is None:
            return self._level_step(buf, q, k_lim)
        return self._heading_step(buf, q, k_lim) or False

    # --- levelling ------------------------------------------------------------------------
    def _level_step(self, buf, q, k_lim) -> bool:
        z = buf.still[:k_lim]
        i = 0
        while i < k_lim:
            if z[i]:
                j = i
                while j < k_lim and z[j]:
                    j += 1
                if self._T == 0.0:
                    self._t_start = float(buf.t[i] - buf.dt[i])
                # stop exactly where the stretch reaches the window (the same sample however the
                # stream was chunked)
                cs = self._T + np.cumsum(buf.dt[i:j])
                if cs[-1] >= self.window_s:
                    j = i + int(np.argmax(cs >= self.window_s)) + 1
                self._w.append(buf.w[i:j])
                self._f.append(buf.f[i:j])
                self._T += float(np.sum(buf.dt[i:j]))
                self._t_end = float(buf.t[j - 1])
                if self._T >= self.window_s:
                    return self._levelled(buf, q, j)
                i = j
                continue
            # motion: a long enough stretch before it levels, a short one is dropped
            if self._T > 0.0:
                if self._T >= min(5.0, self.window_s):
                    return self._levelled(buf, q, i)
                self._w, self._f, self._T = [], [], 0.0
            i += 1
        self._fixes_while_levelling(buf, q, k_lim)
        self._keep_tail(buf, k_lim)
        t_last = float(buf.t[k_lim - 1])
        buf.consume(k_lim)
        # a rest in progress long enough to level at (a shorter one may be a flicker of the test)
        resting = self._T >= min(5.0, self.window_s) and self._moving_t < self._t_start
        if (math.isfinite(self._t_first_fix) and self._tail_T >= self.motion_window_s and not resting
                and t_last - self._t_first_fix >= self.in_motion_after_s):
            self._w, self._f, self._T = [], [], 0.0
            self._level_in_motion(t_last)
            return True
        return False

    def _moved_since_stretch(self, m) -> None:
        """GNSS says "moving" once the position has left the first one of the stationary stretch
        (:func:`ins.init.moved_beyond_noise`)."""
        if m.t_s < self._t_start:
            return
        if self._stretch_fix is None or self._stretch_fix.t_s < self._t_start:
            self._stretch_fix = m.fix
        elif moved_beyond_noise(m.fix, self._stretch_fix):
            self._moving_t = m.t_s

    def _keep_tail(self, buf, k: int) -> None:
        self._tail.append((buf.w[:k], buf.f[:k], buf.dt[:k]))
        self._tail_T += float(np.sum(buf.dt[:k]))
        while len(self._tail) > 1 and self._tail_T - float(np.sum(self._tail[0][2])) >= self.motion_window_s:
            self._tail_T -= float(np.sum(self._tail.pop(0)[2]))

    def _level_in_motion(self, t: float) -> None:
        """No rest to level at (a hand-held or moving start): :func:`level_in_motion` over the
        last ``alignment.in_motion_window_s``; the filter then resolves the tilt from GNSS."""
        w = np.vstack([x[0] for x in self._tail])
        f = np.vstack([x[1] for x in self._tail])
        T = self._tail_T
        lat = self.lat_guess if self.lat_guess is not None else 0.0
        c = [x for x in self._courses if x[0] >= t - T - 1.0]
        st = level_in_motion(w, f, T, self.noise, lat, c, self.motion_accel_mps2)
        if self.cfg.heading_deg is not None:
            st.yaw_rad = math.radians(self.cfg.heading_deg)
            st.yaw_sigma_rad = self._user_heading_sigma()
            st.source += " + given heading"
        self._in_motion = True
        self._set_level(st, f, lat, t, f"levelled in motion over {T:.1f} s (no rest {self.in_motion_after_s:g} s "
                        f"after the first fix)")

    def _user_heading_sigma(self) -> float:
        sig = self.cfg.heading_sigma_deg
        return math.radians(float(sig if sig is not None else self.cfg.filter_profile.get("init.yaw_sigma_deg", 10.0)))

    def _levelled(self, buf, q, k) -> bool:
        self._fixes_while_levelling(buf, q, k)
        if self._moving_t >= self._t_start:
            # GNSS saw motion inside the "rest": a perfectly smooth motion (constant speed, no
            # vibration) is the variance test's blind spot, and levelling there reads the
            # acceleration as tilt; drop the stretch
            self.emit(self._t_end, "imu_bad", f"{self._T:.1f} s that looked like rest to the IMU, but GNSS "
                      "says the vehicle moved: not used for levelling", "debug")
            self._w, self._f, self._T = [], [], 0.0
            self._keep_tail(buf, k)
            buf.consume(k)
            return True
        self._finish_level(buf, self._t_end)
        buf.consume(k)
        return True

    def _fixes_while_levelling(self, buf, q, k: int) -> None:
        """Fixes up to the last consumed sample only give the latest position (and latitude)."""
        if k <= 0:
            return
        t_lim = buf.t[k - 1]
        while len(q) and q[0].t_s <= t_lim:
            m = q.pop()
            if m.kind != POS or not m.fix.usable:
                continue
            if self.lat_guess is None:
                self.lat_guess = m.fix.lat_rad
            if not math.isfinite(self._t_first_fix):
                self._t_first_fix = m.t_s
            self._lvl_pos = [x for x in self._lvl_pos if m.t_s - x.t_s <= 5.0 + 1e-6]
            cf = course_fix(m.fix, self._lvl_pos[0] if self._lvl_pos else None)
            self._lvl_pos.append(m.fix)
            if cf is not None:
                v = np.asarray(cf.v_ned_mps[:2], dtype=float)
                sv = float(np.sqrt(np.max(np.diag(cf.vel_cov())[:2])))
                self._courses.append((m.t_s, v, sv))
                del self._courses[:-20]
                # 5σ of the speed's noise (Rayleigh: a false "moving" once in 2.7e5 fixes at rest)
                if float(np.linalg.norm(v)) > max(0.2, 5.0 * sv):
                    self._moving_t = m.t_s
            self._moved_since_stretch(m)

    def _finish_level(self, buf, t: float) -> None:
        w, f = np.vstack(self._w), np.vstack(self._f)
        W = min(len(w), max(int(self.window_s / max(np.median(buf.dt), 1e-4)), 1))
        lat = self.lat_guess if self.lat_guess is not None else 0.0
        heading = math.radians(self.cfg.heading_deg) if self.cfg.heading_deg is not None else None
        st = static_attitude(w[-W:], f[-W:], self._T, self.noise, lat, heading)
        if heading is None:
            yaw = self._gyrocompass(buf, w[-W:], f[-W:], lat)
            if yaw is not None:
                st = static_attitude(w[-W:], f[-W:], self._T, self.noise, lat, yaw[0])
                st.yaw_sigma_rad = yaw[1]
                st.source = "levelling + gyrocompass"
        else:
            st.yaw_sigma_rad = self._user_heading_sigma()
        self._in_motion = False
        self._set_level(st, f[-W:], lat, t, f"levelled over {st.duration_s:.1f} s at rest")

    def _set_level(self, st, f_level, lat: float, t: float, how: str) -> None:
        self.level = st
        self._lvl_f = f_level
        self.emit(t, "aligned", f"{how}: roll {math.degrees(st.roll_rad):.3f}°, "
                  f"pitch {math.degrees(st.pitch_rad):.3f}° (σ {math.degrees(st.roll_pitch_sigma_rad):.3f}°); "
                  f"gyro bias {np.degrees(st.b_g_rps) * 3600} °/h")
        self._att_nom = np.zeros(L.N_NOM)
        self._att_nom[L.N_LAT] = lat
        self._att_nom[L.N_Q] = dcm_to_quat(euler_to_dcm(st.roll_rad, st.pitch_rad, st.yaw_rad or 0.0))
        self._att_nom[L.N_BG] = st.b_g_rps
        self._att_mem = np.zeros(L.N_MEM)
        self._w, self._f, self._T = [], [], 0.0
        self._tail, self._tail_T = [], 0.0

    def _gyrocompass(self, buf, w, f, lat):
        """(yaw, σ) where gyrocompassing is feasible with this IMU, else None."""
        from ins.align import align_static

        lim = math.radians(float(self.cfg.filter_profile.get("alignment.yaw_sigma_limit_deg", 5.0)))
        dt = float(np.median(buf.dt)) if len(buf.dt) else 0.01
        try:
            b = ImuBatch.from_rates(np.arange(len(w)) * dt, w, f, dt0_s=dt)
            res = align_static(b, self.noise, lat, yaw_sigma_limit_rad=lim)
        except (InsError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            return None  # a failed gyrocompass falls back to the GNSS heading
        if getattr(res, "gyrocompass_feasible", False) and getattr(res, "yaw_rad", None) is not None:
            return float(res.yaw_rad), float(getattr(res, "yaw_sigma_rad", math.radians(5.0)))
        return None

    # --- waiting for a heading ------------------------------------------------------------
    def _heading_step(self, buf, q, k_lim) -> Start | None:
        st = self.level
        i0 = 0
        while True:
            t_next = q.head_t(math.inf)
            k = min(int(np.searchsorted(buf.t[:k_lim], t_next, side="right")), k_lim)
            if k > i0:
                self._att_propagate(buf, i0, k)
                i0 = k
            if not (len(q) and (k < k_lim or (k_lim and t_next <= buf.t[k_lim - 1]))):
                break
            m = q.pop()
            if m.kind != POS:
                continue
            C = quat_to_dcm(self._att_nom[L.N_Q])
            psi_att = _yaw(C)
            cf, dpsi = self._course(m.fix, psi_att) if m.fix.usable else (None, 0.0)
            if st.yaw_rad is not None:
                buf.consume(i0)  # the heading is known: start at this fix, with its velocity if any
                return self._from_fix(cf if cf is not None else m.fix, C, st.yaw_sigma_rad, m.t_s)
            r = (yaw_rotation_from_cog(C, self.mount.C_v_b, cf, self.cog_min_mps, self.cog_sigma_limit_rad, dpsi)
                 if cf is not None else None)
            if r is not None:
                Cc, sig = r
                buf.consume(i0)
                how = "course over ground" if m.fix.has_velocity else "course between successive positions"
                self.emit(m.t_s, "heading", f"heading from the GNSS {how} at "
                          f"{math.hypot(*cf.v_ned_mps[:2]):.1f} m/s: σ {math.degrees(sig):.2f}°")
                return self._from_fix(cf, Cc @ C, sig, m.t_s)
        buf.consume(i0)
        return None

    def _course(self, fix: GnssFix, psi_att: float):
        self._pos_hist, cf, dpsi = chord_course(self._pos_hist, fix, psi_att)
        return cf, dpsi

    def _att_propagate(self, buf, i0, i1):
        """Attitude-only strapdown (velocity and height held at zero) while waiting for heading."""
        C = np.empty((3, 3))
        a = self._att_nom
        for i in range(i0, i1):
            d = buf.dt[i]
            if d <= 0:
                continue
            th = (buf.w[i] - a[L.N_BG]) * d
            dv = (buf.f[i] - a[L.N_BA]) * d
            mech_step(a, self._att_mem, th[0], th[1], th[2], dv[0], dv[1], dv[2], d, True, C)
            a[L.N_LON:L.N_VEL0 + 3] = 0.0
            self._att_mem[L.M_V_PREV:L.M_V_PREV + 3] = 0.0
        if i1 > i0:
            self.omega_last = buf.w[i1 - 1] - a[L.N_BG]

    def _from_fix(self, fix: GnssFix, C_bn: np.ndarray, yaw_sigma: float, te: float) -> Start:
        st = self.level
        d = dpos_ned_to_dllh(fix.lat_rad, fix.h_m, -(C_bn @ self.mount.lever_arm_b_m))
        v = np.asarray(fix.v_ned_mps, dtype=float) if fix.has_velocity else np.zeros(3)
        s = NavState(t_s=te, lat_rad=fix.lat_rad + d[0], lon_rad=fix.lon_rad + d[1], h_m=fix.h_m + d[2],
                     v_ned_mps=v, C_bn=C_bn, b_a_mps2=np.zeros(3), b_g_rps=st.b_g_rps.copy())
        pos_cov = fix.pos_cov()
        if not np.all(np.isfinite(pos_cov)):
            pos_cov = None
        vel_cov = fix.vel_cov() if fix.has_velocity else None
        if vel_cov is not None and not np.all(np.isfinite(vel_cov)):
            vel_cov = None
        if pos_cov is not None:
            pos_cov = np.asarray(pos_cov) + np.diag(self.pos_floor**2)
        if vel_cov is not None:
            vel_cov = np.asarray(vel_cov) + np.diag(np.maximum(self.vel_floor, 0.05) ** 2)
        P = initial_covariance(self.cfg.filter_profile, self.noise, pos_cov=pos_cov, vel_cov=vel_cov,
                               roll_pitch_sigma_rad=st.roll_pitch_sigma_rad, yaw_sigma_rad=yaw_sigma,
                               b_g_sigma_rps=st.b_g_sigma_rps)
        g = float(np.linalg.norm(np.mean(self._lvl_f, axis=0))) if self._lvl_f is not None else 9.8
        vrw = float(np.max(self.noise.accel_vrw_mps_sqrt_s))
        tilt_noise = (st.roll_pitch_sigma_rad if self._in_motion
                      else vrw / g / math.sqrt(max(st.duration_s, 1e-3)))
        P = correlate_level_bias(P, C_bn, g, tilt_noise)
        return Start(s, P, st.source)


def default_covariance(fp, noise) -> np.ndarray:
    """The start covariance of a given state without its own (profile σ's)."""
    return initial_covariance(fp, noise, pos_cov=None, vel_cov=None,
                              roll_pitch_sigma_rad=math.radians(float(fp.get("init.roll_pitch_sigma_deg", 1.0))),
                              yaw_sigma_rad=math.radians(float(fp.get("init.yaw_sigma_deg", 10.0))))


def _yaw(C_bn: np.ndarray) -> float:
    return math.atan2(C_bn[1, 0], C_bn[0, 0])


def chord_course(hist: list, fix: GnssFix, psi_att: float):
    """(the history kept, the fix with a course velocity, how far the attitude has turned since
    the instant that course refers to). Without GNSS velocity the course is the chord from the
    oldest position of the last 5 s (its noise falls as 1/baseline), referred to the chord's
    midpoint: the attitude-only strapdown's own yaw change since then is taken out. ``hist``:
    (t, fix, attitude yaw) of the position fixes so far."""
    if fix.has_velocity:
        return [(fix.t_s, fix, psi_att)], fix, 0.0
    hist = [x for x in hist if fix.t_s - x[0] <= 5.0 + 1e-6] + [(fix.t_s, fix, psi_att)]
    t0, f0, psi0 = hist[0]
    cf = course_fix(fix, f0) if t0 < fix.t_s else None
    return hist, cf, 0.5 * float(wrap_pi(psi_att - psi0))
