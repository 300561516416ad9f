"""Time offset and antenna lever arm by maximum likelihood over the filter's innovations.

θ = (τ, L_x, L_y, L_z): the IMU time offset (t_gps = t_imu + τ, s) and the antenna lever arm
(body FRD, m). For a candidate θ the whole log is navigated (:func:`calibration_filter`: GNSS
positions, no vehicle constraint, no ZUPT, no gate) and every GNSS innovation row gives ν and its
predicted σ. θ̂ minimizes ½Σ(ρ(ν/σ) + log σ²) (ρ the Huber loss, k = 3, against the odd blunder
no gate removes) by Fisher scoring with forward-difference derivatives, each one more run of the
same filter (:func:`fit`). A parameter can be held (the vertical lever arm by default).

The covariance is the sandwich F⁻¹ (Σ_ℓ w_ℓ Γ_ℓ) F⁻¹ over per-epoch scores with Bartlett
weights (Newey–West), so the receiver's time-correlated errors, which make consecutive
innovations alike, widen σ instead of being counted as independent.

The filter is the product's own (:func:`ins.nav.feed.run`): what is fitted is the model that
navigates afterwards.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ins.calib.series import acf_sum_to_first_zero
from ins.config import Profile, with_values

#: forward-difference steps of τ (s) and of each lever-arm axis (m): inside the linear range.
#: τ's is replaced by two IMU sample periods (:func:`fit`'s ``tau_step_s``): a shift by whole
#: samples leaves every fix where it was within its sample, while a fraction of a sample moves
#: the split point of the sample each fix falls in, and with a noisy gyro that jitter, divided
#: by a step of a few ms, is a slope of noise that swamps the true one (σ_τ 1 ms, 20 ms off)
STEP = np.array([0.02, 0.02, 0.02, 0.02])
#: Huber threshold on a whitened innovation
HUBER_K = 3.0
NAMES = ("time_offset_s", "lever_x_m", "lever_y_m", "lever_z_m")
#: offsets in θ
TH_TAU = 0
TH_LEVER0 = 1
TH_LEVER = slice(TH_LEVER0, TH_LEVER0 + 3)
N_TH = 4


@dataclass
class FitResult:
    theta: np.ndarray  # (4,) τ, L_x, L_y, L_z
    cov: np.ndarray  # (4, 4)
    rms: float  # rms whitened innovation at θ̂
    n: int  # innovations used
    iterations: int
    runs: int
    converged: bool
    history: list = field(default_factory=list)

    @property
    def sigma(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))


def calibration_filter(fp: Profile) -> Profile:
    """The filter profile the fits navigate with: GNSS positions only, no vehicle constraint (the
    vehicle frame is not known yet), no NIS gate (the fit weighs outliers), no ZUPT/ZARU (a rest
    decision flips with a few ms of offset on a noisy IMU, and a Jacobian taken across such a
    flip is a step, not a slope; the GNSS alone holds the filter at rest).

    Positions only: the velocity update's lever-arm term ω × l carries the gyro's white noise,
    which its R does not hold, so a longer lever arm fits the velocities worse for no fault of its
    own; with velocities in, every lever-arm axis of a MEMS IMU came out shrunk towards zero
    (1.0 m as 0.53 m, the time offset 20 ms early with it); from the positions alone, within 1σ
    (tools/calibration_study.py)."""
    return with_values(fp, {"nhc.enabled": False, "gnss.gate_prob": 0.0, "gnss.use_position": True,
                            "gnss.use_velocity": False, "zupt.enabled": False, "zupt.zaru": False})


def residuals(out, index: dict | None = None):
    """Whitened GNSS innovations of a run, in a fixed order: (r, index, epochs, σ). ``index`` maps
    (kind, t, axis) → row (from the first run; rows a later run lacks are 0); ``epochs`` the
    fix time of each row (for the per-epoch scores); ``σ`` each row's own predicted σ."""
    rows = []
    for inn in out.innovations:
        if inn.kind not in ("gnss_pos", "gnss_vel"):
            continue
        z, s = np.asarray(inn.z, float), np.sqrt(np.asarray(inn.S_diag, float))
        for a in range(len(z)):
            if np.isfinite(z[a]) and s[a] > 0:
                rows.append(((inn.kind, round(float(inn.t_s), 4), a), z[a], s[a]))
    if index is None:
        index = {k: i for i, (k, _, _) in enumerate(rows)}
    z = np.zeros(len(index))
    sig = np.ones(len(index))
    for k, v, sv in rows:
        i = index.get(k)
        if i is not None:
            z[i], sig[i] = v, sv
    epochs = np.array([k[1] for k in index])
    r = z / sig
    return r, index, epochs, sig


def newey_west(scores_by_epoch: np.ndarray, lags: int) -> np.ndarray:
    """Σ_ℓ w_ℓ (Γ_ℓ + Γ_ℓᵀ) with Bartlett weights w_ℓ = 1 − ℓ/(lags+1) over time-ordered scores (T, p)."""
    g = scores_by_epoch
    S = g.T @ g
    for ell in range(1, lags + 1):
        G = g[ell:].T @ g[:-ell]
        S += (1.0 - ell / (lags + 1.0)) * (G + G.T)
    return S


def _epoch_scores(J: np.ndarray, wr: np.ndarray, epochs: np.ndarray) -> np.ndarray:
    """Per-epoch score g_k = Σ_rows J_rowᵀ w r (rows of one fix summed), time-ordered."""
    u, inv = np.unique(epochs, return_inverse=True)
    g = np.zeros((len(u), J.shape[1]))
    np.add.at(g, inv, J * wr[:, None])
    return g


def _bandwidth(r: np.ndarray, epochs: np.ndarray, n_epochs: int) -> int:
    """Bartlett bandwidth in epochs: the larger of the usual T^(2/9) rule and twice the residuals'
    integral correlation length (autocorrelation summed to its first zero crossing)."""
    u, inv = np.unique(epochs, return_inverse=True)
    e = np.zeros(len(u))
    np.add.at(e, inv, r)
    corr = acf_sum_to_first_zero(e, 200)
    return int(max(4.0 * (n_epochs / 100.0) ** (2.0 / 9.0), 2.0 * corr, 1.0))


def _huber_cost(r: np.ndarray) -> np.ndarray:
    a = np.abs(r)
    return np.where(a <= HUBER_K, a ** 2, 2 * HUBER_K * a - HUBER_K ** 2)


def _neg_log_lik(z: np.ndarray, s: np.ndarray, used: np.ndarray) -> float:
    """½Σ (ρ(ν/σ) + log σ²) over the rows used: ρ the Huber loss, σ each row's predicted σ."""
    return float(0.5 * (_huber_cost(z[used] / s[used]) + 2.0 * np.log(s[used])).sum())


def fit(run, theta0, *, max_iter: int = 8, tol=(5e-4, 2e-3, 2e-3, 2e-3), log=None,
        t_min_s: float = -np.inf, tau_step_s: float | None = None, free=None) -> FitResult:
    """θ̂ by Fisher scoring on the innovations' Gaussian likelihood. ``run(θ)`` navigates and
    returns a PipelineOutput; innovations before ``t_min_s`` (GPS s) are left out: the heading's
    convergence after the start of motion is a transient that depends on θ through the start.

    Per row i (one axis of one fix) with whitened innovation r = ν/σ, J = ∂ν/∂θ / σ and
    D = ∂log σ²/∂θ (forward differences, one run per parameter), the gradient of the negative
    log-likelihood is Σ [w r J + ½(1 − r²) D] and its expected Hessian (Fisher) JᵀWJ + ½DᵀD.
    Both terms matter: a larger lever arm raises σ (attitude errors times the lever arm) as well
    as the innovations, and dropping log σ² (a whitened sum of squares at fixed σ) biased every
    lever-arm axis towards zero on a MEMS IMU (1.0 m fitted as 0.55 m); dividing by each
    candidate's own σ biased it the other way.
    """
    theta = np.asarray(theta0, dtype=float).copy()
    free = np.ones(len(theta), dtype=bool) if free is None else np.asarray(free, dtype=bool)
    step_th = STEP.copy()
    if tau_step_s:
        step_th[TH_TAU] = tau_step_s
    out0 = run(theta)
    _, index, _, _ = residuals(out0)
    index = {k: i for i, k in enumerate([k for k in index if k[1] >= t_min_s])}
    r, index, epochs, sig = residuals(out0, index)
    z = r * sig
    used = z != 0
    runs, hist, converged = 1, [], False
    lam = 0.0
    cost = _neg_log_lik(z, sig, used)
    for it in range(1, max_iter + 1):
        Jn = np.empty((len(r), len(theta)))
        D = np.empty((len(r), len(theta)))
        for j in range(len(theta)):
            if not free[j]:
                Jn[:, j], D[:, j] = 0.0, 0.0
                continue
            th = theta.copy()
            th[j] += step_th[j]
            rj, _, _, sj = residuals(run(th), index)
            Jn[:, j] = (rj * sj - z) / step_th[j] / sig
            D[:, j] = 2.0 * (np.log(sj) - np.log(sig)) / step_th[j]
            runs += 1
        Jn[~used], D[~used] = 0.0, 0.0
        a = np.abs(r)
        w = np.where(a <= HUBER_K, 1.0, HUBER_K / np.maximum(a, 1e-12)) * used
        grad = Jn.T @ (w * r) + 0.5 * D.T @ ((1.0 - r * r) * used)
        fisher = Jn.T @ (w[:, None] * Jn) + 0.5 * D.T @ D
        fisher[~free, ~free] = 1.0  # a fixed parameter: a unit diagonal and a zero gradient
        grad[~free] = 0.0
        while True:
            step = -np.linalg.solve(fisher + lam * np.diag(np.diag(fisher)), grad)
            out_new = run(theta + step)
            runs += 1
            r1, _, _, s1 = residuals(out_new, index)
            cost1 = _neg_log_lik(r1 * s1, s1, used)
            if cost1 <= cost or lam > 1e3:
                break
            lam = max(1e-3, 10 * lam)  # Levenberg: a step that raised the cost is shortened
        lam = lam / 10 if lam > 1e-3 else 0.0
        theta = theta + step
        r, sig, cost0, cost = r1, s1, cost, cost1
        z = r * sig
        hist.append((theta.copy(), float(np.sqrt(np.mean(r[used] ** 2)))))
        if log:
            lx, ly, lz = theta[TH_LEVER]
            log(f"  iteration {it}: τ {theta[TH_TAU]:+.4f} s, lever arm ({lx:+.3f}, {ly:+.3f}, {lz:+.3f}) m, "
                f"rms whitened innovation {hist[-1][1]:.3f} (−log-likelihood {cost0:.1f} → {cost1:.1f})")
        if np.all(np.abs(step) < np.asarray(tol)):
            converged = True
            break
    # covariance at θ̂ from the last iteration's derivatives (the step since is below the
    # tolerance): sandwich of the Fisher matrix around the per-epoch scores (Newey–West)
    a = np.abs(r)
    w = np.where(a <= HUBER_K, 1.0, HUBER_K / np.maximum(a, 1e-12)) * used
    fisher = Jn.T @ (w[:, None] * Jn) + 0.5 * D.T @ D
    Fi = np.linalg.pinv(fisher)  # fixed parameters have zero rows: σ 0 there (not estimated)
    row_score = Jn * (w * r)[:, None] + 0.5 * D * ((1.0 - r * r) * used)[:, None]
    g = _epoch_scores(row_score, np.ones(len(r)), epochs)
    S = newey_west(g, _bandwidth(r, epochs, len(g)))
    cov = Fi @ S @ Fi
    return FitResult(theta, cov, float(np.sqrt(np.mean(r[used] ** 2))), int(used.sum()), len(hist), runs,
                     converged, hist)
