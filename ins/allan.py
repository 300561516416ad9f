"""Allan deviation of IMU rate or increment data: τ grid, overlapping and plain estimators, EDF
confidence intervals, and detection of non-uniform sampling.

Definitions follow NIST SP 1065 (Riley 2008). Rate samples y_k (gyro rad/s, accel m/s²), each the
mean over one sample period τ0, are turned into their integral ("phase", rad or m/s)
x_0 = 0, x_{k+1} = x_k + τ0·(y_k − ȳ); increment samples (Δθ, Δv) are the phase steps directly.
With L = N + 1 phase points and τ = m·τ0:

- overlapping AVAR (SP 1065 eq. 11):  σ²(τ) = Σ_{i=0}^{L−2m−1} (x_{i+2m} − 2x_{i+m} + x_i)² / (2τ²(L−2m))
- plain AVAR (eq. 7): the same sum taken only over i = 0, m, 2m, …

Subtracting the mean ȳ before integrating keeps x small (an accelerometer's 9.8 m/s² would
otherwise cost ~6 digits in the second differences); the second difference cancels any linear
term exactly, so the result does not depend on it.

Confidence intervals use the equivalent degrees of freedom of the overlapping estimator (SP 1065
Table 5, the simple approximations of Howe, Allan and Barnes) for the power-law noise type α at
each τ, and χ² quantiles (SP 1065 eq. 45) — not σ/√n, which is far too narrow at long τ.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

import numpy as np

from ins.errors import InputError
from ins.stats import chi2_ppf

#: Confidence level of the default interval: ±1σ of a normal distribution.
ONE_SIGMA_CI = 0.6826894921370859

#: Below this many second differences (Σ over τ of L − 2m) the overlapping sums are taken with
#: numpy (about a 10 min, 100 Hz axis on the default grid), unless the compiled kernel of
#: :mod:`ins.allan_kernels` is loaded already. Above it the parallel kernel wins even counting
#: the import of numba and the load of its cache, which a short record never pays.
NUMPY_MAX_TERMS = 2_000_000


def _oavar_sums_numpy(x: np.ndarray, ms: np.ndarray) -> np.ndarray:
    """Σ (x_{i+2m} − 2x_{i+m} + x_i)² at each m (overlapping estimator), numpy."""
    L = len(x)
    out = np.zeros(len(ms))
    for j, m in enumerate(ms):
        m = int(m)
        d = x[2 * m:] - 2.0 * x[m:L - m] + x[:L - 2 * m]
        out[j] = float(d @ d)
    return out


def _avar_plain_sums(x: np.ndarray, ms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sums and counts of the plain (non-overlapping, stride m) estimator: the phase at every
    m-th point, its second differences."""
    L = len(x)
    sums = np.zeros(len(ms))
    counts = np.zeros(len(ms), dtype=np.int64)
    for j, m in enumerate(ms):
        m = int(m)
        n_terms = max((L - 1) // m - 1, 0)
        if n_terms:
            xs = x[:(n_terms + 1) * m + 1:m]
            d = xs[2:] - 2.0 * xs[1:-1] + xs[:-2]
            sums[j] = float(d @ d)
        counts[j] = n_terms
    return sums, counts


def _mean(y: np.ndarray) -> float:
    """Mean to remove before integrating; exactly the value for a constant channel, so that a
    dead axis gives an Allan deviation of exactly 0, not rounding noise."""
    if len(y) == 0:
        return 0.0
    if y.min() == y.max():
        return float(y[0])
    return float(y.mean())


def phase_from_rate(y: np.ndarray, tau0_s: float, out: np.ndarray | None = None) -> np.ndarray:
    """Integral of mean-removed rate samples: (N+1,) with x[0] = 0 (SP 1065 eq. 4 analogue).

    ``out`` (length N+1) lets a caller integrate in place and keep one array per axis in memory.
    """
    y = np.asarray(y, dtype=np.float64)
    n = len(y)
    if out is None:
        out = np.empty(n + 1)
    out[0] = 0.0
    np.subtract(y, _mean(y), out=out[1:])
    np.cumsum(out[1:], out=out[1:])
    out[1:] *= tau0_s
    return out


def phase_from_increments(d: np.ndarray) -> np.ndarray:
    """Integral of increment samples (Δθ rad, Δv m/s), mean step removed: (N+1,) with x[0] = 0."""
    d = np.asarray(d, dtype=np.float64)
    x = np.empty(len(d) + 1)
    x[0] = 0.0
    np.subtract(d, _mean(d), out=x[1:])
    np.cumsum(x[1:], out=x[1:])
    return x


def avar_sums(x: np.ndarray, m: np.ndarray, overlapping: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Sum of squared second differences of phase ``x`` and number of terms at each ``m``."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    m = np.ascontiguousarray(m, dtype=np.int64)
    if m.size and m.min() < 1:
        raise ValueError("averaging factors m must be ≥ 1")
    L = len(x)
    if not overlapping:
        return _avar_plain_sums(x, m)
    counts = np.maximum(L - 2 * m, 0).astype(np.int64)
    ok = counts > 0
    sums = np.zeros(len(m))
    if ok.any():
        if int(counts[ok].sum()) <= NUMPY_MAX_TERMS and "ins.allan_kernels" not in sys.modules:
            sums[ok] = _oavar_sums_numpy(x, m[ok])
        else:
            from ins.allan_kernels import oavar_block_sums

            sums[ok] = oavar_block_sums(x, m[ok]).sum(axis=0)  # pairwise sum over blocks
    return sums, counts


# --- τ grid ---------------------------------------------------------------------------------
def tau_grid(n_samples: int, tau0_s: float, per_decade: float = 10.0, max_frac: float = 0.1,
             tau_max_s: float | None = None, tau_min_s: float | None = None,
             include_tau_s: tuple[float, ...] = (1.0, 3.0), name: str = "input") -> np.ndarray:
    """Log-spaced averaging factors m (τ = m·τ0), unique integers, ``per_decade`` per decade.

    From one sample (or ``tau_min_s``) up to ``max_frac``·T (T/10 by default: beyond it the
    overlapping estimate has fewer than ~10 equivalent degrees of freedom for flicker noise) or
    ``tau_max_s`` if given, which must leave at least two τ-intervals in the record.
    ``include_tau_s`` adds the classic read-off points (1 s, 3 s) when they fall on the grid range.
    """
    T = n_samples * tau0_s
    if n_samples < 3:
        raise InputError(f"{name}: {n_samples} sample(s): too short for any Allan deviation (need ≥ 3)")
    m_cap = int(math.floor(max_frac * n_samples))
    if tau_max_s is not None:
        m_req = int(math.floor(tau_max_s / tau0_s + 1e-9))
        m_hard = (n_samples - 1) // 2  # at least two τ-intervals (one second difference)
        if m_req > m_hard:
            raise InputError(f"{name}: record of {T:.6g} s ({n_samples} samples at τ0 = {tau0_s:.6g} s) is too "
                             f"short for τ = {tau_max_s:g} s: the longest τ it supports is "
                             f"{m_hard * tau0_s:.6g} s (T/2); T/10 = {0.1 * T:.6g} s is the default cap")
        m_cap = m_req
    m_min = 1 if tau_min_s is None else max(1, int(round(tau_min_s / tau0_s)))
    m_cap = max(m_cap, 1)
    if m_min > m_cap:
        raise InputError(f"{name}: τ range empty: τ_min {m_min * tau0_s:g} s > τ_max {m_cap * tau0_s:g} s "
                         f"(record {T:.6g} s)")
    k = max(int(math.ceil(per_decade * math.log10(m_cap / m_min))) + 1, 1)
    m = np.unique(np.round(m_min * np.logspace(0, math.log10(m_cap / m_min), k)).astype(np.int64))
    extra = [int(round(t / tau0_s)) for t in include_tau_s
             if abs(t / tau0_s - round(t / tau0_s)) < 1e-6 and m_min <= round(t / tau0_s) <= m_cap]
    return np.unique(np.concatenate([m, np.asarray(extra, dtype=np.int64)]))


# --- equivalent degrees of freedom and confidence intervals ----------------------------------
def edf_overlapping(L: int, m: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """EDF of the overlapping AVAR, NIST SP 1065 Table 5 (simple approximations).

    ``L`` phase points, averaging factor ``m``, power-law exponent ``alpha`` of the frequency
    (rate) PSD: 2 white PM (quantization), 1 flicker PM, 0 white FM (ARW/VRW), −1 flicker FM
    (bias instability), −2 random-walk FM (rate random walk). α < −2 (rate ramp) uses the −2
    formula, the nearest one tabulated. Flicker FM at m = 1 is 2(N−2)²/(2.3N−4.9) (Stein 1985;
    without the square, as some transcriptions have it, it would be < 1 for any N).
    """
    m = np.asarray(m, dtype=float)
    a = np.broadcast_to(np.asarray(alpha), m.shape)
    N = float(L)
    out = np.empty_like(m)
    with np.errstate(all="ignore"):
        wpm = (N + 1) * (N - 2 * m) / (2 * (N - m))
        fpm = np.exp(np.sqrt(np.log((N - 1) / (2 * m)) * np.log((2 * m + 1) * (N - 1) / 4)))
        wfm = (3 * (N - 1) / (2 * m) - 2 * (N - 2) / N) * (4 * m ** 2) / (4 * m ** 2 + 5)
        ffm = np.where(m == 1, 2 * (N - 2) ** 2 / (2.3 * N - 4.9), 5 * N ** 2 / (4 * m * (N + 3 * m)))
        rwfm = (N - 2) / (m * (N - 3) ** 2) * ((N - 1) ** 2 - 3 * m * (N - 1) + 4 * m ** 2)
    out[:] = np.select([a >= 2, a == 1, a == 0, a == -1], [wpm, fpm, wfm, ffm], rwfm)
    # The approximations break down for the last few τ (L − 2m small): never claim more than the
    # number of terms nor less than one degree of freedom.
    n_terms = np.maximum(N - 2 * m, 1.0)
    return np.clip(np.nan_to_num(out, nan=1.0), 1.0, n_terms)


def _chi2_ppf(p: float, edf: np.ndarray) -> np.ndarray:
    # scipy.special is imported in the background by ins-allan (allan_report.preload)
    return chi2_ppf(p, edf)


def confidence_interval(dev: np.ndarray, edf: np.ndarray, ci: float = ONE_SIGMA_CI) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of a deviation from its EDF by χ² quantiles (SP 1065 eq. 45)."""
    dev = np.asarray(dev, dtype=float)
    edf = np.asarray(edf, dtype=float)
    p_lo = (1.0 - ci) / 2.0
    var = dev * dev
    lo = np.sqrt(edf * var / _chi2_ppf(1.0 - p_lo, edf))
    hi = np.sqrt(edf * var / _chi2_ppf(p_lo, edf))
    return lo, hi


def alpha_from_slope(tau_s: np.ndarray, adev: np.ndarray) -> np.ndarray:
    """Dominant power-law noise type at each τ from the local log-log slope μ of σ²(τ).

    σ² ∝ τ^μ with μ = −α − 1 for −2 ≤ α < 1 (and μ = −2 for α = 1, 2: white PM is taken, the
    quantization of an IMU). The slope is a least-squares line over a ±0.3-decade window so
    that scatter between neighbouring τ does not flip the type.
    """
    lt = np.log10(tau_s)
    lv = 2.0 * np.log10(np.maximum(adev, 1e-300))
    mu = np.full_like(lt, -1.0)  # white FM where no slope can be estimated
    for i in range(len(lt)):
        sel = np.abs(lt - lt[i]) <= 0.3
        if sel.sum() >= 2 and np.ptp(lt[sel]) > 0:
            mu[i] = np.polyfit(lt[sel], lv[sel], 1)[0]
        elif i > 0:
            mu[i] = mu[i - 1]
    alpha = np.clip(np.round(-mu - 1.0), -2, 1).astype(int)
    alpha[mu < -1.5] = 2
    return alpha


# --- results -------------------------------------------------------------------------------
@dataclass
class AllanResult:
    """Allan deviation of one channel (possibly pooled over several segments or sessions)."""

    tau_s: np.ndarray  # (K,) averaging times
    m: np.ndarray  # (K,) averaging factors
    adev: np.ndarray  # (K,) Allan deviation, rate units (rad/s or m/s²)
    adev_lo: np.ndarray  # (K,) lower bound of the confidence interval
    adev_hi: np.ndarray  # (K,) upper bound
    n_terms: np.ndarray  # (K,) second differences summed
    edf: np.ndarray  # (K,) equivalent degrees of freedom
    alpha: np.ndarray  # (K,) noise type assumed for the EDF
    tau0_s: float
    n_samples: int  # samples used (all segments)
    tau_cap_s: float  # largest τ asked for (the grid cap, e.g. T/10)
    overlapping: bool = True
    ci: float = ONE_SIGMA_CI
    sums: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)  # Σ d² per τ
    seg_L: list[int] = field(default_factory=list, repr=False)  # phase length of each segment

    @property
    def avar(self) -> np.ndarray:
        return self.adev ** 2

    def with_alpha(self, alpha: np.ndarray) -> "AllanResult":
        """Recompute EDF and interval for a new noise-type assignment (e.g. from a model fit)."""
        alpha = np.asarray(alpha, dtype=int)
        edf = _pooled_edf(self.seg_L, self.m, alpha, self.overlapping)
        lo, hi = confidence_interval(self.adev, edf, self.ci)
        return AllanResult(self.tau_s, self.m, self.adev, lo, hi, self.n_terms, edf, alpha, self.tau0_s,
                           self.n_samples, self.tau_cap_s, self.overlapping, self.ci, self.sums, self.seg_L)


def _pooled_edf(seg_L, m, alpha, overlapping):
    edf = np.zeros(len(m))
    for L in seg_L:
        ok = L - 2 * m >= 1
        if not ok.any():
            continue
        if overlapping:
            e = edf_overlapping(L, m, alpha)
        else:
            # Plain ADEV: terms are nearly independent for white FM; take the count (documented).
            e = np.maximum((L - 1) // m - 1, 1).astype(float)
        edf += np.where(ok, e, 0.0)
    return np.maximum(edf, 1.0)


def combine_sums(m: np.ndarray, tau0_s: float, parts: list[tuple[np.ndarray, np.ndarray, int]],
                 tau_cap_s: float, overlapping: bool = True, ci: float = ONE_SIGMA_CI,
                 alpha: np.ndarray | None = None) -> AllanResult:
    """Pool (sums, counts, L) of several segments into one result.

    Pooling adds the squared second differences of every segment and divides by the total count:
    each term is an unbiased estimate of 2τ²σ², so the pooled estimate is too, and no term ever
    straddles a gap. τ where no segment has a term are dropped.
    """
    sums = np.zeros(len(m))
    counts = np.zeros(len(m), dtype=np.int64)
    seg_L = []
    n_samples = 0
    for s, c, L in parts:
        sums += s
        counts += c
        seg_L.append(int(L))
        n_samples += int(L) - 1
    keep = counts > 0
    m = np.asarray(m)[keep]
    sums = sums[keep]
    counts = counts[keep]
    tau = m * tau0_s
    adev = np.sqrt(sums / (2.0 * tau * tau * counts))
    if alpha is None:
        alpha = alpha_from_slope(tau, adev) if len(tau) > 1 else np.zeros(len(tau), dtype=int)
    else:
        alpha = np.asarray(alpha)[keep]
    edf = _pooled_edf(seg_L, m, alpha, overlapping)
    lo, hi = confidence_interval(adev, edf, ci)
    return AllanResult(tau, m, adev, lo, hi, counts, edf, np.asarray(alpha, dtype=int), tau0_s, n_samples,
                       tau_cap_s, overlapping, ci, sums, seg_L)


def allan_deviation(data: np.ndarray | list[np.ndarray], tau0_s: float, m: np.ndarray | None = None, *,
                    kind: str = "rate", overlapping: bool = True, per_decade: float = 10.0,
                    max_frac: float = 0.1, tau_max_s: float | None = None, ci: float = ONE_SIGMA_CI,
                    name: str = "input") -> AllanResult:
    """Allan deviation of rate (``kind="rate"``) or increment (``kind="increment"``) samples.

    ``data`` is one uniformly sampled array, or a list of such segments (split at gaps, or
    sessions of one sensor) that are pooled. Increment results are in rate units (increment/τ0).
    """
    segs = [np.asarray(data, dtype=np.float64)] if isinstance(data, np.ndarray) else [np.asarray(s, dtype=np.float64) for s in data]
    n_total = sum(len(s) for s in segs)
    if m is None:
        longest = max(len(s) for s in segs) if segs else 0
        m = tau_grid(longest, tau0_s, per_decade, max_frac, tau_max_s, name=name)
    m = np.asarray(m, dtype=np.int64)
    parts = []
    for s in segs:
        if not np.isfinite(s).all():
            k = int(np.flatnonzero(~np.isfinite(s))[0])
            raise InputError(f"{name}: sample {k}: NaN or infinite value; drop or repair it before the Allan analysis")
        if kind == "rate":
            x = phase_from_rate(s, tau0_s)
        elif kind == "increment":
            x = phase_from_increments(s)  # already the integral (rad or m/s)
        else:
            raise ValueError(f"kind must be 'rate' or 'increment', got {kind!r}")
        sm, c = avar_sums(x, m, overlapping)
        parts.append((sm, c, len(x)))
    cap = float(m.max() * tau0_s) if m.size else 0.0
    res = combine_sums(m, tau0_s, parts, cap, overlapping, ci)
    res.n_samples = n_total
    return res


# --- sampling checks -------------------------------------------------------------------------
@dataclass
class SamplingReport:
    """What is wrong with a time axis, 0-based sample indices (rows of the input)."""

    tau0_s: float  # median sample spacing
    n: int
    gaps: list[tuple[int, float]]  # (index of the sample after the gap, missing samples)
    repeats: list[int]  # indices whose time equals (within τ0/2) the previous sample's
    backwards: list[int]  # indices whose time is before the previous sample's
    jitter_rel: float  # robust spread of the spacing, fraction of τ0

    @property
    def uniform(self) -> bool:
        return not (self.gaps or self.repeats or self.backwards)

    def describe(self, name: str, row_offset: int = 0, limit: int = 3, label: str = "sample") -> str:
        """One sentence; positions are 0-based sample indices (+ ``row_offset``, e.g. 2 for
        the line of a CSV with one header line and no comments)."""
        parts = []
        if self.gaps:
            ex = ", ".join(f"{label} {i + row_offset} ({miss:g} samples missing)" for i, miss in self.gaps[:limit])
            parts.append(f"{len(self.gaps)} time gap(s) > 1.5 τ0 (τ0 = {self.tau0_s:.6g} s), first at {ex}")
        if self.repeats:
            ex = ", ".join(f"{label} {i + row_offset}" for i in self.repeats[:limit])
            parts.append(f"{len(self.repeats)} repeated timestamp(s), first at {ex}")
        if self.backwards:
            ex = ", ".join(f"{label} {i + row_offset}" for i in self.backwards[:limit])
            parts.append(f"{len(self.backwards)} backward time step(s), first at {ex}")
        return f"{name}: non-uniform sampling: " + "; ".join(parts)


def check_sampling(t_s: np.ndarray, tau0_s: float | None = None, gap_factor: float = 1.5,
                   start_index: int = 0, prev_t_s: float | None = None) -> SamplingReport:
    """Find gaps (Δt > gap_factor·τ0), repeated and backward timestamps in ``t_s``.

    ``start_index``/``prev_t_s`` let a streaming caller check chunk by chunk.
    """
    t = np.asarray(t_s, dtype=np.float64)
    if prev_t_s is not None:
        t = np.concatenate([[prev_t_s], t])
        base = start_index - 1
    else:
        base = start_index
    d = np.diff(t)
    if tau0_s is None:
        pos = d[d > 0]
        tau0_s = float(np.median(pos)) if pos.size else float("nan")
    gap_i = np.flatnonzero(d > gap_factor * tau0_s)
    rep_i = np.flatnonzero((d >= 0) & (d < 0.5 * tau0_s))
    back_i = np.flatnonzero(d < 0)
    gaps = [(int(i + 1 + base), float(round(d[i] / tau0_s) - 1)) for i in gap_i]
    good = d[(d >= 0.5 * tau0_s) & (d <= gap_factor * tau0_s)]
    jit = float(1.4826 * np.median(np.abs(good - tau0_s)) / tau0_s) if good.size else 0.0
    return SamplingReport(tau0_s, len(t_s), gaps, [int(i + 1 + base) for i in rep_i],
                          [int(i + 1 + base) for i in back_i], jit)


# --- streaming analysis of IMU records ---------------------------------------------------------
#: The six channels of an IMU record, in ImuBatch column order (gyro rad/s, then accel m/s²).
CHANNELS = ("gx", "gy", "gz", "ax", "ay", "az")
GAP_POLICIES = ("error", "split", "fill")


@dataclass
class Spool:
    """One IMU record, checked and written to disk one float64 file per channel.

    Holding six 24 h axes in memory would be 6 × 69 MB; the spool lets the analysis hold one axis
    (its phase array) at a time. ``segments`` are [start, end) sample ranges that are uniformly
    sampled (one, unless gaps were split).
    """

    name: str
    files: list[str]
    n: int
    tau0_s: float
    segments: list[tuple[int, int]]
    sampling: SamplingReport
    filled: int = 0  # samples inserted by the "fill" policy
    dropped: int = 0  # repeated-timestamp samples dropped

    def read_channel(self, c: int, start: int, stop: int, out: np.ndarray) -> np.ndarray:
        """Samples [start, stop) of channel ``c`` into ``out`` (a float64 view of that length)."""
        with open(self.files[c], "rb") as fh:
            fh.seek(start * 8)
            mv = memoryview(out).cast("B")
            got = fh.readinto(mv)
        if got != (stop - start) * 8:
            raise InputError(f"{self.name}: spool file {self.files[c]} truncated")
        return out


def _channel_major(b, name: str, n_in: int) -> np.ndarray:
    """(6, n) channels of batch ``b`` (gyro rad/s, accel m/s²), checked finite with its times."""
    t = b.t_s
    # channel-major (6, n): each channel's run is one contiguous write to its spool file
    y = getattr(b, "y", None)  # ins.log.stream.ImuColumns are channel-major already
    if y is None:
        y = np.concatenate([b.omega_ib_b_rps.T, b.f_ib_b_mps2.T])
    if not (np.isfinite(y).all() and np.isfinite(t).all()):
        bad = ~np.isfinite(y).all(axis=0) | ~np.isfinite(t)
        k = int(np.flatnonzero(bad)[0])
        raise InputError(f"{name}: sample {n_in + k}: NaN or infinite value; drop or repair it before "
                         f"the Allan analysis")
    return y


def _first_tau0(t: np.ndarray, dt_s: np.ndarray, name: str) -> float:
    """Sample period (s) from the first batch: median positive time step, else its dt."""
    d = np.diff(t)
    d = d[d > 0]
    if d.size == 0:
        if len(t) > 1:
            raise InputError(f"{name}: sample 1: time does not advance (t = {t[0]!r} s)")
        tau0 = float(dt_s[0]) if np.isfinite(dt_s[0]) and dt_s[0] > 0 else None
    else:
        # 10 significant digits: timestamps like 1000 + k/50 give 0.0199999999999818,
        # which would put τ = 1 s at 0.99999999999909 s
        tau0 = float(f"{float(np.median(d)):.10g}")
    if tau0 is None:
        raise InputError(f"{name}: cannot tell the sample period from one sample")
    return tau0


def _chunk_pieces(n: int, gap_local) -> list[tuple[int, int, float | None]]:
    """A chunk of n samples cut at its gaps [(local index, missing samples)]: (a, z, None) for
    each run of samples [a, z) and (i, i, missing) for the gap before sample i, in order."""
    pos = 0
    pieces = []
    for gi, miss in gap_local:
        pieces.append((pos, gi, None))
        pieces.append((gi, gi, miss))
        pos = gi
    pieces.append((pos, n, None))
    return pieces


@dataclass
class _SpoolWriter:
    """The six open spool files and what has been written to them."""
    fhs: list
    n_out: int = 0
    prev_row: np.ndarray | None = None
    seg_starts: list = field(default_factory=lambda: [0])
    filled: int = 0

    def write(self, sel: np.ndarray) -> None:
        """Append (6, k) channel-major samples."""
        for c in range(6):
            self.fhs[c].write(np.ascontiguousarray(sel[c]))  # no copy when contiguous
        self.n_out += sel.shape[1]
        if sel.shape[1]:
            self.prev_row = sel[:, -1].copy()

    def cut(self) -> None:
        """Start a new uniform segment (a gap under the "split" policy)."""
        if self.n_out > self.seg_starts[-1]:
            self.seg_starts.append(self.n_out)

    def fill(self, k: int, nxt: np.ndarray) -> None:
        """Insert k samples linearly interpolated from the last written row to ``nxt``."""
        lo = self.prev_row if self.prev_row is not None else nxt
        w = (np.arange(1, k + 1) / (k + 1))[:, None]
        ins = lo[None, :] * (1 - w) + nxt[None, :] * w
        for c in range(6):
            self.fhs[c].write(np.ascontiguousarray(ins[:, c]).tobytes())
        self.n_out += k
        self.filled += k

    def segments(self) -> list[tuple[int, int]]:
        bounds = self.seg_starts + [self.n_out]
        return [(a, z) for a, z in zip(bounds[:-1], bounds[1:]) if z > a]


def _check_chunk(rep: SamplingReport, name: str, gaps: str, csv: bool) -> None:
    """Raise for a backward step, and for gaps or repeats under the "error" policy."""
    if rep.backwards:
        i = rep.backwards[0]
        raise InputError(rep.describe(name) + f" (sample {i}: time goes backwards; "
                         "sort or repair the record)")
    if gaps == "error" and (rep.gaps or rep.repeats):
        where = rep.describe(name) if not csv else rep.describe(name, 2, label="line")
        raise InputError(where + "; choose --gaps split (analyse the uniform "
                         "segments and pool them) or --gaps fill (interpolate short gaps)")


def spool_imu(batches, workdir: str, name: str, gaps: str = "error", gap_factor: float = 1.5,
              progress=None, csv: bool = False) -> Spool:
    """Check the sampling of an IMU stream chunk by chunk and spool it to ``workdir``.

    ``gaps``: ``"error"`` (default) raises :class:`InputError` naming the first bad rows;
    ``"split"`` drops repeated timestamps and cuts segments at gaps (pooled later: no term
    straddles a gap); ``"fill"`` drops repeats and fills each gap with samples linearly
    interpolated between its neighbours (for short gaps; the count is reported). A backward time
    step is always an error. Positions in messages are 0-based sample indices of the input;
    ``csv=True`` also gives the file line (sample + 2: one header line, no comment lines).
    """
    import os
    import tempfile

    if gaps not in GAP_POLICIES:
        raise ValueError(f"gaps must be one of {GAP_POLICIES}")
    os.makedirs(workdir, exist_ok=True)
    # unique names: the same input given twice must not share spool files
    out = _SpoolWriter([tempfile.NamedTemporaryFile(mode="wb", dir=workdir, prefix=f"{c}_", suffix=".f64",
                                                    delete=False) for c in CHANNELS])
    files = [fh.name for fh in out.fhs]
    tau0 = None
    n_in = 0  # input samples seen
    prev_t = None
    all_gaps: list[tuple[int, float]] = []
    all_rep: list[int] = []
    all_back: list[int] = []
    jit = []
    dropped = 0
    try:
        for b in batches:
            if len(b) == 0:
                continue
            t = b.t_s
            y = _channel_major(b, name, n_in)
            if tau0 is None:
                tau0 = _first_tau0(t, b.dt_s, name)
            rep = check_sampling(t, tau0, gap_factor, start_index=n_in, prev_t_s=prev_t)
            jit.append(rep.jitter_rel)
            all_gaps += rep.gaps
            all_rep += rep.repeats
            all_back += rep.backwards
            _check_chunk(rep, name, gaps, csv)
            keep = np.ones(len(t), dtype=bool)
            if rep.repeats:
                keep[np.asarray(rep.repeats) - n_in] = False
                dropped += len(rep.repeats)
            # Walk the gaps of this chunk in order: write the piece before each, then fill or cut.
            for a, z, miss in _chunk_pieces(len(t), [(i - n_in, miss) for i, miss in rep.gaps]):
                if miss is None:
                    out.write(y[:, a:z] if keep[a:z].all() else y[:, a:z][:, keep[a:z]])
                elif gaps == "split":
                    out.cut()
                else:  # fill
                    out.fill(int(miss), y[:, a])
            prev_t = float(t[-1])
            n_in += len(t)
            if progress is not None:
                progress(len(t))
    finally:
        for fh in out.fhs:
            fh.close()
    if tau0 is None or out.n_out == 0:
        raise InputError(f"{name}: no IMU samples")
    sampling = SamplingReport(tau0, n_in, all_gaps, all_rep, all_back, float(np.median(jit)) if jit else 0.0)
    return Spool(name, files, out.n_out, tau0, out.segments(), sampling, out.filled, dropped)


def spool_parts(spool: Spool, c: int, m: np.ndarray, overlapping: bool = True,
                kind: str = "rate") -> list[tuple[np.ndarray, np.ndarray, int]]:
    """(sums, counts, L) of each uniform segment of channel ``c``: one phase array in memory."""
    parts = []
    for a, z in spool.segments:
        n = z - a
        x = np.empty(n + 1)
        spool.read_channel(c, a, z, x[1:])
        x[0] = 0.0
        x[1:] -= _mean(x[1:])
        np.cumsum(x[1:], out=x[1:])
        if kind == "rate":
            x[1:] *= spool.tau0_s
        parts.append(avar_sums(x, m, overlapping) + (n + 1,))
        del x
    return parts
