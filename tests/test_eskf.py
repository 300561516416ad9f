"""Error-state filter internals: error model vs the nonlinear mechanization, Q discretization,
Joseph update, gating, covariance repair, coarse covariance step."""
import math

import numpy as np
import pytest

from ins import eskf
from ins.config import noise_model, resolve_profile
from ins.rotation import dcm_to_quat, euler_to_dcm, quat_to_dcm
from ins.smoother import state_difference
from ins.strapdown import MEM_LEN, NOM_LEN


def _par(noise=None, cov_step=0.01):
    par = np.zeros(eskf.N_PAR)
    par[eskf.P_COV_STEP] = cov_step
    if noise is not None:
        qc, tia, tig = eskf.process_noise_psd(noise)
        par[eskf.P_QC:eskf.P_QC + 12] = qc
        par[eskf.P_TAU_INV_A:eskf.P_TAU_INV_A + 3] = tia
        par[eskf.P_TAU_INV_G:eskf.P_TAU_INV_G + 3] = tig
    par[eskf.P_CONING] = 1.0
    par[eskf.P_C_VB:eskf.P_C_VB + 9] = np.eye(3).ravel()
    return par


def _run(nom, dth, dv, dt, par, P=None):
    n = len(dt)
    P = np.eye(15) * 1e-6 if P is None else P
    out_n = np.empty((n, NOM_LEN))
    out_s = np.empty((n, 15))
    eskf.filter_loop(nom, np.zeros(MEM_LEN), P, np.zeros(eskf.N_ACC), dth, dv, dt, np.zeros(n, bool),
                     np.ones(n, bool), par, np.zeros(eskf.N_STATS, np.int64), out_n, out_s)
    return out_n, P


def test_error_model_predicts_nonlinear_error_growth():
    # Two nominals (true, true ⊕ x0) driven by the same increments for 2 s of accelerating,
    # turning motion; the discrete Φ products along the true path must predict the difference.
    # Tolerance 3 % of each block's size: second-order terms of x0 (1e-3 rad) and the dropped
    # Schuler-scale position couplings are below that.
    rng = np.random.default_rng(0)
    n, d = 200, 0.01
    true = np.zeros(NOM_LEN)
    true[0], true[1], true[2] = math.radians(40.0), 0.1, 100.0
    true[3:6] = [10.0, 3.0, 0.0]
    true[6:10] = dcm_to_quat(euler_to_dcm(0.05, -0.03, 0.7))
    w = np.tile([0.02, -0.01, 0.2], (n, 1)) + rng.normal(0, 0.01, (n, 3))
    f = np.tile([1.5, 2.0, -9.8], (n, 1)) + rng.normal(0, 0.1, (n, 3))
    dth, dv, dt = w * d, f * d, np.full(n, d)
    x0 = np.r_[rng.normal(0, 1.0, 3), rng.normal(0, 0.1, 3), rng.normal(0, 1e-3, 3), rng.normal(0, 0.05, 3),
               rng.normal(0, 1e-3, 3)]
    hat = true.copy()
    eskf.inject(hat, -x0)
    par = _par()
    tn, _ = _run(true.copy(), dth, dv, dt, par)
    hn, _ = _run(hat.copy(), dth, dv, dt, par)
    # Φ along the true path (F evaluated at the start of each step, as the filter does)
    Phi = np.eye(15)
    F = np.empty((15, 15))
    Qc = np.empty((15, 15))
    prev = true.copy()
    for k in range(n):
        C = quat_to_dcm(prev[6:10])
        eskf.error_model(prev, C, f[k] - prev[10:13], par, F, Qc)
        Fd = F * d
        Phi = (np.eye(15) + Fd + 0.5 * Fd @ Fd) @ Phi
        prev = tn[k]
    x_pred = Phi @ x0
    x_true = state_difference(hn[-1], tn[-1])  # computed − true in the filter's error coordinates
    for blk in (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 15)):
        assert np.allclose(x_pred[blk], x_true[blk], atol=0.03 * np.linalg.norm(x_true[blk]) + 1e-9), (blk, x_pred[blk], x_true[blk])


def test_gauss_markov_bias_reaches_its_steady_sigma():
    # Q_d from the profile: a bias state started at 0 must settle at σ = B (the simulator's
    # Gauss–Markov model) after ≫ τ; 2 % covers the O(dt/τ) discretization error.
    nm = noise_model(resolve_profile("adis16354", "imu"))
    par = _par(nm, cov_step=1.0)
    P = np.zeros((15, 15))
    nom = np.zeros(NOM_LEN)
    nom[0] = 0.7
    nom[6] = 1.0
    S = np.empty((5, 15, 15))
    for _ in range(int(10 * nm.gyro_bias_tau_s[0])):
        eskf.propagate_cov(P, nom, np.eye(3), (0.0, 0.0, -9.8), 1.0, par, S[0], S[1], S[2], S[3], S[4])
    assert np.sqrt(P[12, 12]) == pytest.approx(nm.gyro_bi_rps[0], rel=0.02)
    assert np.sqrt(P[9, 9]) == pytest.approx(nm.accel_bi_mps2[0], rel=0.02)


def test_joseph_update_matches_textbook_and_gate_rejects():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(15, 15))
    P = A @ A.T * 0.1 + np.eye(15) * 0.01
    H = rng.normal(size=(3, 15))
    R = np.diag([0.2, 0.3, 0.4])
    dz = rng.normal(size=3) * 0.1
    nom = np.zeros(NOM_LEN)
    nom[0], nom[6] = 0.7, 1.0
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    I_KH = np.eye(15) - K @ H
    P_ref = I_KH @ P @ I_KH.T + K @ R @ K.T
    nis_ref = float(dz @ np.linalg.solve(S, dz))
    P1 = P.copy()
    nis, ok = eskf.kf_update(nom.copy(), P1, dz, H, R, 0.0, False)
    assert ok and nis == pytest.approx(nis_ref, rel=1e-10)
    assert np.allclose(P1, P_ref, rtol=1e-9, atol=1e-12)
    # gated: NIS above the gate leaves P and the state untouched
    P2 = P.copy()
    n2 = nom.copy()
    nis, ok = eskf.kf_update(n2, P2, dz * 1e3, H, R, 21.1, False)
    assert not ok and nis > 21.1
    assert np.array_equal(P2, P) and np.array_equal(n2, nom)


def test_covariance_repair_and_failure_are_reported():
    st = np.zeros(eskf.N_STATS, np.int64)
    P = np.eye(15)
    P[3, 3] = -1e-3
    assert eskf.check_repair_cov(P, st)
    assert st[eskf.S_COV_REPAIR] == 1 and np.all(np.linalg.eigvalsh(P) > 0)
    P[0, 0] = np.nan
    assert not eskf.check_repair_cov(P, st)
    assert st[eskf.S_COV_FAIL] == 1


def test_coarse_covariance_step_keeps_sigma():
    # pyins-style: propagating P every 50 ms instead of every 10 ms must not change the σ's
    # the filter reports (here after 60 s of turning, accelerating motion): within 2 %.
    nm = noise_model(resolve_profile("adis16354", "imu"))
    rng = np.random.default_rng(4)
    n, d = 6000, 0.01
    w = np.tile([0.0, 0.0, 0.1], (n, 1)) + rng.normal(0, 0.02, (n, 3))
    f = np.tile([0.5, 1.0, -9.8], (n, 1)) + rng.normal(0, 0.2, (n, 3))
    nom = np.zeros(NOM_LEN)
    nom[0], nom[2], nom[3], nom[6] = 0.7, 100.0, 10.0, 1.0
    sig = []
    for cs in (0.01, 0.05):
        P0 = np.diag(np.r_[np.ones(3), np.full(3, 0.01), np.full(3, 1e-4), nm.accel_bias_sigma0_mps2**2,
                           nm.gyro_bias_sigma0_rps**2])
        _, P = _run(nom.copy(), w * d, f * d, np.full(n, d), _par(nm, cs), P0)
        sig.append(np.sqrt(np.diag(P)))
    assert np.allclose(sig[0], sig[1], rtol=0.02)


def test_rank_m_joseph_equals_textbook_joseph():
    # kf_update evaluates (I−KH)P(I−KH)ᵀ + KRKᵀ in its O(n²m) form; it must be the same algebra:
    # equal to the dense textbook product to rounding (1e-12 relative; measured 9e-16), for 1–3
    # rows, sparse H and correlated R, and the state correction must be K·δz
    from ins.rotation import dcm_to_quat, euler_to_dcm

    rng = np.random.default_rng(11)
    for _ in range(100):
        m = int(rng.integers(1, 4))
        A = rng.normal(size=(15, 15))
        P = A @ A.T * 10.0 ** rng.uniform(-6, 0) + np.eye(15) * 1e-6
        H = rng.normal(size=(m, 15)) * (rng.random((m, 15)) < 0.4)
        Rm = rng.normal(size=(m, m))
        R = Rm @ Rm.T * 1e-3 + np.eye(m) * 1e-4
        dz = rng.normal(size=m) * 0.01
        nom = np.zeros(NOM_LEN)
        nom[0], nom[2] = 0.7, 100.0
        nom[6:10] = dcm_to_quat(euler_to_dcm(0.01, 0.02, 1.0))
        P1 = P.copy()
        n1 = nom.copy()
        nis, ok = eskf.kf_update(n1, P1, dz, H, R, 0.0, False)
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        IKH = np.eye(15) - K @ H
        Pj = IKH @ P @ IKH.T + K @ R @ K.T
        assert ok and nis == pytest.approx(dz @ np.linalg.solve(S, dz), rel=1e-9)
        assert np.abs(P1 - Pj).max() <= 1e-12 * np.abs(Pj).max()
        assert np.array_equal(P1, P1.T)
        # the velocity states take −K·δz directly (inject: v ← v − δv)
        assert np.allclose(n1[3:6], nom[3:6] - (K @ dz)[3:6], atol=1e-15)
