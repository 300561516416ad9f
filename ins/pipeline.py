"""The navigation pipeline: one code path for live use, replay and GNSS-outage drills.

``Navigator`` takes IMU batches in the IMU's own axes and GNSS fixes as they come, and emits the
solution, the GNSS innovations and events. Inside:

1. IMU samples are moved onto GPS time (mounting ``imu.time_offset_s``) and into body FRD axes
   (``C_b_imu``); samples that must not be fused (flags, NaN, dt ≤ 0) are bridged by holding the
   last good rate over their interval, or dropped when they carry no time (repeated/backward
   stamps), with an event either way.
2. Samples wait ``hold_s`` in a buffer so that a fix arriving after IMU samples past its own time
   (receiver latency) is still applied at its exact time: the IMU increment straddling the fix is
   split at the fix time (constant rate over the sample, as KF-GINS interpolates).
3. Alignment: level over the first stationary stretch, gyro bias from its mean, heading from the
   user, from gyrocompassing when the alignment module says it is feasible, else from the GNSS
   course once moving; position/velocity from that fix.
4. Navigation: numba loop (mechanization, covariance propagation on ``cov_step_s``, ZUPT/ZARU on
   detected rest, NHC for wheeled platforms), GNSS position (lever arm) and velocity (lever-arm
   rotation term, receiver velocity lag) updates with NIS gating at their exact times.

``run(cfg, imu, fixes)`` time-merges two complete streams exactly as live pushes would.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ins import eskf
from ins.config import Profile, mounting, noise_model
from ins.init import correlate_level_bias, initial_covariance, static_attitude, yaw_rotation_from_cog
from ins.measurements import gnss_position, gnss_sigma_floors, gnss_velocity
from ins.stats import chi2_ppf
from ins.rotation import euler_to_dcm, dcm_to_quat, quat_to_dcm
from ins.strapdown import MEM_LEN, NOM_LEN, mech_step, nom_to_solution, nom_to_state, state_to_nom
from ins.types import Event, GnssFix, ImuBatch, Innovation, NavState, SolutionBatch

try:  # the stationarity detector of the alignment module
    from ins.stationary import VIBRATION_ALLOWANCE, window_masks
    from ins.stationary import thresholds as stationary_thresholds
except ImportError:  # pragma: no cover - the module ships with the project
    window_masks = stationary_thresholds = None
    VIBRATION_ALLOWANCE = {}


@dataclass
class PipelineConfig:
    imu_profile: Profile
    filter_profile: Profile
    mounting_profile: Profile | None = None
    gnss_profile: Profile | None = None
    heading_deg: float | None = None
    withheld: list[tuple[float, float]] = field(default_factory=list)
    output_rate_hz: float | None = None
    lat_deg: float | None = None
    #: skip alignment and start from this state (simulations, tests); its P is used if set
    init_state: NavState | None = None
    #: how long IMU samples wait for a late fix (s); 0 in replay changes nothing but latency
    hold_s: float = 0.5


@dataclass
class PipelineOutput:
    solution: SolutionBatch
    innovations: list[Innovation]
    events: list[Event]


def _chi2(prob: float, dof: int) -> float:
    return float(chi2_ppf(prob, dof))


class Navigator:
    """Push IMU batches (IMU axes) and fixes; collect :class:`PipelineOutput` from each call."""

    #: consecutive gated position fixes over this span re-anchor the filter on GNSS
    REANCHOR_AFTER_S = 5.0
    #: the ZUPT's rest reference is forgotten after the detector says "moving" this long
    REST_RESET_S = 1.0
    #: a broken rest is re-armed once the window means have held steady this long
    REST_REARM_S = 1.0
    #: run queued GNSS events through the compiled batch (False: event by event, the reference)
    BATCH_GNSS = True

    def __init__(self, cfg: PipelineConfig, record: bool = False):
        """``record=True`` stores every propagation step and update for :mod:`ins.smoother`."""
        self.cfg = cfg
        self._record = bool(record)
        self._rec = np.empty((0, eskf.R_LEN))
        self._rec_n = np.zeros(1, dtype=np.int64)  # 0: recorder off
        fp = cfg.filter_profile
        self.noise = noise_model(cfg.imu_profile)
        self.mount = mounting(cfg.mounting_profile)
        self.C_b_imu = self.mount.C_b_imu
        self.lever = self.mount.lever_arm_b_m
        self.t_offset = self.mount.imu_time_offset_s
        g = lambda k, d: fp.get(k, d)  # noqa: E731
        self.use_pos = bool(g("gnss.use_position", True))
        self.use_vel = bool(g("gnss.use_velocity", True))
        # per-axis (N, E, D) σ floors: the receiver profile's own, else the filter's defaults
        self.pos_floor, self.vel_floor = gnss_sigma_floors(fp, cfg.gnss_profile)
        self.pos_scale = float(fp.si("gnss.pos_sigma_scale_ratio", 1.0)) ** 2
        self._floors = np.ascontiguousarray(np.stack([self.pos_floor, self.vel_floor]), dtype=float)  # (2, 3) for the compiled batch
        lag = float(fp.si("gnss.velocity_lag_s", 0.0))
        if lag == 0.0 and cfg.gnss_profile is not None:
            lag = float(cfg.gnss_profile.si("timing.velocity_lag_s", 0.0))
        self.vel_lag = lag
        gate_prob = float(g("gnss.gate_prob", 0.9999))
        self.gate3 = _chi2(gate_prob, 3) if 0 < gate_prob < 1 else 0.0
        self.zupt_window = float(fp.si("zupt.window_s", 0.5))
        self.zupt_thr = float(g("zupt.threshold_sigma", 3.0))
        self.zupt_on = bool(g("zupt.enabled", True))
        self.align_window = float(fp.si("alignment.window_s", 30.0))
        self.cog_min = float(fp.si("alignment.cog_min_speed_mps", 3.0))
        self.align_thr = float(g("alignment.stationary_threshold_sigma", 5.0))
        self.vib = VIBRATION_ALLOWANCE.get(self.mount.platform, (0.0, 0.0))

        qc, tia, tig = eskf.process_noise_psd(self.noise)
        par = np.zeros(eskf.N_PAR)
        par[eskf.P_COV_STEP] = float(fp.si("propagation.cov_step_s", 0.01))
        par[eskf.P_TAU_INV_A:eskf.P_TAU_INV_A + 3] = tia
        par[eskf.P_TAU_INV_G:eskf.P_TAU_INV_G + 3] = tig
        par[eskf.P_QC:eskf.P_QC + 12] = qc
        par[eskf.P_CONING] = 1.0 if g("propagation.coning_sculling", True) else 0.0
        nhc = bool(g("nhc.enabled", True)) and self.mount.platform == "wheeled"
        par[eskf.P_NHC_ON] = 1.0 if nhc else 0.0
        par[eskf.P_NHC_SIG_LAT] = float(fp.si("nhc.lateral_sigma_mps", 0.1))
        par[eskf.P_NHC_SIG_VERT] = float(fp.si("nhc.vertical_sigma_mps", 0.1))
        par[eskf.P_NHC_PERIOD] = 1.0 / max(float(fp.si("nhc.rate_hz", 10.0)), 1e-3)
        par[eskf.P_NHC_MIN_SPEED] = float(fp.si("nhc.min_speed_mps", 1.0))
        mp_ = cfg.mounting_profile  # the car's suspension pitch gradient (docs/navigation.md)
        par[eskf.P_NHC_PITCH_GRAD] = float(mp_.si("vehicle.pitch_gradient_deg_per_mps2", 0.0)) if mp_ else 0.0
        par[eskf.P_ZUPT_ON] = 1.0 if self.zupt_on else 0.0
        par[eskf.P_ZUPT_SIG] = float(fp.si("zupt.sigma_mps", 0.02))
        par[eskf.P_ZUPT_PERIOD] = 0.1
        par[eskf.P_ZUPT_MAX_SPEED] = float(fp.si("zupt.max_speed_mps", 1.0))
        par[eskf.P_SAMPLING_K] = float(fp.si("propagation.rate_sampling_noise_ratio", 0.0))
        par[eskf.P_ZARU_ON] = 1.0 if (self.zupt_on and g("zupt.zaru", True)) else 0.0
        par[eskf.P_ZARU_SIG_FLOOR] = math.radians(float(fp.get("zupt.zaru_sigma_floor_dps", 0.005)))
        par[eskf.P_GATE2] = _chi2(gate_prob, 2) if 0 < gate_prob < 1 else 0.0
        par[eskf.P_GATE3] = self.gate3
        par[eskf.P_C_VB:eskf.P_C_VB + 9] = np.asarray(self.mount.C_v_b, dtype=float).ravel()
        self.par = par
        self.stats = np.zeros(eskf.N_STATS, dtype=np.int64)
        self._stats_seen = self.stats.copy()

        # buffered body-frame samples not yet processed
        self._bt = np.zeros(0)
        self._bdt = np.zeros(0)
        self._bw = np.zeros((0, 3))
        self._bf = np.zeros((0, 3))
        self._bz = np.zeros(0, dtype=bool)  # stationary (ZUPT) mask, valid for the first _nz
        self._ba = np.zeros(0, dtype=bool)  # stationary mask for alignment (looser threshold)
        self._rest_st = np.zeros(16)  # _rest_reference's state across pushes
        self._rest_off = np.array([math.inf])
        self._thr_key = None  # (median dt, detector window) the cached thresholds belong to
        self._zrun_t0, self._zrun_on = None, False  # the current rest stretch: start, announced
        self._in_zupt = False
        self._nz = 0
        self._hist_w = np.zeros((0, 3))  # tail of processed samples for the detector window
        self._hist_f = np.zeros((0, 3))
        self._hist_parts: list = []
        self._hist_n = 0
        self._last_t = -math.inf  # last accepted IMU time
        self._last_good_w = None
        self._last_good_f = None
        self._bad_run = 0
        self._bad_t0 = math.nan
        self._meas: list[tuple[float, int, str, GnssFix]] = []  # (t, order, kind, fix)
        self._order = 0

        self.phase = "aligning"
        self.nom = np.zeros(NOM_LEN)
        self.mem = np.zeros(MEM_LEN)
        self.P = np.zeros((15, 15))
        self.acc = np.zeros(eskf.N_ACC)
        self.t = math.nan  # time of the nominal state
        self._omega_last = np.zeros(3)

        # alignment bookkeeping
        self._st_w: list[np.ndarray] = []  # stationary-stretch samples (body)
        self._st_f: list[np.ndarray] = []
        self._st_T = 0.0
        self._static: object | None = None
        self._lvl_f = None
        self._att_nom = None  # attitude-only propagation while waiting for a heading
        self._att_mem = None
        self._moved = False
        self._last_fix: GnssFix | None = None
        self._lat_guess = math.radians(cfg.lat_deg) if cfg.lat_deg is not None else None

        # output bookkeeping
        self._sol: list[SolutionBatch] = []
        self._inn: list[Innovation] = []
        self._ev: list[Event] = []
        self._last_bin = -math.inf
        self._last_fused_t = math.nan
        self._fix_lost = False
        self._rej_since = math.nan
        self._withheld = sorted((float(a), float(b)) for a, b in cfg.withheld)
        self._outage_state = [0] * len(self._withheld)  # 0 before, 1 inside, 2 after

        if cfg.init_state is not None:
            self._start(cfg.init_state, cfg.init_state.P, "given initial state")

    # --- public API ---------------------------------------------------------------------
    @property
    def state(self) -> NavState | None:
        if self.phase != "navigating":
            return None
        return nom_to_state(self.t, self.nom, self.P)

    def held(self):
        """For the live output predictor (:mod:`ins.predictor`): the delayed filter's time,
        nominal state, strapdown memory, covariance, the samples held after it (navigator time,
        interval, body rate, body specific force) and the coning switch. Views: read, don't
        modify. None unless navigating."""
        if self.phase != "navigating":
            return None
        return (self.t, self.nom, self.mem, self.P, self._bt, self._bdt, self._bw, self._bf,
                bool(self.par[eskf.P_CONING] > 0.5))

    def push_imu(self, batch: ImuBatch) -> PipelineOutput:
        self._ingest(batch)
        self._process(self._horizon())
        return self._collect()

    def ingest_imu(self, batch: ImuBatch) -> None:
        """``push_imu`` in two halves (live: the output predictor takes the new samples from
        ``held()`` before the filter runs): this one only buffers them, ``process()`` runs."""
        self._ingest(batch)

    def process(self) -> PipelineOutput:
        self._process(self._horizon())
        return self._collect()

    def push_fix(self, fix: GnssFix) -> PipelineOutput:
        self._queue_fix(fix)
        self._process(self._horizon())
        return self._collect()

    def _queue_fix_lazy(self, fix: GnssFix) -> bool:
        """Queue a fix and process only when that can change anything now: while navigating, with
        every queued event past the horizon, ``push_fix``'s processing is a no-op (the filter
        already stands at the horizon). Used by :func:`run`; what it produces is collected by the
        next push. True when it processed."""
        self._queue_fix(fix)
        if self.phase == "navigating" and not (self._meas and self._meas[0][0] <= self._horizon()):
            return False
        self._process(self._horizon())
        return True

    def finish(self) -> PipelineOutput:
        self._process(math.inf, final=True)
        return self._collect()

    # --- IMU intake -----------------------------------------------------------------------
    def _ev_add(self, t, kind, text, level="info"):
        self._ev.append(Event(float(t), kind, text, level))

    def _ingest(self, b: ImuBatch) -> None:
        n = len(b)
        if n == 0:
            return
        t = b.t_s + self.t_offset
        dt = b.dt_s.astype(float).copy()
        w = b.omega_ib_b_rps @ self.C_b_imu.T
        f = b.f_ib_b_mps2 @ self.C_b_imu.T
        usable = b.usable & np.all(np.isfinite(w), 1) & np.all(np.isfinite(f), 1)
        keep = np.ones(n, dtype=bool)
        # time must advance: drop repeated/backward stamps (they carry no interval)
        last = self._last_t
        tt = np.where(np.isfinite(t), t, -math.inf)
        run_max = np.maximum.accumulate(np.r_[last, tt])[:-1]
        back = ~(tt > run_max)
        if back.any():
            keep &= ~back
            k = np.nonzero(back)[0]
            self._ev_add(t[k[0]] if np.isfinite(t[k[0]]) else self._last_t, "imu_bad",
                         f"{len(k)} IMU sample(s) with repeated or backward time dropped", "warning")
        # recompute dt from the kept stamps (the source's dt may span dropped samples)
        tk = t[keep]
        if len(tk):
            prev = np.r_[last, tk[:-1]]
            dtk = tk - prev
            first_dt = dt[keep][0] if not np.isfinite(last) else dtk[0]
            dtk[0] = first_dt if np.isfinite(first_dt) and first_dt > 0 else (np.median(dtk[1:]) if len(dtk) > 1 else 0.01)
            dt[keep] = dtk
        t, dt, w, f, usable = t[keep], dt[keep], w[keep], f[keep], usable[keep]
        if len(t) == 0:
            return
        # bridge unusable samples by holding the last good rate over their interval
        if not usable.all():
            bad = np.nonzero(~usable)[0]
            good_idx = np.where(usable, np.arange(len(t)), -1)
            good_idx = np.maximum.accumulate(good_idx)
            for i in bad:
                j = good_idx[i]
                if j >= 0:
                    w[i], f[i] = w[j], f[j]
                elif self._last_good_w is not None:
                    w[i], f[i] = self._last_good_w, self._last_good_f
                else:
                    w[i], f[i] = 0.0, 0.0
                    dt[i] = 0.0  # nothing to hold yet: skip the interval
            self._ev_add(t[bad[0]], "imu_bad", f"{len(bad)} IMU sample(s) flagged or non-finite: not fused, "
                         "last good rate held over their interval", "warning")
        if usable.any():
            j = np.nonzero(usable)[0][-1]
            self._last_good_w, self._last_good_f = w[j].copy(), f[j].copy()
        med = np.median(dt[dt > 0]) if np.any(dt > 0) else 0.01
        gaps = np.nonzero(dt > max(5.0 * med, 0.05))[0]
        for i in gaps[:20]:
            self._ev_add(t[i] - dt[i], "imu_gap", f"IMU gap of {dt[i]:.3f} s (nominal {med * 1e3:.1f} ms): "
                         "propagated on the held rate", "warning")
        self._last_t = float(t[-1])
        self._bt = np.r_[self._bt, t]
        self._bdt = np.r_[self._bdt, dt]
        self._bw = np.vstack([self._bw, w])
        self._bf = np.vstack([self._bf, f])
        self._bz = np.r_[self._bz, np.zeros(len(t), dtype=bool)]
        self._ba = np.r_[self._ba, np.zeros(len(t), dtype=bool)]

    def _horizon(self) -> float:
        return self._last_t - self.cfg.hold_s

    def _update_zupt_mask(self, final: bool) -> None:
        """Stationarity for buffered samples whose centred window is complete.

        Two masks: the alignment mask (alignment.stationary_threshold_sigma) and the stricter ZUPT
        mask (zupt.threshold_sigma), which is also broken as soon as the window-mean specific force
        or rate leaves the value it had when the rest began: a variance test alone cannot see a
        smooth start (constant acceleration), and a ZUPT applied then turns acceleration into tilt.
        """
        n = len(self._bt)
        if self._nz >= n:
            return
        if window_masks is None:
            self._bz[self._nz:] = False
            self._ba[self._nz:] = False
            self._nz = n
            return
        limit = self._bt[-1] - (0.0 if final else 0.5 * self.zupt_window)
        upto = n if final else int(np.searchsorted(self._bt, limit, side="right"))
        if upto <= self._nz:
            return
        pos = self._bdt[self._bdt > 0]
        med = float(np.median(pos)) if len(pos) else 0.01
        hw, hf = self._history(int(self.zupt_window / med) + 4)
        # only the samples whose windows reach the new ones: [_nz, upto) and one window either
        # side (the detector's window is ≥ 10 samples, the moving mean's ≥ 3). Recomputing the
        # whole held buffer on every push (0.5 s = 410 samples at 819.2/s, for ~8 new ones)
        # was most of a live push's cost.
        wz = max(int(round(self.zupt_window / med)), 10)  # the detector's window (ins.stationary)
        pad = wz + 4
        lo, hi = max(self._nz - pad, 0), min(upto + pad, n)
        if lo == 0:
            W = np.vstack([hw, self._bw[:hi]])
            Fb = np.vstack([hf, self._bf[:hi]])
            h = len(hw)
        else:
            W, Fb, h = self._bw[lo:hi], self._bf[lo:hi], -lo
        # one compiled pass over just the rows whose masks are new, two thresholds (ZUPT,
        # alignment); the thresholds depend only on the rate and window, so they are kept
        if self._thr_key != (med, wz):
            self._thr_key = (med, wz)
            self._thr = (stationary_thresholds(self.noise, 1.0 / med, wz, self.zupt_thr, self.vib[0], self.vib[1])
                         + stationary_thresholds(self.noise, 1.0 / med, wz, self.align_thr, self.vib[0], self.vib[1]))
        i0, i1 = h + self._nz, h + upto
        mz = np.empty(i1 - i0, dtype=np.bool_)
        ma = np.empty(i1 - i0, dtype=np.bool_)
        window_masks(W, Fb, wz, *self._thr, i0, i1, mz, ma)
        self._ba[self._nz:upto] = ma
        if self.zupt_on:
            wn = max(int(round(self.zupt_window / med)), 3)
            mw = _moving_mean_rows(W, wn, i0, i1)
            mf = _moving_mean_rows(Fb, wn, i0, i1)
            z = mz.copy()
            T = wn * med
            thr_f = 5.0 * float(np.max(self.noise.accel_vrw_mps_sqrt_s)) / math.sqrt(T) + 0.02
            thr_w = 5.0 * float(np.max(self.noise.gyro_arw_rad_sqrt_s)) / math.sqrt(T) + math.radians(0.05)
            # the reference survives flickers of the variance test: it is reset only after the
            # test has said "moving" for REST_RESET_S without a break
            _rest_reference(z, mf, mw, thr_f, thr_w, med, self.REST_RESET_S, self.REST_REARM_S, self._rest_st,
                            self._rest_off)
            self._bz[self._nz:upto] = z
        self._nz = upto

    def _consume(self, k: int) -> None:
        """Drop the first k buffered samples (processed); keep them as detector history."""
        if k <= 0:
            return
        self._hist_parts.append((self._bw[:k], self._bf[:k]))
        self._hist_n += k
        self._bt, self._bdt = self._bt[k:], self._bdt[k:]
        self._bw, self._bf, self._bz, self._ba = self._bw[k:], self._bf[k:], self._bz[k:], self._ba[k:]
        self._nz = max(self._nz - k, 0)

    def _history(self, need: int):
        """The last ``need`` processed samples (body rates, specific forces)."""
        if self._hist_parts:
            w = np.vstack([self._hist_w] + [p[0] for p in self._hist_parts])
            f = np.vstack([self._hist_f] + [p[1] for p in self._hist_parts])
            self._hist_w, self._hist_f = w[-need:], f[-need:]
            self._hist_parts = []
        return self._hist_w, self._hist_f

    # --- fixes ------------------------------------------------------------------------------
    def _in_withheld(self, t: float) -> bool:
        return any(a <= t < b for a, b in self._withheld)

    def _queue_fix(self, fix: GnssFix) -> None:
        t = float(fix.t_s)
        if not fix.usable:
            self._ev_add(t, "fix_rejected", f"fix not usable (valid={fix.valid}, fix_type={fix.fix_type}): not fused",
                         "warning")
            return
        if self._in_withheld(t):
            return
        # the receiver's velocity refers to t − lag (it lags its own position, e.g. 0.13 s on
        # drive-0708): fuse it at that time, the position at t
        items = [(t, "pos")]
        if self.use_vel and fix.has_velocity:
            items.append((t - self.vel_lag, "vel"))
        for te, kind in items:
            if self.phase == "navigating" and np.isfinite(self.t) and te < self.t - 1e-9:
                self._ev_add(t, "fix_rejected", f"{kind} of fix {self.t - te:.3f} s older than the filter time "
                             f"(latency above hold_s = {self.cfg.hold_s} s): not fused", "warning")
                continue
            self._push_meas(te, kind, fix)

    def _push_meas(self, t, kind, fix):
        m = (t, self._order, kind, fix)
        if not self._meas or t >= self._meas[-1][0]:
            self._meas.append(m)  # in time order (the usual case): the same place insort finds
        else:
            bisect.insort(self._meas, m, key=lambda m: (m[0], m[1]))
        self._order += 1

    # --- processing ---------------------------------------------------------------------------
    def _process(self, until: float, final: bool = False) -> None:
        self._update_zupt_mask(final)
        while True:
            if self.phase == "aligning":
                if not self._align_step(until, final):
                    return
                continue
            # navigating: next measurement time, and processable samples
            nz_t = self._bt[self._nz - 1] if self._nz > 0 else -math.inf
            lim = min(until, nz_t) if not final else until
            if self._meas and self._meas[0][0] <= lim:
                if self.BATCH_GNSS and not final:
                    r = self._gnss_batch(lim)
                    if r is False:
                        return
                    if r is True:
                        continue
                te = self._meas[0][0]
                self._advance_to(te)
                if self.phase != "navigating":
                    continue
                if self.t < te - 1e-6 and not final:
                    return  # the samples up to te are not here yet
                _, _, kind, fix = self._meas.pop(0)
                if abs(self.t - te) <= 1e-6:
                    self._apply(kind, fix, te)
                continue
            self._advance_to(lim)
            return

    def _advance_to(self, t_end: float) -> None:
        """Run the filter over buffered samples up to t_end (splitting the straddling sample)."""
        if self.phase != "navigating" or not len(self._bt):
            return
        n_all = len(self._bt)
        k = int(np.searchsorted(self._bt, t_end, side="right"))
        k = min(k, max(self._nz, 0)) if self._nz < n_all else k
        split = None
        if k < n_all and np.isfinite(t_end):
            t1 = self._bt[k]
            t0 = t1 - self._bdt[k]
            if t0 < t_end < t1 and k < self._nz:
                split = (t_end - t0) / self._bdt[k]
        if k == 0 and split is None:
            return
        extra = self._bdt[k] * split if split is not None else 0.0
        ts = self._bt[:k]
        out_mask = self._out_mask(ts, False)
        self._run_kernel(ts, k, extra, out_mask)
        if split is not None:
            self._bdt[k] -= extra
            self.t = float(t_end)
            self._omega_last = self._bw[k] - self.nom[13:16]
        elif k > 0:
            self.t = float(self._bt[k - 1])
            self._omega_last = self._bw[k - 1] - self.nom[13:16]
        self._consume(k)
        self._events_after(self.t)

    def _out_mask(self, ts: np.ndarray, last_is_split: bool) -> np.ndarray:
        """Which samples go to the output: all IMU epochs, or the first of each 1/rate bin."""
        n = len(ts)
        m = np.ones(n, dtype=bool)
        if last_is_split:
            m[-1] = False  # the split remainder is not an IMU epoch
        rate = self.cfg.output_rate_hz
        if rate is None or rate <= 0:
            return m
        ci = np.nonzero(m)[0]
        out = np.zeros(n, dtype=bool)
        if len(ci) == 0:
            return out
        b = np.floor(ts[ci] * rate + 1e-9)
        first = np.r_[True, b[1:] != b[:-1]] & (b > self._last_bin)
        out[ci[first]] = True
        self._last_bin = max(self._last_bin, float(b[-1]))
        return out

    def _run_kernel(self, ts, k, extra, out_mask) -> None:
        n = k + (1 if extra > 0 else 0)
        if n == 0:
            return
        zm = self._bz[:n]
        n_out = int(np.count_nonzero(out_mask))
        out_nom = np.empty((max(n_out, 1), NOM_LEN))
        out_sig = np.empty((max(n_out, 1), 15))
        if self._rec_n[0] >= 1 and len(self._rec) - self._rec_n[0] < n + 4:
            self._rec = np.vstack([self._rec, np.empty((max(len(self._rec), n + 64), eskf.R_LEN))])
        eskf.filter_loop_rates(self.nom, self.mem, self.P, self.acc, self._bw, self._bf, self._bdt, self._bt,
                               self._bz, out_mask, k, extra, self.par, self.stats, out_nom, out_sig,
                               self._rec, self._rec_n)
        if n_out:
            self._sol.append((ts[out_mask], out_nom[:n_out], out_sig[:n_out]))
        self._kernel_tail(float(self._bt[n - 1]), zm, self._bt)

    def _kernel_tail(self, t_last: float, zm: np.ndarray, bt: np.ndarray) -> None:
        """Events after a kernel segment: covariance failure/repair, ZUPT on/off (``zm`` its
        samples' rest flags, ``bt`` their times)."""
        st = self.stats
        if not math.isfinite(float(self.nom.sum())) or st[eskf.S_COV_FAIL] > self._stats_seen[eskf.S_COV_FAIL]:
            self._ev_add(t_last, "cov_failure", "covariance or state became non-finite: filter restarts "
                         "alignment", "error")
            self._stats_seen = self.stats.copy()
            self._restart()
            return
        if self.stats[eskf.S_COV_REPAIR] > self._stats_seen[eskf.S_COV_REPAIR]:
            self._ev_add(t_last, "cov_repaired", f"covariance lost positive definiteness "
                         f"{self.stats[eskf.S_COV_REPAIR] - self._stats_seen[eskf.S_COV_REPAIR]} time(s): "
                         "eigenvalues clipped", "warning")
        self._zupt_edges(zm, bt)
        if st[eskf.S_COV_REPAIR] != self._stats_seen[eskf.S_COV_REPAIR]:
            self._stats_seen = st.copy()

    def _zupt_edges(self, zm: np.ndarray, bt: np.ndarray) -> None:
        """ZUPT on/off events for rest stretches of at least one detector window.

        The variance test flickers for a sample or two at speed (a smooth stretch of road), where
        the kernel's speed guard keeps the update off anyway: announcing each flicker was ~90
        debug events on drive-0708. A stretch is announced once it has lasted ``zupt.window_s``
        (stamped at its start), and its end only if it was announced.
        """
        if not len(zm) or not (self._in_zupt or zm.any()):
            return

        def announce_if_long(t_now):
            if not self._zrun_on and self._zrun_t0 is not None and t_now - self._zrun_t0 >= self.zupt_window:
                self._ev_add(self._zrun_t0, "zupt", "at rest: zero-velocity updates on", "debug")
                self._zrun_on = True

        prev = self._in_zupt
        edges = np.diff(np.r_[prev, zm].astype(np.int8))
        for i in np.nonzero(edges)[0]:
            if edges[i] > 0:
                self._zrun_t0, self._zrun_on = float(bt[i]), False
            else:
                announce_if_long(bt[i])
                if self._zrun_on:
                    self._ev_add(bt[i], "zupt", "moving: zero-velocity updates off", "debug")
                self._zrun_t0, self._zrun_on = None, False
        if zm[-1]:
            announce_if_long(bt[len(zm) - 1])
        self._in_zupt = bool(zm[-1])

    def _gnss_batch(self, lim: float):
        """Run the queued GNSS events up to ``lim`` through :func:`ins.eskf.gnss_batch`.

        Returns None when the ordinary event-by-event path must take the next event (fix lost,
        a rejection streak, a drill boundary ahead), True to go on with the loop, False to wait
        for more samples (what ``_process`` does when the samples up to a fix are missing).
        """
        if self._fix_lost or np.isfinite(self._rej_since) or not len(self._bt):
            return None
        # drill boundaries: the outage events read the state there, so stop before them
        t_bound = math.inf
        for (a, b), stt in zip(self._withheld, self._outage_state):
            if stt == 0:
                t_bound = min(t_bound, a)
            elif stt == 1:
                t_bound = min(t_bound, b)
        evs = []
        for m in self._meas:
            if m[0] > lim or m[0] >= t_bound:
                break
            evs.append(m)
        if not evs:
            return None
        M = len(evs)
        ev_t = np.empty(M)
        ev_kind = np.empty(M, dtype=np.int64)
        ev_z = np.empty((M, 3))
        ev_R = np.empty((M, 3, 3))
        for i, (te, _, kind, fix) in enumerate(evs):
            ev_t[i] = te
            if kind == "pos":
                ev_kind[i] = 0
                ev_z[i] = (fix.lat_rad, fix.lon_rad, fix.h_m)
                ev_R[i] = fix.pos_cov()
            else:
                ev_kind[i] = 1
                ev_z[i] = fix.v_ned_mps
                ev_R[i] = fix.vel_cov()
        ev_R[ev_kind == 0] *= self.pos_scale  # the σ floors are applied inside (measurements._floor)
        n_all = len(self._bt)
        n_cand = min(n_all, max(self._nz, 0) + 1)
        last_bin0 = self._last_bin
        out_mask = np.zeros(n_all, dtype=bool)
        out_mask[:n_cand] = self._out_mask(self._bt[:n_cand], False)
        n_rows = max(int(np.count_nonzero(out_mask)), 1)
        out_nom = np.empty((n_rows, NOM_LEN))
        out_sig = np.empty((n_rows, 15))
        if self._rec_n[0] >= 1 and len(self._rec) - self._rec_n[0] < n_cand + 2 * M + 4:
            self._rec = np.vstack([self._rec, np.empty((max(len(self._rec), n_cand + 2 * M + 64), eskf.R_LEN))])
        io = np.zeros(eskf.N_IO)
        io[eskf.IO_T] = self.t
        io[eskf.IO_OMEGA:eskf.IO_OMEGA + 3] = self._omega_last
        io[eskf.IO_LAST_FUSED] = self._last_fused_t
        io[eskf.IO_ZUPT_GNSS_T] = getattr(self, "_zupt_gnss_t", -math.inf)
        io[eskf.IO_ZUPT_ON] = 1.0 if self.zupt_on else 0.0
        io[eskf.IO_USE_POS] = 1.0 if self.use_pos else 0.0
        io[eskf.IO_GATE3] = self.gate3
        io[eskf.IO_SEEN_FAIL] = self._stats_seen[eskf.S_COV_FAIL]
        io[eskf.IO_SEEN_REPAIR] = self._stats_seen[eskf.S_COV_REPAIR]
        inn = np.zeros((M, eskf.N_INN))
        eskf.gnss_batch(self.nom, self.mem, self.P, self.acc, self._bw, self._bf, self._bdt, self._bt, self._bz,
                        int(self._nz), out_mask, self.par, self.stats, out_nom, out_sig, self._rec, self._rec_n,
                        ev_t, ev_kind, ev_z, ev_R, np.ascontiguousarray(self.lever, dtype=float),
                        self._floors, io, inn)
        code = int(io[eskf.IO_CODE])
        n_ev = int(io[eskf.IO_N_EV])
        b0 = int(io[eskf.IO_B0])
        n_out = int(io[eskf.IO_N_OUT])
        # output rows and the output-rate bin of the samples actually consumed
        if n_out:
            self._sol.append((self._bt[:b0][out_mask[:b0]], out_nom[:n_out], out_sig[:n_out]))
        rate = self.cfg.output_rate_hz
        self._last_bin = last_bin0
        if rate is not None and rate > 0 and b0 > 0:
            self._last_bin = max(last_bin0, float(np.floor(self._bt[b0 - 1] * rate + 1e-9)))
        if io[eskf.IO_SEG_RAN] > 0.5:
            s0, s1 = int(io[eskf.IO_SEG0]), int(io[eskf.IO_SEG1])
            self._zupt_edges(self._bz[:s0], self._bt)
            self._kernel_tail(float(io[eskf.IO_SEG_T]), self._bz[s0:s1], self._bt[s0:])
        self.t = float(io[eskf.IO_T])
        self._omega_last = io[eskf.IO_OMEGA:eskf.IO_OMEGA + 3].copy()
        self._last_fused_t = float(io[eskf.IO_LAST_FUSED])
        if np.isfinite(io[eskf.IO_ZUPT_GNSS_T]):
            self._zupt_gnss_t = float(io[eskf.IO_ZUPT_GNSS_T])
        self._consume(b0)
        for i in range(n_ev):
            te, _, kind, fix = evs[i]
            if kind == "pos" and inn[i, 7] > -1.5:  # -2: older than the filter time, not applied
                self._last_fix = fix
            if inn[i, 7] >= 0:
                name = "gnss_pos" if kind == "pos" else "gnss_vel"
                ok = bool(inn[i, 7] > 0.5)
                self._inn.append(Innovation(float(te), name, inn[i, 0:3].copy(), inn[i, 3:6].copy(), float(inn[i, 6]), ok))
                if not ok:
                    dzn = float(np.linalg.norm(inn[i, 0:3]))
                    self._ev_add(te, "nis_gate", f"{name} rejected: NIS {inn[i, 6]:.1f} > gate {self.gate3:.1f} "
                                 f"(innovation {dzn:.2f})", "warning")
                    if kind == "pos" and not np.isfinite(self._rej_since):
                        self._rej_since = te
        del self._meas[:n_ev]
        if code == 1:
            self._events_after(self.t)
        if code in (1, 3):
            # resume the ordinary path for this event, after its advance
            if self.phase != "navigating":
                return True
            te = self._meas[0][0]
            if self.t < te - 1e-6:
                return False
            _, _, kind, fix = self._meas.pop(0)
            if abs(self.t - te) <= 1e-6:
                self._apply(kind, fix, te)
        return True

    def _restart(self) -> None:
        self.phase = "aligning"
        self._static = None
        self._att_nom = None
        self._st_w, self._st_f, self._st_T = [], [], 0.0

    def _events_after(self, t: float) -> None:
        for i, (a, b) in enumerate(self._withheld):
            if self._outage_state[i] == 0 and t >= a:
                self._outage_state[i] = 1
                self._ev_add(a, "outage_start", f"GNSS withheld from {a:.3f} s to {b:.3f} s ({b - a:.1f} s drill)")
            if self._outage_state[i] == 1 and t >= b:
                self._outage_state[i] = 2
                s = self.state
                txt = f"GNSS drill window of {b - a:.1f} s ends"
                if s is not None:
                    sg = s.sigma
                    txt += f"; filter σ horizontal {math.hypot(sg[0], sg[1]):.2f} m, vertical {sg[2]:.2f} m"
                self._ev_add(b, "outage_end", txt)
        if self.zupt_on and self.par[eskf.P_ZUPT_ON] == 0.0 and t - getattr(self, "_zupt_gnss_t", -math.inf) > 2.0:
            self.par[eskf.P_ZUPT_ON] = 1.0  # no GNSS velocity: the IMU detector alone decides
        if self.phase == "navigating" and np.isfinite(self._last_fused_t) and not self._fix_lost:
            if t - self._last_fused_t > 2.0 and not self._in_withheld(t):
                self._fix_lost = True
                self._ev_add(self._last_fused_t + 2.0, "fix_lost", "no GNSS fix fused for 2 s: dead reckoning",
                             "warning")

    # --- GNSS update ------------------------------------------------------------------------------
    def _apply(self, kind: str, fix: GnssFix, te: float) -> None:
        eskf.flush(self.nom, self.P, self.acc, self.par, self.stats, self._rec, self._rec_n, te)
        if kind == "pos":
            self._last_fix = fix
            ok = True
            if self.use_pos:
                dz, H, R = gnss_position(self.nom, fix, self.lever, self.pos_floor, self.pos_scale)
                ok = self._update("gnss_pos", te, dz, H, R, fix)
            if ok:
                if self._fix_lost:
                    self._ev_add(te, "fix_regained", f"GNSS fused again after {te - self._last_fused_t:.1f} s")
                    self._fix_lost = False
                self._last_fused_t = te
        elif kind == "vel":
            dz, H, R = gnss_velocity(self.nom, fix, self.lever, self._omega_last, self.vel_floor)
            self._update("gnss_vel", te, dz, H, R, fix)
            # GNSS says the vehicle moves: no ZUPT until the next fix says otherwise (the IMU's
            # variance test cannot see a smooth start)
            sig = math.sqrt(max(float(np.max(np.diag(R))), 0.0))
            moving = float(np.linalg.norm(fix.v_ned_mps)) > max(0.1, 3.0 * sig)
            self.par[eskf.P_ZUPT_ON] = 0.0 if (moving or not self.zupt_on) else 1.0
            self._zupt_gnss_t = te

    def _update(self, kind, te, dz, H, R, fix) -> bool:
        if not (math.isfinite(float(dz.sum())) and math.isfinite(float(R.sum()))):
            self._ev_add(te, "fix_rejected", f"{kind}: non-finite measurement or accuracy: not fused", "warning")
            return False
        S_diag = np.einsum("ij,jk,ik->i", H, self.P, H) + np.diag(R)
        force = False
        if kind == "gnss_pos" and np.isfinite(self._rej_since) and te - self._rej_since > self.REANCHOR_AFTER_S:
            # every fix gated for a while: the filter, not GNSS, is wrong. Re-open the
            # position/velocity covariance to the size of the disagreement and take the fix.
            self.P[0:3, :] = 0.0
            self.P[:, 0:3] = 0.0
            self.P[0:3, 0:3] = np.diag(dz**2) + R
            self.P[3:6, 3:6] += np.eye(3) * max(1.0, float(np.max(dz**2)) / 25.0)
            force = True
            self._ev_add(te, "nis_gate", f"{te - self._rej_since:.1f} s of gated fixes: re-anchoring on GNSS "
                         f"(position disagreement {np.linalg.norm(dz):.1f} m)", "warning")
        nis, ok = eskf.kf_update(self.nom, self.P, np.ascontiguousarray(dz, dtype=float),
                                 np.ascontiguousarray(H), np.ascontiguousarray(R, dtype=float),
                                 self.gate3, force)
        if ok and self._rec_n[0] >= 1:
            eskf.rec_post(self.nom, self.P, self._rec, self._rec_n)
        self._inn.append(Innovation(float(te), kind, -np.asarray(dz, dtype=float), S_diag, float(nis), bool(ok)))
        if not ok:
            self._ev_add(te, "nis_gate", f"{kind} rejected: NIS {nis:.1f} > gate {self.gate3:.1f} "
                         f"(innovation {np.linalg.norm(dz):.2f})", "warning")
            if kind == "gnss_pos" and not np.isfinite(self._rej_since):
                self._rej_since = te
        elif kind == "gnss_pos":
            self._rej_since = math.nan
        return bool(ok)

    # --- alignment -----------------------------------------------------------------------------
    def _align_step(self, until: float, final: bool) -> bool:
        """Consume buffered samples while aligning; True when the phase changed (keep going)."""
        n = min(self._nz, len(self._bt))
        k_lim = int(np.searchsorted(self._bt[:n], until, side="right")) if not final else n
        if k_lim == 0:
            return False
        if self._static is None:
            z = self._ba[:k_lim]
            i = 0
            while i < k_lim:
                if z[i]:
                    j = i
                    while j < k_lim and z[j]:
                        j += 1
                    # stop exactly where the stretch reaches the alignment window (the same
                    # sample however the stream was chunked)
                    cs = self._st_T + np.cumsum(self._bdt[i:j])
                    if cs[-1] >= self.align_window:
                        j = i + int(np.argmax(cs >= self.align_window)) + 1
                    self._st_w.append(self._bw[i:j])
                    self._st_f.append(self._bf[i:j])
                    self._st_T += float(np.sum(self._bdt[i:j]))
                    self._st_tend = float(self._bt[j - 1])
                    if self._st_T >= self.align_window:
                        self._pop_fixes_while_levelling(j)
                        self._finish_level(self._st_tend)
                        self._consume(j)
                        return True
                    i = j
                    continue
                # motion: a long enough stretch before it levels, a short one is dropped
                if self._st_T > 0.0:
                    if self._st_T >= min(5.0, self.align_window):
                        self._pop_fixes_while_levelling(i)
                        self._finish_level(self._st_tend)
                        self._consume(i)
                        return True
                    self._st_w, self._st_f, self._st_T = [], [], 0.0
                self._moved = True
                i += 1
            self._pop_fixes_while_levelling(k_lim)
            self._consume(k_lim)
            return False
        # levelled: wait for a heading (and a position)
        return self._heading_step(k_lim)

    def _pop_fixes_while_levelling(self, k: int) -> None:
        """Fixes up to the last consumed sample only give the latest position (and latitude)."""
        if k <= 0:
            return
        t_lim = self._bt[k - 1]
        while self._meas and self._meas[0][0] <= t_lim:
            _, _, kind, fix = self._meas.pop(0)
            if kind == "pos":
                self._last_fix = fix
                if self._lat_guess is None:
                    self._lat_guess = fix.lat_rad

    def _finish_level(self, t: float) -> None:
        w = np.vstack(self._st_w)
        f = np.vstack(self._st_f)
        W = min(len(w), max(int(self.align_window / max(np.median(self._bdt), 1e-4)), 1))
        lat = self._lat_guess if self._lat_guess is not None else 0.0
        heading = math.radians(self.cfg.heading_deg) if self.cfg.heading_deg is not None else None
        st = static_attitude(w[-W:], f[-W:], self._st_T, self.noise, lat, heading)
        self._lvl_f = f[-W:]
        if heading is None:
            yaw = self._try_gyrocompass(w[-W:], f[-W:], lat)
            if yaw is not None:
                st = static_attitude(w[-W:], f[-W:], self._st_T, self.noise, lat, yaw[0])
                st.yaw_sigma_rad = yaw[1]
                st.source = "levelling + gyrocompass"
        elif self.cfg.heading_deg is not None:
            st.yaw_sigma_rad = math.radians(float(self.cfg.filter_profile.get("init.yaw_sigma_deg", 10.0)))
        self._static = st
        self._ev_add(t, "aligned", f"levelled over {st.duration_s:.1f} s at rest: roll {math.degrees(st.roll_rad):.3f}°, "
                     f"pitch {math.degrees(st.pitch_rad):.3f}° (σ {math.degrees(st.roll_pitch_sigma_rad):.3f}°); "
                     f"gyro bias {np.degrees(st.b_g_rps) * 3600} °/h")
        # attitude-only propagation until the heading is known
        self._att_nom = np.zeros(NOM_LEN)
        self._att_nom[0] = lat
        self._att_nom[6:10] = dcm_to_quat(euler_to_dcm(st.roll_rad, st.pitch_rad, st.yaw_rad or 0.0))
        self._att_nom[13:16] = st.b_g_rps
        self._att_mem = np.zeros(MEM_LEN)
        self._att_t = t
        self._st_w, self._st_f, self._st_T = [], [], 0.0

    def _try_gyrocompass(self, w, f, lat):
        try:
            from ins.align import align_static
        except ImportError:
            return None
        try:
            lim = math.radians(float(self.cfg.filter_profile.get("alignment.yaw_sigma_limit_deg", 5.0)))
            dt = float(np.median(self._bdt)) if len(self._bdt) else 0.01
            b = ImuBatch.from_rates(np.arange(len(w)) * dt, w, f, dt0_s=dt)
            res = align_static(b, self.noise, lat, yaw_sigma_limit_rad=lim)
        except Exception:  # noqa: BLE001 - a failed gyrocompass falls back to GNSS heading
            return None
        if getattr(res, "gyrocompass_feasible", False) and getattr(res, "yaw_rad", None) is not None:
            return float(res.yaw_rad), float(getattr(res, "yaw_sigma_rad", math.radians(5.0)))
        return None

    def _heading_step(self, k_lim: int) -> bool:
        st = self._static
        # process samples one measurement at a time
        i0 = 0
        while True:
            t_next_meas = self._meas[0][0] if self._meas else math.inf
            k = int(np.searchsorted(self._bt[:k_lim], t_next_meas, side="right"))
            k = min(k, k_lim)
            if k > i0:
                self._att_propagate(i0, k)
                i0 = k
            if self._meas and (k < k_lim or (k_lim and t_next_meas <= self._bt[k_lim - 1])):
                te, _, kind, fix = self._meas.pop(0)
                if kind != "pos":
                    continue
                self._last_fix = fix
                C = quat_to_dcm(self._att_nom[6:10])
                if st.yaw_rad is not None:
                    self._consume(i0)
                    self._init_from_fix(fix, C, st.yaw_sigma_rad, te)
                    return True
                r = yaw_rotation_from_cog(C, self.mount.C_v_b, fix, self.cog_min)
                if r is not None:
                    Cc, sig = r
                    self._consume(i0)
                    self._ev_add(te, "heading", f"heading from GNSS course over ground at "
                                 f"{math.hypot(*fix.v_ned_mps[:2]):.1f} m/s: σ {math.degrees(sig):.2f}°")
                    self._init_from_fix(fix, Cc @ C, sig, te)
                    return True
                continue
            break
        self._consume(i0)
        return False

    def _att_propagate(self, i0, i1):
        """Attitude-only strapdown (velocity and height held at zero) while waiting for heading."""
        C = np.empty((3, 3))
        a = self._att_nom
        for i in range(i0, i1):
            d = self._bdt[i]
            if d <= 0:
                continue
            th = (self._bw[i] - a[13:16]) * d
            dv = (self._bf[i] - a[10:13]) * d
            mech_step(a, self._att_mem, th[0], th[1], th[2], dv[0], dv[1], dv[2], d, True, C)
            a[1:6] = 0.0
            self._att_mem[6:9] = 0.0
        if i1 > i0:
            self._omega_last = self._bw[i1 - 1] - a[13:16]

    def _init_from_fix(self, fix: GnssFix, C_bn: np.ndarray, yaw_sigma: float, te: float) -> None:
        st = self._static
        l_n = C_bn @ self.lever
        from ins.earth import dpos_ned_to_dllh
        d = dpos_ned_to_dllh(fix.lat_rad, fix.h_m, -l_n)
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
        self._start(s, P, st.source)

    def _start(self, s: NavState, P: np.ndarray | None, source: str) -> None:
        self.nom = state_to_nom(s)
        self.mem = np.zeros(MEM_LEN)
        self.acc = np.zeros(eskf.N_ACC)
        if P is None:
            P = initial_covariance(self.cfg.filter_profile, self.noise, pos_cov=None, vel_cov=None,
                                   roll_pitch_sigma_rad=math.radians(float(self.cfg.filter_profile.get("init.roll_pitch_sigma_deg", 1.0))),
                                   yaw_sigma_rad=math.radians(float(self.cfg.filter_profile.get("init.yaw_sigma_deg", 10.0))))
        self.P = np.array(P, dtype=float)
        self.t = float(s.t_s)
        self.phase = "navigating"
        if self._record:
            # first record: the initial state (Φ = I), marked updated so nothing merges into it
            self._rec = np.empty((1024, eskf.R_LEN))
            r = self._rec[0]
            r[eskf.R_T], r[eskf.R_UPD] = self.t, 1.0
            r[eskf.R_PHI:eskf.R_PHI + 225] = np.eye(15).ravel()
            r[eskf.R_PM:eskf.R_PM + 225] = self.P.ravel()
            r[eskf.R_PP:eskf.R_PP + 225] = self.P.ravel()
            r[eskf.R_NM:eskf.R_NM + 16] = self.nom
            r[eskf.R_NP:eskf.R_NP + 16] = self.nom
            self._rec_n[0] = 1
        self._last_fused_t = float(s.t_s)
        self._ev_add(s.t_s, "aligned" if source == "given initial state" else "heading",
                     f"navigating from {source}: yaw {math.degrees(s.rpy_rad[2]):.2f}° "
                     f"(σ {math.degrees(math.sqrt(self.P[8, 8])):.2f}°)")
        # drop buffered samples that end before the start time; trim the one straddling it
        k = int(np.searchsorted(self._bt, self.t, side="right"))
        if k:
            self._consume(k)
        if len(self._bt) and self._bt[0] - self._bdt[0] < self.t:
            self._bdt[0] = self._bt[0] - self.t

    # --- output ---------------------------------------------------------------------------------
    def _collect(self) -> PipelineOutput:
        if self._sol:
            sol = nom_to_solution(np.concatenate([p[0] for p in self._sol]), np.vstack([p[1] for p in self._sol]),
                                  np.vstack([p[2] for p in self._sol]))
        else:
            sol = SolutionBatch.empty()
        out = PipelineOutput(sol, self._inn, sorted(self._ev, key=lambda e: e.t_s))
        self._sol, self._inn, self._ev = [], [], []
        return out


@njit(nogil=True, cache=True, inline="always")
def _departs(mf, mw, i, st, o, thr_f, thr_w):
    """Row i's window means leave the reference st[o:o+3] (force) / st[o+3:o+6] (rate)."""
    df = math.sqrt((mf[i, 0] - st[o]) ** 2 + (mf[i, 1] - st[o + 1]) ** 2 + (mf[i, 2] - st[o + 2]) ** 2)
    dw = math.sqrt((mw[i, 0] - st[o + 3]) ** 2 + (mw[i, 1] - st[o + 4]) ** 2 + (mw[i, 2] - st[o + 5]) ** 2)
    return df > thr_f or dw > thr_w


@njit(nogil=True, cache=True)
def _rest_reference(z, mf, mw, thr_f, thr_w, dt, reset_s, rearm_s, st, off):
    """Break the rest mask z in place where the window-mean specific force (mf) or rate (mw)
    leaves its value at the start of the rest; re-arm it once the means have held steady for
    ``rearm_s`` since the break.

    The break is what keeps a ZUPT off through a smooth start (constant acceleration does not
    raise the variance). The re-arm is for the other order: a car braking into a stop shows a
    rest-like variance while it still decelerates, the reference is taken there, and without a
    re-arm the whole stop (drive-0708: 11 s at a light) would stay "moving". A re-arm inside a
    perfectly smooth acceleration held for over a second is the variance test's blind spot again:
    in a car road vibration ends it within the first metres, and a GNSS velocity saying "moving"
    vetoes the ZUPT (IO_ZUPT_GNSS_T).
    ``st`` (16,) = [have, ref_f(3), ref_w(3), armed, cand_have, cand_f(3), cand_w(3), cand_held_s]
    and ``off`` = [time the test has said moving] carry the state across calls."""
    for i in range(z.shape[0]):
        if not z[i]:
            off[0] += dt
            if off[0] > reset_s:
                st[0] = 0.0
                st[8] = 0.0
            continue
        off[0] = 0.0
        if st[0] < 0.5:
            st[0] = 1.0
            st[1:4] = mf[i]
            st[4:7] = mw[i]
            st[7] = 1.0
            st[8] = 0.0
        if st[7] > 0.5:
            if _departs(mf, mw, i, st, 1, thr_f, thr_w):
                st[7] = 0.0
                st[8] = 0.0
        else:
            if st[8] < 0.5 or _departs(mf, mw, i, st, 9, thr_f, thr_w):
                st[8] = 1.0
                st[9:12] = mf[i]
                st[12:15] = mw[i]
                st[15] = 0.0
            else:
                st[15] += dt
                if st[15] >= rearm_s:
                    st[1:7] = st[9:15]
                    st[7] = 1.0
                    st[8] = 0.0
        z[i] = st[7] > 0.5


@njit(nogil=True, cache=True)
def _moving_mean_rows(x, w, lo, hi):
    """(hi−lo, k) mean over a window of w samples centred on rows lo…hi−1 of x (clipped at the
    ends), compiled, from a running sum about x[lo] as the window slides: only the rows whose
    values are new are computed."""
    n, k = x.shape
    out = np.empty((max(hi - lo, 0), k))
    if hi <= lo:
        return out
    ref = x[min(lo, n - 1)].copy()
    s = np.zeros(k)
    a = b = min(max(lo - w // 2, 0), n)
    for i in range(lo, hi):
        na = min(max(i - w // 2, 0), n)
        nb = min(max(i - w // 2 + w, 0), n)
        while b < nb:
            for c in range(k):
                s[c] += x[b, c] - ref[c]
            b += 1
        while a < na:
            for c in range(k):
                s[c] -= x[a, c] - ref[c]
            a += 1
        for c in range(k):
            out[i - lo, c] = s[c] / (b - a) + ref[c]
    return out


def _merge(outs: list[PipelineOutput]) -> PipelineOutput:
    return PipelineOutput(SolutionBatch.concat([o.solution for o in outs]),
                          [i for o in outs for i in o.innovations],
                          sorted([e for o in outs for e in o.events], key=lambda e: e.t_s))


def run(cfg: PipelineConfig, imu: ImuBatch, fixes: list[GnssFix], progress=None, _navigator=None) -> PipelineOutput:
    """Replay two complete streams through one :class:`Navigator`, time-merged as live pushes.
    ``progress(n)`` (optional) is called with the number of IMU samples after each push.

    Each fix is pushed before the IMU samples that follow its time (what a receiver with less
    latency than ``cfg.hold_s`` produces live), IMU in chunks between fixes.
    """
    nav = _navigator if _navigator is not None else Navigator(cfg)
    outs = []
    t_imu = imu.t_s
    fx = sorted(fixes, key=lambda f: f.t_s)
    # fix times on the IMU's clock (the pipeline shifts IMU time by the mounting offset)
    ft = np.array([f.t_s for f in fx]) - nav.t_offset
    # IMU in chunks of ~chunk_s; every fix is pushed before the chunk its time falls in (a
    # fix may arrive early, never later than hold_s after its time)
    chunk_s = 10.0
    n = len(imu)
    j = 0
    i0 = 0
    while i0 < n:
        i1 = int(np.searchsorted(t_imu, t_imu[i0] + chunk_s, side="right"))
        i1 = max(i1, i0 + 1)
        t_last = t_imu[i1 - 1]
        while j < len(fx) and ft[j] <= t_last:
            nav._queue_fix_lazy(fx[j])  # its output comes with the next push's
            j += 1
        outs.append(nav.push_imu(imu[i0:i1]))
        if progress is not None:
            progress(i1 - i0)
        i0 = i1
    while j < len(fx):
        outs.append(nav.push_fix(fx[j]))
        j += 1
    outs.append(nav.finish())
    return _merge(outs)
