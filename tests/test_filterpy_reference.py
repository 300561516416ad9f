"""The compiled Joseph-form update held against an independent implementation: filterpy's
``KalmanFilter.update`` (the design's reference library), on random SPD covariances.

Error-state convention (ins.nav.kernels): δz = ŷ − z = H x + v, x = computed − true; the update's
estimate is x̂ = K δz, the same as filterpy's x = x + K(z − Hx) with x = 0 and z = δz. P must agree
to rounding (1e-10 relative: both are a few hundred products of O(1) numbers), the velocity and
bias corrections fed back into the nominal state to 1e-12.
"""
import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from ins.nav import layout as L
from ins.nav.kernels import kf_update


def _spd(rng, n):
    A = rng.normal(0, 1, (n, n))
    return A @ A.T / n + np.eye(n) * 0.1


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("m", [1, 2, 3])
def test_kf_update_equals_filterpy(seed, m):
    rng = np.random.default_rng(seed)
    P = _spd(rng, L.N_X)
    H = rng.normal(0, 1, (m, L.N_X))
    R = _spd(rng, m)
    dz = rng.normal(0, 1, m)
    nom = np.zeros(L.N_NOM)
    nom[L.N_LAT], nom[L.N_H] = 0.7, 100.0
    nom[L.N_Q0] = 1.0
    P_ours = P.copy()
    nis, ok = kf_update(nom, P_ours, dz, H, R, 0.0, False)
    assert ok
    kf = KalmanFilter(dim_x=L.N_X, dim_z=m)
    kf.x, kf.P, kf.H, kf.R = np.zeros(L.N_X), P.copy(), H, R
    kf.update(dz)
    np.testing.assert_allclose(P_ours, kf.P, rtol=1e-10, atol=1e-12)
    # the feedback subtracts the estimate from the nominal: v̂ ← v̂ − δv, b̂ ← b̂ − δb
    np.testing.assert_allclose(-nom[L.N_VEL], kf.x[L.S_VEL], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(-nom[L.N_BA], kf.x[L.S_BA], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(-nom[L.N_BG], kf.x[L.S_BG], rtol=1e-12, atol=1e-12)
    # NIS = δzᵀ S⁻¹ δz with S = H P Hᵀ + R, as filterpy's own S
    assert nis == pytest.approx(float(dz @ np.linalg.solve(kf.S, dz)), rel=1e-10)
