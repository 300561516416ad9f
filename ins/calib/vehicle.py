"""The vehicle frame and the non-holonomic point from a GNSS-aided solution (no vehicle constraint).

A wheeled vehicle moves along its own x axis at one point P (the rear-axle centre of a car): the
velocity there has no lateral or vertical part in the vehicle frame. With the IMU at the body
origin, P at l (body FRD, m) and ω the body rate, v_P = v_IMU + ω × l, so in body axes, with the
vehicle frame yawed by ψ and pitched by θ from the body (small angles, C_vb = Ry(θ)·Rz(ψ)):

    v_b,y = ψ·v_b,x − ω_z·l_x + c·ω_z·v_b,x² + ω_x·l_z  (lateral: yaw, P's offset seen in turns,
                                                          tyre slip)
    v_b,z = −θ·v_b,x + k·a_x·v_b,x + ω_y·l_x − ω_x·l_y  (vertical: pitch and suspension squat k)

The slip term: no tyre rolls without side slip under a side force. The rear tyres' slip angle
grows with the lateral acceleration a_y = ω_z·v_x (linear tyre model: β = c·a_y, c the axle's
cornering compliance, negative in FRD: the rear slides out of the turn), so the lateral velocity
at P has a part c·ω_z·v_x². Without that term the fit reads the slip as a point offset (a
speed-dependent one: −c·v_x²), ahead of the axle by a few cm at town speed and by decimetres on
a highway; with it l_x is the geometric point the NHC model means. ω_z and ω_z·v_x² are told
apart by turns taken at different speeds; where they are not, a prior on c from vehicle dynamics
(:data:`SLIP_PRIOR_SIGMA_RAD_PER_MPS2`) keeps the pair determined.

Both are linear in the unknowns and are solved by least squares over the moving epochs (above
``min_speed_mps``), with σ from the residual scatter widened by the residuals' correlation
length (consecutive epochs are not independent). l_y and l_z are excited only by roll and pitch
rates, which a car barely has: they are reported, not used. The yaw is as good as the solution's
heading, whose own σ (the filter's, averaged over the epochs used) is added in quadrature.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ins.calib.series import acf_sum_to_first_zero, lowpass_first_order
from ins.calib.signals import ImuIntegrals
from ins.earth import G0_MPS2
from ins.nav.kernels import NHC_AX_TAU_S
from ins.nav.layout import X_ATT
from ins.rotation import euler_to_dcm


@dataclass
class VehicleFit:
    pitch_rad: float
    pitch_sigma_rad: float
    yaw_rad: float
    yaw_sigma_rad: float
    nhc_point_x_m: float
    nhc_point_x_sigma_m: float
    slip_rad_per_mps2: float  # rear side-slip angle per m/s² of lateral acceleration (c above)
    slip_sigma: float
    pitch_gradient_rad_per_mps2: float
    pitch_gradient_sigma: float
    n: int
    turn_rate_rms_rps: float
    accel_rms_mps2: float


#: prior σ of the side-slip coefficient c (rad per m/s² of lateral acceleration), mean 0: a
#: passenger car's axle cornering compliance is a few °/g (Gillespie, *Fundamentals of Vehicle
#: Dynamics*, ch. 6), 0.3 °/(m/s²) ≈ 3 °/g. It matters only where the log's turns do not tell the
#: slip from the point (turns all at one speed): there l_x falls back to the fixed-point fit
#: instead of trading metres of l_x against an unresolved c
SLIP_PRIOR_SIGMA_RAD_PER_MPS2 = np.radians(0.3)


def _lstsq(A: np.ndarray, y: np.ndarray, prior_sigma=None):
    """Least squares with σ from the residuals widened by their correlation length; with
    ``prior_sigma`` (per unknown, inf: none) a zero-mean Gaussian prior on each unknown is
    combined with the data's estimate in information form."""
    x, *_ = np.linalg.lstsq(A, y, rcond=None)
    e = y - A @ x
    s2 = float(e @ e) / max(len(y) - A.shape[1], 1) * (1.0 + 2.0 * acf_sum_to_first_zero(e, 500))
    info = (A.T @ A) / s2
    if prior_sigma is not None:
        info_p = np.diag(1.0 / np.asarray(prior_sigma, float) ** 2)
        cov = np.linalg.pinv(info + info_p)
        x = cov @ (info @ x)
    else:
        cov = np.linalg.pinv(info)
    return x, np.sqrt(np.diag(cov))


def lateral_fit(vx: np.ndarray, vy: np.ndarray, wz: np.ndarray,
                slip_prior_sigma: float = SLIP_PRIOR_SIGMA_RAD_PER_MPS2):
    """(ψ, l_x, c) and their σ from v_y = ψ·v_x − ω_z·l_x + c·ω_z·v_x² (body axes, moving epochs),
    c with a zero-mean prior of σ ``slip_prior_sigma``."""
    return _lstsq(np.stack([vx, -wz, wz * vx ** 2], 1), vy, prior_sigma=[np.inf, np.inf, slip_prior_sigma])


def vehicle_fit(sol, imu, C_b_imu: np.ndarray, time_offset_s: float, *, min_speed_mps: float = 3.0,
                skip_s: float = 30.0, rate_hz: float = 10.0, ax_tau_s: float = NHC_AX_TAU_S) -> VehicleFit | None:
    """Fit ψ, θ, l_x and the pitch gradient on ``sol`` (IMU-point solution; NHC off)."""
    t = np.arange(sol.t_s[0] + skip_s, sol.t_s[-1], 1.0 / rate_hz)
    if len(t) < 20:
        return None
    k = np.clip(np.searchsorted(sol.t_s, t), 0, len(sol.t_s) - 1)
    v_n = sol.v_ned_mps[k]
    C = np.stack([euler_to_dcm(*r) for r in sol.rpy_rad[k]])  # C_bn
    v_b = np.einsum("nji,nj->ni", C, v_n)
    ints = ImuIntegrals.of(imu)
    h = 0.5 / rate_hz
    w_b = ints.mean_over("omega", t - h, t + h, time_offset_s) @ C_b_imu.T - sol.b_g_rps[k]
    # along-track acceleration for the suspension term: f_x − b_a,x − g·sin θ, low-passed as the
    # filter's NHC does
    f_b = ints.mean_over("dv", t - h, t + h, time_offset_s) @ C_b_imu.T - sol.b_a_mps2[k]
    a_x = lowpass_first_order(f_b[:, 0] - G0_MPS2 * np.sin(sol.rpy_rad[k, 1]), 1.0 / rate_hz, ax_tau_s)
    speed = np.linalg.norm(v_n[:, :2], axis=1)
    m = (speed > min_speed_mps) & np.isfinite(w_b).all(1) & np.isfinite(v_b).all(1)
    if m.sum() < 50:
        return None
    vx, vy, vz, w = v_b[m, 0], v_b[m, 1], v_b[m, 2], w_b[m]
    (yaw, lx, slip), (s_yaw, s_lx, s_slip) = lateral_fit(vx, vy, w[:, 2])
    (pitch, grad), (s_pitch, s_grad) = _lstsq(np.stack([-vx, a_x[m] * vx], 1), vz)
    s_head = float(np.sqrt(np.mean(sol.sigma[k[m], X_ATT + 2] ** 2)))
    s_tilt = float(np.sqrt(np.mean(sol.sigma[k[m], X_ATT + 1] ** 2)))
    return VehicleFit(float(pitch), float(np.hypot(s_pitch, s_tilt)), float(yaw), float(np.hypot(s_yaw, s_head)),
                      float(lx), float(s_lx), float(slip), float(s_slip), float(grad), float(s_grad), int(m.sum()),
                      float(np.sqrt(np.mean(w[:, 2] ** 2))), float(np.sqrt(np.mean(a_x[m] ** 2))))
