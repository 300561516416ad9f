"""Time-series helpers the calibration fits and the drive study share.

- :func:`lowpass_first_order`: the first-order recursion the filter kernel applies to the
  along-track acceleration its NHC pitch gradient multiplies (``ins.nav.kernels``), so a gradient
  fitted offline is fitted to the same input the filter feeds it.
- :func:`acf_sum_to_first_zero`: Σρ_ℓ (ℓ ≥ 1) of a residual series up to its first non-positive
  autocorrelation; the integral correlation length that turns a white-noise σ into an honest one
  (1 + 2Σρ for a variance inflation, 2Σρ for a Bartlett bandwidth, Δt·(½ + Σρ) for a time).
"""
from __future__ import annotations

import numpy as np


def lowpass_first_order(x: np.ndarray, dt_s: float, tau_s: float) -> np.ndarray:
    """y_k = y_{k−1} + a (x_k − y_{k−1}), a = min(Δt/τ, 1), from y_{−1} = 0."""
    from scipy.signal import lfilter

    a = min(dt_s / tau_s, 1.0)
    return lfilter([a], [1.0, -(1.0 - a)], np.asarray(x, dtype=float))


def acf_sum_to_first_zero(e: np.ndarray, max_lag: int) -> float:
    """Σ_{ℓ=1}^{L} ρ_ℓ with L the lag before the first ρ ≤ 0 (at most ``max_lag`` and a quarter of
    the series). ρ_ℓ = Σ r_{k+ℓ} r_k / Σ r_k² (the biased estimator, which keeps the sum a valid
    spectral estimate) of r = e − mean(e); NaN entries (rows not used) count as zero residuals."""
    r = np.asarray(e, dtype=float)
    fin = np.isfinite(r)
    if not fin.any():
        return 0.0
    r = np.where(fin, r - r[fin].mean(), 0.0)
    v = float(r @ r)
    s = 0.0
    if v <= 0:
        return s
    for ell in range(1, min(max_lag, len(r) // 4)):
        rho = float(r[ell:] @ r[:-ell]) / v
        if rho <= 0:
            break
        s += rho
    return s
