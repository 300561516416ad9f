"""Named offsets of every vector the navigation core passes around, and nothing else.

Integers are what the compiled kernels index with: numba freezes module-level ints as compile-time
constants, so ``nom[N_BG0 + i]`` costs what ``nom[13 + i]`` did. Slices are for Python callers.

Nominal state ``nom`` (16, float64; :mod:`ins.strapdown`): geodetic latitude, longitude (rad),
ellipsoidal height (m), velocity NED (m/s), attitude quaternion q_nb (scalar first, body FRD →
NED), accelerometer bias (m/s², body), gyro bias (rad/s, body).

Error state ``x`` (15; its covariance P, its σ): δr^n (NED metres), δv^n (m/s), φ (rad, the small
rotation with Ĉ_bn = (I − [φ×]) C_bn), δb_a (m/s²), δb_g (rad/s), each *computed minus true*
(Groves 2013 §14.2; KF-GINS' StateID and robot_localization's StateMember name the same blocks).
Optionally augmented (N_X_AUG = 19) by installation states, whose nominal values ride beside the
nominal state in ``aug`` (G_*): the antenna lever arm δl (body FRD, m) and the residual IMU–GNSS
time offset δΔ (s) on top of the profile's. A standalone receiver's slow position error can be
states too (N_X_GNSS = 22, the installation block then present, held where not estimated): δb
(NED, m), a first-order Gauss–Markov process. The kernels size their loops by P's own dimension,
so one compiled kernel serves every size.
"""
from __future__ import annotations

# --- nominal state ------------------------------------------------------------------------------
N_LAT = 0
N_LON = 1
N_H = 2
N_VEL0 = 3  # 3: v_n, v_e, v_d
N_Q0 = 6  # 4: q_nb, scalar first
N_BA0 = 10  # 3
N_BG0 = 13  # 3
N_NOM = 16
N_VEL = slice(N_VEL0, N_VEL0 + 3)
N_Q = slice(N_Q0, N_Q0 + 4)
N_BA = slice(N_BA0, N_BA0 + 3)
N_BG = slice(N_BG0, N_BG0 + 3)
N_POS = slice(N_LAT, N_H + 1)  # lat, lon, h

# --- strapdown memory ``mem`` (float64; :func:`ins.strapdown.mech_step`) ----------------------------
M_DTH_PREV = 0  # 3: the previous step's Δθ (coning)
M_DV_PREV = 3  # 3: the previous step's Δv (sculling)
M_V_PREV = 6  # 3: v^n at the previous step's start (midpoint extrapolation)
M_PREV_OK = 9  # 1 once the previous increments are valid
M_SCRATCH = 10  # 12: the step's quaternions (no allocation in the hot loop)
N_MEM = 22

# --- error state (block starts) -----------------------------------------------------------------
X_POS = 0
X_VEL = 3
X_ATT = 6
X_BA = 9
X_BG = 12
N_X = 15
X_LEVER = 15  # 3: antenna lever-arm error (augmented filter only)
X_DTAU = 18  # 1: residual time-offset error (augmented filter only)
N_X_AUG = 19
X_GNSS = 19  # 3: the receiver's position error, NED (m; receiver-error filter only)
N_X_GNSS = 22
X_YAW = X_ATT + 2  # φ_d: the heading error
S_POS = slice(X_POS, X_POS + 3)
S_VEL = slice(X_VEL, X_VEL + 3)
S_ATT = slice(X_ATT, X_ATT + 3)
S_BA = slice(X_BA, X_BA + 3)
S_BG = slice(X_BG, X_BG + 3)
X_NAMES = (
    "dr_n_m", "dr_e_m", "dr_d_m",
    "dv_n_mps", "dv_e_mps", "dv_d_mps",
    "phi_n_rad", "phi_e_rad", "phi_d_rad",
    "ba_x_mps2", "ba_y_mps2", "ba_z_mps2",
    "bg_x_rps", "bg_y_rps", "bg_z_rps",
)
X_NAMES_AUG = X_NAMES + ("lever_x_m", "lever_y_m", "lever_z_m", "time_offset_s")
X_NAMES_GNSS = X_NAMES_AUG + ("gnss_err_n_m", "gnss_err_e_m", "gnss_err_d_m")

# --- augmented nominal ``aug`` (float64; empty when the filter is not augmented) -------------------
G_LEVER = 0  # 3: antenna lever arm, body FRD (m)
G_DTAU = 3  # 1: residual time offset Δ (s): the total is the profile's time_offset_s + Δ
N_AUG = 4
G_GNSS = 4  # 3: the receiver's position error b, NED (m): its fixes are at the antenna + b
N_AUG_GNSS = 7

# --- kernel parameters ``par`` (float64) ------------------------------------------------------------
P_COV_STEP = 0  # covariance propagation interval (s)
P_TAU_INV_A = 1  # 3: 1/τ of the accelerometer-bias Gauss–Markov process
P_TAU_INV_G = 4  # 3: the gyro's
P_QC = 7  # 12: VRW² (3), ARW² (3), accel-bias driving PSD (3), gyro-bias driving PSD (3)
P_QC_ARW = P_QC + 3
P_QC_BA = P_QC + 6
P_QC_BG = P_QC + 9
P_CONING = 19
P_NHC_ON = 20
P_NHC_SIG_LAT = 21
P_NHC_SIG_VERT = 22
P_NHC_PERIOD = 23
P_NHC_MIN_SPEED = 24
P_ZUPT_ON = 25
P_ZUPT_SIG = 26
P_ZARU_ON = 27
P_ZARU_SIG_FLOOR = 28
P_GATE2 = 29  # χ² gate, 2 dof
P_GATE3 = 30  # χ² gate, 3 dof
P_C_VB = 31  # 9, row-major: body → vehicle frame
P_ZUPT_PERIOD = 40
P_ZUPT_MAX_SPEED = 41  # no ZUPT when the filter's own speed exceeds this (variance-test blind spot)
P_SAMPLING_K = 42  # rate-sampling error: σ of the increment error per sample = k·|Δrate|·dt
P_NHC_PITCH_GRAD = 43  # suspension pitch per longitudinal acceleration (rad per m/s², nose up > 0)
P_ZUPT_ACC_FLOOR = 45  # floor of the horizontal-acceleration bound a ZUPT needs (m/s²)
P_ZUPT_DIVERGED_S = 46  # a rest this long whose ZUPT the filter refuses: the filter diverged (s)
P_ZUPT_ACC_TAU = 47  # time constant of the low-passed horizontal specific force (s)
P_VRW_MAX = 48  # largest accelerometer VRW (m/s/√s), for that bound's noise term
P_GAP_MIN_S = 49  # a sample interval longer than this is an IMU gap (s; 0: no gap handling)
P_GAP_QA = 50  # Brownian-bridge PSD of the specific force over a gap: platform jerk (m²/s⁵)
P_GAP_QW = 51  # … of the body rate: angular acceleration (rad²/s³)
P_NHC_POINT = 52  # 3: the point the NHC holds (rear-axle centre) from the IMU, body FRD (m)
P_QC_DTAU = 55  # random-walk PSD of the time offset (s²/s; augmented filter only)
P_GNSS_TAU_INV = 56  # 1/τ of the receiver's position error (1/s; receiver-error filter only)
P_GNSS_Q = 57  # 3: its driving PSD per NED axis, 2σ²/τ (m²/s)
N_PAR = 60

# --- kernel statistics ``stats`` (int64 counters) ---------------------------------------------------
ST_ZUPT = 0
ST_ZARU = 1
ST_NHC = 2
ST_NHC_REJ = 3
ST_COV_REPAIR = 4
ST_COV_FAIL = 5
ST_ZUPT_REJ = 6
ST_ZUPT_REANCHOR = 7  # velocity re-anchored on a ZUPT the filter had refused at a sustained rest
N_STATS = 8

# --- accumulator ``acc`` (float64): what the sample loop carries between covariance steps ----------
A_DT = 0  # time since the last covariance propagation
A_DV = 1  # 3: Σ Δv (bias-corrected, body) since then
A_DTH = 4  # 3: Σ Δθ since then
A_NHC_T = 7  # time since the last NHC update
A_ZUPT_T = 8
A_ZARU_W = 9  # 3: Σ raw Δθ over the stationary stretch (for ZARU)
A_ZARU_T = 12
A_SAMP_VAR = 13  # 6: accumulated body-axis variance of Δv (3) and Δθ (3) sampling errors
A_PREV = 19  # 6: previous sample's rates (f (3), ω (3)); A_PREV_OK says they are set
A_PREV_OK = 25
A_NHC_AX = 26  # low-passed longitudinal kinematic acceleration (body x, m/s²) for the pitch gradient
A_REST_T = 27  # how long the current rest stretch has lasted (s)
A_FN_LP = 28  # 2: low-passed horizontal specific force in NED (N, E; m/s²)
A_SINCE_POS = 30  # time since the last accepted position update (s)
A_REANCHOR_DV = 31  # velocity disagreement of the last ZUPT re-anchor (m/s)
A_RATE_LP = 32  # 6: raw rates (f (3), ω (3)) low-passed over ins.nav.gap.GAP_END_TAU_S: an IMU gap's start
A_RATE_LP_OK = 38  # 1 once set
A_GAP_VEL = 39  # 1 from an IMU gap until a velocity update is accepted: no ZUPT speed guard, no NHC
N_ACC = 40

# --- smoother recorder rows ``rec`` (float64; :mod:`ins.smoother`) ----------------------------------
R_T = 0  # time of the record (end of the propagation step)
R_UPD = 1  # 1 once a measurement update was applied at this record
R_PHI = 2  # N_X²: Φ from the previous record to this one
R_PM = R_PHI + N_X * N_X  # N_X²: P⁻ (after propagation, before updates)
R_PP = R_PM + N_X * N_X  # N_X²: P⁺ (after updates)
R_NM = R_PP + N_X * N_X  # N_NOM: nominal before updates
R_NP = R_NM + N_NOM  # N_NOM: nominal after updates
R_LEN = R_NP + N_NOM

# --- GNSS event batch in/out ``io`` (float64) --------------------------------------------------------
IO_T = 0  # filter time (in/out)
IO_OMEGA = 1  # 3: bias-corrected body rate of the last sample (lever-arm velocity term), in/out
IO_LAST_FUSED = 4  # time of the last fused position fix (NaN: none), in/out
IO_ZUPT_GNSS_T = 5  # time of the last GNSS velocity (ZUPT permission), in/out
IO_ZUPT_ON = 6  # the profile allows ZUPT (in)
IO_USE_POS = 7  # in
IO_GATE3 = 8  # in
IO_SEEN_FAIL = 9  # covariance failures already reported (in)
IO_SEEN_REPAIR = 10  # covariance repairs already reported (in)
IO_CODE = 11  # out: one of the BATCH_* codes below
IO_N_EV = 12  # out: events taken off the queue
IO_B0 = 13  # out: buffered samples consumed
IO_N_OUT = 14  # out: solution rows written
IO_SEG0 = 15  # out: the last kernel segment: first sample, end (incl. a split sample), time of its
IO_SEG1 = 16  #      last sample, and whether one ran at all
IO_SEG_T = 17
IO_SEG_RAN = 18
IO_FIX_LOST = 19  # in: "no fix fused for a while" already announced (stop at the first fused fix)
IO_REJ_STREAK = 20  # in: position fixes are being gated (stop at the first accepted one)
IO_NZ = 21  # in: samples whose rest flag is final (the batch never runs past them)
IO_F_B = 22  # 3: bias-corrected body specific force of the last samples (time-offset terms), in/out
N_IO = 25
#: IO_CODE values
BATCH_DONE = 0  # every event taken
BATCH_STOPPED = 1  # stopped after advancing, before event IO_N_EV (the caller's event logic)
BATCH_REJECTED = 2  # event IO_N_EV − 1 was gated (processed)
BATCH_WAIT = 3  # stopped before event IO_N_EV without advancing: its samples are not here yet
BATCH_RECOVERED = 4  # event IO_N_EV − 1 ended a loss or a rejection streak (processed)

# --- one GNSS event's innovation row ``inn`` (float64) -------------------------------------------------
INN_DZ = 0  # 3: measured − predicted
INN_S = 3  # 3: diag(H P Hᵀ + R)
INN_NIS = 6
INN_OK = 7  # one of the INN_* outcomes below
N_INN = 8
INN_ACCEPTED = 1.0
INN_GATED = 0.0
INN_NOT_USED = -1.0  # positions not fused (profile), the fix still counts as heard
INN_TOO_OLD = -2.0  # older than the filter time: dropped
INN_NOT_FINITE = -3.0  # non-finite measurement or accuracy: not fused

# --- GNSS event kinds ---------------------------------------------------------------------------------
EV_POS = 0
EV_VEL = 1
