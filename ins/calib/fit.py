"""Time offset and antenna lever arm by the prediction-error method over the filter's innovations.

θ = (τ, L_x, L_y, L_z): the IMU time offset (t_gps = t_imu + τ, s) and the antenna lever arm
(body FRD, m). For a candidate θ the whole log is navigated (GNSS position and velocity, no
vehicle constraint, no gate) and every GNSS innovation ν_k is whitened by its own predicted σ
(√diag S_k). With a Gaussian filter the log-likelihood of θ is −½Σ ν_kᵀS_k⁻¹ν_k + const (S_k
barely depends on θ), so θ̂ minimizes the whitened innovations' sum of squares: a nonlinear
least-squares problem solved by Gauss–Newton with forward-difference Jacobians (each column one
more run of the same filter) and Huber weights (k = 3) against the odd blunder no gate removes.

The covariance is the sandwich (JᵀWJ)⁻¹ (Σ_ℓ w_ℓ Γ_ℓ) (JᵀWJ)⁻¹ over per-epoch scores
g_k = J_kᵀW r_k with Bartlett weights (Newey–West), so the receiver's time-correlated errors,
which make consecutive innovations alike, widen σ instead of being counted as independent.

The filter is the product's own (:func:`ins.nav.feed.run`): what is fitted is the model that
navigates afterwards, its lever-arm velocity term and the receiver's velocity lag included.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from ins.config import Profile, loads_profile, dumps_toml

#: forward-difference steps of τ (s) and of each lever-arm axis (m): above the run-to-run
#: round-off, well inside the linear range (an offset error of a sample period, a few cm)
STEP = np.array([0.004, 0.02, 0.02, 0.02])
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


def with_values(profile: Profile, values: dict) -> Profile:
    """A copy of ``profile`` with ``{"section.key": value}`` set (validated as a file would be)."""
    data = copy.deepcopy(profile.data)
    for dotted, v in values.items():
        sec, key = dotted.split(".")
        data.setdefault(sec, {})[key] = v
    return loads_profile(dumps_toml(data), profile.path, profile.kind)


def calibration_filter(fp: Profile) -> Profile:
    """The filter profile the fits navigate with: GNSS position and velocity, no vehicle
    constraint (the vehicle frame is not known yet), no NIS gate (the fit weighs outliers)."""
    return with_values(fp, {"nhc.enabled": False, "gnss.gate_prob": 0.0, "gnss.use_position": True,
                            "gnss.use_velocity": True})


def residuals(out, index: dict | None = None, scale: np.ndarray | None = None):
    """Whitened GNSS innovations of a run, in a fixed order: (r, index, epochs, σ). ``index`` maps
    (kind, t, axis) → row (from the first run; rows a later run lacks are 0); ``epochs`` the
    fix time of each row (for the per-epoch scores); ``σ`` each row's own predicted σ. With
    ``scale`` the rows are divided by it instead of their own σ: the candidates of one iteration
    are compared at one S, so that a parameter cannot lower the cost by inflating S (the
    log|S| term of the likelihood that a plain whitened sum of squares leaves out)."""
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
    r = z / (sig if scale is None else scale)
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
    e = e - e.mean()
    v = float(e @ e)
    corr = 0.0
    if v > 0:
        for ell in range(1, min(200, len(e) // 4)):
            rho = float(e[ell:] @ e[:-ell]) / v
            if rho <= 0:
                break
            corr += rho
    return int(max(4.0 * (n_epochs / 100.0) ** (2.0 / 9.0), 2.0 * corr, 1.0))


def fit(run, theta0, *, max_iter: int = 8, tol=(5e-4, 2e-3, 2e-3, 2e-3), log=None) -> FitResult:
    """Gauss–Newton on θ. ``run(θ)`` navigates and returns a PipelineOutput."""
    theta = np.asarray(theta0, dtype=float).copy()
    r, index, epochs, sig = residuals(run(theta))
    runs, hist, converged = 1, [], False
    lam = 0.0

    def huber(a):
        return float(np.where(a <= HUBER_K, a ** 2, 2 * HUBER_K * a - HUBER_K ** 2).sum())

    for it in range(1, max_iter + 1):
        J = np.empty((len(r), len(theta)))
        for j in range(len(theta)):
            th = theta.copy()
            th[j] += STEP[j]
            J[:, j] = (residuals(run(th), index, sig)[0] - r) / STEP[j]
            runs += 1
        a = np.abs(r)
        w = np.where(a <= HUBER_K, 1.0, HUBER_K / np.maximum(a, 1e-12))
        A = J.T @ (w[:, None] * J)
        b = -J.T @ (w * r)
        cost0 = huber(a)
        while True:
            step = np.linalg.solve(A + lam * np.diag(np.diag(A)), b)
            out_new = run(theta + step)
            runs += 1
            cost1 = huber(np.abs(residuals(out_new, index, sig)[0]))
            if cost1 <= cost0 or lam > 1e3:
                break
            lam = max(1e-3, 10 * lam)  # Levenberg: a step that raised the cost is shortened
        lam = lam / 10 if lam > 1e-3 else 0.0
        theta = theta + step
        r, _, _, sig = residuals(out_new, index)  # the next iteration compares at the new S
        hist.append((theta.copy(), float(np.sqrt(np.mean(r ** 2)))))
        if log:
            lx, ly, lz = theta[TH_LEVER]
            log(f"  iteration {it}: τ {theta[TH_TAU]:+.4f} s, lever arm ({lx:+.3f}, {ly:+.3f}, {lz:+.3f}) m, "
                f"rms whitened innovation {hist[-1][1]:.3f} (cost {cost0:.0f} → {cost1:.0f})")
        if np.all(np.abs(step) < np.asarray(tol)):
            converged = True
            break
    # covariance at θ̂ (Jacobian of the last iteration: the step since is below the tolerance)
    a = np.abs(r)
    w = np.where(a <= HUBER_K, 1.0, HUBER_K / np.maximum(a, 1e-12))
    A = J.T @ (w[:, None] * J)
    Ai = np.linalg.pinv(A)
    g = _epoch_scores(J, w * r, epochs)
    S = newey_west(g, _bandwidth(r, epochs, len(g)))
    cov = Ai @ S @ Ai
    return FitResult(theta, cov, float(np.sqrt(np.mean(r ** 2))), int(np.count_nonzero(r)), len(hist), runs,
                     converged, hist)
