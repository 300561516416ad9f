"""Standalone-receiver GNSS from an RTK log: the fixes a u-blox LEA-6T would have reported.

An RTK solution (≈ 1–2 cm) is the truth; the degraded fixes are that truth plus a standalone
receiver's error, on the receiver's own epoch grid:

* **Epochs** (:func:`grid_indices`): the receiver computes a solution on whole multiples of its
  measurement period (1 Hz default, up to 5 Hz: LEA-6 data sheet GPS.G6-HW-09004, "max navigation
  update rate"). Each epoch takes the RTK fix nearest to it if one lies within
  ``grid_tolerance_s``; the fix keeps its own time stamp, so a position is never moved in time
  and nothing is interpolated across a gap (an epoch without a nearby fix is simply missing).
* **Position error** per NED axis (:func:`gauss_markov`, :func:`degrade_fixes`): a first-order
  Gauss–Markov process (atmosphere, orbit/clock and slow multipath: errors correlated over
  minutes), discretised exactly on the actual epoch spacing,
  e_{k+1} = φ e_k + σ √(1 − φ²) w_k with φ = exp(−Δt/τ) (Gelb 1974 §4.2; Groves 2013 §3.2.2),
  started from its stationary N(0, σ²); plus white noise (receiver noise, fast multipath).
  Down uses ``vertical_ratio`` × the horizontal σ's (VDOP ≈ 1.5–2 × HDOP in open sky).
  Defaults σ_GM 1.8 m and white 0.5 m give a per-axis σ of 1.87 m, i.e. a CEP of
  1.1774 × 1.87 = 2.2 m, just inside the data sheet's 2.5 m CEP (LEA-6 data sheet Table 1).
* **Multipath jumps** (:func:`multipath_steps`, off by default): a Poisson process of steps of
  ``jump_size_m`` horizontally (random direction) lasting about ``jump_duration_s`` — a
  reflected signal taken into the solution. The receiver's hAcc does not see them.
* **Velocity error**: white, ``sigma_vel_mps`` per axis. A u-blox velocity comes from Doppler
  (carrier-rate) measurements in each epoch, whose errors are nearly uncorrelated from one 1 s
  epoch to the next (assumed, typical; it is why Doppler velocity is the receiver's best output,
  0.1 m/s in the data sheet Table 1).
* **Reported accuracies** (:func:`reported_accuracy`): u-blox 6 hAcc/vAcc/sAcc are the
  receiver's own estimates (u-blox 6 Receiver Description GPS.G6-SW-10018, NAV-POSLLH and
  NAV-VELNED: "Horizontal/Vertical/Speed Accuracy Estimate"), not measured errors. hAcc is read
  as the horizontal RMS √(σ_N² + σ_E²) of the solution covariance (u-blox forum answer,
  forum.u-blox.com question 24428, confirmed there by experiment), so here
  hAcc = ``h_acc_scale_ratio`` · √2 · σ_axis ≈ 2.6 m, inside the 2–4 m a u-blox 6 reports in
  open sky (assumed, typical); vAcc = ``v_acc_scale_ratio`` · σ_down (≈ 1.4 × hAcc) and
  sAcc = ``s_acc_scale_ratio`` · √3 · σ_vel ≈ 0.18 m/s (a 3-D speed estimate, in the 0.1–0.3 m/s
  seen in practice: assumed, typical). A slow mean-one log-normal factor (``acc_wander_ratio``,
  ``acc_wander_tau_s``) lets the estimates wander with the geometry while the error statistics
  stay stationary. Values are quantised as the receiver sends them: hAcc/vAcc in mm, sAcc and
  velocity in cm/s, latitude/longitude in 1e-7°, height in mm.

With hAcc the horizontal RMS, |e_h| ≤ hAcc holds on 1 − e⁻¹ = 63 % of the epochs (Rayleigh);
:meth:`GnssFix.pos_cov` reads it back as hAcc/√2 on each horizontal axis.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from gnss.gpstime import gps_s_to_week_tow
from ins.earth import radii
from ins.types import CARRIER_NONE, FIX_3D, GnssFix, SolutionBatch

_DEG7 = math.radians(1e-7)  # NAV-POSLLH lat/lon resolution, rad


@dataclass
class DegradeParams:
    """Standalone-receiver error model (defaults: a u-blox LEA-6T in open sky, see module doc)."""

    rate_hz: float = 1.0  # output epochs per second (LEA-6: 1 Hz default, ≤ 5 Hz)
    grid_tolerance_s: float = 0.1  # an RTK fix further than this from an epoch is not used
    sigma_gm_m: float = 1.8  # horizontal Gauss–Markov σ per axis
    tau_s: float = 120.0  # its correlation time
    white_m: float = 0.5  # horizontal white position noise σ per axis
    vertical_ratio: float = 2.0  # down σ's / horizontal σ's
    sigma_vel_mps: float = 0.07  # white velocity noise σ per axis
    jump_rate_hz: float = 0.0  # multipath jumps per second (Poisson; 1/600: one per 10 min); 0: none
    jump_size_m: float = 4.0  # horizontal size of a jump
    jump_duration_s: float = 30.0  # mean length of a jump (uniform 0.5–1.5 × this)
    h_acc_scale_ratio: float = 1.0  # hAcc / √2 σ_axis
    v_acc_scale_ratio: float = 1.0  # vAcc / σ_down
    s_acc_scale_ratio: float = 1.5  # sAcc / √3 σ_vel (receivers report speed conservatively)
    acc_wander_ratio: float = 0.15  # σ of ln(factor) on hAcc/vAcc/sAcc
    acc_wander_tau_s: float = 300.0  # its correlation time

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"degrade parameter {f.name} must be a finite number ≥ 0, got {v!r}")
        if self.rate_hz <= 0 or self.tau_s <= 0 or self.acc_wander_tau_s <= 0:
            raise ValueError("degrade parameters rate_hz, tau_s and acc_wander_tau_s must be > 0")
        if self.grid_tolerance_s >= 0.5 / self.rate_hz:
            raise ValueError(f"grid_tolerance_s ({self.grid_tolerance_s:g} s) must be below half the epoch "
                             f"period ({0.5 / self.rate_hz:g} s) so that a fix serves one epoch only")

    @classmethod
    def from_profile(cls, profile, **overrides) -> "DegradeParams":
        """Defaults, then a GNSS profile's ``[degrade]`` keys (same names), then ``overrides``
        (None values ignored). A grid tolerance nobody gave is the default 0.1 s or 0.4 of the
        epoch period, whichever is smaller (at 5 Hz 0.08 s: the 0.1 s default would let one fix
        serve two epochs)."""
        names = {f.name for f in dataclasses.fields(cls)}
        sec = (profile.get("degrade", {}) if profile is not None else {}) or {}
        kw = {k: float(v) for k, v in sec.items() if k in names}
        kw.update({k: float(v) for k, v in overrides.items() if v is not None})
        rate = kw.get("rate_hz", cls.rate_hz)
        if "grid_tolerance_s" not in kw and rate > 0:
            kw["grid_tolerance_s"] = min(cls.grid_tolerance_s, 0.4 / rate)
        return cls(**kw)


@dataclass
class Degraded:
    """Degraded fixes, the RTK fixes they came from (one each) and the errors applied."""

    fixes: list[GnssFix]
    truth: list[GnssFix]
    err_ned_m: np.ndarray  # (N, 3) position error added, NED, m (jumps included)
    jump_ned_m: np.ndarray  # (N, 3) the multipath part of it
    jumps: list[tuple[float, float, np.ndarray]] = field(default_factory=list)  # (t0, t1, step NED m)


def grid_indices(t_s: np.ndarray, rate_hz: float, tolerance_s: float) -> np.ndarray:
    """Indices into sorted ``t_s`` of the fix nearest each epoch k / rate_hz (GPS s) that has one
    within ``tolerance_s``: one fix per epoch at most, no epoch inside a gap."""
    t = np.asarray(t_s, dtype=float)
    if len(t) == 0:
        return np.zeros(0, dtype=np.int64)
    k = np.arange(math.ceil((t[0] - tolerance_s) * rate_hz), math.floor((t[-1] + tolerance_s) * rate_hz) + 1)
    epochs = k / rate_hz
    j = np.searchsorted(t, epochs)
    left, right = np.clip(j - 1, 0, len(t) - 1), np.clip(j, 0, len(t) - 1)
    i = np.where(np.abs(t[left] - epochs) <= np.abs(t[right] - epochs), left, right)
    return i[np.abs(t[i] - epochs) <= tolerance_s]


def gauss_markov(t_s: np.ndarray, sigma: float, tau_s: float, rng: np.random.Generator, axes: int = 1) -> np.ndarray:
    """(N, axes) first-order Gauss–Markov samples at times ``t_s``, exact for any spacing,
    started from the stationary distribution N(0, σ²)."""
    t = np.asarray(t_s, dtype=float)
    w = rng.standard_normal((len(t), axes))
    if len(t) == 0:
        return w
    phi = np.exp(-np.diff(t) / tau_s)
    q = np.sqrt(1.0 - phi**2)
    e = np.empty_like(w)
    e[0] = w[0]
    for k in range(1, len(t)):  # a recursion; N is the number of fixes (thousands)
        e[k] = phi[k - 1] * e[k - 1] + q[k - 1] * w[k]
    return sigma * e


def multipath_steps(t_s: np.ndarray, p: DegradeParams, rng: np.random.Generator):
    """(N, 3) NED offsets of Poisson-timed multipath jumps and the list of (t0, t1, step)."""
    t = np.asarray(t_s, dtype=float)
    out = np.zeros((len(t), 3))
    jumps = []
    if p.jump_rate_hz <= 0 or len(t) == 0:
        return out, jumps
    mean_gap_s = 1.0 / p.jump_rate_hz
    start = t[0] + rng.exponential(mean_gap_s)
    while start <= t[-1]:
        length = p.jump_duration_s * rng.uniform(0.5, 1.5)
        az = rng.uniform(0.0, 2.0 * math.pi)
        step = p.jump_size_m * np.array([math.cos(az), math.sin(az), p.vertical_ratio * rng.uniform(-0.5, 0.5)])
        out[(t >= start) & (t < start + length)] += step
        jumps.append((float(start), float(start + length), step))
        start += length + rng.exponential(mean_gap_s)
    return out, jumps


def reported_accuracy(t_s: np.ndarray, p: DegradeParams, rng: np.random.Generator):
    """(hAcc m, vAcc m, sAcc m/s) per epoch as the receiver reports them (module doc)."""
    sig_h = math.hypot(p.sigma_gm_m, p.white_m)
    g = np.exp(gauss_markov(t_s, p.acc_wander_ratio, p.acc_wander_tau_s, rng)[:, 0] - 0.5 * p.acc_wander_ratio**2)
    h_acc = np.round(p.h_acc_scale_ratio * math.sqrt(2.0) * sig_h * g, 3)
    v_acc = np.round(p.v_acc_scale_ratio * p.vertical_ratio * sig_h * g, 3)
    s_acc = np.round(p.s_acc_scale_ratio * math.sqrt(3.0) * p.sigma_vel_mps * g, 2)
    return h_acc, v_acc, s_acc


def degrade_fixes(rtk: list[GnssFix], p: DegradeParams, rng: np.random.Generator) -> Degraded:
    """Standalone fixes from RTK fixes (usable ones only, any rate), with the RTK kept as truth.

    Random draws happen in a fixed order (position GM, white, velocity, accuracies, jumps) so
    that switching jumps on or off leaves every other error of the same seed unchanged.
    """
    src = sorted((f for f in rtk if f.usable), key=lambda f: f.t_s)
    t_all = np.array([f.t_s for f in src])
    truth = [src[i] for i in grid_indices(t_all, p.rate_hz, p.grid_tolerance_s)]
    t = np.array([f.t_s for f in truth])
    n = len(t)
    scale = np.array([1.0, 1.0, p.vertical_ratio])
    err = gauss_markov(t, p.sigma_gm_m, p.tau_s, rng, 3) * scale
    err += rng.standard_normal((n, 3)) * p.white_m * scale
    dv = rng.standard_normal((n, 3)) * p.sigma_vel_mps
    h_acc, v_acc, s_acc = reported_accuracy(t, p, rng)
    jump, jumps = multipath_steps(t, p, rng)
    err += jump
    fixes = _standalone(truth, err, dv, h_acc, v_acc, s_acc)
    return Degraded(fixes, truth, err, jump, jumps)


def _standalone(truth: list[GnssFix], dr_ned_m, dv_ned_mps, h_acc_m, v_acc_m, s_acc_mps) -> list[GnssFix]:
    """``truth`` moved by ``dr_ned_m``, velocities by ``dv_ned_mps``, quantised as NAV-POSLLH /
    NAV-VELNED carry them, with u-blox 6 standalone status (no carrier, no covariance)."""
    lat0 = np.array([f.lat_rad for f in truth], dtype=float)
    h0 = np.array([f.h_m for f in truth], dtype=float)
    R_N, R_E = radii(lat0)
    lat = np.round((lat0 + dr_ned_m[:, 0] / (R_N + h0)) / _DEG7) * _DEG7
    lon0 = np.array([f.lon_rad for f in truth], dtype=float)
    lon = np.round((lon0 + dr_ned_m[:, 1] / ((R_E + h0) * np.cos(lat0))) / _DEG7) * _DEG7
    h = np.round(h0 - dr_ned_m[:, 2], 3)
    v = np.round(np.array([f.v_ned_mps for f in truth], dtype=float).reshape(-1, 3) + dv_ned_mps, 2)  # NaN stays
    out = []
    for k, f in enumerate(truth):
        week, tow = gps_s_to_week_tow(float(f.t_s))
        out.append(GnssFix(t_s=float(f.t_s), lat_rad=float(lat[k]), lon_rad=float(lon[k]), h_m=float(h[k]),
                           v_ned_mps=v[k], h_acc_m=float(h_acc_m[k]), v_acc_m=float(v_acc_m[k]),
                           s_acc_mps=float(s_acc_mps[k]), fix_type=FIX_3D, num_sv=f.num_sv, gps_week=week,
                           tow_s=tow, valid=True, carrier=CARRIER_NONE, device_time_s=f.device_time_s,
                           source="degraded"))
    return out


def truth_batch(fixes: list[GnssFix]) -> SolutionBatch:
    """RTK fixes as a /truth trajectory of the antenna: positions and velocities, attitude NaN
    (which tells :func:`ins.outage.reference_of` that it is an antenna-point reference)."""
    n = len(fixes)
    return SolutionBatch(t_s=np.array([f.t_s for f in fixes], dtype=float),
                         lat_rad=np.array([f.lat_rad for f in fixes], dtype=float),
                         lon_rad=np.array([f.lon_rad for f in fixes], dtype=float),
                         h_m=np.array([f.h_m for f in fixes], dtype=float),
                         v_ned_mps=np.array([f.v_ned_mps for f in fixes], dtype=float).reshape(n, 3),
                         rpy_rad=np.full((n, 3), np.nan))


def horizontal_error_m(fixes: list[GnssFix], truth: list[GnssFix]) -> np.ndarray:
    """(N,) horizontal distance of each fix from its truth, m (small-offset NED)."""
    lat = np.array([f.lat_rad for f in truth])
    h = np.array([f.h_m for f in truth])
    R_N, R_E = radii(lat)
    dn = (np.array([f.lat_rad for f in fixes]) - lat) * (R_N + h)
    de = (np.array([f.lon_rad for f in fixes]) - np.array([f.lon_rad for f in truth])) * (R_E + h) * np.cos(lat)
    return np.hypot(dn, de)
