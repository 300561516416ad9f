"""Static levelling and gyrocompassing: attitude, gyro bias and their σ from a window at rest.

One function, :func:`level_static`, serves both the navigator (through
:func:`ins.init.static_attitude`) and ``ins-align`` (through :func:`ins.align.align_static`),
so both report the same angles with the same σ for the same samples.

Frames: NED navigation, FRD body; C_bn = euler_to_dcm(φ, θ, ψ) (ZYX). The derivations are our
own (the paper's levelling and gyrocompass equations carry typos, see docs/alignment.md).

Levelling. At rest the accelerometers sense the reaction to gravity, f^b = C_nb·(−g^n) with
g^n = [0, 0, g], i.e. f^b = g·[sin θ, −sin φ cos θ, −cos φ cos θ], hence

    φ = atan2(−f_y, −f_z),  θ = atan2(f_x, √(f_y² + f_z²))              (four-quadrant)   (1)

Gyrocompassing. At rest the gyros sense Earth rate, ω^b = C_nb·ω_ie^n with
ω_ie^n = ω_e·[cos L, 0, −sin L]. Rotating ω^b back by roll and pitch only (the level frame,
C_bl = euler_to_dcm(φ, θ, 0)) leaves a rotation by yaw: ω^l = Rz(ψ)·ω_ie^n (passive), so
ω^l_x = ω_e cos L cos ψ and ω^l_y = −ω_e cos L sin ψ, hence

    ψ = atan2(−ω^l_y, ω^l_x)                                                          (2)

The σ model (first order; one per sensor, used for every σ below). The T-second mean of a
sensor axis with white-noise density N, bias instability B and rate random walk K differs from
its mean over a long run by a variance

    σ²_mean(T) = N²/T + (0.664·B)² + K²·T/3                                           (3)

N²/T is white noise averaged over T (VRW or ARW over the window length); 0.664·B is the Allan
floor of a flicker bias (IEEE Std 952 Annex C), the part of the in-run bias that no averaging
removes; K²T/3 is the variance of the mean of a random walk over T about its start.

- Roll/pitch: Σ_(φ,θ) = J·Σ_f·Jᵀ with J = ∂(φ, θ)/∂f^b of (1) and Σ_f the per-axis (3) of the
  accelerometers rotated into body axes. For a level IMU J reduces to δφ = −δf_y/g,
  δθ = δf_x/g: σ_φ ≈ σ_mean,y/g.
- The bias allowance: a profile's accelerometer turn-on bias σ0_a (constant over a power-up) is
  read by (1) as tilt, δφ = −δb_y/g, δθ = δb_x/g, and no static method separates the two. It is
  added to Σ_f for ``*_sigma_total_rad`` (what a filter's attitude σ must start with) and left
  out of ``*_sigma_rad`` (the repeatability of the levelling itself, which repeated windows on
  one power-up show: the paper's block statistics).
- Gyro bias: b̂_g = ω̄^b − C_nb·ω_ie^n with σ² = (3) of the gyros. With yaw unknown only the
  vertical Earth rate can be removed; the horizontal ω_e cos L, of unknown direction, is added
  to every axis's σ. Without latitude no Earth rate is removed and ω_e is added.
- Yaw from (2): a rate error δω_⊥ across north turns ψ by δω_⊥/(ω_e cos L), and a tilt error ε
  moves the vertical Earth rate into the horizontal and adds ε·tan L:

      σ_ψ² = (N_g²/T + σ0_g² + (0.664·B_g)² + K_g²T/3) / (ω_e cos L)² + σ_tilt²·tan² L  (4)

  with the gyro turn-on bias σ0_g (it is what gyrocompassing cannot separate from Earth rate),
  the larger eigenvalue of the horizontal rate covariance in the level frame (so the verdict
  does not depend on the yaw it judges) and σ_tilt the larger of the total roll/pitch σ.
  Gyrocompassing is feasible when σ_ψ ≤ the caller's limit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ins.config import NoiseModel
from ins.earth import OMEGA_IE_RPS
from ins.rotation import euler_to_dcm, wrap_pi

#: Allan-deviation floor of a flicker bias of instability B is 0.664·B (IEEE Std 952 Annex C).
FLICKER_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
#: Beyond this σ_ψ the first-order budget is meaningless: yaw is as good as uniform on the circle
#: (a uniform angle has σ = π/√3 ≈ 104°).
YAW_UNDETERMINED_RAD = math.pi / math.sqrt(3.0)
#: Shortest window the σ model divides by (s): a zero-length window must not divide by zero.
MIN_WINDOW_S = 1e-3


# --- the σ model (3) -----------------------------------------------------------------------
def accel_mean_var(noise: NoiseModel, T_s: float, turn_on: bool = False) -> np.ndarray:
    """(3,) variance (m/s²)² of a T-second mean specific force, eq. (3), per IMU axis; with
    ``turn_on`` plus the accelerometer turn-on bias σ0_a²."""
    v = (noise.accel_vrw_mps_sqrt_s**2 / T_s + (FLICKER_FLOOR * noise.accel_bi_mps2) ** 2
         + noise.accel_rrw_mps2_sqrt_s**2 * T_s / 3.0)
    return v + (noise.accel_bias_sigma0_mps2**2 if turn_on else 0.0)


def gyro_mean_var(noise: NoiseModel, T_s: float, turn_on: bool = True) -> np.ndarray:
    """(3,) variance (rad/s)² of a T-second mean rate about the true rate, eq. (3), per IMU
    axis; with ``turn_on`` plus the gyro turn-on bias σ0_g²."""
    v = (noise.gyro_arw_rad_sqrt_s**2 / T_s + (FLICKER_FLOOR * noise.gyro_bi_rps) ** 2
         + noise.gyro_rrw_rps_sqrt_s**2 * T_s / 3.0)
    return v + (noise.gyro_bias_sigma0_rps**2 if turn_on else 0.0)


def axis_cov(sig2_imu: np.ndarray, C_b_imu: np.ndarray | None) -> np.ndarray:
    """(3,3) covariance in body axes from per-axis variances of the IMU's own axes."""
    S = np.diag(np.asarray(sig2_imu, dtype=float))
    return S if C_b_imu is None else C_b_imu @ S @ C_b_imu.T


# --- levelling (1) ---------------------------------------------------------------------------
def level(f_b_mean_mps2: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) in rad from the mean specific force in body FRD axes (at rest), eq. (1)."""
    fx, fy, fz = np.asarray(f_b_mean_mps2, dtype=float)
    return float(math.atan2(-fy, -fz)), float(math.atan2(fx, math.hypot(fy, fz)))


def level_jacobian(f_b_mps2: np.ndarray) -> np.ndarray:
    """(2,3) ∂(φ, θ)/∂f^b of :func:`level` (rad per m/s²)."""
    fx, fy, fz = np.asarray(f_b_mps2, dtype=float)
    # Guards: at pitch ±90° roll is undefined (r2 → 0) and with no specific force nothing is;
    # the σ then come out huge instead of a ZeroDivisionError.
    r2 = max(fy * fy + fz * fz, 1e-24)
    h = math.sqrt(r2)
    g2 = max(r2 + fx * fx, 1e-24)
    return np.array([[0.0, fz / r2, -fy / r2],
                     [h / g2, -fx * fy / (h * g2), -fx * fz / (h * g2)]])


def level_sigma(f_b_mps2: np.ndarray, cov_f_b: np.ndarray) -> tuple[float, float]:
    """(σ_φ, σ_θ) rad from the body-axis covariance of the mean specific force: J Σ_f Jᵀ."""
    J = level_jacobian(f_b_mps2)
    S = J @ cov_f_b @ J.T
    return float(math.sqrt(S[0, 0])), float(math.sqrt(S[1, 1]))


def predict_level_sigma(noise: NoiseModel, T_s: float, f_b_mps2: np.ndarray,
                        C_b_imu: np.ndarray | None = None, turn_on: bool = False) -> tuple[float, float]:
    """Predicted (σ_φ, σ_θ) rad of levelling over a T-second window; ``turn_on`` adds the
    accelerometer turn-on bias (module docstring: the bias allowance)."""
    return level_sigma(f_b_mps2, axis_cov(accel_mean_var(noise, T_s, turn_on), C_b_imu))


# --- gyrocompassing (2), (4) ---------------------------------------------------------------
def gyrocompass(omega_b_mean_rps: np.ndarray, roll_rad: float, pitch_rad: float) -> float:
    """Yaw (rad) from the mean body rate at rest, given roll and pitch, eq. (2)."""
    w_l = euler_to_dcm(roll_rad, pitch_rad, 0.0) @ np.asarray(omega_b_mean_rps, dtype=float)
    return float(math.atan2(-w_l[1], w_l[0]))


def horizontal_earth_rate(lat_rad: float) -> float:
    """ω_e·|cos L| (rad/s): the Earth rate gyrocompassing measures."""
    return OMEGA_IE_RPS * abs(math.cos(lat_rad))


def predict_yaw_sigma(noise: NoiseModel, T_s: float, lat_rad: float, roll_rad: float, pitch_rad: float,
                      tilt_sigma_rad: float = 0.0, C_b_imu: np.ndarray | None = None,
                      turn_on: bool = True) -> tuple[float, dict]:
    """Predicted σ_ψ (rad) of gyrocompassing over T at latitude L, eq. (4), and its budget.

    Uses the larger eigenvalue of the horizontal rate covariance in the level frame (so the
    verdict does not depend on the yaw it is judging). Returns inf at the pole.
    """
    C_bl = euler_to_dcm(roll_rad, pitch_rad, 0.0)
    parts = {
        "white": noise.gyro_arw_rad_sqrt_s**2 / T_s,
        "turn_on_bias": noise.gyro_bias_sigma0_rps**2 if turn_on else np.zeros(3),
        "bias_instability": (FLICKER_FLOOR * noise.gyro_bi_rps) ** 2,
        "rate_random_walk": noise.gyro_rrw_rps_sqrt_s**2 * T_s / 3.0,
    }
    horiz = {}
    for k, v in parts.items():
        S_l = C_bl @ axis_cov(v, C_b_imu) @ C_bl.T
        horiz[k] = float(np.linalg.eigvalsh(S_l[:2, :2])[-1])
    S_tot = C_bl @ axis_cov(sum(parts.values()), C_b_imu) @ C_bl.T
    var_perp = float(np.linalg.eigvalsh(S_tot[:2, :2])[-1])
    w_h = horizontal_earth_rate(lat_rad)
    tilt_term = tilt_sigma_rad * abs(math.tan(lat_rad)) if abs(math.cos(lat_rad)) > 1e-12 else math.inf
    sig = math.sqrt(var_perp) / w_h if w_h > 0 else math.inf
    total = math.hypot(sig, tilt_term) if math.isfinite(sig) and math.isfinite(tilt_term) else math.inf
    budget = {
        "gyro_rate_sigma_rps": math.sqrt(var_perp),
        "horizontal_earth_rate_rps": w_h,
        "tilt_term_rad": tilt_term,
        **{f"{k}_rps": math.sqrt(v) for k, v in horiz.items()},
    }
    return total, budget


# --- the one levelling ---------------------------------------------------------------------
@dataclass
class Levelling:
    """Attitude and gyro bias from a window at rest (SI; body FRD axes).

    ``roll_sigma_rad``/``pitch_sigma_rad``: σ from accelerometer noise over the window and the
    in-run bias floor, eq. (3). ``*_sigma_total_rad`` add the accelerometer turn-on bias.
    ``gyrocompass_*``: yaw from eq. (2) and its σ from eq. (4) (None without latitude);
    ``gyrocompass_feasible`` is σ_ψ ≤ the limit given (False without one); ``gyrocompass_budget``
    the terms of eq. (4) (rad/s, and ``tilt_term_rad``). ``yaw_used_rad`` is the yaw whose
    Earth rate was removed from ``b_g_rps`` (None: only the vertical part was removed).
    """

    roll_rad: float
    pitch_rad: float
    roll_sigma_rad: float
    pitch_sigma_rad: float
    roll_sigma_total_rad: float
    pitch_sigma_total_rad: float
    b_g_rps: np.ndarray
    b_g_sigma_rps: np.ndarray
    duration_s: float
    mean_f_b_mps2: np.ndarray
    mean_omega_b_rps: np.ndarray
    gyrocompass_yaw_rad: float | None = None
    gyrocompass_yaw_sigma_rad: float | None = None
    gyrocompass_feasible: bool = False
    gyrocompass_budget: dict = field(default_factory=dict)
    yaw_used_rad: float | None = None

    @property
    def tilt_sigma_rad(self) -> float:
        """The larger total roll/pitch σ: one attitude σ for both tilt axes of a filter."""
        return max(self.roll_sigma_total_rad, self.pitch_sigma_total_rad)

    @property
    def tilt_noise_sigma_rad(self) -> float:
        """The larger roll/pitch σ without the turn-on bias (the part not correlated with it)."""
        return max(self.roll_sigma_rad, self.pitch_sigma_rad)


def gyro_bias_at_rest(w_mean_b: np.ndarray, roll_rad: float, pitch_rad: float, yaw_rad: float | None,
                      lat_rad: float | None, noise: NoiseModel, T_s: float,
                      C_b_imu: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(b̂_g, σ) rad/s in body axes: the mean rate less the Earth rate at rest (module docstring)."""
    var = np.diag(axis_cov(gyro_mean_var(noise, T_s, turn_on=False), C_b_imu))
    if lat_rad is None:
        return np.array(w_mean_b, dtype=float), np.sqrt(var + OMEGA_IE_RPS**2)
    C_bn = euler_to_dcm(roll_rad, pitch_rad, 0.0 if yaw_rad is None else yaw_rad)
    w_ie_n = OMEGA_IE_RPS * np.array([math.cos(lat_rad), 0.0, -math.sin(lat_rad)])
    if yaw_rad is None:
        # only the vertical Earth rate is known in body axes; the horizontal part enters σ
        w_ie_n = np.array([0.0, 0.0, w_ie_n[2]])
        var = var + (OMEGA_IE_RPS * math.cos(lat_rad)) ** 2
    return np.asarray(w_mean_b, dtype=float) - C_bn.T @ w_ie_n, np.sqrt(var)


def level_static(omega_b_rps: np.ndarray, f_b_mps2: np.ndarray, duration_s: float, noise: NoiseModel,
                 lat_rad: float | None = None, *, heading_rad: float | None = None,
                 yaw_sigma_limit_rad: float | None = None,
                 C_b_imu: np.ndarray | None = None) -> Levelling:
    """Level, gyrocompass and estimate the gyro bias from (N,3) body-frame samples at rest.

    ``duration_s``: the averaging time of the samples (s). ``noise`` is per IMU axis; pass
    ``C_b_imu`` to rotate its variances into body axes. ``lat_rad`` None: no gyrocompass and
    no Earth rate removed from the bias. The bias is taken about ``heading_rad`` if given, else
    about the gyrocompass yaw when feasible (``yaw_sigma_limit_rad`` given and met), else with
    only the vertical Earth rate removed. Stationarity is the caller's to judge.
    """
    f_mean = np.mean(np.asarray(f_b_mps2, dtype=float), axis=0)
    w_mean = np.mean(np.asarray(omega_b_rps, dtype=float), axis=0)
    T = max(float(duration_s), MIN_WINDOW_S)
    roll, pitch = level(f_mean)
    s_roll, s_pitch = predict_level_sigma(noise, T, f_mean, C_b_imu)
    s_roll_tot, s_pitch_tot = predict_level_sigma(noise, T, f_mean, C_b_imu, turn_on=True)
    gc_yaw = gc_sig = None
    budget: dict = {}
    feasible = False
    if lat_rad is not None:
        gc_sig, budget = predict_yaw_sigma(noise, T, lat_rad, roll, pitch, max(s_roll_tot, s_pitch_tot), C_b_imu)
        gc_yaw = float(wrap_pi(gyrocompass(w_mean, roll, pitch)))
        feasible = yaw_sigma_limit_rad is not None and gc_sig <= yaw_sigma_limit_rad
    yaw_used = heading_rad if heading_rad is not None else (gc_yaw if feasible else None)
    b_g, b_g_sig = gyro_bias_at_rest(w_mean, roll, pitch, yaw_used, lat_rad, noise, T, C_b_imu)
    return Levelling(roll_rad=roll, pitch_rad=pitch, roll_sigma_rad=s_roll, pitch_sigma_rad=s_pitch,
                     roll_sigma_total_rad=s_roll_tot, pitch_sigma_total_rad=s_pitch_tot,
                     b_g_rps=b_g, b_g_sigma_rps=b_g_sig, duration_s=T, mean_f_b_mps2=f_mean,
                     mean_omega_b_rps=w_mean, gyrocompass_yaw_rad=gc_yaw, gyrocompass_yaw_sigma_rad=gc_sig,
                     gyrocompass_feasible=bool(feasible), gyrocompass_budget=budget, yaw_used_rad=yaw_used)
