"""The error-state filter: nominal state, covariance and kernel parameters, and the one caller of the
compiled kernels (:mod:`ins.nav.kernels`).

Maths without I/O, as robot_localization's ``FilterBase`` beside its ROS node: it propagates over
IMU samples it is handed and applies the measurement events it is handed, and says what happened
in counters and codes; what that means (events, re-anchoring, restarts) is the navigator's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ins.config import NoiseModel, Profile
from ins.nav import kernels as K
from ins.nav import layout as L
from ins.nav.gap import gap_model
from ins.nav.installation import InstallationPrior, augmented_cov, installation_estimate, opened_cov
from ins.nav.kernel_args import FilterState, GnssEvents, GnssModel, Outputs, Recorder, Samples
from ins.nav.receiver_error import driving_psd, start_block
from ins.stats import chi2_ppf
from ins.earth import dpos_ned_to_dllh
from ins.strapdown import MEM_LEN, gravity_down, nom_to_state, state_to_nom
from ins.types import NavState


def chi2_gate(prob: float, dof: int) -> float:
    """The NIS gate for ``prob`` (0 < prob < 1) and ``dof``; 0 (no gate) otherwise."""
    return float(chi2_ppf(prob, dof)) if 0 < prob < 1 else 0.0


def kernel_parameters(noise: NoiseModel, fp: Profile, mount, mounting_profile: Profile | None,
                      zupt_on: bool) -> np.ndarray:
    """The kernels' parameter vector (layout ``P_*``) from the noise model (the Allan output),
    the filter profile and the mounting (its platform decides NHC, its vehicle section the
    suspension pitch gradient)."""
    g = fp.get
    gate_prob = float(g("gnss.gate_prob", 0.9999))
    qc, tia, tig = K.process_noise_psd(noise)
    par = np.zeros(L.N_PAR)
    par[L.P_COV_STEP] = float(fp.si("propagation.cov_step_s", 0.01))
    par[L.P_TAU_INV_A:L.P_TAU_INV_A + 3] = tia
    par[L.P_TAU_INV_G:L.P_TAU_INV_G + 3] = tig
    par[L.P_QC:L.P_QC + 12] = qc
    par[L.P_CONING] = 1.0 if g("propagation.coning_sculling", True) else 0.0
    par[L.P_NHC_ON] = 1.0 if (bool(g("nhc.enabled", True)) and mount.platform == "wheeled") else 0.0
    par[L.P_NHC_SIG_LAT] = float(fp.si("nhc.lateral_sigma_mps", 0.1))
    par[L.P_NHC_SIG_VERT] = float(fp.si("nhc.vertical_sigma_mps", 0.1))
    par[L.P_NHC_PERIOD] = 1.0 / max(float(fp.si("nhc.rate_hz", 10.0)), 1e-3)
    par[L.P_NHC_MIN_SPEED] = float(fp.si("nhc.min_speed_mps", 1.0))
    mp = mounting_profile
    par[L.P_NHC_PITCH_GRAD] = float(mp.si("vehicle.pitch_gradient_deg_per_mps2", 0.0)) if mp else 0.0
    # the point the NHC holds (rear-axle centre) from the IMU; 0: the constraint at the IMU
    par[L.P_NHC_POINT:L.P_NHC_POINT + 3] = np.asarray(mp.get("vehicle.nhc_point_b_m", [0.0, 0.0, 0.0]) if mp else [0.0] * 3,
                                                      dtype=float)
    par[L.P_ZUPT_ON] = 1.0 if zupt_on else 0.0
    par[L.P_ZUPT_SIG] = float(fp.si("zupt.sigma_mps", 0.02))
    par[L.P_ZUPT_PERIOD] = 0.1
    par[L.P_ZUPT_MAX_SPEED] = float(fp.si("zupt.max_speed_mps", 1.0))
    par[L.P_SAMPLING_K] = float(fp.si("propagation.rate_sampling_noise_ratio", 0.0))
    par[L.P_ZARU_ON] = 1.0 if (zupt_on and g("zupt.zaru", True)) else 0.0
    par[L.P_ZARU_SIG_FLOOR] = math.radians(float(g("zupt.zaru_sigma_floor_dps", 0.005)))
    par[L.P_GATE2] = chi2_gate(gate_prob, 2)
    par[L.P_GATE3] = chi2_gate(gate_prob, 3)
    par[L.P_C_VB:L.P_C_VB + 9] = np.asarray(mount.C_v_b, dtype=float).ravel()
    window_s = float(fp.si("zupt.window_s", 0.5))
    par[L.P_ZUPT_ACC_TAU] = window_s
    par[L.P_ZUPT_ACC_FLOOR] = float(fp.si("zupt.max_horizontal_accel_floor_mps2", 0.1))
    par[L.P_ZUPT_DIVERGED_S] = float(fp.si("zupt.diverged_after_s", 2.0))
    par[L.P_VRW_MAX] = float(np.max(noise.accel_vrw_mps_sqrt_s))
    gm = gap_model(fp)
    par[L.P_GAP_MIN_S] = 0.0  # no gap handling: the navigator sets it from the stream's nominal interval
    par[L.P_GAP_QA] = gm.q_a_m2ps5
    par[L.P_GAP_QW] = gm.q_w_rad2ps3
    return par


@dataclass
class ErrorStateFilter:
    """Nominal state ``nom`` (layout ``N_*``), covariance ``P`` (``X_*``), strapdown memory,
    the sample accumulator, the kernel parameters and counters; an optional smoother recorder.
    With an installation prior that estimates something (``inst.on``) the filter is augmented:
    P is N_X_AUG square and ``aug`` holds the installation states (:mod:`ins.nav.installation`);
    with ``rx_tau_s`` > 0 it also estimates the receiver's position error (N_X_GNSS square,
    :mod:`ins.nav.receiver_error`; ``inst`` then required, held where it estimates nothing)."""
    par: np.ndarray
    lever_b_m: np.ndarray
    floors: np.ndarray  # (2, 3): σ floors of position (m) and velocity (m/s), NED
    record: bool = False
    inst: InstallationPrior | None = None
    nom: np.ndarray = field(default_factory=lambda: np.zeros(L.N_NOM))
    mem: np.ndarray = field(default_factory=lambda: np.zeros(MEM_LEN))
    P: np.ndarray = field(default_factory=lambda: np.zeros((L.N_X, L.N_X)))
    acc: np.ndarray = field(default_factory=lambda: np.zeros(L.N_ACC))
    stats: np.ndarray = field(default_factory=lambda: np.zeros(L.N_STATS, dtype=np.int64))
    stats_seen: np.ndarray = field(default_factory=lambda: np.zeros(L.N_STATS, dtype=np.int64))
    rec: np.ndarray = field(default_factory=lambda: np.empty((0, L.R_LEN)))
    rec_n: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype=np.int64))  # 0: recorder off
    t: float = math.nan  # time of the nominal state
    omega_last: np.ndarray = field(default_factory=lambda: np.zeros(3))  # bias-corrected body rate
    #: bias-corrected body specific force of the last samples (the GNSS models' acceleration)
    f_last: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.80665]))
    aug: np.ndarray = field(default_factory=lambda: np.empty(0))  # installation states (G_*)
    inst_open: bool = False  # the installation states are being estimated (opened, :meth:`open_installation`)
    rx_tau_s: float = 0.0  # > 0: the receiver's position error as states, correlation time (s)
    #: the receiver's correlated variance per NED axis (m²), the error states' stationary σ²
    rx_corr_var: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        if self.augmented:
            if self.record:
                raise ValueError("the smoother keeps the 15-state filter: estimate the installation with "
                                 "ins-calibrate and the receiver error by inflation, or navigate without smoothing")
            # a held offset stays held: no walk
            self.par[L.P_QC_DTAU] = self.inst.dtau_walk_s2ps if self.inst.time_offset else 0.0
            self.aug = np.zeros(L.N_AUG_GNSS if self.rx_tau_s > 0.0 else L.N_AUG)
            self.aug[:L.N_AUG] = self.inst.aug0()
            if self.rx_tau_s > 0.0:
                self.par[L.P_GNSS_TAU_INV] = 1.0 / self.rx_tau_s

    @property
    def augmented(self) -> bool:
        return self.inst is not None and (self.inst.on or self.rx_tau_s > 0.0)

    @property
    def estimates_installation(self) -> bool:
        return self.inst is not None and self.inst.on

    @property
    def n_states(self) -> int:
        """The error state's size: N_X, N_X_AUG (installation) or N_X_GNSS (receiver error)."""
        return L.N_X_GNSS if self.rx_tau_s > 0.0 else L.N_X_AUG if self.augmented else L.N_X

    def set_receiver_error(self, corr_var_m2: np.ndarray) -> None:
        """The receiver's correlated variance per NED axis (m², from its latest fix): the error
        states' stationary σ², their driving PSD 2σ²/τ."""
        self.rx_corr_var = np.asarray(corr_var_m2, dtype=float).copy()
        self.par[L.P_GNSS_Q:L.P_GNSS_Q + 3] = driving_psd(self.rx_corr_var, self.rx_tau_s)

    def start(self, s: NavState, P: np.ndarray, f_b_mps2=None, from_gnss: bool = False) -> None:
        """Start from a state and its covariance (the recorder's first row: Φ = I, marked updated
        so nothing merges into it); ``f_b_mps2`` the bias-corrected body specific force there (None:
        at rest), the GNSS models' acceleration until samples run. The augmented filter keeps what
        it learnt of the installation across a restart (its block of P) and correlates the start's
        errors with it (:func:`ins.nav.installation.augmented_cov`); a start ``from_gnss`` (position
        and velocity of a fix at the start time) is moved to the filter's time by the time offset
        learnt so far (p + vΔ, v + aΔ) and to the lever arm learnt so far (it was placed with the
        profile's l₀: p − Ĉ(l̂ − l₀))."""
        self.nom = state_to_nom(s)
        self.mem = np.zeros(MEM_LEN)
        self.acc = np.zeros(L.N_ACC)
        C = np.asarray(s.C_bn)
        self.f_last = (C.T @ -self._gravity_n(s.lat_rad, s.h_m) if f_b_mps2 is None
                       else np.asarray(f_b_mps2, dtype=float).copy())
        if self.augmented:
            restart = self.P.shape[0] == self.n_states and math.isfinite(self.t)
            # held (variance 0) until the heading has converged (open_installation)
            P_inst = self.P[L.N_X:L.N_X_AUG, L.N_X:L.N_X_AUG] if restart else np.zeros((L.N_AUG, L.N_AUG))
            a_n = self._kinematic_accel_n(C, s.lat_rad, s.h_m)
            dtau = float(self.aug[L.G_DTAU])
            dl = self.aug[L.G_LEVER:L.G_LEVER + 3] - self.inst.lever_b_m
            if from_gnss and (dtau != 0.0 or np.any(dl != 0.0)):
                dr = s.v_ned_mps * dtau - C @ dl
                self.nom[L.N_POS] += dpos_ned_to_dllh(self.nom[L.N_LAT], self.nom[L.N_H], dr)
                self.nom[L.N_VEL] += a_n * dtau
            Pa = augmented_cov(P, P_inst, C, s.v_ned_mps, a_n)
            if self.rx_tau_s > 0.0:
                Pg = np.zeros((L.N_X_GNSS, L.N_X_GNSS))
                Pg[:L.N_X_AUG, :L.N_X_AUG] = Pa
                if restart and not from_gnss:  # kept across a restart the fixes did not place
                    Pg[L.X_GNSS:, L.X_GNSS:] = self.P[L.X_GNSS:, L.X_GNSS:]
                else:
                    self.aug[L.G_GNSS:L.G_GNSS + 3] = 0.0
                    Pg = start_block(Pg, self.rx_corr_var, from_gnss)
                Pa = Pg
            self.P = Pa
        else:
            self.P = np.array(P, dtype=float)
        self.t = float(s.t_s)
        if self.record:
            self.rec = np.empty((1024, L.R_LEN))
            r = self.rec[0]
            r[L.R_T], r[L.R_UPD] = self.t, 1.0
            r[L.R_PHI:L.R_PHI + L.N_X ** 2] = np.eye(L.N_X).ravel()
            r[L.R_PM:L.R_PM + L.N_X ** 2] = self.P.ravel()
            r[L.R_PP:L.R_PP + L.N_X ** 2] = self.P.ravel()
            r[L.R_NM:L.R_NM + L.N_NOM] = self.nom
            r[L.R_NP:L.R_NP + L.N_NOM] = self.nom
            self.rec_n[0] = 1

    def state(self) -> NavState:
        return nom_to_state(self.t, self.nom, self.P)

    def gps_time(self, t: np.ndarray) -> np.ndarray:
        """Solution stamps: the filter's time, plus the residual time offset the augmented filter
        has learnt (its state at time t is the vehicle's at GPS time t + Δ)."""
        return t + self.aug[L.G_DTAU] if self.augmented and self.aug[L.G_DTAU] != 0.0 else t

    def open_installation(self) -> bool:
        """Start estimating the installation states once the heading's σ is below the prior's
        threshold; True when they opened now. Held until then: while the heading is still tens of
        degrees uncertain, the antenna's Ĉ_bn l and the attitude corrections are not linear in
        each other (the lever-arm Jacobian is taken at l̂), and a 1 m prior on l swings by metres
        on a single heading correction (seen on simulated starts at walking speed)."""
        if not self.estimates_installation or self.inst_open or self.P.shape[0] != self.n_states:
            return False
        if math.sqrt(max(self.P[L.X_YAW, L.X_YAW], 0.0)) > self.inst.open_yaw_sigma_rad:
            return False
        C = nom_to_state(self.t, self.nom).C_bn
        opened_cov(self.P, self.inst.P0(), C, self.nom[L.N_VEL],
                   self._kinematic_accel_n(C, self.nom[L.N_LAT], self.nom[L.N_H]))
        self.inst_open = True
        return True

    @staticmethod
    def _gravity_n(lat_rad: float, h_m: float) -> np.ndarray:
        return np.array([0.0, 0.0, gravity_down(lat_rad, h_m)])

    def _kinematic_accel_n(self, C_bn: np.ndarray, lat_rad: float, h_m: float) -> np.ndarray:
        """a^n = C_bn f + g^n from the last samples' specific force (what the kernels' GNSS
        models form from the same mean)."""
        return C_bn @ self.f_last + self._gravity_n(lat_rad, h_m)

    def installation(self, time_offset0_s: float):
        """The installation states with their σ (:class:`ins.nav.installation.InstallationEstimate`;
        ``time_offset0_s`` the profile's offset the residual adds to), or None unless augmented."""
        if not self.estimates_installation or self.P.shape[0] != self.n_states:
            return None
        return installation_estimate(self.aug, self.P, time_offset0_s, self.inst.dtau_sigma_s)

    @property
    def coning(self) -> bool:
        return bool(self.par[L.P_CONING] > 0.5)

    def _state(self) -> FilterState:
        """The arrays the kernels update in place, as they take them (built per call: ``start``
        rebinds them)."""
        return FilterState(self.nom, self.mem, self.P, self.acc, self.aug)

    def _recorder(self) -> Recorder:
        return Recorder(self.rec, self.rec_n)

    def _reserve(self, rows: int) -> None:
        if self.rec_n[0] >= 1 and len(self.rec) - self.rec_n[0] < rows + 4:
            self.rec = np.vstack([self.rec, np.empty((max(len(self.rec), rows + 64), L.R_LEN))])

    def propagate(self, s: Samples, k: int, extra_dt: float, out_mask: np.ndarray):
        """Samples 0…k−1, then the first ``extra_dt`` s of sample k (a split at a measurement time).
        Returns the (nominal, σ) rows of the samples ``out_mask`` selects."""
        n_out = int(np.count_nonzero(out_mask[:k]))
        out_nom = np.empty((max(n_out, 1), L.N_NOM))
        out_sig = np.empty((max(n_out, 1), L.N_X))
        self._reserve(k + 1)
        K.filter_loop_rates(self._state(), s, Outputs(out_mask, out_nom, out_sig), k, extra_dt, self.par,
                            self.stats, self._recorder())
        if k > 0 or extra_dt > 0:
            last = k if extra_dt > 0 else k - 1
            self.omega_last = s.omega_b_rps[last] - self.nom[L.N_BG]
            self.f_last = s.f_b_mps2[last] - self.nom[L.N_BA]
        return out_nom[:n_out], out_sig[:n_out]

    def gnss(self, s: Samples, n_ready: int, ev: GnssEvents, out_mask: np.ndarray, io: np.ndarray,
             inn: np.ndarray):
        """Advance through the samples and apply the events (:func:`ins.nav.kernels.gnss_batch`);
        ``io`` (layout ``IO_*``) carries the caller's event state in and the outcome out. Returns
        the (nominal, σ) rows written."""
        n_rows = max(int(np.count_nonzero(out_mask)), 1)
        out_nom = np.empty((n_rows, L.N_NOM))
        out_sig = np.empty((n_rows, L.N_X))
        self._reserve(n_ready + 2 * len(ev.t_s) + 60)
        io[L.IO_T] = self.t
        io[L.IO_OMEGA:L.IO_OMEGA + 3] = self.omega_last
        io[L.IO_F_B:L.IO_F_B + 3] = self.f_last
        io[L.IO_SEEN_FAIL] = self.stats_seen[L.ST_COV_FAIL]
        io[L.IO_SEEN_REPAIR] = self.stats_seen[L.ST_COV_REPAIR]
        io[L.IO_NZ] = n_ready
        K.gnss_batch(self._state(), s, Outputs(out_mask, out_nom, out_sig), self._recorder(), ev,
                     GnssModel(self.lever_b_m, self.floors), self.par, self.stats, io, inn)
        self.t = float(io[L.IO_T])
        self.omega_last = io[L.IO_OMEGA:L.IO_OMEGA + 3].copy()
        self.f_last = io[L.IO_F_B:L.IO_F_B + 3].copy()
        n_out = int(io[L.IO_N_OUT])
        return out_nom[:n_out], out_sig[:n_out]

    def diverged(self) -> bool:
        """Non-finite state or a covariance that could not be repaired since last looked."""
        return (not math.isfinite(float(self.nom.sum()))
                or self.stats[L.ST_COV_FAIL] > self.stats_seen[L.ST_COV_FAIL])

    def new_reanchors(self) -> int:
        """ZUPT re-anchors since last looked (the last one's velocity disagreement: ``acc``)."""
        return int(self.stats[L.ST_ZUPT_REANCHOR] - self.stats_seen[L.ST_ZUPT_REANCHOR])

    def new_repairs(self) -> int:
        return int(self.stats[L.ST_COV_REPAIR] - self.stats_seen[L.ST_COV_REPAIR])
