"""IEEE Std 952-1997 noise-model fit of an Allan variance curve, and the classic read-offs.

Model (IEEE 952 Annex C, two-sided PSD convention, rate units):

    σ²(τ) = 3Q²/τ² + N²/τ + (2 ln2/π)·B² + K²τ/3 + R²τ²/2

Q quantization (rad or m/s), N white rate noise (ARW/VRW, rad/s/√Hz or m/s²/√Hz), B bias
instability (rad/s or m/s²), K rate random walk (rad/s/√s or m/s²/√s), R rate ramp (rad/s² or
m/s³). The unknowns c = (Q², N², B², K², R²) enter linearly and must be ≥ 0: a weighted
non-negative least-squares fit (exact, over the 2⁵ supports: :func:`nnls_small`). The weight of each τ is the
inverse variance of its AVAR estimate, var(σ̂²) ≈ 2σ⁴/EDF, with σ² from the model of the previous
iteration (iteratively reweighted, so low points are not favoured as they are when the data
weigh themselves) plus a small model-error floor, and the EDF recomputed for the noise type the model says dominates at that τ.

A term is *identifiable* when the record constrains it: its coefficient exceeds twice its
standard error and it supplies at least 20 % of the model variance somewhere in the fitted τ
range. Otherwise it is reported as not identifiable (``None``) with an upper bound, never as a
number the filter could mistake for a measurement (K from a short record is the usual case).

Standard errors come from the weighted normal equations, scaled by a correlation factor
(neighbouring τ of an overlapping ADEV are strongly correlated, which the normal equations
ignore, see :func:`fit_noise`); identifiability is judged on these statistical errors. The
reported σ and upper bounds are further scaled by √χ²_red when the model misfits (a real
sensor's bumps from temperature control or filters are not IEEE terms, and would otherwise make
every term look unidentifiable wherever the misfit is). The read-offs' intervals
(from the ADEV's own χ² interval at one τ) are given beside them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ins.allan import AllanResult

TERMS = ("quantization", "white", "bias_instability", "rate_random_walk", "rate_ramp")
#: Power-law exponent α of the rate PSD each term is (for the EDF): white PM, white FM, flicker
#: FM, random-walk FM, and rate ramp (not a power-law noise; treated as random-walk FM).
TERM_ALPHA = np.array([2, 0, -1, -2, -2])
#: Order in which unidentifiable terms are dropped (indices into TERMS): R, Q, K, B, N.
DROP_ORDER = (4, 0, 3, 2, 1)
#: IEEE 952: the flicker floor is σ = √(2 ln2/π)·B = 0.6643·B.
FLICKER_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
#: First-order Gauss–Markov: its Allan deviation peaks at τ ≈ 1.89·T_c (IEEE 952 Annex C.6).
GM_PEAK_RATIO = 1.89


def basis(tau_s: np.ndarray) -> np.ndarray:
    """(K, 5) σ² contributions per unit coefficient², columns in :data:`TERMS` order."""
    t = np.asarray(tau_s, dtype=float)
    return np.column_stack([3.0 / t ** 2, 1.0 / t, np.full_like(t, FLICKER_FLOOR ** 2), t / 3.0, t ** 2 / 2.0])


def local_slope(tau_s: np.ndarray, adev: np.ndarray, half_width_dec: float = 0.3) -> np.ndarray:
    """d log σ / d log τ by a least-squares line over ±``half_width_dec`` decades."""
    lt = np.log10(tau_s)
    ls = np.log10(np.maximum(adev, 1e-300))
    out = np.full(len(lt), np.nan)
    for i in range(len(lt)):
        sel = np.abs(lt - lt[i]) <= half_width_dec
        if sel.sum() >= 2 and np.ptp(lt[sel]) > 0:
            out[i] = np.polyfit(lt[sel], ls[sel], 1)[0]
    return out


@dataclass
class ReadOff:
    """A classic graphical read-off with its interval (from the ADEV's χ² interval)."""

    value: float | None  # SI, None when the curve has no such region
    lo: float | None
    hi: float | None
    tau_s: float | None  # τ where it was read
    note: str = ""

    def as_dict(self) -> dict:
        return {"value": self.value, "lo": self.lo, "hi": self.hi, "tau_s": self.tau_s, "note": self.note}


@dataclass
class NoiseFit:
    """Result of :func:`fit_noise` for one channel (SI units throughout)."""

    value: np.ndarray  # (5,) fitted coefficients (Q, N, B, K, R), ≥ 0
    sigma: np.ndarray  # (5,) 1σ standard errors of the coefficients
    identifiable: np.ndarray  # (5,) bool
    upper: np.ndarray  # (5,) ~95 % upper bound (value + 2σ)
    max_fraction: np.ndarray  # (5,) largest share of the model variance over the fitted τ
    tau_s: np.ndarray  # the τ fitted
    chi2_red: float
    tau_min_s: float  # τ of the smallest ADEV point
    adev_min: float
    corr_time_s: float  # Gauss–Markov correlation time τ_min / 1.89
    corr_time_note: str
    readoffs: dict[str, ReadOff] = field(default_factory=dict)
    alpha: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # noise type per τ
    note: str = ""  # why there is no fit, if there is none

    def coef(self, term: str) -> float | None:
        """The coefficient of ``term`` if identifiable, else None."""
        j = TERMS.index(term)
        return float(self.value[j]) if self.identifiable[j] else None

    def model_adev(self, tau_s: np.ndarray, only: str | None = None) -> np.ndarray:
        """Allan deviation of the fitted model (or of one term)."""
        c2 = self.value ** 2
        if only is not None:
            c2 = np.where(np.arange(5) == TERMS.index(only), c2, 0.0)
        return np.sqrt(basis(tau_s) @ c2)

    def as_dict(self) -> dict:
        d = {t: self.coef(t) for t in TERMS}
        d.update({
            "sigma": {t: float(self.sigma[j]) for j, t in enumerate(TERMS)},
            "estimate": {t: float(self.value[j]) for j, t in enumerate(TERMS)},
            "upper_bound": {t: float(self.upper[j]) for j, t in enumerate(TERMS)},
            "identifiable": {t: bool(self.identifiable[j]) for j, t in enumerate(TERMS)},
            "chi2_reduced": self.chi2_red,
            "tau_min_s": self.tau_min_s,
            "adev_min": self.adev_min,
            "correlation_time_s": self.corr_time_s,
            "correlation_time_note": self.corr_time_note,
            "readoff": {k: v.as_dict() for k, v in self.readoffs.items()},
            "note": self.note,
        })
        return d


def _support_solutions(A: np.ndarray, b: np.ndarray, sups: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares solutions (C, k) and residual norms² (C,) of ``b`` on each column support
    in ``sups`` (C, k), batched: QR of every (m, k) submatrix at once."""
    As = np.ascontiguousarray(np.moveaxis(A[:, sups], 1, 0))  # (C, m, k)
    try:
        Q, R = np.linalg.qr(As)
        c = np.linalg.solve(R, np.einsum("cmk,m->ck", Q, b)[..., None])[..., 0]
    except np.linalg.LinAlgError:  # a rank-deficient support in the batch: one at a time
        c = np.array([np.linalg.lstsq(M, b, rcond=None)[0] for M in As])
    r = np.einsum("cmk,ck->cm", As, c) - b
    return c, np.einsum("cm,cm->c", r, r)


def nnls_small(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """min ‖Ac − b‖ subject to c ≥ 0, exactly, for a few columns (≤ 8).

    The problem is convex, so its minimum is the unconstrained least-squares solution on its own
    support S, which is then ≥ 0; every support whose least-squares solution is ≥ 0 gives a
    feasible point, so the best of those is the minimum. With the 5 IEEE-952 terms that is 31
    small solves, batched by support size: faster than importing scipy.optimize (which
    Lawson–Hanson would need), and the same answer to rounding (tests/test_noise_tools.py).
    """
    from itertools import combinations

    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    n = A.shape[1]
    if n > 8:
        raise ValueError(f"nnls_small: {n} columns; it enumerates 2^n supports (≤ 8 columns)")
    best, best_r = np.zeros(n), float(b @ b)
    for k in range(1, n + 1):
        sups = np.array(list(combinations(range(n), k)), dtype=np.int64)
        c, rr = _support_solutions(A, b, sups)
        ok = np.flatnonzero(np.all(c >= 0, axis=1) & np.isfinite(rr))
        if ok.size == 0:
            continue
        j = int(ok[np.argmin(rr[ok])])
        if rr[j] < best_r * (1.0 - 1e-12):  # strictly better; ties keep the smaller support
            best_r = float(rr[j])
            best = np.zeros(n)
            best[sups[j]] = c[j]
    return best


def _wnnls(Phi: np.ndarray, s2: np.ndarray, w: np.ndarray) -> np.ndarray:
    """min Σ w (Φc − s²)² subject to c ≥ 0, with column scaling for conditioning."""
    A = Phi * np.sqrt(w)[:, None]
    b = s2 * np.sqrt(w)
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    return nnls_small(A / scale, b) / scale


def _weights(edf: np.ndarray, model: np.ndarray, floor: float) -> np.ndarray:
    """1 / var(σ̂²): statistical 2σ⁴/EDF plus a model-error floor (floor·σ²)²."""
    return 1.0 / (np.maximum(model, 1e-300) ** 2 * (2.0 / edf + floor ** 2))


def _fit_terms(res: AllanResult, use: np.ndarray, iterations: int, inflate: float, floor: float):
    """IRLS fit with the terms in ``use``; returns (c², σ(c²), model, result with α, χ²_red)."""
    tau = res.tau_s
    # Work in units of the median σ²: a gyro's 1e-12 rad²/s² squared in the weights would
    # underflow. Scale back at the end.
    s_ref = float(np.median(res.adev ** 2))
    s2 = res.adev ** 2 / s_ref
    Phi_u = basis(tau)[:, use]
    r = res
    model = np.maximum(s2, 1e-12)
    c = np.zeros(use.sum())
    for _ in range(iterations):
        w = _weights(r.edf, model, floor)
        c = _wnnls(Phi_u, s2, w)
        model = np.maximum(Phi_u @ c, 1e-12)
        dom = np.argmax(Phi_u * c[None, :], axis=1)
        r = r.with_alpha(TERM_ALPHA[use][dom])
    w = _weights(r.edf, model, floor)
    resid = (s2 - model) * np.sqrt(w)
    dof = max(len(tau) - int((c > 0).sum()), 1)
    chi2_red = float(resid @ resid / dof)
    # Standard errors of c² from the weighted normal equations (all used terms free).
    A = Phi_u * np.sqrt(w)[:, None]
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    An = A / scale
    cov = np.linalg.pinv(An.T @ An, rcond=1e-12) / np.outer(scale, scale)
    cov *= inflate
    sig_stat = np.sqrt(np.maximum(np.diag(cov), 0.0)) * s_ref
    return c * s_ref, sig_stat, sig_stat * math.sqrt(max(chi2_red, 1.0)), model * s_ref, r, chi2_red


def fit_noise(res: AllanResult, terms: tuple[str, ...] = TERMS, iterations: int = 4,
              min_share: float = 0.2, independent_per_decade: float = 2.5,
              model_floor: float = 0.02, tau_min_s: float | None = None) -> NoiseFit:
    """Weighted NNLS fit of the IEEE 952 model to ``res`` and the classic read-offs.

    All ``terms`` are fitted; then, while some term is not identifiable, one of those is dropped
    (rate ramp first, then quantization, rate random walk, bias instability: the order of how
    rarely a MEMS record shows them; K and R are nearly degenerate over one day, so dropping
    by significance can remove both and push their rise into B) and the rest refitted, so that a term the data cannot
    see (K or R from a short record) does not distort the ones it can. A dropped term keeps the
    upper bound of the last fit that had it.

    ``independent_per_decade``: overlapping ADEV points closer than ~0.4 decade are strongly
    correlated, so the covariance from the (independence-assuming) normal equations is scaled
    by (points per decade) / this number.

    ``model_floor``: relative error of σ² below which no τ is trusted (2 %, i.e. 1 % in σ). At
    short τ the EDF is in the millions, and a real sensor's anti-alias and averaging filters
    bend the curve away from the IEEE model there; without the floor those few points would
    outweigh the whole floor and long-τ region.

    ``tau_min_s``: shortest τ fitted, 10·τ0 by default. The first decade of a MEMS record is
    shaped by the sensor's decimation/averaging filter and sample-and-hold repeats (white noise
    there is not flat), which the IEEE model does not have. The read-offs use every τ.
    """
    full = res
    t_lo = 10.0 * res.tau0_s if tau_min_s is None else tau_min_s
    ok = np.isfinite(res.adev) & (res.adev > 0)
    if ok.sum() < 3:
        return _no_fit(res, "fewer than 3 τ with a nonzero Allan deviation (a constant or dead channel)")
    if not ok.all():
        res = _subset(res, ok)
        full = res
    sel = res.tau_s >= t_lo * (1 - 1e-9)
    if sel.sum() >= 3:
        res = _subset(res, sel)
    tau = res.tau_s
    if len(tau) < 2:
        raise ValueError("need at least two τ to fit a noise model")
    per_dec = (len(tau) - 1) / max(np.log10(tau[-1] / tau[0]), 1e-9)
    inflate = max(per_dec / independent_per_decade, 1.0)
    use = np.array([t in terms for t in TERMS])
    value = np.zeros(5)
    sigma = np.full(5, np.inf)
    upper = np.zeros(5)
    share = np.zeros(5)
    ident = np.zeros(5, dtype=bool)
    while True:
        c, sig_c2, sig_rep, model, r, chi2_red = _fit_terms(res, use, iterations, inflate, model_floor)
        frac = (basis(tau)[:, use] * c[None, :]) / model[:, None]
        idx = np.flatnonzero(use)
        for k, j in enumerate(idx):
            value[j] = math.sqrt(c[k])
            # σ of the coefficient from σ of its square: d√c = dc/(2√c); at c = 0 use √σ_c.
            sigma[j] = sig_rep[k] / (2.0 * value[j]) if value[j] > 0 else math.sqrt(sig_rep[k])
            upper[j] = math.sqrt(c[k] + 2.0 * sig_rep[k])
            share[j] = float(frac[:, k].max())
            ident[j] = c[k] > 2.0 * sig_c2[k] and share[j] >= min_share
        bad = [k for k, j in enumerate(idx) if not ident[j]]
        if not bad or len(idx) <= 1:
            break
        j = next(j for j in DROP_ORDER if j in idx[bad])
        use[j] = False
        value[j] = 0.0

    # τ of the Allan minimum: the fitted model's when it turns up inside the range (K or R
    # identified: smoother than the data), else the data's.
    i_min = int(np.argmin(res.adev))
    tau_min = float(tau[i_min])
    where = "data"
    if ident[3] or ident[4]:
        tt = np.logspace(np.log10(tau[0]), np.log10(tau[-1]), 400)
        c2 = np.where(ident, value, 0.0) ** 2
        j = int(np.argmin(basis(tt) @ c2))
        if 0 < j < len(tt) - 1:
            tau_min, where = float(tt[j]), "fitted model"
    if where == "data" and i_min == len(tau) - 1:
        note = (f"Allan minimum at the longest τ analysed ({tau_min:g} s): the curve never turns up, "
                f"so τ_c = τ_min/{GM_PEAK_RATIO} is a lower bound")
    else:
        note = (f"τ at the Allan minimum of the {where} ({tau_min:.4g} s) / {GM_PEAK_RATIO} "
                f"(first-order Gauss–Markov peak, IEEE 952 C.6)")
    return NoiseFit(value, sigma, ident, upper, share, tau, chi2_red, tau_min, float(res.adev[i_min]),
                    tau_min / GM_PEAK_RATIO, note, readoffs=readoffs(full), alpha=_alpha_full(full, value))


def _subset(res: AllanResult, sel: np.ndarray) -> AllanResult:
    from dataclasses import replace

    return replace(res, tau_s=res.tau_s[sel], m=res.m[sel], adev=res.adev[sel], adev_lo=res.adev_lo[sel],
                   adev_hi=res.adev_hi[sel], n_terms=res.n_terms[sel], edf=res.edf[sel], alpha=res.alpha[sel],
                   sums=res.sums[sel] if len(res.sums) == len(sel) else res.sums)


def _no_fit(res: AllanResult, why: str) -> NoiseFit:
    """A fit that identifies nothing (all coefficients 0, not identifiable), saying why."""
    z = np.zeros(5)
    fit = NoiseFit(z.copy(), np.full(5, np.inf), np.zeros(5, dtype=bool), z.copy(), z.copy(), res.tau_s,
                   float("nan"), float("nan"), 0.0, 0.0, f"no fit: {why}",
                   readoffs={t: ReadOff(None, None, None, None, why) for t in ("white", "bias_instability",
                                                                             "rate_random_walk")},
                   alpha=res.alpha)
    fit.note = why
    return fit


def _alpha_full(res: AllanResult, value: np.ndarray) -> np.ndarray:
    """Noise type per τ of the whole curve: the dominant fitted term (slope-based where none)."""
    contrib = basis(res.tau_s) * (value ** 2)[None, :]
    if not np.any(contrib > 0):
        return res.alpha
    return TERM_ALPHA[np.argmax(contrib, axis=1)]


def readoffs(res: AllanResult) -> dict[str, ReadOff]:
    """Classic read-offs: N at τ = 1 s on the −½ line, B = σ_min/0.664, K at τ = 3 s on the +½ line."""
    tau, adev, lo, hi = res.tau_s, res.adev, res.adev_lo, res.adev_hi
    slope = local_slope(tau, adev)
    out: dict[str, ReadOff] = {}

    # N: the −½ line through the point nearest τ = 1 s whose local slope is within ±0.15 of −½.
    cand = np.flatnonzero(np.abs(slope + 0.5) <= 0.15)
    if cand.size:
        i = int(cand[np.argmin(np.abs(np.log10(tau[cand])))])
        f = math.sqrt(tau[i])  # σ_line(1 s) = σ(τ)·√τ
        note = "σ(1 s)" if abs(tau[i] - 1.0) < 1e-9 else f"−½ line through τ = {tau[i]:g} s, read at 1 s"
        out["white"] = ReadOff(float(adev[i] * f), float(lo[i] * f), float(hi[i] * f), float(tau[i]), note)
    else:
        out["white"] = ReadOff(None, None, None, None, "no −½ slope region in the curve")

    i = int(np.argmin(adev))
    out["bias_instability"] = ReadOff(float(adev[i] / FLICKER_FLOOR), float(lo[i] / FLICKER_FLOOR),
                                      float(hi[i] / FLICKER_FLOOR), float(tau[i]),
                                      "σ_min / 0.664" + (" (minimum at the last τ: an upper bound)" if i == len(tau) - 1 else ""))

    # K: the +½ line through the longest τ whose local slope is within ±0.2 of +½, read at 3 s.
    cand = np.flatnonzero(np.abs(slope - 0.5) <= 0.2)
    if cand.size:
        i = int(cand[-1])
        f = math.sqrt(3.0 / tau[i])
        out["rate_random_walk"] = ReadOff(float(adev[i] * f), float(lo[i] * f), float(hi[i] * f), float(tau[i]),
                                          f"+½ line through τ = {tau[i]:g} s, read at 3 s")
    else:
        out["rate_random_walk"] = ReadOff(None, None, None, None,
                                          "not identifiable: no +½ slope region (record too short)")
    return out
