"""Stationarity detection: is the IMU at rest, and where does it move?

Test statistic (per axis, per sample): the sample variance of the angular rate and of the
specific force over a moving window of ``window_s`` centred on the sample, computed with
cumulative sums (O(N), no Python loop over samples).

Thresholds come from the noise profile. At rest a white-noise channel with two-sided density N
(rad/√s or m/s/√s, IEEE-952 convention, as :mod:`ins.sim.imu_errors` generates it) has a
per-sample variance σ² = N²·f_s. The sample variance of W samples is then σ²·χ²_{W−1}/(W−1),
and a window is "moving" when its variance exceeds

    (σ² + v²) · q_k(χ²_{W−1}/(W−1))          k = ``threshold_sigma``

with q_k the quantile whose tail probability is that of k normal σ (:func:`chi2_ratio_quantile`)

on any axis of either sensor. ``v`` is the **vibration allowance**: an rms (rad/s, m/s²) that a
platform at rest shows on top of sensor noise and that Allan analysis does not see (a periodic
line averages out at τ = 1 s). Example: drive-0708's car at engine idle shows 2.7 °/s rms on the
pitch gyro (a 31 Hz line) against 0.43 °/s from its own 1 s Allan value. The defaults depend on
the platform: :data:`VIBRATION_ALLOWANCE` (bench "other": none beyond noise; "wheeled": engine
running). The accelerometer channel is what separates a car at idle from a car driving: driving
raises its 0.5 s std to ≥ 0.8 m/s² on some axis in most windows, idle stays at 0.05–0.14 m/s²,
people moving in the car reach 0.35 m/s² and a door 0.49 m/s² (:func:`ins.align.align_static`
drops such sub-second knocks).

Known blind spot of any variance test: a perfectly smooth motion (constant rate, constant
acceleration) does not raise the variance. :func:`ins.align.align_static` adds checks of the
mean rate (against Earth rate plus the gyro's turn-on bias) and of the mean specific-force
magnitude (against gravity) for that case.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ins.config import NoiseModel

#: Vibration allowance per platform type: (gyro rms rad/s, accel rms m/s²). "wheeled" is sized
#: on drive-0708's engine idle (pitch gyro 2.7 °/s, accelerometers ≤ 0.14 m/s² rms at rest, up to
#: 0.35 m/s² while people move in the car, where the threshold ends near 0.43 m/s²);
#: "other" is a bench or a tripod.
VIBRATION_ALLOWANCE: dict[str, tuple[float, float]] = {
    "other": (0.0, 0.0),
    "wheeled": (math.radians(4.0), 0.25),
}


@dataclass
class StationaryTest:
    """The detector's internals, for reports: per-sample window std and the thresholds (SI)."""

    gyro_std_rps: np.ndarray  # (N,3) moving-window std of the angular rate
    accel_std_mps2: np.ndarray  # (N,3) moving-window std of the specific force
    gyro_threshold_rps: np.ndarray  # (3,) std above which the window moves
    accel_threshold_mps2: np.ndarray  # (3,)
    window_samples: int
    mask: np.ndarray  # (N,) bool, True = stationary


def _rate_hz(dt_s, n: int) -> float:
    dt = np.asarray(dt_s, dtype=float)
    if dt.ndim == 0:
        d = float(dt)
    else:
        good = dt[np.isfinite(dt) & (dt > 0)]
        d = float(np.median(good)) if good.size else float("nan")
    if not (math.isfinite(d) and d > 0):
        raise ValueError("sample interval dt_s must be positive and finite")
    return 1.0 / d


def moving_std(x: np.ndarray, w: int) -> np.ndarray:
    """(N,k) standard deviation over a window of ``w`` samples centred on each sample.

    Windows are clipped at the ends (fewer samples there). Cumulative sums of the de-meaned data
    keep the difference of large sums accurate for long records; full windows are differences of
    shifted slices (no fancy indexing: 3 M samples × 3 axes in well under a second).
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n == 0:
        return np.zeros_like(x)
    x = x - x.mean(axis=0)
    k = x.shape[1]
    w = max(int(w), 2)
    c1 = np.empty((n + 1, k))
    c2 = np.empty((n + 1, k))
    c1[0] = 0.0
    c2[0] = 0.0
    np.cumsum(x, axis=0, out=c1[1:])
    np.cumsum(x * x, axis=0, out=c2[1:])
    h = w // 2
    out = np.empty_like(x)
    if n >= w:
        # sample i has the window [i − h, i − h + w); full for h ≤ i ≤ n − w + h
        s1 = c1[w:] - c1[:-w]
        s2 = c2[w:] - c2[:-w]
        s2 -= s1 * s1 / w
        s2 /= (w - 1)
        out[h:n - w + h + 1] = s2
        edge = np.r_[np.arange(0, h), np.arange(n - w + h + 1, n)]
    else:
        edge = np.arange(n)
    if len(edge):
        lo = np.clip(edge - h, 0, n)
        hi = np.clip(edge - h + w, 0, n)
        cnt = (hi - lo).astype(float)[:, None]
        e1 = c1[hi] - c1[lo]
        e2 = c2[hi] - c2[lo]
        out[edge] = (e2 - e1 * e1 / cnt) / np.maximum(cnt - 1.0, 1.0)
    np.clip(out, 0.0, None, out=out)
    return np.sqrt(out, out=out)


@njit(nogil=True, cache=True)
def window_masks(w_b, f_b, w, g_thr, a_thr, g_thr2, a_thr2, lo, hi, mask, mask2):
    """The detector's two masks for rows lo…hi−1 only, in one compiled pass (the navigator's
    per-push path: a few hundred new rows, where :func:`moving_std`'s thirty numpy calls cost
    more than the arithmetic).

    Row i's window is [i − w//2, i − w//2 + w) clipped to the array, as in :func:`moving_std`;
    its sample std (ddof 1, divisor at least 1) per channel from running sums about the first
    window row's value (as moving_std de-means before its cumulative sums), updated as the window
    slides. ``mask[i − lo]``: every gyro std ≤ ``g_thr`` and accel std ≤ ``a_thr``; ``mask2``
    the same against the second pair. Rows must be finite (the navigator bridges bad samples
    before buffering them).
    """
    n = w_b.shape[0]
    h = w // 2
    if hi <= lo:
        return
    ref = np.empty(6)
    s1 = np.zeros(6)
    s2 = np.zeros(6)
    a0 = min(max(lo - h, 0), n)
    for c in range(3):
        ref[c] = w_b[a0, c] if a0 < n else 0.0
        ref[3 + c] = f_b[a0, c] if a0 < n else 0.0
    a = a0
    b = a0  # the running sums cover [a, b)
    for i in range(lo, hi):
        na = min(max(i - h, 0), n)
        nb = min(max(i - h + w, 0), n)
        while b < nb:
            for c in range(3):
                d = w_b[b, c] - ref[c]
                s1[c] += d
                s2[c] += d * d
                d = f_b[b, c] - ref[3 + c]
                s1[3 + c] += d
                s2[3 + c] += d * d
            b += 1
        while a < na:
            for c in range(3):
                d = w_b[a, c] - ref[c]
                s1[c] -= d
                s2[c] -= d * d
                d = f_b[a, c] - ref[3 + c]
                s1[3 + c] -= d
                s2[3 + c] -= d * d
            a += 1
        cnt = b - a
        ok1 = True
        ok2 = True
        for c in range(6):
            v = (s2[c] - s1[c] * s1[c] / cnt) / max(cnt - 1.0, 1.0)
            sd = math.sqrt(v) if v > 0.0 else 0.0
            t1 = g_thr[c] if c < 3 else a_thr[c - 3]
            t2 = g_thr2[c] if c < 3 else a_thr2[c - 3]
            if not sd <= t1:
                ok1 = False
            if not sd <= t2:
                ok2 = False
        mask[i - lo] = ok1
        mask2[i - lo] = ok2


def chi2_ratio_quantile(k_sigma: float, dof: int) -> float:
    """Upper quantile of χ²_ν/ν with the tail probability of a k-σ normal deviate.

    Wilson–Hilferty (1931): (χ²/ν)^(1/3) is close to normal with mean 1 − 2/(9ν) and variance
    2/(9ν); the plain normal approximation 1 + k√(2/ν) is far too tight for short windows
    (ν ≈ 10–50), where the χ² tail is long.
    """
    nu = max(int(dof), 1)
    c = 2.0 / (9.0 * nu)
    return (1.0 - c + k_sigma * math.sqrt(c)) ** 3


def family_sigma(k_sigma: float, n_tests: float) -> float:
    """The k' whose one-sided normal tail is that of k divided by ``n_tests`` (Bonferroni).

    A whole alignment window holds many windows (6 axes × N/W nearly independent ones): at a
    fixed per-window k = 5 a 10-minute, 100 Hz record still raises a false alarm in about one
    run of two hundred. Judging the whole record at a family-wise k' keeps that rate at k's.
    """
    from statistics import NormalDist

    p = NormalDist().cdf(-k_sigma) / max(float(n_tests), 1.0)
    return -NormalDist().inv_cdf(max(p, 1e-300))


def thresholds(noise: NoiseModel, fs_hz: float, w: int, threshold_sigma: float,
               vibration_gyro_rps: float = 0.0, vibration_accel_mps2: float = 0.0
               ) -> tuple[np.ndarray, np.ndarray]:
    """Window-std thresholds (gyro rad/s (3,), accel m/s² (3,)) from the noise model."""
    grow = chi2_ratio_quantile(threshold_sigma, w - 1)
    # Quantizing the integral (angle, velocity) to steps Q and differencing it adds a per-sample
    # rate variance 2·(Q²/12)·f_s² (two independent uniform rounding errors).
    g_var = np.asarray(noise.gyro_arw_rad_sqrt_s) ** 2 * fs_hz + (np.asarray(noise.gyro_quant_rad) * fs_hz) ** 2 / 6.0
    a_var = np.asarray(noise.accel_vrw_mps_sqrt_s) ** 2 * fs_hz + (np.asarray(noise.accel_quant_mps) * fs_hz) ** 2 / 6.0
    # Bias instability B wanders inside the window too: W samples scatter about their mean by
    # (B²/π)·ln W on average (the block formula of ins.align with blocks of one sample). That
    # scatter is a slow drift with about one degree of freedom per window, so its k-σ excursion
    # is ~k² times its mean, not the χ² factor of white noise. It matters only at low rates with
    # long windows (a tactical accelerometer at a few Hz); at 100 Hz and more white noise rules.
    fl = math.log(max(w, 2)) / math.pi * threshold_sigma**2
    g_fl = np.asarray(noise.gyro_bi_rps) ** 2 * fl
    a_fl = np.asarray(noise.accel_bi_mps2) ** 2 * fl
    g_thr = np.sqrt((g_var + vibration_gyro_rps**2) * grow + g_fl)
    a_thr = np.sqrt((a_var + vibration_accel_mps2**2) * grow + a_fl)
    return g_thr, a_thr


def stationary_test(omega_ib_b_rps: np.ndarray, f_ib_b_mps2: np.ndarray, dt_s, noise: NoiseModel,
                    window_s: float = 0.5, threshold_sigma: float = 5.0, *,
                    vibration_gyro_rps: float = 0.0, vibration_accel_mps2: float = 0.0) -> StationaryTest:
    """Run the detector and keep its statistics (see the module docstring for the test)."""
    w_b = np.asarray(omega_ib_b_rps, dtype=float)
    f_b = np.asarray(f_ib_b_mps2, dtype=float)
    n = len(w_b)
    if f_b.shape != w_b.shape or w_b.ndim != 2 or w_b.shape[1] != 3:
        raise ValueError(f"omega_ib_b_rps and f_ib_b_mps2 must both be (N,3), got {w_b.shape} and {f_b.shape}")
    fs = _rate_hz(dt_s, n) if n else 1.0
    w = max(int(round(window_s * fs)), 10)  # fewer than 10 samples: a variance says too little
    g_thr, a_thr = thresholds(noise, fs, w, threshold_sigma, vibration_gyro_rps, vibration_accel_mps2)
    g_std = moving_std(w_b, w)
    a_std = moving_std(f_b, w)
    finite = np.all(np.isfinite(w_b), axis=1) & np.all(np.isfinite(f_b), axis=1)
    mask = finite & np.all(g_std <= g_thr, axis=1) & np.all(a_std <= a_thr, axis=1)
    return StationaryTest(g_std, a_std, g_thr, a_thr, w, mask)


def detect_stationary(omega_ib_b_rps: np.ndarray, f_ib_b_mps2: np.ndarray, dt_s, noise: NoiseModel,
                      window_s: float = 0.5, threshold_sigma: float = 5.0, *,
                      vibration_gyro_rps: float = 0.0, vibration_accel_mps2: float = 0.0) -> np.ndarray:
    """Boolean mask (N,): True where the window centred on the sample is at rest.

    ``dt_s`` is the (N,) sample interval or one float; the sample rate is its median.
    ``threshold_sigma`` is k of the module docstring (filter.toml: alignment.stationary_threshold_sigma);
    the vibration allowances are rms values (see :data:`VIBRATION_ALLOWANCE`).
    """
    return stationary_test(omega_ib_b_rps, f_ib_b_mps2, dt_s, noise, window_s, threshold_sigma,
                           vibration_gyro_rps=vibration_gyro_rps,
                           vibration_accel_mps2=vibration_accel_mps2).mask


def _runs(t_s: np.ndarray, mask: np.ndarray, value: bool, min_duration_s: float) -> list[tuple[float, float]]:
    t = np.asarray(t_s, dtype=float)
    m = np.asarray(mask, dtype=bool) == value
    if len(t) == 0 or not m.any():
        return []
    edges = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    out = [(float(t[a]), float(t[b])) for a, b in zip(starts, ends)]
    return [s for s in out if s[1] - s[0] >= min_duration_s]


def stationary_segments(t_s: np.ndarray, mask: np.ndarray, min_duration_s: float = 0.0) -> list[tuple[float, float]]:
    """Time spans (t0_s, t1_s) of consecutive stationary samples, at least ``min_duration_s`` long."""
    return _runs(t_s, mask, True, min_duration_s)


def motion_segments(t_s: np.ndarray, mask: np.ndarray, min_duration_s: float = 0.0) -> list[tuple[float, float]]:
    """Time spans (t0_s, t1_s) where the IMU moves (the complement of :func:`stationary_segments`)."""
    return _runs(t_s, mask, False, min_duration_s)


def describe_segments(segs: list[tuple[float, float]], t_ref_s: float = 0.0, limit: int = 5) -> str:
    """'12.30–14.10 s, 20.00–21.50 s (+3 more)' relative to ``t_ref_s``."""
    parts = [f"{a - t_ref_s:.2f}–{b - t_ref_s:.2f} s" for a, b in segs[:limit]]
    more = f" (+{len(segs) - limit} more)" if len(segs) > limit else ""
    return ", ".join(parts) + more
