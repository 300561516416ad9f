"""Static alignment: leveling from gravity, gyrocompassing from Earth rate, an honest verdict.

Frames: NED navigation, FRD body; C_bn = euler_to_dcm(φ, θ, ψ) (ZYX). Derivations (our own; the
paper's eqs. 9–10 and 15–17 carry typos, see docs/alignment.md):

Leveling. At rest the accelerometers sense the reaction to gravity, f^b = C_nb·(−g^n) with
g^n = [0, 0, g], i.e. f^b = g·[sin θ, −sin φ cos θ, −cos φ cos θ], hence

    φ = atan2(−f_y, −f_z),  θ = atan2(f_x, √(f_y² + f_z²))              (four-quadrant)

Gyrocompassing. At rest the gyros sense Earth rate, ω^b = C_nb·ω_ie^n with
ω_ie^n = ω_e·[cos L, 0, −sin L]. Rotating ω^b back by roll and pitch only (the level frame,
C_bl = euler_to_dcm(φ, θ, 0)) leaves a rotation by yaw: ω^l = Rz(ψ)·ω_ie^n (passive), so
ω^l_x = ω_e cos L cos ψ and ω^l_y = −ω_e cos L sin ψ, hence

    ψ = atan2(−ω^l_y, ω^l_x)

Error budgets (first order). A rate error δω_⊥ across north in the level frame turns ψ by
δω_⊥ / (ω_e cos L): a gyro bias b alone gives σ_ψ = b / (ω_e cos L), which is why a MEMS gyro
(bias ≫ 10 °/h) cannot gyrocompass and why every gyro fails near the pole. A tilt error ε
moves the vertical Earth rate ω_e sin L into the horizontal and adds ε·tan L. Averaging over T
shrinks white noise N as N/√T but not the bias: the turn-on bias σ0 (constant, unknown) and the
flicker floor 0.664·B (IEEE Std 952, the Allan minimum of bias instability B) stay. So

    σ_ψ² = (N²/T + σ0² + (0.664 B)² + K²T/3) / (ω_e cos L)² + σ_tilt² tan² L

and for leveling, with the Jacobian J of (φ, θ) with respect to f^b and the per-axis
accelerometer terms Σ_f = diag(N_a²/T + (0.664 B_a)² + K_a²T/3) rotated into body axes,
Σ_(φ,θ) = J Σ_f Jᵀ. The constant accelerometer turn-on bias σ0_a tilts the solution by σ0_a/g:
no static method can separate it from tilt, so it is reported apart (``*_sigma_total_rad``).

Block statistics (the paper's Tables 2–3): attitude from each block of T_b, and the sample
standard deviation of the M block values. For white noise its expectation is J·N/√T_b; a
flicker bias adds, per axis, (B²/π)·ln M·M/(M−1) to the block-mean variance (the spectrum
B²/(2π f) integrated against sinc²(π f T_b) − sinc²(π f M T_b), a Frullani integral).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ins.config import NoiseModel
from ins.earth import OMEGA_IE_RPS, gravity_magnitude
from ins.errors import InputError
from ins.heading import Magnetometer, heading_from_magnetometer
from ins.rotation import euler_to_dcm, wrap_pi
from ins.stationary import (VIBRATION_ALLOWANCE, describe_segments, family_sigma, motion_segments,
                            stationary_test)
from ins.types import ImuBatch

#: Allan-deviation floor of a flicker bias of instability B is 0.664·B (IEEE Std 952 Annex C).
FLICKER_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
#: Beyond this σ_ψ the first-order budget is meaningless: yaw is as good as uniform on the circle
#: (a uniform angle has σ = π/√3 ≈ 104°).
YAW_UNDETERMINED_RAD = math.pi / math.sqrt(3.0)

_R2D = 180.0 / math.pi


@dataclass
class AlignmentResult:
    """The outcome of a static alignment (SI inside; blocks and stats in degrees for reports).

    ``roll_sigma_rad``/``pitch_sigma_rad``: predicted σ from accelerometer noise over the window
    and the in-run bias floor. ``roll_sigma_total_rad``/``pitch_sigma_total_rad`` add the
    accelerometer turn-on bias (σ0_a/g), which static leveling cannot see: initialize a filter's
    attitude σ with these. ``yaw_sigma_rad`` is the gyrocompass budget including the gyro's
    turn-on bias (or the σ of the chosen heading source); None when no heading is available.
    ``heading_source``: "gyrocompass" | "gnss_cog" | "magnetometer" | "user" | "none" —
    "gnss_cog" means: no yaw yet, the navigation takes it from the course once moving.
    """

    roll_rad: float
    pitch_rad: float
    yaw_rad: float | None
    roll_sigma_rad: float
    pitch_sigma_rad: float
    yaw_sigma_rad: float | None
    gyrocompass_feasible: bool
    heading_source: str
    verdict: str
    t0_s: float
    t1_s: float
    stationary: bool
    blocks: list[dict] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    mean_f_b_mps2: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    mean_omega_b_rps: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    roll_sigma_total_rad: float = float("nan")
    pitch_sigma_total_rad: float = float("nan")
    gyrocompass_yaw_rad: float | None = None
    gyrocompass_yaw_sigma_rad: float | None = None
    motion: list[tuple[float, float]] = field(default_factory=list)

    @property
    def C_bn(self) -> np.ndarray | None:
        """Body-to-NED DCM, or None while yaw is unknown."""
        if self.yaw_rad is None:
            return None
        return euler_to_dcm(self.roll_rad, self.pitch_rad, self.yaw_rad)


# --- leveling ----------------------------------------------------------------------------
def level(f_b_mean_mps2: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) in rad from the mean specific force in body FRD axes (at rest)."""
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


def _axis_cov(sig2_imu: np.ndarray, C_b_imu: np.ndarray | None) -> np.ndarray:
    """Per-axis variances of the IMU's own axes → covariance in body axes."""
    S = np.diag(np.asarray(sig2_imu, dtype=float))
    return S if C_b_imu is None else C_b_imu @ S @ C_b_imu.T


def accel_mean_var(noise: NoiseModel, T_s: float) -> np.ndarray:
    """(3,) variance (m/s²)² of a T-second mean specific force: white, flicker floor, RRW."""
    return (noise.accel_vrw_mps_sqrt_s**2 / T_s + (FLICKER_FLOOR * noise.accel_bi_mps2) ** 2
            + noise.accel_rrw_mps2_sqrt_s**2 * T_s / 3.0)


def gyro_mean_var(noise: NoiseModel, T_s: float, turn_on: bool = True) -> np.ndarray:
    """(3,) variance (rad/s)² of a T-second mean rate about the true rate: white, turn-on bias
    (if ``turn_on``), flicker floor, RRW."""
    v = (noise.gyro_arw_rad_sqrt_s**2 / T_s + (FLICKER_FLOOR * noise.gyro_bi_rps) ** 2
         + noise.gyro_rrw_rps_sqrt_s**2 * T_s / 3.0)
    return v + (noise.gyro_bias_sigma0_rps**2 if turn_on else 0.0)


def level_sigma(f_b_mps2: np.ndarray, cov_f_b: np.ndarray) -> tuple[float, float]:
    J = level_jacobian(f_b_mps2)
    P = J @ cov_f_b @ J.T
    return float(math.sqrt(P[0, 0])), float(math.sqrt(P[1, 1]))


def predict_level_sigma(noise: NoiseModel, T_s: float, f_b_mps2: np.ndarray,
                        C_b_imu: np.ndarray | None = None, turn_on: bool = False) -> tuple[float, float]:
    """Predicted (σ_φ, σ_θ) rad of leveling over a T-second window (see module docstring)."""
    v = accel_mean_var(noise, T_s) + (noise.accel_bias_sigma0_mps2**2 if turn_on else 0.0)
    return level_sigma(f_b_mps2, _axis_cov(v, C_b_imu))


def predict_block_sigma(noise: NoiseModel, block_s: float, n_blocks: int, f_b_mps2: np.ndarray,
                        C_b_imu: np.ndarray | None = None) -> tuple[float, float]:
    """Expected sample std (rad) of (φ, θ) over ``n_blocks`` blocks of ``block_s`` (ddof = 1)."""
    M = max(int(n_blocks), 2)
    v = (noise.accel_vrw_mps_sqrt_s**2 / block_s
         + noise.accel_bi_mps2**2 / math.pi * math.log(M) * M / (M - 1)
         + noise.accel_rrw_mps2_sqrt_s**2 * block_s * (M + 1) / 12.0)  # random walk: σ² of M means
    return level_sigma(f_b_mps2, _axis_cov(v, C_b_imu))


# --- gyrocompassing -----------------------------------------------------------------------
def gyrocompass(omega_b_mean_rps: np.ndarray, roll_rad: float, pitch_rad: float) -> float:
    """Yaw (rad) from the mean body rate at rest, given roll and pitch (module docstring)."""
    w_l = euler_to_dcm(roll_rad, pitch_rad, 0.0) @ np.asarray(omega_b_mean_rps, dtype=float)
    return float(math.atan2(-w_l[1], w_l[0]))


def horizontal_earth_rate(lat_rad: float) -> float:
    return OMEGA_IE_RPS * abs(math.cos(lat_rad))


def predict_yaw_sigma(noise: NoiseModel, T_s: float, lat_rad: float, roll_rad: float, pitch_rad: float,
                      tilt_sigma_rad: float = 0.0, C_b_imu: np.ndarray | None = None,
                      turn_on: bool = True) -> tuple[float, dict]:
    """Predicted σ_ψ (rad) of gyrocompassing over T at latitude L, and its budget.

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
        S_l = C_bl @ _axis_cov(v, C_b_imu) @ C_bl.T
        horiz[k] = float(np.linalg.eigvalsh(S_l[:2, :2])[-1])
    S_tot = C_bl @ _axis_cov(sum(parts.values()), C_b_imu) @ C_bl.T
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


# --- the whole static alignment -----------------------------------------------------------
def _blocks(t_s: np.ndarray, t0: float, block_s: float) -> list[np.ndarray]:
    """Index arrays of the full blocks of ``block_s`` from ``t0`` (a short window: one block)."""
    k = np.floor((t_s - t0) / block_s + 1e-9).astype(int)
    # A block 98 % full counts: a window of exactly k blocks ends up to one sample short.
    n_full = int(np.floor((t_s[-1] - t0) / block_s + 0.02))
    if n_full < 1:
        return [np.arange(len(t_s))]
    k = np.minimum(k, n_full - 1)  # the last samples of a 98 %-full window join the last block
    # t_s is increasing, so k is too: block boundaries by binary search, O(N + M log N).
    edges = np.searchsorted(k, np.arange(n_full + 1), side="left")
    return [np.arange(a, c) for a, c in zip(edges[:-1], edges[1:]) if c > a]


def _series_stats(vals_rad: np.ndarray) -> dict:
    v = np.degrees(np.asarray(vals_rad, dtype=float))
    if len(v) == 0:
        return {}
    return {"mean_deg": float(v.mean()), "min_deg": float(v.min()), "max_deg": float(v.max()),
            "variance_deg2": float(v.var(ddof=1)) if len(v) > 1 else float("nan"),
            "std_deg": float(v.std(ddof=1)) if len(v) > 1 else float("nan")}


def _noise_in_body(noise: NoiseModel, C_b_imu: np.ndarray | None) -> NoiseModel:
    """Per-axis densities seen on the body axes (diagonal of C·diag(σ²)·Cᵀ)."""
    if C_b_imu is None:
        return noise
    import dataclasses

    rot = lambda s: np.sqrt(np.diag(_axis_cov(np.asarray(s) ** 2, C_b_imu)))  # noqa: E731
    return dataclasses.replace(noise, gyro_arw_rad_sqrt_s=rot(noise.gyro_arw_rad_sqrt_s),
                               accel_vrw_mps_sqrt_s=rot(noise.accel_vrw_mps_sqrt_s),
                               gyro_bi_rps=rot(noise.gyro_bi_rps), accel_bi_mps2=rot(noise.accel_bi_mps2),
                               gyro_quant_rad=rot(noise.gyro_quant_rad), accel_quant_mps=rot(noise.accel_quant_mps))


def _fmt_rate(rps: float) -> str:
    return f"{rps * 3600 * _R2D:.3g} °/h"


def align_static(batch_body: ImuBatch, noise: NoiseModel, lat_rad: float | None, *,
                 yaw_sigma_limit_rad: float, block_s: float = 10.0, heading_rad: float | None = None,
                 magnetometer: Magnetometer | None = None, heading_sigma_rad: float = math.radians(5.0),
                 C_b_imu: np.ndarray | None = None, h_m: float = 0.0,
                 window_s: float = 0.5, threshold_sigma: float = 5.0, platform: str = "other",
                 vibration_gyro_rps: float | None = None, vibration_accel_mps2: float | None = None,
                 gnss_available: bool = True, max_transient_s: float = 1.0,
                 max_transient_fraction: float = 0.1) -> AlignmentResult:
    """Level, gyrocompass, pick the heading source and judge the window.

    ``batch_body``: IMU samples already in body FRD axes. ``noise`` is in the IMU's own axes;
    pass ``C_b_imu`` (Mounting.C_b_imu) to rotate its per-axis variances into body axes.
    ``lat_rad`` None skips gyrocompassing. Heading priority: ``heading_rad`` (user, σ
    ``heading_sigma_rad``) > a feasible gyrocompass > ``magnetometer`` > GNSS course (once
    moving; ``gnss_available``) > none. A window that moves is refused: ``stationary`` False,
    no yaw, and ``verdict``/``motion`` say where (times relative to the window start).
    Stationarity is judged at a family-wise ``threshold_sigma`` over the whole window (see
    :func:`ins.stationary.family_sigma`), with the platform's vibration allowance. Knocks shorter
    than ``max_transient_s`` and together at most ``max_transient_fraction`` of the window are
    dropped and reported (``stats['transients_s']``) instead of refusing the window.
    """
    n = len(batch_body)
    if n < 2:
        raise InputError(f"alignment window has {n} IMU sample(s); need a stationary window of several seconds")
    use = batch_body.usable & np.all(np.isfinite(batch_body.omega_ib_b_rps), axis=1) \
        & np.all(np.isfinite(batch_body.f_ib_b_mps2), axis=1)
    if use.sum() < 2:
        raise InputError("alignment window has no usable IMU samples (all flagged or non-finite)")
    b = batch_body if use.all() else batch_body[np.flatnonzero(use)]
    t = b.t_s
    dt = b.dt_s
    t0 = float(t[0] - (dt[0] if np.isfinite(dt[0]) else 0.0))
    t1 = float(t[-1])
    T = t1 - t0
    if not T > 0:
        raise InputError("alignment window has zero length")
    w = b.omega_ib_b_rps
    f = b.f_ib_b_mps2
    f_mean = f.mean(axis=0)
    w_mean = w.mean(axis=0)

    # Stationarity: window variance test, then the two smooth-motion checks on the means.
    vib_g, vib_a = VIBRATION_ALLOWANCE.get(platform, VIBRATION_ALLOWANCE["other"])
    vib_g = vib_g if vibration_gyro_rps is None else vibration_gyro_rps
    vib_a = vib_a if vibration_accel_mps2 is None else vibration_accel_mps2
    noise_b = _noise_in_body(noise, C_b_imu)
    good_dt = dt[np.isfinite(dt) & (dt > 0)]
    if good_dt.size == 0:
        raise InputError("alignment window has no positive sample interval (dt_s): time stamps do not advance")
    fs = 1.0 / float(np.median(good_dt))
    k_family = family_sigma(threshold_sigma, 6.0 * len(t) / max(window_s * fs, 1.0))
    st = stationary_test(w, f, dt, noise_b, window_s, k_family,
                         vibration_gyro_rps=vib_g, vibration_accel_mps2=vib_a)
    moving = motion_segments(t, st.mask)
    reasons = []
    transients: list[tuple[float, float]] = []
    frac = sum(c - a + 1.0 / fs for a, c in moving) / T
    if moving and all(c - a < max_transient_s for a, c in moving) and frac <= max_transient_fraction:
        # Short knocks (a door, a step in the car) leave the platform where it was: drop the
        # flagged samples (each spans the knock ± half a window) and keep the rest.
        transients = moving
        keep = st.mask
        w, f, t = w[keep], f[keep], t[keep]
        f_mean, w_mean = f.mean(axis=0), w.mean(axis=0)
        moving = []
    elif moving:
        reasons.append(f"rate/specific-force variance above the noise-profile threshold at "
                       f"{describe_segments(moving, t0)} ({100 * frac:.1f} % of the window)")
    lat_g = lat_rad if lat_rad is not None else math.radians(45.0)
    g = float(gravity_magnitude(lat_g, h_m))
    # |ω̄| at rest: Earth rate plus bias and noise; k σ of the 3-axis sum bounds it.
    rate_lim = OMEGA_IE_RPS + threshold_sigma * math.sqrt(float(np.sum(gyro_mean_var(noise, T))))
    if np.linalg.norm(w_mean) > rate_lim:
        reasons.append(f"mean rotation rate {np.degrees(np.linalg.norm(w_mean)):.3f} °/s exceeds the "
                       f"{np.degrees(rate_lim):.3f} °/s that Earth rate and the gyro bias allow")
    # |f̄| at rest is g ± bias; latitude unknown adds the 0.05 m/s² spread of g over the Earth.
    f_lim = threshold_sigma * math.sqrt(float(np.sum(accel_mean_var(noise, T) + noise.accel_bias_sigma0_mps2**2))) \
        + float(np.max(noise.accel_sf_ratio)) * g * threshold_sigma + (0.0 if lat_rad is not None else 0.03)
    if abs(np.linalg.norm(f_mean) - g) > f_lim:
        units = (" — is the input in g instead of m/s²?" if abs(np.linalg.norm(f_mean) - 1.0) < 0.1 else "")
        reasons.append(f"mean specific force {np.linalg.norm(f_mean):.3f} m/s² differs from gravity "
                       f"{g:.3f} m/s² by more than {f_lim:.3f} m/s² (sustained acceleration){units}")
    stationary = not reasons

    roll, pitch = level(f_mean)
    T_avg = T * len(t) / len(b)  # dropped knocks shorten the averaging time
    s_roll, s_pitch = predict_level_sigma(noise, T_avg, f_mean, C_b_imu)
    s_roll_tot, s_pitch_tot = predict_level_sigma(noise, T_avg, f_mean, C_b_imu, turn_on=True)

    # Gyrocompass.
    gc_yaw = gc_sig = None
    budget: dict = {}
    feasible = False
    if lat_rad is not None:
        gc_sig, budget = predict_yaw_sigma(noise, T_avg, lat_rad, roll, pitch, max(s_roll_tot, s_pitch_tot), C_b_imu)
        gc_yaw = float(wrap_pi(gyrocompass(w_mean, roll, pitch)))
        feasible = bool(stationary and gc_sig <= yaw_sigma_limit_rad)

    # Blocks (paper Tables 2–3).
    blocks = []
    idx = _blocks(t, t0, block_s)
    r_b, p_b, y_b = [], [], []
    for ii in idx:
        # block start on the block grid from the window start (a knock may empty a block's head)
        kb = int(np.floor((t[ii[0]] - t0) / block_s + 1e-9)) if len(idx) > 1 else 0
        fm, wm = f[ii].mean(axis=0), w[ii].mean(axis=0)
        r, p = level(fm)
        y = float(wrap_pi(gyrocompass(wm, r, p))) if feasible else None
        r_b.append(r)
        p_b.append(p)
        if y is not None:
            y_b.append(y)
        blocks.append({"t0_s": kb * float(block_s), "roll_deg": r * _R2D, "pitch_deg": p * _R2D,
                       "yaw_deg": None if y is None else y * _R2D})
    blk_s = [math.nan, math.nan]
    if len(idx) >= 2:
        blk_s = list(predict_block_sigma(noise, block_s, len(idx), f_mean, C_b_imu))
    stats = {
        "window_s": T, "samples": int(len(t)), "rate_hz": float(1.0 / np.median(dt[np.isfinite(dt)])),
        "block_s": float(block_s), "blocks": len(idx),
        "roll": _series_stats(r_b), "pitch": _series_stats(p_b),
        "predicted_block_sigma_deg": {"roll": blk_s[0] * _R2D, "pitch": blk_s[1] * _R2D},
        "roll_sigma_total_deg": s_roll_tot * _R2D, "pitch_sigma_total_deg": s_pitch_tot * _R2D,
        "mean_f_b_mps2": f_mean.tolist(), "mean_omega_b_dps": np.degrees(w_mean).tolist(),
        "gravity_mps2": g, "lat_deg": None if lat_rad is None else lat_rad * _R2D,
        "stationary_window_s": window_s, "stationary_threshold_sigma": threshold_sigma,
        "stationary_family_sigma": k_family,
        "stationary_gyro_threshold_dps": np.degrees(st.gyro_threshold_rps).tolist(),
        "stationary_accel_threshold_mps2": st.accel_threshold_mps2.tolist(),
        "max_window_gyro_std_dps": np.degrees(st.gyro_std_rps.max(axis=0)).tolist(),
        "max_window_accel_std_mps2": st.accel_std_mps2.max(axis=0).tolist(),
        "motion_s": [(a - t0, c - t0) for a, c in moving],
        "transients_s": [(a - t0, c - t0) for a, c in transients],
        "samples_used": int(len(t)),
    }
    if y_b:
        stats["yaw"] = _series_stats(np.unwrap(np.asarray(y_b)))
    if budget:
        stats["gyrocompass"] = {
            "yaw_deg": gc_yaw * _R2D, "yaw_sigma_deg": gc_sig * _R2D if math.isfinite(gc_sig) else None,
            "yaw_sigma_limit_deg": yaw_sigma_limit_rad * _R2D,
            "gyro_rate_sigma_deg_h": budget["gyro_rate_sigma_rps"] * 3600 * _R2D,
            "horizontal_earth_rate_deg_h": budget["horizontal_earth_rate_rps"] * 3600 * _R2D,
            "turn_on_bias_deg_h": budget["turn_on_bias_rps"] * 3600 * _R2D,
            "bias_instability_floor_deg_h": budget["bias_instability_rps"] * 3600 * _R2D,
            "white_deg_h": budget["white_rps"] * 3600 * _R2D,
            "tilt_term_deg": budget["tilt_term_rad"] * _R2D if math.isfinite(budget["tilt_term_rad"]) else None,
        }

    # Heading source and verdict.
    parts = []
    if transients:
        parts.append(f"short disturbances dropped from the averages: {describe_segments(transients, t0)}")
    if not stationary:
        parts.append("refused: the window is not stationary: " + "; ".join(reasons))
    if lat_rad is None:
        parts.append("gyrocompassing not attempted: latitude unknown (give --lat or a log with GNSS fixes)")
    else:
        gb = budget
        sig_txt = (f"{gc_sig * _R2D:.3g}°" if gc_sig < YAW_UNDETERMINED_RAD
                   else f"{gc_sig * _R2D:.3g}° (beyond {YAW_UNDETERMINED_RAD * _R2D:.0f}°: Earth rate invisible, yaw undetermined)"
                   if math.isfinite(gc_sig) else "infinite (at the pole)")
        bias_txt = (f"gyro bias {_fmt_rate(math.hypot(gb['turn_on_bias_rps'], gb['bias_instability_rps']))} "
                    f"(turn-on {_fmt_rate(gb['turn_on_bias_rps'])}, bias instability B {_fmt_rate(gb['bias_instability_rps'] / FLICKER_FLOOR)} "
                    f"whose Allan floor 0.664·B is {_fmt_rate(gb['bias_instability_rps'])}, "
                    f"white noise over {T:.0f} s {_fmt_rate(gb['white_rps'])})")
        ref = f"horizontal Earth rate {_fmt_rate(gb['horizontal_earth_rate_rps'])} at {lat_rad * _R2D:.2f}° latitude"
        if feasible:
            parts.append(f"gyrocompassing feasible: {bias_txt} against the {ref}; predicted σ_yaw {sig_txt} "
                         f"≤ limit {yaw_sigma_limit_rad * _R2D:.3g}°")
        else:
            why = "" if stationary else " (and the window moves)"
            parts.append(f"gyrocompassing infeasible{why}: {bias_txt} against the {ref}; predicted σ_yaw {sig_txt} "
                         f"> limit {yaw_sigma_limit_rad * _R2D:.3g}°" if gc_sig > yaw_sigma_limit_rad else
                         f"gyrocompassing infeasible{why}: predicted σ_yaw {sig_txt} would meet the limit, "
                         "but a moving window cannot gyrocompass")
    yaw = ysig = None
    if heading_rad is not None:
        source, yaw, ysig = "user", float(wrap_pi(heading_rad)), float(heading_sigma_rad)
        parts.append(f"heading from the user: {yaw * _R2D:.2f}° ± {ysig * _R2D:.2f}°")
    elif feasible:
        source, yaw, ysig = "gyrocompass", gc_yaw, gc_sig
        parts.append(f"heading from gyrocompassing: {yaw * _R2D:.2f}° ± {ysig * _R2D:.2f}°")
    elif magnetometer is not None:
        source = "magnetometer"
        yaw = heading_from_magnetometer(magnetometer.m_b, roll, pitch, magnetometer.declination_rad)
        ysig = float(magnetometer.heading_sigma_rad)
        parts.append(f"heading from the magnetometer (declination {magnetometer.declination_rad * _R2D:.2f}°): "
                     f"{yaw * _R2D:.2f}° ± {ysig * _R2D:.2f}°")
    elif gnss_available:
        source = "gnss_cog"
        parts.append("heading will come from the GNSS course over ground once the vehicle moves faster "
                     "than the threshold (σ from the speed accuracy)")
    else:
        source = "none"
        parts.append("no heading source: give --heading, a magnetometer or GNSS")
    if not stationary and source != "user":
        yaw = ysig = None  # a refused window gives no yaw; only the user's own heading stands
    verdict = ". ".join(parts) + "."
    return AlignmentResult(
        roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw, roll_sigma_rad=s_roll, pitch_sigma_rad=s_pitch,
        yaw_sigma_rad=ysig, gyrocompass_feasible=feasible, heading_source=source, verdict=verdict,
        t0_s=t0, t1_s=t1, stationary=stationary, blocks=blocks, stats=stats,
        mean_f_b_mps2=f_mean, mean_omega_b_rps=w_mean, roll_sigma_total_rad=s_roll_tot,
        pitch_sigma_total_rad=s_pitch_tot, gyrocompass_yaw_rad=gc_yaw, gyrocompass_yaw_sigma_rad=gc_sig,
        motion=moving,
    )
