"""Rauch–Tung–Striebel smoother over the closed-loop error-state filter (post-processing).

The forward pass is the ordinary pipeline (:func:`ins.pipeline.run`) with a recorder on: every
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

from ins import eskf
from ins.earth import radii
from ins.pipeline import Navigator, PipelineConfig, PipelineOutput, run
from ins.rotation import dcm_to_quat, euler_to_dcm, quat_to_dcm
from ins.strapdown import NOM_LEN, quat_to_rpy
from ins.types import Event, GnssFix, ImuBatch, SolutionBatch


def state_difference(hat: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Error-state vector x = hat − ref (filter coordinates: NED metres, φ with Ĉ = (I − [φ×])C)."""
    RN, RE = radii(ref[0])
    x = np.zeros(15)
    x[0] = (hat[0] - ref[0]) * (RN + ref[2])
    x[1] = (hat[1] - ref[1]) * (RE + ref[2]) * math.cos(ref[0])
    x[2] = -(hat[2] - ref[2])
    x[3:6] = hat[3:6] - ref[3:6]
    M = np.eye(3) - quat_to_dcm(hat[6:10]) @ quat_to_dcm(ref[6:10]).T
    x[6:9] = [0.5 * (M[2, 1] - M[1, 2]), 0.5 * (M[0, 2] - M[2, 0]), 0.5 * (M[1, 0] - M[0, 1])]
    x[9:15] = hat[10:16] - ref[10:16]
    return x


def rts(rec: np.ndarray):
    """Backward pass over the records: (t (K,), smoothed nominal (K,16), P^s (K,15,15), forward
    posterior nominal (K,16))."""
    K = len(rec)
    t = rec[:, eskf.R_T].copy()
    Phi = rec[:, eskf.R_PHI:eskf.R_PHI + 225].reshape(K, 15, 15)
    Pm = rec[:, eskf.R_PM:eskf.R_PM + 225].reshape(K, 15, 15)
    Pp = rec[:, eskf.R_PP:eskf.R_PP + 225].reshape(K, 15, 15)
    nm = rec[:, eskf.R_NM:eskf.R_NM + NOM_LEN]
    npost = rec[:, eskf.R_NP:eskf.R_NP + NOM_LEN]
    xs = np.empty((K, NOM_LEN))
    Ps = np.empty((K, 15, 15))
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
        eskf.inject(s, ek)
        xs[k] = s
        P = Pp[k] + Ck @ (Ps[k + 1] - Pm[k + 1]) @ Ck.T
        Ps[k] = 0.5 * (P + P.T)
    return t, xs, Ps, npost


def smooth(cfg: PipelineConfig, imu: ImuBatch, fixes: list[GnssFix], out: PipelineOutput | None = None) -> PipelineOutput:
    """Forward filter with the recorder, then RTS; returns the smoothed solution at the forward
    solution's epochs (innovations and events of the forward pass, plus one "smoothed" event).

    ``out`` (a forward result already computed) is not reused: the recorder needs its own pass.
    """
    nav = Navigator(cfg, record=True)
    fwd = run(cfg, imu, fixes, _navigator=nav)
    n_rec = int(nav._rec_n[0])
    sol = fwd.solution
    if n_rec < 2 or len(sol) == 0:
        return fwd
    rec = nav._rec[:n_rec]
    t_r, xs, Ps, npost = rts(rec)
    nprior = rec[:, eskf.R_NM:eskf.R_NM + NOM_LEN]
    # forward − smoothed at each record, on both sides of its update: the forward solution at a
    # record's own time is written before the update (prior), just after it is the posterior
    c_pre = np.array([state_difference(nprior[k], xs[k]) for k in range(len(t_r))])
    c_post = np.array([state_difference(npost[k], xs[k]) for k in range(len(t_r))])
    sig_r = np.sqrt(np.clip(np.einsum("kii->ki", Ps), 0.0, None))
    eps = 1e-6  # s: above the float resolution of GPS seconds (2.4e-7 at 1.4e9), below any IMU dt
    knots = np.ravel(np.column_stack([t_r, t_r + eps]))
    cvals = np.empty((2 * len(t_r), 15))
    cvals[0::2], cvals[1::2] = c_pre, c_post
    svals = np.repeat(sig_r, 2, axis=0)
    order = np.argsort(knots, kind="stable")  # a split sample can repeat a record time
    knots, cvals, svals = knots[order], cvals[order], svals[order]
    tt = np.clip(sol.t_s, knots[0], knots[-1])
    c = np.stack([np.interp(tt, knots, cvals[:, i]) for i in range(15)], -1)
    sg = np.stack([np.interp(tt, knots, svals[:, i]) for i in range(15)], -1)
    noms = np.empty((len(sol), NOM_LEN))
    for i in range(len(sol)):
        n = np.empty(NOM_LEN)
        n[0], n[1], n[2] = sol.lat_rad[i], sol.lon_rad[i], sol.h_m[i]
        n[3:6] = sol.v_ned_mps[i]
        n[6:10] = dcm_to_quat(euler_to_dcm(*sol.rpy_rad[i]))
        n[10:13] = sol.b_a_mps2[i]
        n[13:16] = sol.b_g_rps[i]
        eskf.inject(n, c[i])
        noms[i] = n
    smoothed = SolutionBatch(t_s=sol.t_s.copy(), lat_rad=noms[:, 0], lon_rad=noms[:, 1], h_m=noms[:, 2],
                             v_ned_mps=noms[:, 3:6], rpy_rad=quat_to_rpy(noms[:, 6:10]), b_a_mps2=noms[:, 10:13],
                             b_g_rps=noms[:, 13:16], sigma=sg)
    ev = list(fwd.events) + [Event(float(sol.t_s[-1]), "smoothed",
                                   f"RTS smoother over {len(t_r)} records ({t_r[-1] - t_r[0]:.0f} s)")]
    return PipelineOutput(smoothed, fwd.innovations, sorted(ev, key=lambda e: e.t_s))
