"""The RTS smoother (ins.smoother.rts) held against an independent implementation: filterpy's
``KalmanFilter.rts_smoother``, on one seeded linear-Gaussian forward pass that both smooth.

The forward pass is filterpy's own KalmanFilter (predict with a new Φ and Q each step, an update
with a new H and R on most steps, none on every third, as the navigator's records without an
update). Its priors and posteriors are written into the project's record rows (ins.nav.layout
R_*: Φ from the previous record, P⁻, P⁺, the nominal before and after the update), with the
filter's estimate as the nominal state: in the closed-loop filter the nominal is the estimate, so
rts's ``n⁻ ⊖ s`` is x̂⁻ − x^s and its injection s = n⁺ ⊖ C·e is x̂⁺ + C(x^s − x̂⁻), filterpy's
``x[k] += K[k] (x[k+1] − F x[k])``.

- a dense 15-state problem: every state coupled; the nominal arithmetic (⊖ and the feedback
  inject, which are nonlinear for position and attitude) is replaced by plain vector arithmetic,
  so the test holds the recursion itself: gain, state and covariance;
- a block problem through the real ⊖ and inject: position and attitude decoupled and unmeasured
  (their estimates stay exactly 0), velocity and biases coupled and measured, so the signs and
  indices of the real feedback are held too.

Tolerance 1e-9 relative (and 1e-9 of the largest element for the near-zero ones): both evaluate
the same recursion in float64, only in another order (np.linalg.solve against filterpy's inv then
products), which moves results by about cond(P⁻)·eps per step, far below it here; anything
structural (a gain with P⁻ instead of (P⁻)⁻¹, a missing transpose, a sign) is off by O(1).
"""
import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

import ins.smoother as smoother
from ins.nav import layout as L

N = L.N_X
K_STEPS = 40
N2 = N * N


def _spd(rng, n, scale=1.0):
    A = rng.normal(0, 1, (n, n))
    return scale * (A @ A.T / n + 0.1 * np.eye(n))


def _block(rng, blocks, f):
    """An N×N matrix with f(rng, len(b)) on each index block ``b`` and zero elsewhere."""
    M = np.zeros((N, N))
    for b in blocks:
        M[np.ix_(b, b)] = f(rng, len(b))
    return M


def _problem(seed, blocks, measured):
    """Φ_k, Q_k, P0 and each step's (H_k, R_k, z_k) (None: no update) of a seeded system whose
    states are coupled within ``blocks`` only and whose measurements see the ``measured`` ones."""
    rng = np.random.default_rng(seed)
    Fs = [np.eye(N)] + [_block(rng, blocks, lambda r, n: np.eye(n) + 0.08 * r.normal(0, 1, (n, n)))
                        for _ in range(K_STEPS - 1)]
    Qs = [np.zeros((N, N))] + [_block(rng, blocks, lambda r, n: _spd(r, n, 0.05)) for _ in range(K_STEPS - 1)]
    P0 = _block(rng, blocks, lambda r, n: _spd(r, n, 2.0))
    x_true = rng.multivariate_normal(np.zeros(N), P0)
    steps = []
    for k in range(K_STEPS):
        if k:
            x_true = Fs[k] @ x_true + rng.multivariate_normal(np.zeros(N), Qs[k])
        if k % 3 == 2:
            steps.append(None)
            continue
        m = int(rng.integers(2, 5))
        H = np.zeros((m, N))
        H[:, measured] = rng.normal(0, 1, (m, len(measured)))
        R = _spd(rng, m, 0.5)
        z = H @ x_true + rng.multivariate_normal(np.zeros(m), R)
        steps.append((H, R, z))
    return Fs, Qs, P0, steps


def _forward(Fs, Qs, P0, steps):
    """filterpy's forward pass: priors and posteriors (x⁻, P⁻, x⁺, P⁺) of every step."""
    kf = KalmanFilter(dim_x=N, dim_z=1)
    kf.x, kf.P = np.zeros(N), P0.copy()
    xm, Pm, xp, Pp = [], [], [], []
    for k in range(K_STEPS):
        if k:
            kf.predict(F=Fs[k], Q=Qs[k])
        xm.append(kf.x.copy())
        Pm.append(kf.P.copy())
        if steps[k] is not None:
            H, R, z = steps[k]
            kf.update(z, R=R, H=H)
        xp.append(kf.x.copy())
        Pp.append(kf.P.copy())
    return kf, np.array(xm), np.array(Pm), np.array(xp), np.array(Pp)


def _records(Fs, steps, Pm, Pp, nom_m, nom_p):
    """The forward pass as the navigator's recorder rows (ins.nav.layout R_*)."""
    rec = np.zeros((K_STEPS, L.R_LEN))
    for k in range(K_STEPS):
        rec[k, L.R_T] = 0.1 * k
        rec[k, L.R_UPD] = steps[k] is not None
        rec[k, L.R_PHI:L.R_PHI + N2] = Fs[k].ravel()
        rec[k, L.R_PM:L.R_PM + N2] = Pm[k].ravel()
        rec[k, L.R_PP:L.R_PP + N2] = Pp[k].ravel()
        rec[k, L.R_NM:L.R_NM + L.N_NOM] = nom_m[k]
        rec[k, L.R_NP:L.R_NP + L.N_NOM] = nom_p[k]
    return rec


def _assert_close(ours, ref):
    np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def _smoothing_matters(xs_ref, Ps_ref, xp, Pp):
    """The problem is no trivial one: smoothing moves every early estimate and shrinks P."""
    assert np.abs(xs_ref[:-3] - xp[:-3]).max() > 1e-2
    assert np.all(np.trace(Ps_ref[:-1], axis1=1, axis2=2) < np.trace(Pp[:-1], axis1=1, axis2=2) - 1e-3)


@pytest.mark.parametrize("seed", range(3))
def test_rts_recursion_equals_filterpy_dense(seed, monkeypatch):
    Fs, Qs, P0, steps = _problem(seed, [list(range(N))], list(range(N)))
    kf, xm, Pm, xp, Pp = _forward(Fs, Qs, P0, steps)
    xs_ref, Ps_ref, _, _ = kf.rts_smoother(xp, Pp, Fs=Fs, Qs=Qs)
    _smoothing_matters(xs_ref, Ps_ref, xp, Pp)

    # the nominal holds the estimate in its first N slots; ⊖ and inject as vector arithmetic
    def pad(x):
        return np.column_stack([x, np.zeros(len(x))])

    monkeypatch.setattr(smoother, "state_difference", lambda hat, ref: hat[:N] - ref[:N])

    def inject(nom, dx):
        nom[:N] -= dx
    monkeypatch.setattr(smoother, "inject", inject)
    t, xs, Ps, npost = smoother.rts(_records(Fs, steps, Pm, Pp, pad(xm), pad(xp)))
    assert np.array_equal(t, 0.1 * np.arange(K_STEPS)) and np.array_equal(npost[:, :N], xp)
    _assert_close(xs[:, :N], xs_ref)
    _assert_close(Ps, Ps_ref)


@pytest.mark.parametrize("seed", range(3))
def test_rts_through_the_real_feedback_equals_filterpy(seed):
    pos_att = list(range(L.X_POS, L.X_POS + 3)) + list(range(L.X_ATT, L.X_ATT + 3))
    additive = list(range(L.X_VEL, L.X_VEL + 3)) + list(range(L.X_BA, L.X_BA + 3)) + list(range(L.X_BG, L.X_BG + 3))
    Fs, Qs, P0, steps = _problem(100 + seed, [pos_att, additive], additive)
    kf, xm, Pm, xp, Pp = _forward(Fs, Qs, P0, steps)
    assert np.all(xp[:, pos_att] == 0.0)  # unmeasured, uncoupled: exactly zero throughout
    xs_ref, Ps_ref, _, _ = kf.rts_smoother(xp, Pp, Fs=Fs, Qs=Qs)
    _smoothing_matters(xs_ref[:, additive], Ps_ref, xp[:, additive], Pp)

    ref_nom = np.zeros(L.N_NOM)
    ref_nom[L.N_LAT], ref_nom[L.N_LON], ref_nom[L.N_H], ref_nom[L.N_Q0] = 0.7, -1.8, 1500.0, 1.0

    def nominal(x):
        n = np.tile(ref_nom, (len(x), 1))
        n[:, L.N_VEL], n[:, L.N_BA], n[:, L.N_BG] = x[:, L.S_VEL], x[:, L.S_BA], x[:, L.S_BG]
        return n

    _, xs, Ps, _ = smoother.rts(_records(Fs, steps, Pm, Pp, nominal(xm), nominal(xp)))
    _assert_close(xs[:, L.N_VEL], xs_ref[:, L.S_VEL])
    _assert_close(xs[:, L.N_BA], xs_ref[:, L.S_BA])
    _assert_close(xs[:, L.N_BG], xs_ref[:, L.S_BG])
    np.testing.assert_array_equal(xs[:, L.N_POS], np.tile(ref_nom[L.N_POS], (K_STEPS, 1)))
    np.testing.assert_array_equal(xs[:, L.N_Q], np.tile(ref_nom[L.N_Q], (K_STEPS, 1)))
    _assert_close(Ps, Ps_ref)
