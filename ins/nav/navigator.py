"""The navigator: one code path for live use, replay and GNSS-outage drills.

Push IMU batches (IMU axes and clock) and GNSS fixes as they come; collect the solution, the
GNSS innovations and events. The navigator orchestrates and owns no maths:

1. intake (:mod:`ins.nav.intake`) moves samples onto GPS time and into body axes, and holds them
   ``hold_s`` in a buffer (:mod:`ins.nav.buffer`) so that a fix arriving after IMU samples past its
   own time (receiver latency) is still applied at its exact time; a fix that reaches it more
   than ``hold_s`` after its time is dropped (:func:`ins.nav.timing.late_part`: by its recorded
   arrival when it has one, so live and the replay of its log decide alike);
2. rest detection (:mod:`ins.nav.rest`) flags the held samples as their windows complete;
3. start-up (:mod:`ins.nav.startup`) levels at rest and waits for a heading;
4. the filter (:mod:`ins.nav.filter`) runs the samples and the time-ordered measurement queue
   (:mod:`ins.nav.queue`) under one timing policy (:mod:`ins.nav.timing`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ins.config import Profile, mounting, noise_model
from ins.nav import layout as L
from ins.nav.aids import LEVER_RATE_WINDOW_S, gnss_sigma_floors, lever_rate_variance
from ins.nav.buffer import SampleBuffer
from ins.nav.filter import ErrorStateFilter, chi2_gate, kernel_parameters
from ins.nav.gap import gap_model, is_gap
from ins.nav.gnss_book import GnssBook
from ins.nav.installation import installation_prior
from ins.nav.intake import IntakeState, body_samples
from ins.nav.output import OutputRows
from ins.nav.queue import MeasurementQueue
from ins.nav.rest import RestAnnouncer, RestDetector
from ins.nav.startup import Start, Startup, default_covariance
from ins.nav.receiver_error import fix_for_filter, receiver_error_model
from ins.nav.timing import Next, fix_parts, gnss_events, horizon, late_part, next_step
from ins.types import Event, GnssFix, ImuBatch, Innovation, NavState, SolutionBatch

ALIGNING = "aligning"
NAVIGATING = "navigating"


@dataclass
class PipelineConfig:
    imu_profile: Profile
    filter_profile: Profile
    mounting_profile: Profile | None = None
    gnss_profile: Profile | None = None
    #: the user's heading (deg from north) and its 1σ (deg; None: the filter profile's init.yaw_sigma_deg)
    heading_deg: float | None = None
    heading_sigma_deg: float | None = None
    #: GNSS drill windows [a, b) (GPS s): :func:`ins.nav.feed.run` withholds their fixes
    withheld: list[tuple[float, float]] = field(default_factory=list)
    output_rate_hz: float | None = None
    lat_deg: float | None = None
    #: skip alignment and start from this state (simulations, tests); its P is used if set
    init_state: NavState | None = None
    #: how long IMU samples wait for a late fix (s): a fix that reaches the navigator more than
    #: this after its time is dropped (by its recorded arrival time when it has one, ins.nav.timing)
    hold_s: float = 0.5
    #: installation states the filter estimates (ins.nav.installation.ESTIMABLE names; None: the
    #: filter profile's [estimate] switches)
    estimate: tuple[str, ...] | None = None


@dataclass
class PipelineOutput:
    solution: SolutionBatch
    innovations: list[Innovation]
    events: list[Event]
    #: the augmented filter's installation estimate at the end of the run
    #: (:meth:`ins.nav.installation.InstallationEstimate.as_dict`), set by ``finish``
    installation: dict | None = None


def installation_of(nav: "Navigator"):
    """The navigator's installation estimate now (:meth:`ErrorStateFilter.installation`), None
    unless it navigates (not augmented, not started, or restarting after a divergence)."""
    return nav.filter.installation(nav.t_offset) if nav.phase == NAVIGATING else None


class Navigator:
    """Push IMU batches and fixes; collect :class:`PipelineOutput` from each call."""

    #: consecutive gated position fixes over this span re-anchor the filter on GNSS (s) …
    REANCHOR_AFTER_S = 5.0
    #: … if there were at least this many (one gated fix before an outage is no streak)
    REANCHOR_MIN_GATED = 3
    #: no position fused for this long: dead reckoning, announced (s)
    FIX_LOST_AFTER_S = 2.0
    #: most GNSS events handed to the filter at once (1: event by event, the same results)
    MAX_EVENTS = 1 << 30

    def __init__(self, cfg: PipelineConfig, record: bool = False):
        """``record=True`` stores every propagation step and update for :mod:`ins.smoother`."""
        self.cfg = cfg
        fp = cfg.filter_profile
        self.noise = noise_model(cfg.imu_profile)
        self.mount = mounting(cfg.mounting_profile)
        self.C_b_imu, self.t_offset = self.mount.C_b_imu, self.mount.imu_time_offset_s
        self.use_pos = bool(fp.get("gnss.use_position", True))
        self.use_vel = bool(fp.get("gnss.use_velocity", True))
        self.pos_floor, self.vel_floor = gnss_sigma_floors(fp, cfg.gnss_profile)
        self.pos_scale = float(fp.si("gnss.pos_sigma_scale_ratio", 1.0)) ** 2
        inst = installation_prior(fp, self.mount.lever_arm_b_m, cfg.estimate)
        self.vel_var_add = lever_rate_variance(self.noise.gyro_arw_rad_sqrt_s, inst.lever_for_rate_noise(),
                                               LEVER_RATE_WINDOW_S)
        lag = float(fp.si("gnss.velocity_lag_s", 0.0))
        if lag == 0.0 and cfg.gnss_profile is not None:
            lag = float(cfg.gnss_profile.si("timing.velocity_lag_s", 0.0))
        self.vel_lag = lag
        self.gate3 = chi2_gate(float(fp.get("gnss.gate_prob", 0.9999)), 3)
        self.rx = receiver_error_model(fp, cfg.gnss_profile)
        self._last_pos_t = math.nan
        self.rest = RestDetector(self.noise, fp, self.mount.platform)
        self.zupt_on = self.rest.zupt_on
        self.filter = ErrorStateFilter(kernel_parameters(self.noise, fp, self.mount, cfg.mounting_profile, self.zupt_on),
                                       np.ascontiguousarray(self.mount.lever_arm_b_m, dtype=float),
                                       np.ascontiguousarray(np.stack([self.pos_floor, self.vel_floor]), dtype=float),
                                       record=bool(record),
                                       inst=inst, rx_tau_s=self.rx.tau_s if self.rx.as_states else 0.0)
        self.par = self.filter.par
        self.buf = SampleBuffer()
        self.intake = IntakeState(gap=gap_model(fp))
        self.arrived_s = -math.inf  # the newest IMU arrival handed in (GPS s; live only)
        self.announcer = RestAnnouncer(self.rest.window_s)
        self.q = MeasurementQueue()
        self.out = OutputRows(cfg.output_rate_hz)
        self._inn: list[Innovation] = []
        self._ev: list[Event] = self.intake.events  # one event list: intake appends to it too
        self.startup = Startup(cfg, self.noise, self.mount, self.pos_floor, self.vel_floor, self._emit)
        self.phase = ALIGNING
        self.book = GnssBook()
        if cfg.init_state is not None:
            P = cfg.init_state.P if cfg.init_state.P is not None else default_covariance(fp, self.noise)
            self._start(Start(cfg.init_state, P, "given initial state"))

    # --- public API ---------------------------------------------------------------------
    @property
    def state(self) -> NavState | None:
        return self.filter.state() if self.phase == NAVIGATING else None

    @property
    def t(self) -> float:
        return self.filter.t

    def held(self):
        """For the live output predictor (:mod:`ins.predictor`): the delayed filter's time,
        nominal state, strapdown memory, covariance, the samples held after it (navigator time,
        interval, body rate, body specific force) and the coning switch. Views: read, don't
        modify. None unless navigating."""
        if self.phase != NAVIGATING:
            return None
        F, b = self.filter, self.buf
        return F.t, F.nom, F.mem, F.P, b.t, b.dt, b.w, b.f, F.coning

    def push_imu(self, batch: ImuBatch, arrival_t_s: float = math.nan) -> PipelineOutput:
        self.ingest_imu(batch, arrival_t_s)
        return self.process()

    def ingest_imu(self, batch: ImuBatch, arrival_t_s: float = math.nan) -> None:
        """``push_imu`` in two halves (live: the output predictor takes the new samples from
        ``held()`` before the filter runs): this one only buffers them, ``process()`` runs.
        ``arrival_t_s``: when the batch's newest sample reached the host (GPS s; live): the filter
        then also stays ``hold_s`` behind it (:func:`ins.nav.timing.horizon`)."""
        if math.isfinite(arrival_t_s):
            self.arrived_s = max(self.arrived_s, float(arrival_t_s))
        s = body_samples(self.intake, batch, self.C_b_imu, self.t_offset)
        # the kernels call an interval an IMU gap from the stream's own nominal rate
        self.par[L.P_GAP_MIN_S] = self.intake.gap_threshold_s()
        if s is not None:
            self.buf.append(*s)

    def process(self) -> PipelineOutput:
        self._process(self._horizon())
        return self._collect()

    def push_fix(self, fix: GnssFix) -> PipelineOutput:
        self._queue_fix(fix)
        return self.process()

    def queue_fix_lazy(self, fix: GnssFix) -> bool:
        """Queue a fix and process only when that can change anything now (navigating, every
        queued event past the horizon: nothing to do). Its output comes with the next push's.
        True when it processed."""
        self._queue_fix(fix)
        if self.phase == NAVIGATING and not (len(self.q) and self.q[0].t_s <= self._horizon()):
            return False
        self._process(self._horizon())
        return True

    _queue_fix_lazy = queue_fix_lazy

    def finish(self) -> PipelineOutput:
        self._process(math.inf, final=True)
        est = installation_of(self)
        if est is not None:
            self._emit(self.filter.t, "installation", est.text(), est.level())
        return replace(self._collect(), installation=None if est is None else est.as_dict())

    # --- internals ------------------------------------------------------------------------
    def _emit(self, t, kind, text, level="info") -> None:
        self._ev.append(Event(float(t), kind, text, level))

    def _horizon(self) -> float:
        """How far the filter may run now: :func:`ins.nav.timing.horizon`, down to the end of a
        held sample. A filter stopped inside a sample splits it, and a split sample propagates
        (coning memory, one more Φ/Q and aid step) a little differently from a whole one: the
        state then depended on where each push happened to end (mm over a minute), where
        stopping on sample ends makes live's many small pushes and a replay's chunks agree.
        Measurements still split the sample they fall in, in every run alike."""
        return self.buf.end_at_or_before(horizon(self.intake.last_t, self.arrived_s, self.cfg.hold_s))

    def _queue_fix(self, fix: GnssFix) -> None:
        t = float(fix.t_s)
        if not fix.usable:
            self._emit(t, "fix_rejected", f"fix not usable (valid={fix.valid}, fix_type={fix.fix_type}): not fused",
                       "warning")
            return
        dt = t - self._last_pos_t if math.isfinite(self._last_pos_t) else self.rx.tau_s
        self._last_pos_t = t
        fix, corr_var = fix_for_filter(self.rx, fix, dt)
        if corr_var is not None:
            self.filter.set_receiver_error(corr_var)
        t_filter = self.filter.t if self.phase == NAVIGATING else -math.inf
        for te, kind in fix_parts(t, fix.has_velocity, self.use_vel, self.vel_lag):
            why = late_part(kind, te, float(fix.arrival_t_s), self.cfg.hold_s, t_filter, self.intake.last_t)
            if why:
                self._emit(t, "fix_rejected", why, "warning")
                continue
            self.q.push(te, kind, fix)

    def _process(self, until: float, final: bool = False) -> None:
        self.rest.update(self.buf, final)
        while True:
            if self.phase == ALIGNING:
                r = self.startup.step(self.buf, self.q, until, final)
                if isinstance(r, Start):
                    self._start(r)
                if r:
                    continue
                return
            lim = until if final else min(until, self.buf.ready_until())
            if len(self.q) and self.q[0].t_s <= lim:
                nxt = self._gnss(lim, final)
                if nxt is Next.WAIT:
                    return
                if nxt is Next.DROP:
                    self.q.pop()
                continue
            self._advance_to(lim)
            return

    def _advance_to(self, t_end: float) -> None:
        """Run the held samples up to t_end (splitting the one that straddles it, unless it is an
        IMU gap: a gap runs whole)."""
        b = self.buf
        if self.phase != NAVIGATING or not len(b):
            return
        n_all = len(b)
        k = int(np.searchsorted(b.t, t_end, side="right"))
        k = min(k, max(b.n_ready, 0)) if b.n_ready < n_all else k
        extra = 0.0
        if k < n_all and np.isfinite(t_end):
            t0 = b.t[k] - b.dt[k]
            if t0 < t_end < b.t[k] and k < b.n_ready and not is_gap(b.dt[k], self.par[L.P_GAP_MIN_S]):
                extra = b.dt[k] * ((t_end - t0) / b.dt[k])
        if k == 0 and extra == 0.0:
            return
        ts = b.t[:k]
        mask = self.out.mask(ts)
        nom, sig = self.filter.propagate(b.samples(), k, extra, mask)
        self.out.add(self.filter.gps_time(ts[mask]), nom, sig)
        n = k + (1 if extra > 0 else 0)
        self._segment_tail(float(b.t[n - 1]), b.rest[:n], b.t)
        if extra > 0:
            b.dt[k] -= extra
            self.filter.t = float(t_end)
        else:
            self.filter.t = float(b.t[k - 1])
        b.consume(k)
        self._events_after(self.filter.t)

    def _gnss(self, lim: float, final: bool) -> Next:
        """Run the queued GNSS events due by ``lim`` through the filter; what to do next."""
        b, F = self.buf, self.filter
        meas = self.q.up_to(lim)[:self.MAX_EVENTS]
        streak = self.book.rej_since if self.book.rej_count >= self.REANCHOR_MIN_GATED else math.nan
        ev = gnss_events(meas, self.pos_scale, streak, self.REANCHOR_AFTER_S, self.vel_var_add)
        n_ready = b.n_ready  # every held sample when final (the rest detector's final pass)
        n_cand = min(len(b), max(n_ready, 0) + 1)
        mask = np.zeros(len(b), dtype=bool)
        mask[:n_cand] = self.out.peek(b.t[:n_cand])
        io = np.zeros(L.N_IO)
        io[[L.IO_LAST_FUSED, L.IO_ZUPT_GNSS_T, L.IO_ZUPT_ON, L.IO_USE_POS, L.IO_GATE3, L.IO_FIX_LOST,
            L.IO_REJ_STREAK]] = (self.book.last_fused_t, self.book.zupt_gnss_t, self.zupt_on, self.use_pos, self.gate3,
                                 self.book.fix_lost, np.isfinite(self.book.rej_since))
        inn = np.zeros((len(meas), L.N_INN))
        nom, sig = F.gnss(b.samples(), n_ready, ev, mask, io, inn)
        b0, n_ev = int(io[L.IO_B0]), int(io[L.IO_N_EV])
        self.out.add(self.filter.gps_time(b.t[:b0][mask[:b0]]), nom, sig)
        if b0 > 0:
            self.out.ran(float(b.t[b0 - 1]))
        if io[L.IO_SEG_RAN] > 0.5:
            s0, s1 = int(io[L.IO_SEG0]), int(io[L.IO_SEG1])
            self._ev.extend(self.announcer.edges(b.rest[:s0], b.t))
            self._segment_tail(float(io[L.IO_SEG_T]), b.rest[s0:s1], b.t[s0:])
        last_fused = self.book.last_fused_t
        self.book.last_fused_t = float(io[L.IO_LAST_FUSED])
        if np.isfinite(io[L.IO_ZUPT_GNSS_T]):
            self.book.zupt_gnss_t = float(io[L.IO_ZUPT_GNSS_T])
        b.consume(b0)
        for m, row, forced in zip(meas[:n_ev], inn[:n_ev], ev.force[:n_ev]):
            self.book.account(m, row, bool(forced), last_fused, self._emit, self._inn, self.gate3)
        self.q.drop(n_ev)
        code = int(io[L.IO_CODE])
        if code == L.BATCH_STOPPED:
            self._events_after(F.t)
        if self.phase != NAVIGATING or not len(self.q):
            return Next.CONTINUE
        return next_step(code, F.t, self.q.head_t(math.inf), final)

    def _segment_tail(self, t_last: float, rest: np.ndarray, t: np.ndarray) -> None:
        """Events after a filter segment: divergence (restart), covariance repair, ZUPT edges."""
        F = self.filter
        if F.diverged():
            self._emit(t_last, "cov_failure", "covariance or state became non-finite: filter restarts alignment",
                       "error")
            F.stats_seen = F.stats.copy()
            self.phase = ALIGNING
            self.startup.reset()
            return
        n_rep = F.new_repairs()
        if n_rep:
            self._emit(t_last, "cov_repaired", f"covariance lost positive definiteness {n_rep} time(s): "
                       "eigenvalues clipped", "warning")
        n_re = F.new_reanchors()
        if n_re:
            self._emit(t_last, "zupt_reanchor", f"at rest the filter refused zero velocity (it had "
                       f"{F.acc[L.A_REANCHOR_DV]:.2f} m/s): velocity re-anchored, position σ grown "
                       f"({n_re} time(s))", "warning")
        self._ev.extend(self.announcer.edges(rest, t))
        if n_rep or n_re:
            F.stats_seen = F.stats.copy()

    def _events_after(self, t: float) -> None:
        if self.phase == NAVIGATING and self.filter.open_installation():
            self._emit(t, "installation", f"heading converged: estimating the {self.filter.inst.names()}")
        if self.zupt_on and self.par[L.P_ZUPT_ON] == 0.0 and t - self.book.zupt_gnss_t > self.FIX_LOST_AFTER_S:
            self.par[L.P_ZUPT_ON] = 1.0  # no GNSS velocity lately: the IMU's rest detector alone decides
        if self.phase == NAVIGATING and np.isfinite(self.book.last_fused_t) and not self.book.fix_lost:
            if t - self.book.last_fused_t > self.FIX_LOST_AFTER_S:
                self.book.fix_lost = True
                self._emit(self.book.last_fused_t + self.FIX_LOST_AFTER_S, "fix_lost",
                           f"no GNSS fix fused for {self.FIX_LOST_AFTER_S:g} s: dead reckoning", "warning")

    def _start(self, st: Start) -> None:
        F, s = self.filter, st.state
        f_b = self.buf.mean_specific_force(s.t_s, LEVER_RATE_WINDOW_S)
        F.start(s, st.P, None if f_b is None else f_b - s.b_a_mps2, from_gnss=st.source != "given initial state")
        F.omega_last = self.startup.omega_last.copy()
        self.phase = NAVIGATING
        self.book.last_fused_t = float(s.t_s)
        self._emit(s.t_s, "aligned" if st.source == "given initial state" else "heading",
                   f"navigating from {st.source}: yaw {math.degrees(s.rpy_rad[2]):.2f}° "
                   f"(σ {math.degrees(math.sqrt(F.P[L.X_YAW, L.X_YAW])):.2f}°)")
        # drop held samples that end before the start time; trim the one straddling it
        b = self.buf
        k = int(np.searchsorted(b.t, F.t, side="right"))
        b.consume(k)
        if len(b) and b.t[0] - b.dt[0] < F.t:
            b.dt[0] = b.t[0] - F.t

    def _collect(self) -> PipelineOutput:
        out = PipelineOutput(self.out.take(), self._inn, sorted(self._ev, key=lambda e: e.t_s))
        self._inn = []
        self._ev.clear()
        return out
