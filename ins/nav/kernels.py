"""15-state error-state (indirect) Kalman filter: error model, process noise, update, feedback.

Error state x = [δr^n (m), δv^n (m/s), φ (rad), δb_a (m/s²), δb_g (rad/s)] (order of
:mod:`ins.states`), every error defined as *computed minus true*. The attitude error φ is the
small rotation with Ĉ_bn = (I − [φ×]) C_bn (Groves 2013 §14.2; Shin 2005 eq. 2.63, phi-angle form).

Continuous-time error dynamics (Groves eqs. 14.63–14.71 specialised to NED with the small
Schuler-period position couplings dropped, which MEMS-grade sensors cannot see):

    δṙ = δv
    δv̇ = [f^n×] φ − (2ω_ie + ω_en)×δv − C_bn δb_a + (2g/R)·e_d e_dᵀ δr + C_bn w_a
    φ̇  = −ω_in×φ + C_bn δb_g − C_bn w_g
    δḃ_a = −δb_a/τ_a + w_ba,   δḃ_g = −δb_g/τ_g + w_bg

w_a, w_g are white with PSDs VRW², ARW² (per axis, from the IMU profile's [noise]); the biases are
first-order Gauss–Markov with steady σ = bias instability B and correlation time τ (driving PSD
2B²/τ), plus a random walk K² when the profile gives K; τ = 0 means a pure random walk.

Discretization (second order): Φ = I + FΔt + ½(FΔt)², Q_d = ½(Φ Q_c Φᵀ + Q_c)Δt (trapezoid,
Groves eq. 3.46 family); accurate while ‖F‖Δt ≪ 1, which holds for Δt ≤ 0.1 s.

Measurement updates take δz = ŷ − z (predicted minus measured) = H x + v; the Joseph form
P⁺ = (I−KH)P(I−KH)ᵀ + KRKᵀ keeps P symmetric positive definite in floating point; the NIS
δzᵀS⁻¹δz is gated against a χ² quantile. After each accepted update the estimate is fed back into
the nominal state (closed loop) and x is reset to zero.

The compiled kernels of the navigation core; :class:`ins.nav.filter.ErrorStateFilter` is their one
caller. Every vector they touch is indexed through :mod:`ins.nav.layout`, every aid's (δz, H, R)
comes from :mod:`ins.nav.aids`. The sample loop and the GNSS batch take their arrays in the named
groups of :mod:`ins.nav.kernel_args` (``st``: FilterState, ``s``: Samples, ``out``: Outputs,
``rec``: Recorder, ``ev``: GnssEvents, ``work``: Scratch).

Flags and counts that callers pass as constants are float64 (``zflag``, ``force``, ``n_gain``)
or start from ``np.int64(0)``: numba types a constant bool or int argument as a literal and
compiles a separate copy of the callee (and of everything inlined into it) for each literal
value, which had the sample step, the update and the batch advance compiled two and three times
over on a first run.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ins.config import NoiseModel
from ins.earth import OMEGA_IE_RPS
from ins.nav.aids import LEVER_RATE_WINDOW_S, gnss_model, nhc_model, zaru_model, zupt_model
from ins.nav.gap import GAP_END_TAU_S, GAP_SUBSTEP_S, inflate_gap, is_gap
from ins.nav.kernel_args import FilterState, Outputs, Recorder, Samples, Scratch
from ins.nav.layout import *  # noqa: F403  (the named offsets are this module's vocabulary)
from ins.strapdown import gravity_down, mech_step, omega_in3, quat_dcm, quat_mul, radii_nb, rotvec_quat

#: time constant of the longitudinal-acceleration low-pass (s) for the NHC's suspension pitch: the
#: body-pitch mode of a car on its suspension is ~1–2 Hz
NHC_AX_TAU_S = 0.5
#: records merge while no update happens, up to this span (s)
R_MERGE_S = 1.0


def process_noise_psd(noise: NoiseModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q_c (12,), 1/τ_a (3,), 1/τ_g (3,)) from the noise model, SI.

    q_c = [VRW², ARW², 2B_a²/τ_a + K_a², 2B_g²/τ_g + K_g²]; an axis with τ = 0 (or B = 0) has a
    random-walk bias driven by K² alone (1/τ = 0).
    """
    def drive(B, tau, K):
        tau = np.asarray(tau, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            gm = np.where(tau > 0, 2.0 * np.asarray(B) ** 2 / np.where(tau > 0, tau, 1.0), 0.0)
            tinv = np.where(tau > 0, 1.0 / np.where(tau > 0, tau, 1.0), 0.0)
        return gm + np.asarray(K) ** 2, tinv

    qa, tia = drive(noise.accel_bi_mps2, noise.accel_bias_tau_s, noise.accel_rrw_mps2_sqrt_s)
    qg, tig = drive(noise.gyro_bi_rps, noise.gyro_bias_tau_s, noise.gyro_rrw_rps_sqrt_s)
    qc = np.concatenate([noise.accel_vrw_mps_sqrt_s ** 2, noise.gyro_arw_rad_sqrt_s ** 2, qa, qg])
    return qc, tia, tig


@njit(nogil=True, cache=True, inline="always")
def _speed(nom):
    return math.sqrt(nom[N_VEL0] ** 2 + nom[N_VEL0 + 1] ** 2 + nom[N_VEL0 + 2] ** 2)


@njit(nogil=True, cache=True)
def error_model(nom, C, f_b, par, F, Qc):
    """Fill F (n,n) and the continuous process-noise matrix G Q Gᵀ (n,n) at the nominal state.

    ``f_b`` is the mean bias-corrected specific force (body, m/s²) over the step. In the augmented
    filter (n = N_X_AUG) the lever arm is a random constant (no dynamics, no noise) and the time
    offset a random walk of PSD ``P_QC_DTAU`` (a serial link's latency wanders slowly). In the
    receiver-error filter (n = N_X_GNSS) the receiver's position error is a first-order
    Gauss–Markov process per NED axis: ḃ = −b/τ + w, PSD ``P_GNSS_Q`` = 2σ²/τ (stationary σ²).
    """
    lat = nom[N_LAT]
    h = nom[N_H]
    vn, ve, vd = nom[N_VEL0], nom[N_VEL0 + 1], nom[N_VEL0 + 2]
    F[:, :] = 0.0
    Qc[:, :] = 0.0
    w = omega_in3(lat, h, vn, ve)
    wie0 = OMEGA_IE_RPS * math.cos(lat)
    wie2 = -OMEGA_IE_RPS * math.sin(lat)
    # 2ω_ie + ω_en = ω_in + ω_ie
    c0, c1, c2 = w[0] + wie0, w[1], w[2] + wie2
    fn0 = C[0, 0] * f_b[0] + C[0, 1] * f_b[1] + C[0, 2] * f_b[2]
    fn1 = C[1, 0] * f_b[0] + C[1, 1] * f_b[1] + C[1, 2] * f_b[2]
    fn2 = C[2, 0] * f_b[0] + C[2, 1] * f_b[1] + C[2, 2] * f_b[2]
    RN, RE = radii_nb(lat)
    g = gravity_down(lat, h)
    p, v, a = X_POS, X_VEL, X_ATT
    for i in range(3):
        F[p + i, v + i] = 1.0
    F[v + 2, p + 2] = 2.0 * g / (math.sqrt(RN * RE) + h)
    # −[c×]
    F[v, v + 1] = c2
    F[v, v + 2] = -c1
    F[v + 1, v] = -c2
    F[v + 1, v + 2] = c0
    F[v + 2, v] = c1
    F[v + 2, v + 1] = -c0
    # [f^n×]
    F[v, a + 1] = -fn2
    F[v, a + 2] = fn1
    F[v + 1, a] = fn2
    F[v + 1, a + 2] = -fn0
    F[v + 2, a] = -fn1
    F[v + 2, a + 1] = fn0
    # −[ω_in×]
    F[a, a + 1] = w[2]
    F[a, a + 2] = -w[1]
    F[a + 1, a] = -w[2]
    F[a + 1, a + 2] = w[0]
    F[a + 2, a] = w[1]
    F[a + 2, a + 1] = -w[0]
    for i in range(3):
        for j in range(3):
            F[v + i, X_BA + j] = -C[i, j]
            F[a + i, X_BG + j] = C[i, j]
        F[X_BA + i, X_BA + i] = -par[P_TAU_INV_A + i]
        F[X_BG + i, X_BG + i] = -par[P_TAU_INV_G + i]
    # C diag(q) Cᵀ for the white accelerometer and gyro noise
    for i in range(3):
        for j in range(3):
            sa = 0.0
            sg = 0.0
            for k in range(3):
                sa += C[i, k] * par[P_QC + k] * C[j, k]
                sg += C[i, k] * par[P_QC_ARW + k] * C[j, k]
            Qc[v + i, v + j] = sa
            Qc[a + i, a + j] = sg
        Qc[X_BA + i, X_BA + i] = par[P_QC_BA + i]
        Qc[X_BG + i, X_BG + i] = par[P_QC_BG + i]
    if F.shape[0] > N_X:
        Qc[X_DTAU, X_DTAU] = par[P_QC_DTAU]
    if F.shape[0] > N_X_AUG:
        for i in range(3):
            F[X_GNSS + i, X_GNSS + i] = -par[P_GNSS_TAU_INV]
            Qc[X_GNSS + i, X_GNSS + i] = par[P_GNSS_Q + i]


@njit(nogil=True, cache=True)
def _sparse_mm(A, B, out):
    """out = A @ B for n×n matrices, skipping the zeros of A (Φ and F are ~35 % dense)."""
    n = A.shape[0]
    m = B.shape[1]
    for i in range(n):
        for k in range(m):
            out[i, k] = 0.0
        for j in range(n):
            a = A[i, j]
            if a != 0.0:
                for k in range(m):
                    out[i, k] += a * B[j, k]


@njit(nogil=True, cache=True)
def propagate_cov(P, nom, C, f_b, dt, par, F, Qc, Phi, W1, W2):
    """P ← Φ P Φᵀ + Q_d over dt; W1, W2 are n×n scratch, Φ is left in ``Phi`` (the smoother's).

    Φ = I + FΔt + ½(FΔt)² (second order). Q_d = Q_cΔt + ½(F Q_c + Q_c Fᵀ)Δt², the second-order
    expansion of the exact (van Loan) discretization: the same order as the trapezoid
    ½(Φ Q_c Φᵀ + Q_c)Δt, without its two full products. Φ P Φᵀ = Φ (Φ P)ᵀ because P is symmetric,
    so both products run over Φ's non-zeros (90 of 225) with contiguous inner loops. This step is
    most of the compiled loop's cost (docs/navigation.md).
    """
    n = P.shape[0]
    error_model(nom, C, f_b, par, F, Qc)
    for i in range(n):
        for j in range(n):
            F[i, j] *= dt
    _sparse_mm(F, F, W1)
    for i in range(n):
        for j in range(n):
            Phi[i, j] = F[i, j] + 0.5 * W1[i, j]
        Phi[i, i] += 1.0
    # W2 = (FΔt) Q_c
    _sparse_mm(F, Qc, W2)
    # P ← Φ (Φ P)ᵀ
    _sparse_mm(Phi, P, W1)
    for i in range(n):
        for j in range(i + 1, n):
            t = W1[i, j]
            W1[i, j] = W1[j, i]
            W1[j, i] = t
    _sparse_mm(Phi, W1, P)
    for i in range(n):
        for j in range(i, n):
            q = dt * Qc[i, j] + 0.5 * dt * (W2[i, j] + W2[j, i])
            a = 0.5 * (P[i, j] + P[j, i]) + q
            P[i, j] = a
            P[j, i] = a


@njit(nogil=True, cache=True)
def check_repair_cov(P, stats) -> bool:
    """Symmetrize P; if a diagonal is ≤ 0 or anything is non-finite, repair it (eigenvalue clip)
    and count it. Returns False when P cannot be repaired (non-finite). An installation state of
    the augmented filter may have variance exactly 0: it is held at its nominal value."""
    n = P.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            a = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = a
            P[j, i] = a
    ok = True
    for i in range(n):
        d = P[i, i]
        if not (d > 0.0 or (i >= N_X and d == 0.0)) or not math.isfinite(d):
            ok = False
            break
    if ok:
        return True
    for i in range(n):
        for j in range(n):
            if not math.isfinite(P[i, j]):
                stats[ST_COV_FAIL] += 1
                return False
    wv, V = np.linalg.eigh(P)
    for i in range(n):
        if wv[i] < 1e-18:
            wv[i] = 1e-18
    P[:, :] = (V * wv) @ V.T
    stats[ST_COV_REPAIR] += 1
    return True


@njit(nogil=True, cache=True)
def inject(nom, dx, aug=None):
    """Closed-loop feedback of the error estimate dx (computed − true) into the nominal state and,
    in the augmented filter, into the installation states ``aug`` (layout ``G_*``)."""
    if aug is not None:
        for i in range(dx.shape[0] - N_X):
            aug[i] -= dx[N_X + i]
    lat = nom[N_LAT]
    h = nom[N_H]
    RN, RE = radii_nb(lat)
    nom[N_LAT] = lat - dx[X_POS] / (RN + h)
    nom[N_LON] = nom[N_LON] - dx[X_POS + 1] / ((RE + h) * math.cos(lat))
    nom[N_H] = h + dx[X_POS + 2]
    for i in range(3):
        nom[N_VEL0 + i] -= dx[X_VEL + i]
        nom[N_BA0 + i] -= dx[X_BA + i]
        nom[N_BG0 + i] -= dx[X_BG + i]
    # C_true = exp([φ×]) Ĉ: left-multiply q_nb by the navigation-frame rotation φ
    qe = np.empty(4)
    rotvec_quat(dx[X_ATT], dx[X_ATT + 1], dx[X_ATT + 2], qe)
    q = nom[N_Q0:N_Q0 + 4].copy()
    out = np.empty(4)
    quat_mul(qe, q, out)
    nrm = math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    s = 1.0 / nrm if out[0] >= 0 else -1.0 / nrm
    for i in range(4):
        nom[N_Q0 + i] = out[i] * s


@njit(nogil=True, cache=True)
def _inv_small(S, out):
    """Inverse of an m×m SPD matrix (m ≤ 6) by Gauss–Jordan with partial pivoting; False if singular."""
    m = S.shape[0]
    A = S.copy()
    for i in range(m):
        for j in range(m):
            out[i, j] = 1.0 if i == j else 0.0
    for c in range(m):
        p = c
        for r in range(c + 1, m):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if not (abs(A[p, c]) > 0.0):
            return False
        if p != c:
            for j in range(m):
                A[c, j], A[p, j] = A[p, j], A[c, j]
                out[c, j], out[p, j] = out[p, j], out[c, j]
        d = 1.0 / A[c, c]
        for j in range(m):
            A[c, j] *= d
            out[c, j] *= d
        for r in range(m):
            if r != c:
                f = A[r, c]
                if f != 0.0:
                    for j in range(m):
                        A[r, j] -= f * A[c, j]
                        out[r, j] -= f * out[c, j]
    return True


@njit(nogil=True, cache=True)
def kf_update(nom, P, dz, H, R, gate, force, aug=None, n_gain=0.0):
    """Joseph-form update with δz = ŷ − z. Returns (nis, accepted).

    ``gate`` ≤ 0 disables gating; ``force`` (> 0.5, or True) accepts regardless (used to recover
    after many consecutive rejections). An accepted update is fed back into ``nom`` (and the
    augmented filter's installation states ``aug``) at once. ``n_gain`` > 0: only the first n_gain states
    take a gain, the rest are considered (Schmidt–Kalman: their uncertainty in S and in P's cross
    terms, their estimates untouched; the Joseph form holds for any gain). Explicit loops (no
    BLAS): for m ≤ 3 rows this is ~10× faster than small-matrix BLAS calls. The state dimension
    is P's.
    """
    m = dz.shape[0]
    n = P.shape[0]
    PHt = np.zeros((n, m))
    for i in range(n):
        for j in range(n):
            pij = P[i, j]
            for r in range(m):
                h = H[r, j]
                if h != 0.0:
                    PHt[i, r] += pij * h
    S = np.empty((m, m))
    for a in range(m):
        for b in range(m):
            acc = R[a, b]
            for j in range(n):
                h = H[a, j]
                if h != 0.0:
                    acc += h * PHt[j, b]
            S[a, b] = acc
    Sinv = np.empty((m, m))
    if not _inv_small(S, Sinv):
        return math.inf, False
    nis = 0.0
    for a in range(m):
        for b in range(m):
            nis += dz[a] * Sinv[a, b] * dz[b]
    if not math.isfinite(nis):
        return nis, False
    if gate > 0.0 and nis > gate and not force > 0.5:
        return nis, False
    K = np.zeros((n, m))
    for i in range(n):
        for b in range(m):
            acc = 0.0
            for a in range(m):
                acc += PHt[i, a] * Sinv[a, b]
            K[i, b] = acc
    if 0 < n_gain < n:
        for i in range(int(n_gain), n):
            for b in range(m):
                K[i, b] = 0.0
    dx = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for a in range(m):
            acc += K[i, a] * dz[a]
        dx[i] = acc
    # Joseph, P = (I−KH) P (I−KH)ᵀ + K R Kᵀ, evaluated in its rank-m form (the same algebra, O(n²m)
    # instead of O(n³); m ≤ 3 here): A = (I−KH)P = P − K(PHᵀ)ᵀ, then
    # P⁺ = A − (AHᵀ)Kᵀ + (KR)Kᵀ; P⁺ is symmetric, so only i ≤ k is computed and mirrored.
    A = np.empty((n, n))
    for i in range(n):
        for k in range(n):
            acc = P[i, k]
            for a in range(m):
                acc -= K[i, a] * PHt[k, a]
            A[i, k] = acc
    AHt = np.zeros((n, m))
    KR = np.zeros((n, m))
    for a in range(m):
        for j in range(n):
            h = H[a, j]
            if h != 0.0:
                for i in range(n):
                    AHt[i, a] += A[i, j] * h
        for i in range(n):
            acc = 0.0
            for b in range(m):
                acc += K[i, b] * R[b, a]
            KR[i, a] = acc
    for i in range(n):
        for k in range(i, n):
            acc = A[i, k]
            for a in range(m):
                acc += (KR[i, a] - AHt[i, a]) * K[k, a]
            P[i, k] = acc
            P[k, i] = acc
    inject(nom, dx, aug)
    return nis, True


@njit(nogil=True, cache=True)
def _nhc_update(nom, P, C, par, stats, ax, w, w_var, aug):
    """The non-holonomic constraint (:func:`ins.nav.aids.nhc_model`) through the gated update;
    ``w`` the bias-corrected body rate (rad/s) and ``w_var`` its per-axis noise variance."""
    dz = np.empty(2)
    H = np.empty((2, P.shape[0]))
    R = np.empty((2, 2))
    nhc_model(nom, C, par, ax, w, w_var, dz, H, R)
    nis, ok = kf_update(nom, P, dz, H, R, par[P_GATE2], 0.0, aug, 0.0)
    if ok:
        stats[ST_NHC] += 1
    else:
        stats[ST_NHC_REJ] += 1


@njit(nogil=True, cache=True)
def _zupt_precondition(P, acc, par) -> bool:
    """A ZUPT needs no sustained horizontal acceleration: at rest the low-passed horizontal
    specific force is only g·(tilt error) + accelerometer bias + noise; 3σ of that from the
    filter's own covariance, with a floor, bounds it. A car still braking into its stop
    (0.5–3 m/s²) fails it, a standing one passes. (That the rest has lasted a detector window is
    the rest flag's own rule, :class:`ins.nav.rest.RestDetector`.)"""
    g = 9.80665
    var = (g * g * (P[X_ATT, X_ATT] + P[X_ATT + 1, X_ATT + 1]) + P[X_BA, X_BA] + P[X_BA + 1, X_BA + 1]
           + 2.0 * par[P_VRW_MAX] ** 2 / max(par[P_ZUPT_ACC_TAU], 1e-3))
    bound = max(3.0 * math.sqrt(var), par[P_ZUPT_ACC_FLOOR])
    return math.sqrt(acc[A_FN_LP] ** 2 + acc[A_FN_LP + 1] ** 2) <= bound


@njit(nogil=True, cache=True)
def _reanchor_velocity(P, dz, R, since_pos_s):
    """A sustained, trusted rest whose ZUPT the filter gates: the filter's velocity is wrong, not
    the rest. Re-open the velocity covariance to the
    disagreement (cross terms cleared) and grow the position's by what that velocity error can
    have integrated since the last position update (½|δv|·T, a ramp from zero)."""
    m = 0.0
    for a in range(3):
        m += dz[a] * dz[a]
    _reopen_block(P, np.int64(X_VEL), dz, R)
    grow = 0.5 * math.sqrt(m) * since_pos_s
    for a in range(3):
        P[X_POS + a, X_POS + a] += grow * grow
    return math.sqrt(m)


@njit(nogil=True, cache=True)
def _zupt_update(nom, P, C, par, acc, stats, aug, diverged=False):
    """Zero velocity and, where enabled, zero angular rate over the rest so far
    (:func:`ins.nav.aids.zupt_model`, :func:`ins.nav.aids.zaru_model`). ``diverged``: the rest has
    lasted long enough to be trusted over the filter; a refused ZUPT then re-anchors it."""
    dz = np.empty(3)
    H = np.empty((3, P.shape[0]))
    R = np.empty((3, 3))
    zupt_model(nom, par, dz, H, R)
    nis, ok = kf_update(nom, P, dz, H, R, par[P_GATE3], 0.0, aug, 0.0)
    if not ok and diverged:
        acc[A_REANCHOR_DV] = _reanchor_velocity(P, dz, R, acc[A_SINCE_POS])
        nis, ok = kf_update(nom, P, dz, H, R, par[P_GATE3], 1.0, aug, 0.0)
        stats[ST_ZUPT_REANCHOR] += 1
    if ok:
        stats[ST_ZUPT] += 1
        acc[A_GAP_VEL] = 0.0
    else:
        stats[ST_ZUPT_REJ] += 1
    T = acc[A_ZARU_T]
    if par[P_ZARU_ON] > 0.5 and T > 0.0:
        quat_dcm(nom[N_Q0:N_Q0 + 4], C)
        zaru_model(nom, C, par, acc[A_ZARU_W:A_ZARU_W + 3], T, dz, H, R)
        nis, ok = kf_update(nom, P, dz, H, R, par[P_GATE3], 0.0, aug, 0.0)
        if ok:
            stats[ST_ZARU] += 1
    acc[A_ZARU_T] = 0.0
    for i in range(3):
        acc[A_ZARU_W + i] = 0.0


@njit(nogil=True, cache=True)
def _scratch(n):
    """The work arrays of one kernel call for an n-state filter (allocated once per call, never
    per sample)."""
    return Scratch(np.empty((3, 3)), np.empty((5, n, n)))


@njit(nogil=True, cache=True)
def flush_cov(st, par, work, stats, rec, t):
    """Propagate P over the time accumulated since the last propagation (``st.acc``).

    With a recorder (``rec.n[0]`` ≥ 1) the step is stored for the RTS smoother: a new record, or
    merged into the last one (Φ chained) when no update happened there and it spans < 1 s. The
    records hold the 15-state filter (:class:`ins.nav.filter.ErrorStateFilter` records only that).
    """
    nom, P, acc = st.nom, st.P, st.acc
    T = acc[A_DT]
    if T <= 0.0:
        return
    C, S = work.C, work.S
    fb = (acc[A_DV] / T, acc[A_DV + 1] / T, acc[A_DV + 2] / T)
    quat_dcm(nom[N_Q0:N_Q0 + 4], C)
    propagate_cov(P, nom, C, fb, T, par, S[0], S[1], S[2], S[3], S[4])
    if P.shape[0] > N_X_AUG:
        # the receiver error's estimate decays as its mean does, E[b(t+T)] = e^(−T/τ) b(t)
        dec = math.exp(-T * par[P_GNSS_TAU_INV])
        for i in range(3):
            st.aug[G_GNSS + i] *= dec
    # rate-sampling errors of the step, body axes → NED: C diag(var) Cᵀ on δv and φ
    for blk in range(2):
        o = 3 + 3 * blk
        for i in range(3):
            for j in range(3):
                a = 0.0
                for k in range(3):
                    a += C[i, k] * acc[A_SAMP_VAR + 3 * blk + k] * C[j, k]
                P[o + i, o + j] += a
    for i in range(6):
        acc[A_SAMP_VAR + i] = 0.0
    check_repair_cov(P, stats)
    acc[A_DT] = 0.0
    for i in range(6):
        acc[A_DV + i] = 0.0
    rows, n = rec.rows, rec.n
    if n[0] >= 1 and n[0] < rows.shape[0]:
        j = n[0] - 1
        Phi = S[2]
        if j > 0 and rows[j, R_UPD] < 0.5 and t - rows[j - 1, R_T] < R_MERGE_S:
            # chain: Φ_j ← Φ_step Φ_j
            W = S[3]
            for a in range(N_X):
                for b in range(N_X):
                    acc2 = 0.0
                    for c in range(N_X):
                        acc2 += Phi[a, c] * rows[j, R_PHI + N_X * c + b]
                    W[a, b] = acc2
            for a in range(N_X):
                for b in range(N_X):
                    rows[j, R_PHI + N_X * a + b] = W[a, b]
        else:
            j += 1
            n[0] = j + 1
            for a in range(N_X):
                for b in range(N_X):
                    rows[j, R_PHI + N_X * a + b] = Phi[a, b]
            rows[j, R_UPD] = 0.0
        rows[j, R_T] = t
        for a in range(N_X):
            for b in range(N_X):
                rows[j, R_PM + N_X * a + b] = P[a, b]
                rows[j, R_PP + N_X * a + b] = P[a, b]
        for a in range(N_NOM):
            rows[j, R_NM + a] = nom[a]
            rows[j, R_NP + a] = nom[a]


@njit(nogil=True, cache=True)
def rec_post(st, rec):
    """After an accepted update: the last record's posterior is the current P and nominal."""
    nom, P = st.nom, st.P
    rows, n = rec.rows, rec.n
    if n[0] >= 1 and n[0] <= rows.shape[0]:
        j = n[0] - 1
        rows[j, R_UPD] = 1.0
        for a in range(N_X):
            for b in range(N_X):
                rows[j, R_PP + N_X * a + b] = P[a, b]
        for a in range(N_NOM):
            rows[j, R_NP + a] = nom[a]


@njit(nogil=True, cache=True)
def rec_prior(st, rec):
    """After P grew outside a propagation step (an IMU gap's inflation): the last record's prior
    and posterior are the current P, so the smoother sees that growth as the step's Q."""
    rows, n = rec.rows, rec.n
    if n[0] >= 1 and n[0] <= rows.shape[0]:
        j = n[0] - 1
        for a in range(N_X):
            for b in range(N_X):
                rows[j, R_PM + N_X * a + b] = st.P[a, b]
                rows[j, R_PP + N_X * a + b] = st.P[a, b]


@njit(nogil=True, cache=True)
def _gap_ends(st, s, k, par):
    """Sample k of ``s``, whose interval is an IMU gap (:mod:`ins.nav.gap`): the state runs over
    the gap's real duration in sub-steps on the rates interpolated linearly between its two ends
    (:func:`filter_loop_rates`), rather than sample k's rate held over it; no ZUPT inside it (the
    motion there is not measured: a rest restarts after it); then :func:`_gap_close`. The ends are
    means over ~GAP_END_TAU_S, not single samples (road vibration is metres per second squared
    per sample): before, the low-passed raw rates (``A_RATE_LP``); after, the dt-weighted mean of
    sample k and the held samples within GAP_END_TAU_S after it. Returns (ends: row 0 before the
    gap, row 1 after it, f (3) then ω (3), raw; the number of sub-steps)."""
    d, ts = s.dt_s[k], s.t_s
    r = np.zeros((2, 6))
    wsum = 0.0
    j = k
    while j < ts.shape[0] and (j == k or (ts[j] - ts[k] < GAP_END_TAU_S
                                          and not is_gap(s.dt_s[j], par[P_GAP_MIN_S]))):
        # sample k's own interval is the gap: it weighs as one nominal interval
        wj = s.dt_s[j] if j > k else (s.dt_s[k + 1] if k + 1 < ts.shape[0] else 1.0)
        for i in range(3):
            r[1, i] += s.f_b_mps2[j, i] * wj
            r[1, 3 + i] += s.omega_b_rps[j, i] * wj
        wsum += wj
        j += 1
    for i in range(6):
        r[1, i] /= wsum
        r[0, i] = st.acc[A_RATE_LP + i] if st.acc[A_RATE_LP_OK] > 0.5 else r[1, i]
    return r, np.int64(math.ceil(d / GAP_SUBSTEP_S))


@njit(nogil=True, cache=True)
def _gap_close(st, par, stats, work, rec, t, d):
    """After a gap's sub-steps (:func:`_gap_ends`): P takes the Brownian bridge's end-of-gap
    covariance, and the smoother's last record with it; until a velocity update is accepted
    (``A_GAP_VEL``) the ZUPT has no speed guard and the NHC waits, and a GNSS velocity's veto is
    lifted until the next one."""
    flush_cov(st, par, work, stats, rec, t)
    inflate_gap(st.P, par[P_GAP_QA], par[P_GAP_QW], d)
    rec_prior(st, rec)
    st.acc[A_GAP_VEL] = 1.0
    # a GNSS velocity's "moving" (P_ZUPT_ON = 0) is stale after a gap: the vehicle may have
    # stopped inside it. The next GNSS velocity decides again (_zupt_permission); where the
    # profile disables the ZUPT no sample carries a rest flag, so this turns nothing on.
    par[P_ZUPT_ON] = 1.0


@njit(nogil=True, cache=True)
def _sample(st, dth, dv, d, zflag, par, stats, work, rec, t):
    """One IMU sample: raw increments (Δθ, Δv: 3-tuples) over d, rest flag ``zflag`` (1.0: at rest,
    0.0; a float so that no caller's constant compiles a second copy); see :func:`filter_loop`.

    The state is read as ``st.acc[…]`` etc. throughout, not bound to locals: numba takes a
    reference to a tuple member bound to a local and, in a function with this many exits, does
    not prune it, which would cost reference counting on every sample."""
    if d <= 0.0:
        return
    th0, th1, th2 = dth
    u0, u1, u2 = dv
    coning = par[P_CONING] > 0.5
    t0 = th0 - st.nom[N_BG0] * d
    t1 = th1 - st.nom[N_BG0 + 1] * d
    t2 = th2 - st.nom[N_BG0 + 2] * d
    v0 = u0 - st.nom[N_BA0] * d
    v1 = u1 - st.nom[N_BA0 + 1] * d
    v2 = u2 - st.nom[N_BA0 + 2] * d
    mech_step(st.nom, st.mem, t0, t1, t2, v0, v1, v2, d, coning, work.C)
    ks = par[P_SAMPLING_K]
    if ks > 0.0:
        # A sampled-rate IMU (not an increment IMU) integrates ω·dt, f·dt: when the rate changes
        # between samples the increment is wrong by up to ½|Δrate|·dt. Under road vibration (a
        # bump can swing the rate by tens of °/s between samples) this is the dominant attitude
        # error; modelled as white, per sample, with σ = k·|Δrate|·dt.
        if st.acc[A_PREV_OK] > 0.5:
            rates = (u0 / d, u1 / d, u2 / d, th0 / d, th1 / d, th2 / d)
            for i in range(6):
                e = ks * (rates[i] - st.acc[A_PREV + i]) * d
                st.acc[A_SAMP_VAR + i] += e * e
        st.acc[A_PREV], st.acc[A_PREV + 1], st.acc[A_PREV + 2] = u0 / d, u1 / d, u2 / d
        st.acc[A_PREV + 3], st.acc[A_PREV + 4], st.acc[A_PREV + 5] = th0 / d, th1 / d, th2 / d
        st.acc[A_PREV_OK] = 1.0
    # the raw rates low-passed: an IMU gap starts its line from them (_gap_ends), not from one
    # sample's vibration
    a_end = min(d / GAP_END_TAU_S, 1.0) if st.acc[A_RATE_LP_OK] > 0.5 else 1.0
    st.acc[A_RATE_LP] += (u0 / d - st.acc[A_RATE_LP]) * a_end
    st.acc[A_RATE_LP + 1] += (u1 / d - st.acc[A_RATE_LP + 1]) * a_end
    st.acc[A_RATE_LP + 2] += (u2 / d - st.acc[A_RATE_LP + 2]) * a_end
    st.acc[A_RATE_LP + 3] += (th0 / d - st.acc[A_RATE_LP + 3]) * a_end
    st.acc[A_RATE_LP + 4] += (th1 / d - st.acc[A_RATE_LP + 4]) * a_end
    st.acc[A_RATE_LP + 5] += (th2 / d - st.acc[A_RATE_LP + 5]) * a_end
    st.acc[A_RATE_LP_OK] = 1.0
    if par[P_NHC_PITCH_GRAD] != 0.0:
        # longitudinal kinematic acceleration a_x = f_x + (C_bnᵀ g^n)_x, low-passed (first order)
        a_x = v0 / d + gravity_down(st.nom[N_LAT], st.nom[N_H]) * work.C[2, 0]
        st.acc[A_NHC_AX] += (a_x - st.acc[A_NHC_AX]) * min(d / NHC_AX_TAU_S, 1.0)
    st.acc[A_DT] += d
    st.acc[A_DV] += v0
    st.acc[A_DV + 1] += v1
    st.acc[A_DV + 2] += v2
    st.acc[A_DTH] += t0
    st.acc[A_DTH + 1] += t1
    st.acc[A_DTH + 2] += t2
    st.acc[A_NHC_T] += d
    st.acc[A_ZUPT_T] += d
    if st.acc[A_DT] >= par[P_COV_STEP] - 0.25 * d:
        flush_cov(st, par, work, stats, rec, t)
    # horizontal specific force in NED, low-passed: at rest it is only tilt error, bias and noise
    a_lp = min(d / par[P_ZUPT_ACC_TAU], 1.0) if par[P_ZUPT_ACC_TAU] > 0.0 else 1.0
    for r in range(2):
        fr = (work.C[r, 0] * v0 + work.C[r, 1] * v1 + work.C[r, 2] * v2) / d
        st.acc[A_FN_LP + r] += (fr - st.acc[A_FN_LP + r]) * a_lp
    st.acc[A_SINCE_POS] += d
    if zflag > 0.5:
        st.acc[A_REST_T] += d
        st.acc[A_ZARU_W] += th0
        st.acc[A_ZARU_W + 1] += th1
        st.acc[A_ZARU_W + 2] += th2
        st.acc[A_ZARU_T] += d
        if (par[P_ZUPT_ON] > 0.5 and st.acc[A_ZUPT_T] >= par[P_ZUPT_PERIOD] - 0.25 * d
                and _zupt_precondition(st.P, st.acc, par)):
            # above the speed guard the filter is trusted over the detector: a perfectly smooth
            # motion (constant speed, no vibration) is the variance test's blind spot
            diverged = st.acc[A_REST_T] >= par[P_ZUPT_DIVERGED_S]
            # … unless the filter's velocity was not measured since an IMU gap: a car that
            # stopped inside the gap is shown moving at the speed the gap left it
            if _speed(st.nom) <= par[P_ZUPT_MAX_SPEED] or st.acc[A_GAP_VEL] > 0.5:
                flush_cov(st, par, work, stats, rec, t)
                quat_dcm(st.nom[N_Q0:N_Q0 + 4], work.C)
                _zupt_update(st.nom, st.P, work.C, par, st.acc, stats, st.aug, diverged)
                rec_post(st, rec)
                st.acc[A_ZUPT_T] = 0.0
                st.acc[A_NHC_T] = 0.0
    else:
        st.acc[A_REST_T] = 0.0
        st.acc[A_ZARU_T] = 0.0
        st.acc[A_ZARU_W] = 0.0
        st.acc[A_ZARU_W + 1] = 0.0
        st.acc[A_ZARU_W + 2] = 0.0
        if par[P_NHC_ON] > 0.5 and st.acc[A_NHC_T] >= par[P_NHC_PERIOD] - 0.25 * d:
            sp = _speed(st.nom)
            # not while the velocity is unmeasured since an IMU gap: the NHC's attitude rows scale
            # with the filter's speed, wrong there by metres per second (a car stopped inside
            # the gap would read its yaw off a speed it does not have)
            if sp >= par[P_NHC_MIN_SPEED] and st.acc[A_GAP_VEL] < 0.5:
                flush_cov(st, par, work, stats, rec, t)
                quat_dcm(st.nom[N_Q0:N_Q0 + 4], work.C)
                # the sample's own rate, its ARW noise (q/d per axis) in R
                w_b = np.empty(3)
                w_b[0], w_b[1], w_b[2] = t0 / d, t1 / d, t2 / d
                q_w = max(par[P_QC_ARW], par[P_QC_ARW + 1], par[P_QC_ARW + 2])
                _nhc_update(st.nom, st.P, work.C, par, stats, st.acc[A_NHC_AX], w_b, q_w / d, st.aug)
                rec_post(st, rec)
            st.acc[A_NHC_T] = 0.0


@njit(nogil=True, cache=True)
def _write_out(st, out, n_out):
    """Solution row ``n_out``: the nominal state and the error states' σ."""
    for i in range(N_NOM):
        out.nom[n_out, i] = st.nom[i]
    for i in range(N_X):
        out.sig[n_out, i] = math.sqrt(st.P[i, i]) if st.P[i, i] > 0 else 0.0


@njit(nogil=True, cache=True)
def filter_loop(nom, mem, P, acc, dtheta, dv, dt, zupt, out_mask, par, stats, out_nom, out_sig):
    """Mechanize, propagate P, and apply the in-loop constraints (ZUPT/ZARU, NHC) over N samples.

    ``dtheta``/``dv`` are raw body increments (biases are removed here with the current estimate);
    ``zupt[k]`` says sample k is stationary; ``out_mask[k]`` selects samples written to
    ``out_nom``/``out_sig`` (in order). Returns the number of rows written. (The flat signature
    is the one ``ins.eskf`` scripts and tools/bench_replay.py call; no recorder.)
    """
    st = FilterState(nom, mem, P, acc, np.empty(0))
    out = Outputs(out_mask, out_nom, out_sig)
    work = _scratch(P.shape[0])
    rec = Recorder(np.empty((0, R_LEN)), np.zeros(1, dtype=np.int64))
    n_out = np.int64(0)  # not a literal 0: callees compile once (module docstring)
    for k in range(dt.shape[0]):
        _sample(st, (dtheta[k, 0], dtheta[k, 1], dtheta[k, 2]), (dv[k, 0], dv[k, 1], dv[k, 2]),
                dt[k], 1.0 if zupt[k] else 0.0, par, stats, work, rec, 0.0)
        if out_mask[k]:
            _write_out(st, out, n_out)
            n_out += 1
    return n_out


@njit(nogil=True, cache=True)
def filter_loop_rates(st, s, out, n, extra_dt, par, stats, rec):
    """As :func:`filter_loop` on the mean rates (ω, f) of samples ``s`` 0…n−1, then, if
    ``extra_dt`` > 0, the first ``extra_dt`` seconds of sample n (a fix between two samples:
    constant-rate split; never inside an IMU gap, which runs whole: :func:`_gap_ends`).
    ``out.mask`` selects the samples written to ``out``; the sample times stamp the smoother's
    records (``rec``). Returns the number of rows written."""
    work = _scratch(st.P.shape[0])
    w, f, dt, ts, zupt = s.omega_b_rps, s.f_b_mps2, s.dt_s, s.t_s, s.rest
    n_out = np.int64(0)
    for k in range(n):
        d = dt[k]
        if is_gap(d, par[P_GAP_MIN_S]):  # the gap branch's one comparison per sample
            # here, not in a function of its own that calls _sample: every compiled caller of
            # _sample re-optimizes all it inlines (the first run's compile time)
            r, n_sub = _gap_ends(st, s, k, par)
            h = d / n_sub
            m = np.empty(6)
            for j in range(n_sub):
                # the line's mean over the sub-step is its value at the sub-step's midpoint
                u = (j + 0.5) / n_sub
                for i in range(6):
                    m[i] = (r[0, i] + (r[1, i] - r[0, i]) * u) * h
                _sample(st, (m[3], m[4], m[5]), (m[0], m[1], m[2]), h, 0.0, par, stats, work, rec,
                        ts[k] - d + (j + 1) * h)
            _gap_close(st, par, stats, work, rec, ts[k], d)
        else:
            _sample(st, (w[k, 0] * d, w[k, 1] * d, w[k, 2] * d), (f[k, 0] * d, f[k, 1] * d, f[k, 2] * d),
                    d, 1.0 if zupt[k] else 0.0, par, stats, work, rec, ts[k])
        if out.mask[k]:
            _write_out(st, out, n_out)
            n_out += 1
    if extra_dt > 0.0:
        d = extra_dt
        _sample(st, (w[n, 0] * d, w[n, 1] * d, w[n, 2] * d), (f[n, 0] * d, f[n, 1] * d, f[n, 2] * d),
                d, 1.0 if zupt[n] else 0.0, par, stats, work, rec, ts[n] - dt[n] + d)
    return n_out


def flush(nom, P, acc, par, stats, rec=None, rec_n=None, t=0.0):
    """Bring P to the current time (what every measurement update does first). The flat
    signature ``ins.eskf`` scripts call; the strapdown memory is not needed (``flush_cov`` does
    not read it)."""
    if rec is None:
        rec, rec_n = np.empty((0, R_LEN)), np.zeros(1, dtype=np.int64)
    n = P.shape[0]
    flush_cov(FilterState(nom, np.empty(0), P, acc, np.empty(0)), par, Scratch(np.empty((3, 3)), np.empty((5, n, n))),
              stats, Recorder(rec, rec_n), float(t))


@njit(nogil=True, cache=True)
def _advance_span(s, par, b0, nz, te):
    """The buffered samples ``s`` to run from b0 up to the event time te: (k, split), samples
    b0…k−1 whole and, with split ≥ 0, that fraction of sample k (the sample that straddles te is
    split at te: constant rate over the sample, as KF-GINS interpolates); :func:`gnss_batch` runs
    them (:func:`filter_loop_rates`) and closes the step (:func:`_advance_close`). Kept apart from
    the run so that only one compiled caller re-optimizes what _sample inlines."""
    ts, dt = s.t_s, s.dt_s
    n_all = ts.shape[0]
    kk = b0
    while kk < n_all and ts[kk] <= te:
        kk += 1
    if nz < n_all and kk > nz:
        kk = nz
    split = -1.0
    if kk < n_all and math.isfinite(te):
        t1 = ts[kk]
        t0 = t1 - dt[kk]
        if t0 < te < t1 and kk < nz:
            if is_gap(dt[kk], par[P_GAP_MIN_S]):
                kk += 1  # an event inside an IMU gap: the gap runs whole, the event is then too old
            else:
                split = (te - t0) / dt[kk]
    return kk, split


@njit(nogil=True, cache=True)
def _advance_close(st, s, io, b0, kk, split, extra, te):
    """After samples b0…kk−1 (and ``extra`` s of sample kk) ran: the segment and the filter time
    in ``io``, sample kk's rest left for the next step, and the body rate and specific force the
    next GNSS update's lever-arm and time-offset terms use (:func:`_lever_rate`)."""
    ts, dt = s.t_s, s.dt_s
    seg_end = kk + (1 if extra > 0.0 else 0)
    io[IO_SEG0] = b0
    io[IO_SEG1] = seg_end
    io[IO_SEG_T] = ts[seg_end - 1] if seg_end > 0 else io[IO_T]
    io[IO_SEG_RAN] = 1.0
    if split >= 0.0:
        dt[kk] -= extra
        io[IO_T] = te
        last = kk
    else:
        io[IO_T] = ts[kk - 1]
        last = kk - 1
    _lever_rate(s.omega_b_rps, s.f_b_mps2, dt, ts, last, st.nom, io)


@njit(nogil=True, cache=True)
def _lever_rate(w, f, dt, ts, last, nom, io):
    """The body rate the GNSS velocity's lever-arm term ω × l uses: the dt-weighted mean of the
    buffered samples over the last LEVER_RATE_WINDOW_S, bias-corrected. One sample's rate
    carries the gyro's full white noise (ARW/√dt: ~1°/s at 100 Hz for a MEMS gyro), which
    ω × l turns into ~2 cm/s per metre of lever arm; the mean over 50 ms has √5 less (and that
    rest is added to the velocity's R: ins.nav.aids.lever_rate_variance), and its 25 ms lag
    moves ω × l by (dω/dt)·0.025 s·|l|, ~1 mm/s per metre in a car's turn-in. The specific
    force's mean over the same window goes to ``IO_F_B``: the acceleration the time-offset terms
    of the augmented filter need (one sample's is metres per second squared of road vibration)."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    fs0 = 0.0
    fs1 = 0.0
    fs2 = 0.0
    T = 0.0
    k = last
    while k >= 0 and (T == 0.0 or ts[last] - ts[k] < LEVER_RATE_WINDOW_S):
        d = dt[k]
        if d > 0.0 and math.isfinite(w[k, 0]) and math.isfinite(w[k, 1]) and math.isfinite(w[k, 2]):
            s0 += w[k, 0] * d
            s1 += w[k, 1] * d
            s2 += w[k, 2] * d
            fs0 += f[k, 0] * d
            fs1 += f[k, 1] * d
            fs2 += f[k, 2] * d
            T += d
        k -= 1
    if T > 0.0:
        io[IO_OMEGA] = s0 / T - nom[N_BG0]
        io[IO_OMEGA + 1] = s1 / T - nom[N_BG0 + 1]
        io[IO_OMEGA + 2] = s2 / T - nom[N_BG0 + 2]
        io[IO_F_B] = fs0 / T - nom[N_BA0]
        io[IO_F_B + 1] = fs1 / T - nom[N_BA0 + 1]
        io[IO_F_B + 2] = fs2 / T - nom[N_BA0 + 2]
    else:
        for j in range(3):
            io[IO_OMEGA + j] = w[last, j] - nom[N_BG0 + j]
            io[IO_F_B + j] = f[last, j] - nom[N_BA0 + j]


#: half-width of the centred body-rate mean the augmented filter's GNSS velocity uses (s)
CENTRED_RATE_HALF_S = 0.1


@njit(nogil=True, cache=True)
def _centered_rate(s, te, nz, nom, fallback, gap_min_s):
    """The bias-corrected body rate at te as the dt-weighted mean of the held samples within
    CENTRED_RATE_HALF_S either side of it (the filter runs hold_s behind the newest sample, so
    the samples after te are there; IMU gaps left out): no lag, and a quarter of the 50 ms
    trailing mean's noise variance. ``fallback`` where no sample is ready.

    The augmented filter's GNSS velocity uses it for its lever-arm term Ĉ(ω×l̂): that term's
    rate noise is a noisy regressor for the lever arm the positions are learning (through the
    cross-covariances the considered update keeps), and on simulated drives with MEMS gyro noise
    the 50 ms trailing mean left the lever arm pulled 10–15 % toward its prior (x errors
    −0.07…−0.21 m, to 2.6σ, over four seeds); on this mean −0.13…+0.04 m, within 1.6σ."""
    ts, dt, w = s.t_s, s.dt_s, s.omega_b_rps
    out = np.zeros(3)
    T = 0.0
    n = min(ts.shape[0], nz)
    for k in range(n):
        if ts[k] - dt[k] >= te + CENTRED_RATE_HALF_S:
            break
        if ts[k] > te - CENTRED_RATE_HALF_S and dt[k] > 0.0 and not is_gap(dt[k], gap_min_s):
            for j in range(3):
                out[j] += w[k, j] * dt[k]
            T += dt[k]
    if T <= 0.0:
        return fallback.copy()
    for j in range(3):
        out[j] = out[j] / T - nom[N_BG0 + j]
    return out


@njit(nogil=True, cache=True)
def _diverged(nom, stats, io) -> bool:
    """A state the caller must see before anything else is fused: non-finite, or a covariance
    failure or repair not yet reported."""
    s = 0.0
    for j in range(N_NOM):
        s += nom[j]
    return (not math.isfinite(s) or stats[ST_COV_FAIL] > io[IO_SEEN_FAIL]
            or stats[ST_COV_REPAIR] > io[IO_SEEN_REPAIR])


@njit(nogil=True, cache=True)
def _reopen_block(P, o, dz, R):
    """The 3-block at offset ``o`` decorrelated from every other state and set to R + diag(δz²):
    the size of a disagreement the filter had ruled out."""
    for a in range(3):
        for j in range(P.shape[0]):
            P[o + a, j] = 0.0
            P[j, o + a] = 0.0
    for a in range(3):
        for b in range(3):
            P[o + a, o + b] = R[a, b]
        P[o + a, o + a] += dz[a] * dz[a]


@njit(nogil=True, cache=True)
def _reanchor(P, dz, R):
    """Every position fix gated for a while: the filter, not GNSS, is wrong. Re-open the position
    covariance to the size of the disagreement (and the velocity's with it) so the fix is taken."""
    m = 0.0
    for a in range(3):
        if dz[a] * dz[a] > m:
            m = dz[a] * dz[a]
    _reopen_block(P, np.int64(X_POS), dz, R)
    for a in range(3):
        P[X_VEL + a, X_VEL + a] += max(1.0, m / 25.0)


@njit(nogil=True, cache=True)
def _log_innovation(P, dz, H, R, inn_i):
    """Measured − predicted and diag(H P Hᵀ + R) into one innovation row."""
    n = P.shape[0]
    for r in range(3):
        acc2 = R[r, r]
        for j in range(n):
            hj = H[r, j]
            if hj != 0.0:
                for k in range(n):
                    acc2 += hj * P[j, k] * H[r, k]
        inn_i[INN_S + r] = acc2
        inn_i[INN_DZ + r] = -dz[r]


@njit(nogil=True, cache=True)
def _zupt_permission(par, io, v_f, R, te):
    """A GNSS velocity says whether the vehicle moves: no ZUPT until the next one says otherwise
    (the IMU's variance test cannot see a smooth start)."""
    m = 0.0
    for a in range(3):
        if R[a, a] > m:
            m = R[a, a]
    sig = math.sqrt(m)
    sp = math.sqrt(v_f[0] ** 2 + v_f[1] ** 2 + v_f[2] ** 2)
    moving = sp > max(0.1, 3.0 * sig)
    par[P_ZUPT_ON] = 0.0 if (moving or io[IO_ZUPT_ON] < 0.5) else 1.0
    io[IO_ZUPT_GNSS_T] = te


@njit(nogil=True, cache=True)
def _nis_scaled_r(P, dz, H, R, r_scale):
    """δzᵀ(H P Hᵀ + r_scale·R)⁻¹δz (3 rows)."""
    S = np.empty((3, 3))
    n = P.shape[0]
    for a in range(3):
        for b in range(3):
            acc2 = r_scale * R[a, b]
            for j in range(n):
                ha = H[a, j]
                if ha != 0.0:
                    for k in range(n):
                        acc2 += ha * P[j, k] * H[b, k]
            S[a, b] = acc2
    Si = np.empty((3, 3))
    if not _inv_small(S, Si):
        return math.inf
    nis = 0.0
    for a in range(3):
        for b in range(3):
            nis += dz[a] * Si[a, b] * dz[b]
    return nis


@njit(nogil=True, cache=True)
def gnss_batch(st, s, out, rec, ev, gm, par, stats, io, inn):
    """Advance through the buffered samples ``s`` and apply the queued GNSS events ``ev``
    (``EV_POS``/``EV_VEL``) at their own times: the one update path of the filter (one event or
    many), through the models of ``gm`` (:class:`ins.nav.kernel_args.GnssModel`).

    ``ev.force[i]`` re-anchors the filter on position event i (:func:`_reanchor`);
    ``ev.gate_scale[i]`` < 1: R is inflated by 1/scale and the gate is judged on scale·R.
    ``io`` carries the filter time and the caller's event state in and out (layout ``IO_*``); it
    stops where the caller's event logic must run (``BATCH_*`` codes): a rejection, a loss of fixes
    or its end, a covariance repair or failure, or samples not yet there. ``inn[i]`` is event i's
    innovation row (``INN_*``). ``s.dt_s`` is modified in place where a sample is split at an
    event time.
    """
    nom, P, acc = st.nom, st.P, st.acc
    n_x = P.shape[0]
    work = _scratch(n_x)
    dz = np.empty(3)
    H = np.empty((3, n_x))
    R = np.empty((3, 3))
    lever = np.empty(3)  # the antenna's: the profile's, or the augmented filter's estimate
    a_n = np.zeros(3)  # kinematic acceleration NED (time-offset terms)
    b_n = np.zeros(3)  # the receiver's position error NED (receiver-error filter; else 0)
    nz = int(io[IO_NZ])
    b0 = np.int64(0)
    n_out = np.int64(0)
    io[IO_SEG_RAN] = 0.0
    io[IO_CODE] = BATCH_DONE
    n_ev = 0
    for i in range(ev.t_s.shape[0]):
        te = ev.t_s[i]
        kk, split = _advance_span(s, par, b0, nz, te)
        advanced = kk > b0 or split >= 0.0
        if advanced:
            extra = s.dt_s[kk] * split if split >= 0.0 else 0.0
            ts = s.t_s
            seg = Samples(ts[b0:], s.dt_s[b0:], s.omega_b_rps[b0:], s.f_b_mps2[b0:], s.rest[b0:])
            n_out += filter_loop_rates(st, seg, Outputs(out.mask[b0:], out.nom[n_out:], out.sig[n_out:]), kk - b0,
                                       extra, par, stats, rec)
            _advance_close(st, s, io, b0, kk, split, extra, te)
            b0 = kk
        t = io[IO_T]
        if advanced:
            if _diverged(nom, stats, io):
                io[IO_CODE] = BATCH_STOPPED
                break
            if math.isfinite(io[IO_LAST_FUSED]) and t - io[IO_LAST_FUSED] > 2.0 and io[IO_FIX_LOST] < 0.5:
                io[IO_CODE] = BATCH_STOPPED  # the caller announces the loss
                break
            if io[IO_ZUPT_ON] > 0.5 and par[P_ZUPT_ON] == 0.0 and t - io[IO_ZUPT_GNSS_T] > 2.0:
                par[P_ZUPT_ON] = 1.0  # no GNSS velocity lately: the IMU's rest detector alone decides
        if t < te - 1e-6:
            io[IO_CODE] = BATCH_STOPPED if advanced else BATCH_WAIT
            break
        n_ev += 1
        inn[i, INN_OK] = INN_NOT_USED
        if abs(t - te) > 1e-6:
            inn[i, INN_OK] = INN_TOO_OLD
            continue
        kind = ev.kind[i]
        flush_cov(st, par, work, stats, rec, te)
        if kind == EV_POS and io[IO_USE_POS] < 0.5:
            io[IO_LAST_FUSED] = te
            if io[IO_FIX_LOST] > 0.5:
                io[IO_CODE] = BATCH_RECOVERED
                break
            continue
        zf = ev.z[i]
        dtau = 0.0
        if n_x > N_X_AUG:
            for a in range(3):
                b_n[a] = st.aug[G_GNSS + a]
        if n_x > N_X:
            for a in range(3):
                lever[a] = st.aug[G_LEVER + a]
            dtau = st.aug[G_DTAU]
            quat_dcm(nom[N_Q0:N_Q0 + 4], work.C)
            for a in range(3):
                a_n[a] = (work.C[a, 0] * io[IO_F_B] + work.C[a, 1] * io[IO_F_B + 1]
                          + work.C[a, 2] * io[IO_F_B + 2])
            a_n[2] += gravity_down(nom[N_LAT], nom[N_H])
        else:
            for a in range(3):
                lever[a] = gm.lever_b_m[a]
        w_l = io[IO_OMEGA:IO_OMEGA + 3]
        if n_x > N_X and kind == EV_VEL:
            # the installation's velocity lever term on a centred mean: see _centered_rate
            w_l = _centered_rate(s, te, nz, nom, io[IO_OMEGA:IO_OMEGA + 3], par[P_GAP_MIN_S])
        gnss_model(nom, kind == EV_VEL, zf, ev.R[i], lever, w_l, dtau, a_n, b_n,
                   gm.floors[kind], dz, H, R)
        fin = True
        for a in range(3):
            if not math.isfinite(dz[a]):
                fin = False
            for b in range(3):
                if not math.isfinite(R[a, b]):
                    fin = False
        if not fin:
            inn[i, INN_OK] = INN_NOT_FINITE
            if kind == EV_VEL:
                _zupt_permission(par, io, zf, R, te)
            continue
        _log_innovation(P, dz, H, R, inn[i])
        force = ev.force[i] != 0
        if force:
            _reanchor(P, dz, R)
        gate = io[IO_GATE3]
        if ev.gate_scale[i] < 1.0 and gate > 0.0 and not force:
            # R is inflated for time-correlated receiver errors (information weighting); whether
            # this one fix is plausible is judged against the receiver's own accuracy: a blunder
            # must not hide behind the inflation
            nis_g = _nis_scaled_r(P, dz, H, R, ev.gate_scale[i])
            if nis_g > gate:
                inn[i, INN_NIS] = nis_g
                inn[i, INN_OK] = INN_GATED
                io[IO_CODE] = BATCH_REJECTED
                break
            gate = 0.0
        # a GNSS velocity considers the installation states (kf_update's n_gain): its Jacobians on
        # them are built on the measured rate and specific force, whose white noise is there on
        # every straight where the true rate and acceleration are zero, and a regressor with noise
        # biases a regression toward zero (errors in variables). On simulated drives with MEMS gyro
        # noise the velocity's gain shrank the estimated lever arm by 20–60 % (3–9σ); learnt from
        # the positions (Jacobians Ĉ and −v̂, noise-free) each axis and the offset came within 2.3σ
        nis, ok = kf_update(nom, P, dz, H, R, gate, 1.0 if force else 0.0, st.aug, float(N_X) if kind == EV_VEL else 0.0)
        if ok and rec.n[0] >= 1:
            rec_post(st, rec)
        inn[i, INN_NIS] = nis
        inn[i, INN_OK] = INN_ACCEPTED if ok else INN_GATED
        if kind == EV_VEL:
            _zupt_permission(par, io, zf, R, te)
            if ok:
                acc[A_GAP_VEL] = 0.0
        elif ok:
            io[IO_LAST_FUSED] = te
            acc[A_SINCE_POS] = 0.0
            if io[IO_FIX_LOST] > 0.5 or io[IO_REJ_STREAK] > 0.5:
                io[IO_CODE] = BATCH_RECOVERED
                break
        if not ok:
            io[IO_CODE] = BATCH_REJECTED
            break
    io[IO_N_EV] = n_ev
    io[IO_B0] = b0
    io[IO_N_OUT] = n_out
