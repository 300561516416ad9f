"""Coarse calibration from raw streams, before any navigation: the IMU's down axis, the IMU–GNSS
time offset and the IMU's yaw in the vehicle, from IMU axes and fixes alone (no mounting prior).

1. Down axis (:func:`down_axis`): at rest the specific force is −g, so its mean over the GNSS
   rests gives the IMU's up direction in IMU axes, assuming the vehicle stands level (a road's
   camber or a parking slope is the error: roll and pitch of the vehicle, not of the mounting).
   Pitch is refined later from the velocity (:mod:`ins.calib.vehicle`); roll is not observable
   from the motion of a vehicle that does not slip sideways.
2. Time offset (:func:`time_offset_accel`): the horizontal specific force (levelled IMU frame)
   matches the GNSS acceleration over each span between velocity samples; with t_gps = t_imu + τ
   the residual J(τ) of the 2-D fit of step 3 is searched on a grid and refined by a parabola,
   σ_τ = √(2/J''). The jerk (brakings, turn-ins) decides it. A course-rate match, the usual
   choice, confounds τ with the antenna's distance x_a ahead of the rear axle (its course leads
   the heading by x_a·ω/v, at one speed a time shift x_a/v).
3. Yaw about the down axis (:func:`yaw_about_down`): the horizontal specific force in the
   levelled IMU frame matches the GNSS acceleration in along-/cross-track axes (plus g·grade
   along track); the 2-D rotation between them is closed-form (Procrustes), σ from the residual.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ins.calib.signals import ImuIntegrals, Spans
from ins.earth import G0_MPS2
from ins.rotation import rot_x, rot_y


@dataclass
class DownAxis:
    C_l_imu: np.ndarray  # IMU axes → levelled frame (z down), yaw arbitrary (IMU x projected)
    samples: int  # IMU samples averaged
    at_rest: bool  # from rests (True) or the whole log's mean (False)
    sigma_rad: float  # 1σ of roll and pitch of the down axis (level assumption included)


@dataclass
class Estimate:
    value: float
    sigma: float
    note: str


def rest_mask_imu(imu_t_s: np.ndarray, fixes, speed_mps: float = 0.2) -> np.ndarray:
    """IMU samples within GNSS rests: the nearest velocity sample slower than ``speed_mps``."""
    from ins.calib.signals import velocity_samples

    t, v, _, _ = velocity_samples(fixes)
    if len(t) < 2:
        return np.zeros(len(imu_t_s), dtype=bool)
    slow = np.linalg.norm(v, axis=1) < speed_mps
    k = np.clip(np.searchsorted(t, imu_t_s), 1, len(t) - 1)
    near = np.where(imu_t_s - t[k - 1] < t[k] - imu_t_s, k - 1, k)
    close = np.abs(imu_t_s - t[near]) < 1.5 * float(np.median(np.diff(t)))
    return slow[near] & close


def levelling_dcm(f_up_imu: np.ndarray) -> np.ndarray:
    """C_l_imu with C_l_imu·f̂ = (0, 0, −1): roll and pitch of the IMU from its specific force at
    rest (Groves eq. 5.101 for FRD, any orientation incl. upside down), yaw zero."""
    fx, fy, fz = f_up_imu
    roll = np.arctan2(-fy, -fz)
    pitch = np.arctan2(fx, np.hypot(fy, fz))
    # C_imu_l = (Rx(roll) Ry(pitch))ᵀ; the levelled frame from IMU axes is its transpose's inverse
    return (rot_x(roll) @ rot_y(pitch)).T


def down_axis(imu, fixes, level_sigma_rad: float = np.radians(1.0)) -> DownAxis:
    """The IMU's down axis from the mean specific force over GNSS rests (≥ 2 s of samples), else
    over the whole log (the drive's accelerations and grades average in: σ doubled)."""
    rest = rest_mask_imu(imu.t_s, fixes) & np.isfinite(imu.f_ib_b_mps2).all(1)
    at_rest = int(rest.sum()) * float(np.median(imu.dt_s)) >= 2.0
    m = rest if at_rest else np.isfinite(imu.f_ib_b_mps2).all(1)
    f = imu.f_ib_b_mps2[m].mean(0)
    return DownAxis(levelling_dcm(f), int(m.sum()), at_rest, level_sigma_rad * (1.0 if at_rest else 2.0))


def _procrustes(f_l: np.ndarray, sp: Spans):
    """(ψ, weighted squared residual, excess) of the 2-D fit Rz(ψ)·f_h ≈ GNSS acceleration.
    ``excess`` = Σw|a|² − 2N, the GNSS acceleration's weighted energy above what its own noise
    gives (2 per span): the information there is to fit, in χ² units."""
    c, s = np.cos(sp.course_rad), np.sin(sp.course_rad)
    a = sp.a_ned_mps2
    along = c * a[:, 0] + s * a[:, 1] + G0_MPS2 * (-sp.v_down_mps / sp.speed_mps)  # + g·grade
    cross = -s * a[:, 0] + c * a[:, 1]
    # the grade term's own noise, g·σ_v/v, joins the acceleration's: at walking pace it is the larger
    w = 1.0 / (sp.sigma_a_mps2 ** 2 + (G0_MPS2 * sp.sigma_v_mps / sp.speed_mps) ** 2)
    num = (w * (along * f_l[:, 1] - cross * f_l[:, 0])).sum()
    den = (w * (along * f_l[:, 0] + cross * f_l[:, 1])).sum()
    psi = float(np.arctan2(num, den))
    cp, sn = np.cos(psi), np.sin(psi)
    fx = cp * f_l[:, 0] + sn * f_l[:, 1]
    fy = -sn * f_l[:, 0] + cp * f_l[:, 1]
    J = float((w * ((fx - along) ** 2 + (fy - cross) ** 2)).sum())
    return psi, J, float((w * (along ** 2 + cross ** 2)).sum()) - 2.0 * len(sp)


def _dynamics_note(excess: float, n: int, chi2_red: float) -> str | None:
    """Why the spans cannot calibrate, or None: the GNSS accelerations must stand out of the
    comparison's noise by 10√N in χ² (5σ of a noise-only sum of 2N squares, whose σ is 2√N). The
    noise is the receiver's, scaled up by the fit's reduced χ² when that exceeds 1: sway or
    vibration the IMU senses and the GNSS does not is noise to this comparison too."""
    snr = excess / max(chi2_red, 1.0)
    lim = 10.0 * np.sqrt(max(n, 1))
    if snr < lim:
        return (f"not observable: the GNSS accelerations over {n} spans barely stand out of the noise "
                f"(χ² {snr:.0f} above it, {lim:.0f} needed; fit reduced χ² {chi2_red:.1f}); the log needs "
                "turns, brakings or accelerations")
    return None


def time_offset_accel(ints: ImuIntegrals, C_l_imu: np.ndarray, spans: Spans, max_offset_s: float = 1.0,
                      step_s: float = 0.002) -> Estimate:
    """τ (t_gps = t_imu + τ) from the horizontal specific force against the GNSS acceleration:
    J(τ) the weighted residual of the 2-D fit of :func:`yaw_about_down` at each candidate τ.
    Sensitivity is the jerk (brakings, turn-ins); the antenna's own lever arm enters only through
    ω×(ω×l), a few cm/s² per metre, where a course-based offset would confound x_a/v with τ."""
    ok = ints.covers(spans.t0_s, spans.t1_s, 0.0, max_offset_s + 0.1)
    sp = spans.select(ok)
    if len(sp) < 20:
        return Estimate(0.0, np.inf, f"not observable: only {len(sp)} GNSS spans in motion")

    def cost(tau):
        return _procrustes(ints.mean_over("dv", sp.t0_s, sp.t1_s, float(tau)) @ C_l_imu.T, sp)[1]

    _, J0, excess0 = _procrustes(ints.mean_over("dv", sp.t0_s, sp.t1_s, 0.0) @ C_l_imu.T, sp)
    why = _dynamics_note(excess0, len(sp), J0 / max(2 * len(sp) - 1, 1))
    if why:
        return Estimate(0.0, np.inf, why)
    taus = np.arange(-max_offset_s, max_offset_s + 0.5 * step_s, step_s)
    J = np.array([cost(t) for t in taus])
    k = int(np.argmin(J))
    if k == 0 or k == len(taus) - 1:
        return Estimate(float(taus[k]), np.inf, f"not found: the best offset lies at the search limit ±{max_offset_s:g} s")
    h = 5 * step_s
    J3 = np.array([cost(taus[k] - h), cost(taus[k]), cost(taus[k] + h)])
    curv = (J3[0] - 2 * J3[1] + J3[2]) / h ** 2
    if not curv > 0:
        return Estimate(float(taus[k]), np.inf, "not observable: the mismatch is flat in the offset")
    tau = float(taus[k] - h * (J3[2] - J3[0]) / (2 * (J3[0] - 2 * J3[1] + J3[2])))
    chi2_red = cost(tau) / max(2 * len(sp) - 2, 1)
    sigma = float(np.sqrt(2.0 / curv * max(1.0, chi2_red)))
    return Estimate(tau, sigma, f"{len(sp)} GNSS spans in motion, reduced χ² {chi2_red:.2f}")


def yaw_about_down(ints: ImuIntegrals, C_l_imu: np.ndarray, spans: Spans, offset_s: float) -> Estimate:
    """Yaw ψ of the levelled IMU frame in the vehicle (C_v_l = Rz(ψ)) by 2-D Procrustes of the
    horizontal specific force against the GNSS along-/cross-track acceleration."""
    ok = ints.covers(spans.t0_s, spans.t1_s, offset_s, 0.0)
    sp = spans.select(ok)
    if len(sp) < 10:
        return Estimate(0.0, np.inf, f"not observable: only {len(sp)} GNSS spans in motion")
    psi, J, excess = _procrustes(ints.mean_over("dv", sp.t0_s, sp.t1_s, offset_s) @ C_l_imu.T, sp)
    s2 = J / max(2 * len(sp) - 1, 1)
    why = _dynamics_note(excess, len(sp), s2)
    if why:
        return Estimate(psi, np.inf, why)
    # δψ moves the fit by |a|·δψ perpendicular to a: σ_ψ² = σ_r² / Σw|a|², with the signal's energy
    # net of its noise (excess) and σ_r² the weighted residual per degree of freedom (≥ 1: the
    # receiver's own σ; above it when sway or vibration the GNSS does not see is in the IMU)
    sigma = float(np.sqrt(max(s2, 1.0) / excess))
    return Estimate(psi, sigma, f"{len(sp)} GNSS spans, excess χ² of the accelerations {excess:.0f}, "
                                f"reduced χ² of the fit {s2:.2f}")