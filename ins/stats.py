"""Distribution quantiles shared by the filter's innovation gate and the Allan confidence intervals."""
from __future__ import annotations

import numpy as np


def chi2_ppf(p: float, dof):
    """χ² quantile, 2·P⁻¹(ν/2, p) with P the regularized lower incomplete gamma function: what
    scipy.stats.chi2.ppf computes for 0 < p < 1, ν > 0 (bit-identical, tests/test_allan_stream.py),
    without importing scipy.stats (≈ 1 s of start-up for ins-run and ins-allan)."""
    from scipy.special import gammaincinv

    return 2.0 * gammaincinv(np.asarray(dof, dtype=float) / 2.0, p)
