"""The project's data model: IMU samples, GNSS fixes, navigation states, events.

Everything is SI (m, s, rad, m/s, m/s², rad/s). Frames: navigation frame NED (north-east-down),
body frame FRD (forward-right-down). Sources (drivers, the MCAP reader, importers) produce these;
the pipeline consumes them; sinks (the MCAP writer, rerun, CSV) write them. Nothing here does I/O.

Time base: ``t_s`` is GPS time in seconds since the GPS epoch (1980-01-06 00:00:00, no leap
seconds) once it is known (see :mod:`gnss.gpstime`). Before a source knows GPS time it puts its
best host-side estimate there. Every record also keeps the raw device time (``device_time_s``:
the IMU bridge clock, unwrapped; the receiver's host receive time) so a log can be re-timed.

IMU samples come in batches (structure of arrays) because every consumer — the strapdown loop,
Allan deviation, alignment — works on arrays; a single sample is a batch of length one.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# --- IMU sample flags (bit field, uint16) -----------------------------------------------------
FLAG_NEW_DATA = 1 << 0  # ND bit of every output word was set: a fresh sensor sample
FLAG_ALARM = 1 << 1  # EA bit set: DIAG_STAT has an alarm (see diag_stat)
FLAG_SATURATED = 1 << 2  # some axis at or beyond its measurement range
FLAG_REPEATED = 1 << 3  # same content/time as the previous sample (a stale re-read)
FLAG_GAP_BEFORE = 1 << 4  # samples were lost before this one (sequence gap or port gap)
FLAG_INVALID = 1 << 5  # NaN/inf or otherwise unusable: never fused

#: Flags that forbid using a sample in the filter (it is still logged).
FLAGS_DO_NOT_FUSE = FLAG_ALARM | FLAG_SATURATED | FLAG_INVALID | FLAG_REPEATED


@dataclass
class ImuBatch:
    """N IMU samples, structure of arrays.

    ``omega_ib_b_rps`` and ``f_ib_b_mps2`` are body-frame angular rate (rad/s) and specific force
    (m/s²), each the mean over the interval ``(t_s - dt_s, t_s]``. Increment sources (KF-GINS
    Δθ/Δv) are stored as increment / dt, which is lossless; :attr:`dtheta_b_rad` and
    :attr:`dv_b_mps` give the increments back.
    """

    t_s: np.ndarray  # (N,) float64, GPS time at the end of each sample interval
    dt_s: np.ndarray  # (N,) float64, interval length
    omega_ib_b_rps: np.ndarray  # (N, 3) float64
    f_ib_b_mps2: np.ndarray  # (N, 3) float64
    device_time_s: np.ndarray | None = None  # (N,) raw device clock, unwrapped, s
    seq: np.ndarray | None = None  # (N,) int64 device sequence counter (-1 unknown)
    temp_c: np.ndarray | None = None  # (N, 3) sensor temperatures, °C (NaN unknown)
    flags: np.ndarray | None = None  # (N,) uint16, FLAG_* bits

    def __post_init__(self) -> None:
        n = len(self.t_s)
        self.t_s = np.asarray(self.t_s, dtype=np.float64)
        self.dt_s = np.asarray(self.dt_s, dtype=np.float64)
        self.omega_ib_b_rps = np.asarray(self.omega_ib_b_rps, dtype=np.float64).reshape(n, 3)
        self.f_ib_b_mps2 = np.asarray(self.f_ib_b_mps2, dtype=np.float64).reshape(n, 3)
        if self.device_time_s is None:
            self.device_time_s = self.t_s.copy()
        if self.seq is None:
            self.seq = np.full(n, -1, dtype=np.int64)
        if self.temp_c is None:
            self.temp_c = np.full((n, 3), np.nan)
        if self.flags is None:
            self.flags = np.zeros(n, dtype=np.uint16)
        self.flags = np.asarray(self.flags, dtype=np.uint16)

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def dtheta_b_rad(self) -> np.ndarray:
        return self.omega_ib_b_rps * self.dt_s[:, None]

    @property
    def dv_b_mps(self) -> np.ndarray:
        return self.f_ib_b_mps2 * self.dt_s[:, None]

    @property
    def usable(self) -> np.ndarray:
        """Boolean mask of samples the filter may fuse."""
        return (self.flags & FLAGS_DO_NOT_FUSE) == 0

    def __getitem__(self, idx) -> "ImuBatch":
        if isinstance(idx, (int, np.integer)):
            idx = slice(int(idx), int(idx) + 1)
        return ImuBatch(
            t_s=self.t_s[idx],
            dt_s=self.dt_s[idx],
            omega_ib_b_rps=self.omega_ib_b_rps[idx],
            f_ib_b_mps2=self.f_ib_b_mps2[idx],
            device_time_s=self.device_time_s[idx],
            seq=self.seq[idx],
            temp_c=self.temp_c[idx],
            flags=self.flags[idx],
        )

    @classmethod
    def concat(cls, batches: list["ImuBatch"]) -> "ImuBatch":
        if not batches:
            return cls.empty()
        return cls(
            t_s=np.concatenate([b.t_s for b in batches]),
            dt_s=np.concatenate([b.dt_s for b in batches]),
            omega_ib_b_rps=np.concatenate([b.omega_ib_b_rps for b in batches]),
            f_ib_b_mps2=np.concatenate([b.f_ib_b_mps2 for b in batches]),
            device_time_s=np.concatenate([b.device_time_s for b in batches]),
            seq=np.concatenate([b.seq for b in batches]),
            temp_c=np.concatenate([b.temp_c for b in batches]),
            flags=np.concatenate([b.flags for b in batches]),
        )

    @classmethod
    def empty(cls) -> "ImuBatch":
        z = np.zeros(0)
        return cls(t_s=z, dt_s=z, omega_ib_b_rps=np.zeros((0, 3)), f_ib_b_mps2=np.zeros((0, 3)))

    @classmethod
    def from_rates(cls, t_s, omega_ib_b_rps, f_ib_b_mps2, dt0_s: float | None = None, **kw) -> "ImuBatch":
        """Build from time-stamped rate samples; dt is the spacing to the previous sample."""
        t_s = np.asarray(t_s, dtype=np.float64)
        dt = np.diff(t_s, prepend=np.nan)
        if len(t_s):
            dt[0] = dt0_s if dt0_s is not None else (np.median(np.diff(t_s)) if len(t_s) > 1 else 0.0)
        return cls(t_s=t_s, dt_s=dt, omega_ib_b_rps=omega_ib_b_rps, f_ib_b_mps2=f_ib_b_mps2, **kw)


# --- GNSS ------------------------------------------------------------------------------------
FIX_NONE = 0
FIX_DEAD_RECKONING = 1
FIX_2D = 2
FIX_3D = 3
FIX_GNSS_DR = 4
FIX_TIME_ONLY = 5

#: Carrier-phase solution quality, when the source knows it (RTKLIB Q, NAV-PVT carrSoln).
CARRIER_NONE = 0
CARRIER_FLOAT = 1
CARRIER_FIXED = 2

#: Each horizontal axis' variance as a fraction of hAcc²: hAcc is the horizontal RMS error,
#: √(σ_N² + σ_E²) (u-blox's reading, forum.u-blox.com question 24428), so a circular error has
#: σ_N² = σ_E² = hAcc²/2.
H_ACC_AXIS_VAR_RATIO = 0.5


@dataclass
class GnssFix:
    """One receiver navigation epoch.

    Position is geodetic WGS-84 (radians, ellipsoidal height in metres). ``v_ned_mps`` is NaN
    where the source gives no velocity. Accuracies are the receiver's own 1σ estimates (u-blox
    hAcc/vAcc/sAcc; hAcc is horizontal, √(σ_N² + σ_E²), vAcc the down σ, sAcc the speed's per
    axis); ``pos_cov_ned_m2`` is the full covariance when the source has one (RTKLIB
    sdn/sde/sdu/sdne/…), else ``None`` and the filter builds a diagonal one from the accuracies.
    """

    t_s: float  # GPS time of the epoch, s since GPS epoch
    lat_rad: float
    lon_rad: float
    h_m: float  # ellipsoidal height
    v_ned_mps: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    h_acc_m: float = np.nan  # horizontal RMS, √(σ_N² + σ_E²)
    v_acc_m: float = np.nan
    s_acc_mps: float = np.nan
    fix_type: int = FIX_3D
    num_sv: int = 0
    gps_week: int = -1
    tow_s: float = np.nan
    valid: bool = True  # gnssFixOK (or equivalent); invalid fixes are logged, not fused
    carrier: int = CARRIER_NONE
    pos_cov_ned_m2: np.ndarray | None = None  # (3, 3) or None
    vel_cov_ned_m2ps2: np.ndarray | None = None  # (3, 3) or None
    device_time_s: float = np.nan  # host receive time (or source's own clock), s
    source: str = ""  # "ubx", "rtklib", "kfgins", "sim", ...
    #: < 1 where the filter inflated pos_cov for time-correlated receiver errors: its NIS gate
    #: judges gate_scale × pos_cov, the receiver's own accuracy (ins.nav.timing)
    gate_scale: float = 1.0
    #: when the fix reached the navigator, on GPS time (live: its host arrival through the live
    #: time map, never before data already handed on); NaN unknown (imported, simulated). The
    #: navigator drops a fix whose arrival is more than ``hold_s`` after its time (ins.nav.timing)
    arrival_t_s: float = np.nan

    @property
    def usable(self) -> bool:
        return bool(self.valid and self.fix_type in (FIX_3D, FIX_GNSS_DR) and np.isfinite(self.lat_rad))

    @property
    def has_velocity(self) -> bool:
        return bool(np.all(np.isfinite(self.v_ned_mps)))

    def pos_cov(self) -> np.ndarray:
        """3×3 NED position covariance, m²: the source's own, else from hAcc/vAcc."""
        if self.pos_cov_ned_m2 is not None:
            return np.asarray(self.pos_cov_ned_m2, dtype=float)
        # hAcc is the horizontal RMS √(σ_N² + σ_E²) (u-blox's reading: forum.u-blox.com question
        # 24428; the importers form it so from per-axis σ), so each horizontal axis gets hAcc²/2
        return np.diag([H_ACC_AXIS_VAR_RATIO * self.h_acc_m**2, H_ACC_AXIS_VAR_RATIO * self.h_acc_m**2,
                        self.v_acc_m**2])

    def vel_cov(self) -> np.ndarray:
        """3×3 NED velocity covariance, (m/s)²: the source's own, else sAcc on every axis."""
        if self.vel_cov_ned_m2ps2 is not None:
            return np.asarray(self.vel_cov_ned_m2ps2, dtype=float)
        return np.eye(3) * self.s_acc_mps**2


# --- Navigation solution ---------------------------------------------------------------------
@dataclass
class NavState:
    """Navigation solution at one time.

    ``C_bn`` rotates body (FRD) vectors into NED. ``P`` is the 15-state error covariance in the
    order of :mod:`ins.states` (δr_ned m, δv_ned m/s, attitude error rad, accel bias m/s², gyro
    bias rad/s).
    """

    t_s: float
    lat_rad: float
    lon_rad: float
    h_m: float
    v_ned_mps: np.ndarray
    C_bn: np.ndarray
    b_a_mps2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    b_g_rps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    P: np.ndarray | None = None

    @property
    def rpy_rad(self) -> np.ndarray:
        from ins.rotation import dcm_to_euler

        return dcm_to_euler(self.C_bn)

    @property
    def sigma(self) -> np.ndarray:
        """1σ of each of the 15 error states (NaN without covariance)."""
        if self.P is None:
            return np.full(15, np.nan)
        return np.sqrt(np.clip(np.diag(self.P), 0.0, None))


@dataclass
class Event:
    """Something a person reading the log wants to know about: aligned, fix rejected, reconnect."""

    t_s: float
    kind: str  # short machine-readable tag: "aligned", "fix_rejected", "fix_lost", "reconnect", ...
    text: str  # one human sentence with the numbers
    level: str = "info"  # "debug" | "info" | "warning" | "error"


@dataclass
class SolutionBatch:
    """Navigation solution at N epochs, structure of arrays (what the pipeline emits and the log,
    CSV and rerun sinks take). ``sigma`` holds the 1σ of the 15 error states (order of
    :mod:`ins.states`); ``rpy_rad`` is ZYX roll, pitch, yaw of C_bn."""

    t_s: np.ndarray  # (N,)
    lat_rad: np.ndarray  # (N,)
    lon_rad: np.ndarray  # (N,)
    h_m: np.ndarray  # (N,)
    v_ned_mps: np.ndarray  # (N, 3)
    rpy_rad: np.ndarray  # (N, 3)
    b_a_mps2: np.ndarray | None = None  # (N, 3)
    b_g_rps: np.ndarray | None = None  # (N, 3)
    sigma: np.ndarray | None = None  # (N, 15)

    def __post_init__(self) -> None:
        n = len(self.t_s)
        if self.b_a_mps2 is None:
            self.b_a_mps2 = np.zeros((n, 3))
        if self.b_g_rps is None:
            self.b_g_rps = np.zeros((n, 3))
        if self.sigma is None:
            self.sigma = np.full((n, 15), np.nan)

    def __len__(self) -> int:
        return len(self.t_s)

    def __getitem__(self, idx) -> "SolutionBatch":
        return SolutionBatch(**{k: getattr(self, k)[idx] for k in _SOL_FIELDS})

    @classmethod
    def concat(cls, parts: list["SolutionBatch"]) -> "SolutionBatch":
        parts = [p for p in parts if p is not None and len(p)]
        if not parts:
            return cls.empty()
        return cls(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in _SOL_FIELDS})

    @classmethod
    def empty(cls) -> "SolutionBatch":
        z = np.zeros(0)
        return cls(z, z, z, z, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 15)))


_SOL_FIELDS = ("t_s", "lat_rad", "lon_rad", "h_m", "v_ned_mps", "rpy_rad", "b_a_mps2", "b_g_rps", "sigma")


@dataclass
class Innovation:
    """One measurement update (accepted or rejected), for gating diagnostics and plots."""

    t_s: float
    kind: str  # "gnss_pos" | "gnss_vel" | "zupt" | "zaru" | "nhc" | ...
    z: np.ndarray  # innovation vector (measurement minus prediction), SI
    S_diag: np.ndarray  # diagonal of the innovation covariance
    nis: float  # normalized innovation squared zᵀS⁻¹z
    accepted: bool
