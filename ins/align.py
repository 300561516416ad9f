"""Static alignment for ``ins-align``: judge the window, level, gyrocompass, pick the heading
source, block statistics, an honest verdict.

The levelling, gyrocompassing and their σ model are :mod:`ins.nav.alignment` (equations there
and in docs/alignment.md); this module re-exports them under their old names and adds what only
the alignment report needs: the stationarity verdict, the block statistics and the heading
choice.

Block statistics (the paper's Tables 2–3): attitude from each block of T_b, and the sample
standard deviation of the M block values. For white noise its expectation is J·N/√T_b; a
flicker bias adds, per axis, (B²/π)·ln M·M/(M−1) to the block-mean variance (the spectrum
B²/(2π f) integrated against sinc²(π f T_b) − sinc²(π f M T_b), a Frullani integral).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ins.config import NoiseModel
from ins.earth import OMEGA_IE_RPS, gravity_magnitude
from ins.errors import InputError
from ins.heading import Magnetometer, heading_from_magnetometer
from ins.nav.alignment import (FLICKER_FLOOR, YAW_UNDETERMINED_RAD, Levelling, accel_mean_var,  # noqa: F401
                               axis_cov, gyro_mean_var, gyrocompass, horizontal_earth_rate, level,
                               level_jacobian, level_sigma, level_static, predict_level_sigma,
                               predict_yaw_sigma)
from ins.rotation import euler_to_dcm, wrap_pi
from ins.stationary import (VIBRATION_ALLOWANCE, describe_segments, family_sigma, motion_segments,
                            stationary_test)
from ins.types import ImuBatch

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
    ``b_g_rps``/``b_g_sigma_rps``: the gyro bias at rest (:func:`ins.nav.alignment.gyro_bias_at_rest`).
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
    b_g_rps: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    b_g_sigma_rps: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))

    @property
    def C_bn(self) -> np.ndarray | None:
        """Body-to-NED DCM, or None while yaw is unknown."""
        if self.yaw_rad is None:
            return None
        return euler_to_dcm(self.roll_rad, self.pitch_rad, self.yaw_rad)


# --- block statistics ----------------------------------------------------------------------
def predict_block_sigma(noise: NoiseModel, block_s: float, n_blocks: int, f_b_mps2: np.ndarray,
                        C_b_imu: np.ndarray | None = None) -> tuple[float, float]:
    """Expected sample std (rad) of (φ, θ) over ``n_blocks`` blocks of ``block_s`` (ddof = 1)."""
    M = max(int(n_blocks), 2)
    v = (noise.accel_vrw_mps_sqrt_s**2 / block_s
         + noise.accel_bi_mps2**2 / math.pi * math.log(M) * M / (M - 1)
         + noise.accel_rrw_mps2_sqrt_s**2 * block_s * (M + 1) / 12.0)  # random walk: σ² of M means
    return level_sigma(f_b_mps2, axis_cov(v, C_b_imu))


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
    rot = lambda s: np.sqrt(np.diag(axis_cov(np.asarray(s) ** 2, C_b_imu)))  # noqa: E731
    return dataclasses.replace(noise, gyro_arw_rad_sqrt_s=rot(noise.gyro_arw_rad_sqrt_s),
                               accel_vrw_mps_sqrt_s=rot(noise.accel_vrw_mps_sqrt_s),
                               gyro_bi_rps=rot(noise.gyro_bi_rps), accel_bi_mps2=rot(noise.accel_bi_mps2),
                               gyro_quant_rad=rot(noise.gyro_quant_rad), accel_quant_mps=rot(noise.accel_quant_mps))


def _deg_h(rps: float) -> float:
    return rps * 3600 * _R2D


def _fmt_rate(rps: float) -> str:
    return f"{_deg_h(rps):.3g} °/h"



@dataclass
class _Window:
    """The samples kept for averaging and what the stationarity test found (times absolute)."""

    w: np.ndarray
    f: np.ndarray
    t: np.ndarray
    moving: list
    transients: list
    reasons: list
    test: object
    k_family: float


def _usable(batch_body: ImuBatch) -> tuple[ImuBatch, float, float, float]:
    """(usable samples, t0, t1, fs): flagged and non-finite samples dropped, clear errors."""
    n = len(batch_body)
    if n < 2:
        raise InputError(f"alignment window has {n} IMU sample(s); need a stationary window of several seconds")
    use = batch_body.usable & np.all(np.isfinite(batch_body.omega_ib_b_rps), axis=1) \
        & np.all(np.isfinite(batch_body.f_ib_b_mps2), axis=1)
    if use.sum() < 2:
        raise InputError("alignment window has no usable IMU samples (all flagged or non-finite)")
    b = batch_body if use.all() else batch_body[np.flatnonzero(use)]
    dt = b.dt_s
    t0 = float(b.t_s[0] - (dt[0] if np.isfinite(dt[0]) else 0.0))
    t1 = float(b.t_s[-1])
    if not t1 - t0 > 0:
        raise InputError("alignment window has zero length")
    good_dt = dt[np.isfinite(dt) & (dt > 0)]
    if good_dt.size == 0:
        raise InputError("alignment window has no positive sample interval (dt_s): time stamps do not advance")
    return b, t0, t1, 1.0 / float(np.median(good_dt))


def _stationarity(b: ImuBatch, noise_b: NoiseModel, t0: float, fs: float, window_s: float,
                  threshold_sigma: float, vib_g: float, vib_a: float, max_transient_s: float,
                  max_transient_fraction: float) -> _Window:
    """Window variance test at a family-wise k (:func:`ins.stationary.family_sigma`); short
    knocks are dropped from the samples instead of refusing the window."""
    w, f, t, dt = b.omega_ib_b_rps, b.f_ib_b_mps2, b.t_s, b.dt_s
    T = float(t[-1]) - t0
    k_family = family_sigma(threshold_sigma, 6.0 * len(t) / max(window_s * fs, 1.0))
    st = stationary_test(w, f, dt, noise_b, window_s, k_family,
                         vibration_gyro_rps=vib_g, vibration_accel_mps2=vib_a)
    moving = motion_segments(t, st.mask)
    reasons, transients = [], []
    frac = sum(c - a + 1.0 / fs for a, c in moving) / T
    if moving and all(c - a < max_transient_s for a, c in moving) and frac <= max_transient_fraction:
        # Short knocks (a door, a step in the car) leave the platform where it was: drop the
        # flagged samples (each spans the knock ± half a window) and keep the rest.
        transients = moving
        w, f, t = w[st.mask], f[st.mask], t[st.mask]
        moving = []
    elif moving:
        reasons.append(f"rate/specific-force variance above the noise-profile threshold at "
                       f"{describe_segments(moving, t0)} ({100 * frac:.1f} % of the window)")
    return _Window(w, f, t, moving, transients, reasons, st, k_family)


def _mean_checks(w_mean: np.ndarray, f_mean: np.ndarray, noise: NoiseModel, lat_rad: float | None,
                 h_m: float, T: float, threshold_sigma: float) -> tuple[list[str], float]:
    """(reasons, g): smooth motion a variance test cannot see, from the window means."""
    reasons = []
    g = float(gravity_magnitude(lat_rad if lat_rad is not None else math.radians(45.0), h_m))
    # |ω̄| at rest: Earth rate plus bias and noise; k σ of the 3-axis sum bounds it.
    rate_lim = OMEGA_IE_RPS + threshold_sigma * math.sqrt(float(np.sum(gyro_mean_var(noise, T))))
    if np.linalg.norm(w_mean) > rate_lim:
        reasons.append(f"mean rotation rate {np.degrees(np.linalg.norm(w_mean)):.3f} °/s exceeds the "
                       f"{np.degrees(rate_lim):.3f} °/s that Earth rate and the gyro bias allow")
    # |f̄| at rest is g ± bias; latitude unknown adds the 0.05 m/s² spread of g over the Earth.
    f_lim = threshold_sigma * math.sqrt(float(np.sum(accel_mean_var(noise, T, turn_on=True)))) \
        + float(np.max(noise.accel_sf_ratio)) * g * threshold_sigma + (0.0 if lat_rad is not None else 0.03)
    if abs(np.linalg.norm(f_mean) - g) > f_lim:
        units = (" — is the input in g instead of m/s²?" if abs(np.linalg.norm(f_mean) - 1.0) < 0.1 else "")
        reasons.append(f"mean specific force {np.linalg.norm(f_mean):.3f} m/s² differs from gravity "
                       f"{g:.3f} m/s² by more than {f_lim:.3f} m/s² (sustained acceleration){units}")
    return reasons, g


def _block_attitudes(win: _Window, t0: float, block_s: float, with_yaw: bool) -> tuple[list[dict], dict]:
    """Per-block attitude (paper Tables 2–3) and the series statistics of roll, pitch, yaw."""
    blocks, r_b, p_b, y_b = [], [], [], []
    idx = _blocks(win.t, t0, block_s)
    for ii in idx:
        # block start on the block grid from the window start (a knock may empty a block's head)
        kb = int(np.floor((win.t[ii[0]] - t0) / block_s + 1e-9)) if len(idx) > 1 else 0
        r, p = level(win.f[ii].mean(axis=0))
        y = float(wrap_pi(gyrocompass(win.w[ii].mean(axis=0), r, p))) if with_yaw else None
        r_b.append(r)
        p_b.append(p)
        if y is not None:
            y_b.append(y)
        blocks.append({"t0_s": kb * float(block_s), "roll_deg": r * _R2D, "pitch_deg": p * _R2D,
                       "yaw_deg": None if y is None else y * _R2D})
    series = {"blocks": len(idx), "roll": _series_stats(r_b), "pitch": _series_stats(p_b)}
    if y_b:
        series["yaw"] = _series_stats(np.unwrap(np.asarray(y_b)))
    return blocks, series


def _gyrocompass_stats(lv: Levelling, limit_rad: float) -> dict:
    """The gyrocompass budget of ``stats`` (degrees and °/h at this edge)."""
    gb, sig = lv.gyrocompass_budget, lv.gyrocompass_yaw_sigma_rad
    return {
        "yaw_deg": lv.gyrocompass_yaw_rad * _R2D, "yaw_sigma_deg": sig * _R2D if math.isfinite(sig) else None,
        "yaw_sigma_limit_deg": limit_rad * _R2D,
        "gyro_rate_sigma_deg_h": _deg_h(gb["gyro_rate_sigma_rps"]),
        "horizontal_earth_rate_deg_h": _deg_h(gb["horizontal_earth_rate_rps"]),
        "turn_on_bias_deg_h": _deg_h(gb["turn_on_bias_rps"]),
        "bias_instability_floor_deg_h": _deg_h(gb["bias_instability_rps"]),
        "white_deg_h": _deg_h(gb["white_rps"]),
        "tilt_term_deg": gb["tilt_term_rad"] * _R2D if math.isfinite(gb["tilt_term_rad"]) else None,
    }


def _stats(win: _Window, t0: float, T: float, fs_median: float, block_s: float, series: dict,
           blk_sigma: list, lv: Levelling, g: float, lat_rad: float | None, window_s: float,
           threshold_sigma: float) -> dict:
    st = win.test
    return {
        "window_s": T, "samples": int(len(win.t)), "rate_hz": fs_median,
        "block_s": float(block_s), "blocks": series["blocks"],
        "roll": series["roll"], "pitch": series["pitch"],
        "predicted_block_sigma_deg": {"roll": blk_sigma[0] * _R2D, "pitch": blk_sigma[1] * _R2D},
        "roll_sigma_total_deg": lv.roll_sigma_total_rad * _R2D, "pitch_sigma_total_deg": lv.pitch_sigma_total_rad * _R2D,
        "mean_f_b_mps2": lv.mean_f_b_mps2.tolist(), "mean_omega_b_dps": np.degrees(lv.mean_omega_b_rps).tolist(),
        "gravity_mps2": g, "lat_deg": None if lat_rad is None else lat_rad * _R2D,
        "stationary_window_s": window_s, "stationary_threshold_sigma": threshold_sigma,
        "stationary_family_sigma": win.k_family,
        "stationary_gyro_threshold_dps": np.degrees(st.gyro_threshold_rps).tolist(),
        "stationary_accel_threshold_mps2": st.accel_threshold_mps2.tolist(),
        "max_window_gyro_std_dps": np.degrees(st.gyro_std_rps.max(axis=0)).tolist(),
        "max_window_accel_std_mps2": st.accel_std_mps2.max(axis=0).tolist(),
        "motion_s": [(a - t0, c - t0) for a, c in win.moving],
        "transients_s": [(a - t0, c - t0) for a, c in win.transients],
        "samples_used": int(len(win.t)),
    }


def _gyrocompass_sentence(lv: Levelling, lat_rad: float, T: float, stationary: bool, feasible: bool,
                          limit_rad: float) -> str:
    """The verdict's gyrocompass sentence: the bias against the horizontal Earth rate."""
    gb, gc_sig = lv.gyrocompass_budget, lv.gyrocompass_yaw_sigma_rad
    sig_txt = (f"{gc_sig * _R2D:.3g}°" if gc_sig < YAW_UNDETERMINED_RAD
               else f"{gc_sig * _R2D:.3g}° (beyond {YAW_UNDETERMINED_RAD * _R2D:.0f}°: Earth rate invisible, yaw undetermined)"
               if math.isfinite(gc_sig) else "infinite (at the pole)")
    bias_txt = (f"gyro bias {_fmt_rate(math.hypot(gb['turn_on_bias_rps'], gb['bias_instability_rps']))} "
                f"(turn-on {_fmt_rate(gb['turn_on_bias_rps'])}, bias instability B {_fmt_rate(gb['bias_instability_rps'] / FLICKER_FLOOR)} "
                f"whose Allan floor 0.664·B is {_fmt_rate(gb['bias_instability_rps'])}, "
                f"white noise over {T:.0f} s {_fmt_rate(gb['white_rps'])})")
    ref = f"horizontal Earth rate {_fmt_rate(gb['horizontal_earth_rate_rps'])} at {lat_rad * _R2D:.2f}° latitude"
    lim_txt = f"{limit_rad * _R2D:.3g}°"
    if feasible:
        return f"gyrocompassing feasible: {bias_txt} against the {ref}; predicted σ_yaw {sig_txt} ≤ limit {lim_txt}"
    why = "" if stationary else " (and the window moves)"
    if gc_sig > limit_rad:
        return f"gyrocompassing infeasible{why}: {bias_txt} against the {ref}; predicted σ_yaw {sig_txt} > limit {lim_txt}"
    return (f"gyrocompassing infeasible{why}: predicted σ_yaw {sig_txt} would meet the limit, "
            "but a moving window cannot gyrocompass")


def _heading(lv: Levelling, feasible: bool, heading_rad: float | None, heading_sigma_rad: float,
             magnetometer: Magnetometer | None, gnss_available: bool) -> tuple[str, float | None, float | None, str]:
    """(source, yaw, σ, sentence) by priority: user > gyrocompass > magnetometer > GNSS course > none."""
    if heading_rad is not None:
        yaw, ysig = float(wrap_pi(heading_rad)), float(heading_sigma_rad)
        return "user", yaw, ysig, f"heading from the user: {yaw * _R2D:.2f}° ± {ysig * _R2D:.2f}°"
    if feasible:
        yaw, ysig = lv.gyrocompass_yaw_rad, lv.gyrocompass_yaw_sigma_rad
        return "gyrocompass", yaw, ysig, f"heading from gyrocompassing: {yaw * _R2D:.2f}° ± {ysig * _R2D:.2f}°"
    if magnetometer is not None:
        yaw = heading_from_magnetometer(magnetometer.m_b, lv.roll_rad, lv.pitch_rad, magnetometer.declination_rad)
        ysig = float(magnetometer.heading_sigma_rad)
        return "magnetometer", yaw, ysig, (f"heading from the magnetometer (declination "
                                           f"{magnetometer.declination_rad * _R2D:.2f}°): {yaw * _R2D:.2f}° ± {ysig * _R2D:.2f}°")
    if gnss_available:
        return "gnss_cog", None, None, ("heading will come from the GNSS course over ground once the vehicle moves "
                                        "faster than the threshold (σ from the speed accuracy)")
    return "none", None, None, "no heading source: give --heading, a magnetometer or GNSS"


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
    dropped and reported (``stats['transients_s']``) instead of refusing the window. Angles and
    σ come from :func:`ins.nav.alignment.level_static` over the samples kept.
    """
    b, t0, t1, fs = _usable(batch_body)
    T = t1 - t0
    vib_g, vib_a = VIBRATION_ALLOWANCE.get(platform, VIBRATION_ALLOWANCE["other"])
    vib_g = vib_g if vibration_gyro_rps is None else vibration_gyro_rps
    vib_a = vib_a if vibration_accel_mps2 is None else vibration_accel_mps2
    win = _stationarity(b, _noise_in_body(noise, C_b_imu), t0, fs, window_s, threshold_sigma, vib_g, vib_a,
                        max_transient_s, max_transient_fraction)
    T_avg = T * len(win.t) / len(b)  # dropped knocks shorten the averaging time
    lv = level_static(win.w, win.f, T_avg, noise, lat_rad, heading_rad=heading_rad,
                      yaw_sigma_limit_rad=yaw_sigma_limit_rad, C_b_imu=C_b_imu)
    mean_reasons, g = _mean_checks(lv.mean_omega_b_rps, lv.mean_f_b_mps2, noise, lat_rad, h_m, T, threshold_sigma)
    reasons = win.reasons + mean_reasons
    stationary = not reasons
    feasible = bool(stationary and lv.gyrocompass_feasible)

    blocks, series = _block_attitudes(win, t0, block_s, feasible)
    blk_sigma = [math.nan, math.nan]
    if series["blocks"] >= 2:
        blk_sigma = list(predict_block_sigma(noise, block_s, series["blocks"], lv.mean_f_b_mps2, C_b_imu))
    dt = b.dt_s
    stats = _stats(win, t0, T, float(1.0 / np.median(dt[np.isfinite(dt)])), block_s, series, blk_sigma, lv, g,
                   lat_rad, window_s, threshold_sigma)
    if "yaw" in series:
        stats["yaw"] = series["yaw"]
    if lv.gyrocompass_budget:
        stats["gyrocompass"] = _gyrocompass_stats(lv, yaw_sigma_limit_rad)

    parts = []
    if win.transients:
        parts.append(f"short disturbances dropped from the averages: {describe_segments(win.transients, t0)}")
    if not stationary:
        parts.append("refused: the window is not stationary: " + "; ".join(reasons))
    if lat_rad is None:
        parts.append("gyrocompassing not attempted: latitude unknown (give --lat or a log with GNSS fixes)")
    else:
        parts.append(_gyrocompass_sentence(lv, lat_rad, T, stationary, feasible, yaw_sigma_limit_rad))
    source, yaw, ysig, sentence = _heading(lv, feasible, heading_rad, heading_sigma_rad, magnetometer, gnss_available)
    parts.append(sentence)
    if not stationary and source != "user":
        yaw = ysig = None  # a refused window gives no yaw; only the user's own heading stands
    return AlignmentResult(
        roll_rad=lv.roll_rad, pitch_rad=lv.pitch_rad, yaw_rad=yaw, roll_sigma_rad=lv.roll_sigma_rad,
        pitch_sigma_rad=lv.pitch_sigma_rad, yaw_sigma_rad=ysig, gyrocompass_feasible=feasible,
        heading_source=source, verdict=". ".join(parts) + ".", t0_s=t0, t1_s=t1, stationary=stationary,
        blocks=blocks, stats=stats, mean_f_b_mps2=lv.mean_f_b_mps2, mean_omega_b_rps=lv.mean_omega_b_rps,
        roll_sigma_total_rad=lv.roll_sigma_total_rad, pitch_sigma_total_rad=lv.pitch_sigma_total_rad,
        gyrocompass_yaw_rad=lv.gyrocompass_yaw_rad, gyrocompass_yaw_sigma_rad=lv.gyrocompass_yaw_sigma_rad,
        motion=win.moving, b_g_rps=lv.b_g_rps, b_g_sigma_rps=lv.b_g_sigma_rps,
    )
