"""Rauch–Tung–Striebel smoother over the closed-loop error-state filter (post-processing).

The forward pass is the ordinary navigator (:func:`ins.nav.feed.run`) with a recorder on: every
covariance propagation stores Φ, P⁻ and the nominal state before updates; every accepted update
refreshes that record's P⁺ and nominal (records without an update are chained, Φ multiplied, up
to 1 s). Backwards, with every error relative to the filter's own nominal (x⁺_k = 0, x⁻_{k+1} = 0
in closed loop), RTS (Rauch, Tung & Striebel 1965; Groves 2013 §3.4.2) reads

    C_k   = P⁺_k Φ_{k+1}ᵀ (P⁻_{k+1})⁻¹
    x^s_k = C_k · x^s_{k+1},     x^s_{k+1} = n⁻_{k+1} ⊖ s_{k+1}   (computed − smoothed)
    s_k   = n⁺_k ⊖ x^s_k,        P^s_k = P⁺_k + C_k (P^s_{k+1} − P⁻_{k+1}) C_kᵀ

and the smoothed correction (forward − smoothed, per record) is interpolated linearly onto the
forward solution's epochs. During a GNSS outage the smoothed error is bounded from both ends,
which is what post-processing a drill wants (`ins-replay --smooth`).
"""
from __future__ import annotations

import math

import numpy as np

from ins.earth import radii
from ins.errors import InputError
from ins.nav import layout as L
from ins.nav.feed import run
from ins.nav.kernels import inject
from ins.nav.navigator import Navigator, PipelineConfig, PipelineOutput
from ins.rotation import dcm_to_quat_stack, euler_to_dcm, quat_to_dcm
from ins.strapdown import quat_to_rpy
from ins.types import Event, GnssFix, ImuBatch, SolutionBatch


def state_difference(hat: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Error-state vector x = hat − ref (filter coordinates: NED metres, φ with Ĉ = (I − [φ×])C)."""
    lat, h = ref[L.N_LAT], ref[L.N_H]
    RN, RE = radii(lat)
    x = np.zeros(L.N_X)
    x[L.X_POS] = (hat[L.N_LAT] - lat) * (RN + h)
    x[L.X_POS + 1] = (hat[L.N_LON] - ref[L.N_LON]) * (RE + h) * math.cos(lat)
    x[L.X_POS + 2] = -(hat[L.N_H] - h)
    x[L.S_VEL] = hat[L.N_VEL] - ref[L.N_VEL]
    M = np.eye(3) - quat_to_dcm(hat[L.N_Q]) @ quat_to_dcm(ref[L.N_Q]).T
    x[L.S_ATT] = [0.5 * (M[2, 1] - M[1, 2]), 0.5 * (M[0, 2] - M[2, 0]), 0.5 * (M[1, 0] - M[0, 1])]
    x[L.S_BA] = hat[L.N_BA] - ref[L.N_BA]
    x[L.S_BG] = hat[L.N_BG] - ref[L.N_BG]
    return x


def rts(rec: np.ndarray):
    """Backward pass over the records: (t (K,), smoothed nominal (K,16), P^s (K,15,15), forward
    posterior nominal (K,16))."""
    K = len(rec)
    n2 = L.N_X * L.N_X
    t = rec[:, L.R_T].copy()
    Phi = rec[:, L.R_PHI:L.R_PHI + n2].reshape(K, L.N_X, L.N_X)
    Pm = rec[:, L.R_PM:L.R_PM + n2].reshape(K, L.N_X, L.N_X)
    Pp = rec[:, L.R_PP:L.R_PP + n2].reshape(K, L.N_X, L.N_X)
    nm = rec[:, L.R_NM:L.R_NM + L.N_NOM]
    npost = rec[:, L.R_NP:L.R_NP + L.N_NOM]
    xs = np.empty((K, L.N_NOM))
    Ps = np.empty((K, L.N_X, L.N_X))
    xs[-1] = npost[-1]
    Ps[-1] = Pp[-1]
    for k in range(K - 2, -1, -1):
        A = Pp[k] @ Phi[k + 1].T
        try:
            Ck = np.linalg.solve(Pm[k + 1].T, A.T).T  # A · (P⁻_{k+1})⁻¹ (P⁻ symmetric)
        except np.linalg.LinAlgError:
            Ck = A @ np.linalg.pinv(Pm[k + 1])
        e1 = state_difference(nm[k + 1], xs[k + 1])
        ek = Ck @ e1
        s = npost[k].copy()
        inject(s, ek)
        xs[k] = s
        P = Pp[k] + Ck @ (Ps[k + 1] - Pm[k + 1]) @ Ck.T
        Ps[k] = 0.5 * (P + P.T)
    return t, xs, Ps, npost


def smooth(cfg: PipelineConfig, imu: ImuBatch, fixes: list[GnssFix], out: PipelineOutput | None = None) -> PipelineOutput:
    """Forward filter with the recorder, then RTS; returns the smoothed solution at the forward
    solution's epochs (innovations and events of the forward pass, plus one "smoothed" event).

    ``out`` (a forward result already computed) is not reused: the recorder needs its own pass.
    """
    try:
        nav = Navigator(cfg, record=True)
    except ValueError as e:  # a filter the recorder cannot keep (more than the 15 states)
        raise InputError(f"--smooth: {e}") from None
    fwd = run(cfg, imu, fixes, _navigator=nav)
    n_rec = int(nav.filter.rec_n[0])
    sol = fwd.solution
    if n_rec < 2 or len(sol) == 0:
        return fwd
    rec = nav.filter.rec[:n_rec]
    t_r, xs, Ps, npost = rts(rec)
    nprior = rec[:, L.R_NM:L.R_NM + L.N_NOM]
    # forward − smoothed at each record, on both sides of its update: the forward solution at a
    # record's own time is written before the update (prior), just after it is the posterior
    c_pre = np.array([state_difference(nprior[k], xs[k]) for k in range(len(t_r))])
    c_post = np.array([state_difference(npost[k], xs[k]) for k in range(len(t_r))])
    sig_r = np.sqrt(np.clip(np.einsum("kii->ki", Ps), 0.0, None))
    eps = 1e-6  # s: above the float resolution of GPS seconds (2.4e-7 at 1.4e9), below any IMU dt
    knots = np.ravel(np.column_stack([t_r, t_r + eps]))
    cvals = np.empty((2 * len(t_r), L.N_X))
    cvals[0::2], cvals[1::2] = c_pre, c_post
    svals = np.repeat(sig_r, 2, axis=0)
    order = np.argsort(knots, kind="stable")  # a split sample can repeat a record time
    knots, cvals, svals = knots[order], cvals[order], svals[order]
    tt = np.clip(sol.t_s, knots[0], knots[-1])
    c = np.stack([np.interp(tt, knots, cvals[:, i]) for i in range(L.N_X)], -1)
    sg = np.stack([np.interp(tt, knots, svals[:, i]) for i in range(L.N_X)], -1)
    noms = np.empty((len(sol), L.N_NOM))
    noms[:, L.N_LAT], noms[:, L.N_LON], noms[:, L.N_H] = sol.lat_rad, sol.lon_rad, sol.h_m
    noms[:, L.N_VEL] = sol.v_ned_mps
    noms[:, L.N_BA] = sol.b_a_mps2
    noms[:, L.N_BG] = sol.b_g_rps
    noms[:, L.N_Q] = dcm_to_quat_stack(np.array([euler_to_dcm(*r) for r in sol.rpy_rad]).reshape(-1, 3, 3))
    for i in range(len(sol)):
        inject(noms[i], c[i])
    smoothed = SolutionBatch(t_s=sol.t_s.copy(), lat_rad=noms[:, L.N_LAT], lon_rad=noms[:, L.N_LON],
                             h_m=noms[:, L.N_H], v_ned_mps=noms[:, L.N_VEL], rpy_rad=quat_to_rpy(noms[:, L.N_Q]),
                             b_a_mps2=noms[:, L.N_BA], b_g_rps=noms[:, L.N_BG], sigma=sg)
    ev = list(fwd.events) + [Event(float(sol.t_s[-1]), "smoothed",
                                   f"RTS smoother over {len(t_r)} records ({t_r[-1] - t_r[0]:.0f} s)")]
    return PipelineOutput(smoothed, fwd.innovations, sorted(ev, key=lambda e: e.t_s))
