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
from ins.init import correlate_level_bias, initial_covariance, static_attitude, yaw_rotation_from_cog
from ins.nav import layout as L
from ins.nav.buffer import SampleBuffer
from ins.nav.queue import POS, MeasurementQueue
from ins.rotation import dcm_to_quat, euler_to_dcm, quat_to_dcm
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
        self.cog_min_mps = float(fp.si("alignment.cog_min_speed_mps", 3.0))
        self.lat_guess = math.radians(cfg.lat_deg) if cfg.lat_deg is not None else None
        self.omega_last = np.zeros(3)
        self.reset()

    def reset(self) -> None:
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
        buf.consume(k_lim)
        return False

    def _levelled(self, buf, q, k) -> bool:
        self._fixes_while_levelling(buf, q, k)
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
            if m.kind == POS and self.lat_guess is None:
                self.lat_guess = m.fix.lat_rad

    def _finish_level(self, buf, t: float) -> None:
        w, f = np.vstack(self._w), np.vstack(self._f)
        W = min(len(w), max(int(self.window_s / max(np.median(buf.dt), 1e-4)), 1))
        lat = self.lat_guess if self.lat_guess is not None else 0.0
        heading = math.radians(self.cfg.heading_deg) if self.cfg.heading_deg is not None else None
        st = static_attitude(w[-W:], f[-W:], self._T, self.noise, lat, heading)
        self._lvl_f = f[-W:]
        if heading is None:
            yaw = self._gyrocompass(buf, w[-W:], f[-W:], lat)
            if yaw is not None:
                st = static_attitude(w[-W:], f[-W:], self._T, self.noise, lat, yaw[0])
                st.yaw_sigma_rad = yaw[1]
                st.source = "levelling + gyrocompass"
        else:
            sig = self.cfg.heading_sigma_deg
            st.yaw_sigma_rad = math.radians(float(sig if sig is not None
                                                  else self.cfg.filter_profile.get("init.yaw_sigma_deg", 10.0)))
        self.level = st
        self.emit(t, "aligned", f"levelled over {st.duration_s:.1f} s at rest: roll {math.degrees(st.roll_rad):.3f}°, "
                  f"pitch {math.degrees(st.pitch_rad):.3f}° (σ {math.degrees(st.roll_pitch_sigma_rad):.3f}°); "
                  f"gyro bias {np.degrees(st.b_g_rps) * 3600} °/h")
        self._att_nom = np.zeros(L.N_NOM)
        self._att_nom[L.N_LAT] = lat
        self._att_nom[L.N_Q] = dcm_to_quat(euler_to_dcm(st.roll_rad, st.pitch_rad, st.yaw_rad or 0.0))
        self._att_nom[L.N_BG] = st.b_g_rps
        self._att_mem = np.zeros(L.N_MEM)
        self._w, self._f, self._T = [], [], 0.0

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
            if st.yaw_rad is not None:
                buf.consume(i0)
                return self._from_fix(m.fix, C, st.yaw_sigma_rad, m.t_s)
            r = yaw_rotation_from_cog(C, self.mount.C_v_b, m.fix, self.cog_min_mps)
            if r is not None:
                Cc, sig = r
                buf.consume(i0)
                self.emit(m.t_s, "heading", f"heading from GNSS course over ground at "
                          f"{math.hypot(*m.fix.v_ned_mps[:2]):.1f} m/s: σ {math.degrees(sig):.2f}°")
                return self._from_fix(m.fix, Cc @ C, sig, m.t_s)
        buf.consume(i0)
        return None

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
        P = correlate_level_bias(P, C_bn, g, vrw / g / math.sqrt(max(st.duration_s, 1e-3)))
        return Start(s, P, st.source)


def default_covariance(fp, noise) -> np.ndarray:
    """The start covariance of a given state without its own (profile σ's)."""
    return initial_covariance(fp, noise, pos_cov=None, vel_cov=None,
                              roll_pitch_sigma_rad=math.radians(float(fp.get("init.roll_pitch_sigma_deg", 1.0))),
                              yaw_sigma_rad=math.radians(float(fp.get("init.yaw_sigma_deg", 10.0))))
