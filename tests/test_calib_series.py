"""The shared time-series helpers of the calibration (ins/calib/series.py)."""
from __future__ import annotations

import math

import numpy as np

from ins.calib.series import acf_sum_to_first_zero, lowpass_first_order


def test_lowpass_is_the_kernels_recursion():
    # the filter kernel's y += (x − y)·min(dt/τ, 1), sample by sample from y = 0
    rng = np.random.default_rng(0)
    x = rng.normal(size=500)
    y, ref = lowpass_first_order(x, 0.01, 0.5), np.empty(500)
    acc = 0.0
    for k, xk in enumerate(x):
        acc += (xk - acc) * min(0.01 / 0.5, 1.0)
        ref[k] = acc
    assert np.max(np.abs(y - ref)) < 1e-12


def test_acf_sum_of_an_ar1_series():
    # AR(1) with ρ = 0.8: Σ_{ℓ≥1} ρ^ℓ = ρ/(1−ρ) = 4 in the limit; the sum stops at the first
    # non-positive estimate, which for 200 000 samples lies where ρ^ℓ ~ the estimator's noise
    # (1/√N ≈ 0.002), so the truncation costs Σ_{ℓ>L} ρ^ℓ ≲ 0.01 and the estimate's own
    # scatter is ≈ 0.05 (√(2·(1+ρ)/(1−ρ)/N)·L): 4 ± 0.25 catches a missing or doubled term
    rng = np.random.default_rng(1)
    rho, n = 0.8, 200_000
    w = rng.normal(size=n)
    e = np.empty(n)
    e[0] = w[0]
    for k in range(1, n):
        e[k] = rho * e[k - 1] + math.sqrt(1 - rho * rho) * w[k]
    assert abs(acf_sum_to_first_zero(e, 500) - rho / (1 - rho)) < 0.25
    # white noise: the first lag is already about zero
    assert acf_sum_to_first_zero(w, 500) < 0.02
    # NaN rows count as zero residuals, not as a failure
    e[::7] = np.nan
    assert np.isfinite(acf_sum_to_first_zero(e, 500))
