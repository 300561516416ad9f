"""Compiled kernel of the overlapping Allan variance sums (numba), for long records.

Imported by :func:`ins.allan.avar_sums` only when a record is long enough to need it: importing
numba and loading its cached kernel costs more start-up than a short record's whole analysis.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

#: Block length of the summation. Every τ is summed block by block and the blocks run in
#: parallel: a block of x and its neighbours at +m, +2m stay in cache while all τ use them, so
#: the 69 MB phase array of a 24 h axis is streamed from memory a few times rather than once per
#: τ; and the error of the sum grows like (B + L/B)·ε instead of L·ε for one running sum.
_BLOCK = 2048


@njit(fastmath=True, inline="always", cache=True)
def _sq2diff(a, b, c):  # pragma: no cover - compiled
    """Σ (a_i − 2b_i + c_i)² over equal-length views (vectorizes: no index arithmetic)."""
    s = 0.0
    for i in range(a.shape[0]):
        d = a[i] - 2.0 * b[i] + c[i]
        s += d * d
    return s


@njit(parallel=True, fastmath=True, cache=True)
def oavar_block_sums(x, ms):  # pragma: no cover - compiled
    """(blocks, K) partial sums of squared second differences, overlapping estimator."""
    L = x.shape[0]
    K = ms.shape[0]
    nt_max = L - 2 * ms.min()
    nb = (nt_max + _BLOCK - 1) // _BLOCK
    part = np.zeros((nb, K))
    for b in prange(nb):
        i0 = b * _BLOCK
        for j in range(K):
            m = ms[j]
            i1 = min(i0 + _BLOCK, L - 2 * m)
            if i1 > i0:
                part[b, j] = _sq2diff(x[i0 + 2 * m:i1 + 2 * m], x[i0 + m:i1 + m], x[i0:i1])
    return part
