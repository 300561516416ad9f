"""The live session's plain state: its configuration, the ports' state, the run's counters."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ins.config import Profile


@dataclass
class LiveConfig:
    imu_port: str
    gps_port: str
    imu_profile: Profile
    gnss_profile: Profile
    mounting_profile: Profile
    filter_profile: Profile
    record_path: str
    duration_s: float | None = None
    viewer_mode: str = "none"
    viewer_target: str | None = None
    imu_baud: int | None = None
    gps_baud: int | None = None
    configure: bool = True
    imu_rate_hz: float | None = None  # None: the IMU profile's sampling.rate_hz
    gnss_rate_hz: float | None = None  # None: the GNSS profile's rates.nav_rate_hz
    heading_deg: float | None = None
    heading_sigma_deg: float | None = None  # None: the filter profile's init.yaw_sigma_deg
    estimate: tuple[str, ...] | None = None  # installation states estimated (None: the filter profile's)
    output_rate_hz: float = 10.0  # /nav/state rate in the log and viewer
    hold_s: float = 0.5  # how long the navigator waits for a late fix
    process_interval_s: float = 0.05  # the delayed filter runs at most this often (see _flush_imu)
    retry_s: float = 0.5
    port_wait_s: float = 10.0  # a port missing at the start is waited for this long (from the start)
    #: end the run (cleanly, log finished) when both ports have been gone this long; 0: never
    stop_when_gone_s: float = 10.0
    #: a log waits for both devices' first bytes; after this long with one only, it is made anyway
    one_device_s: float = 10.0
    max_unlocked_s: float = 10.0
    status: bool = True
    status_stream: object = None
    stats_path: str | None = None  # JSON summary (latency, counts) at the end, for benchmarks


@dataclass
class PortState:
    name: str
    path: str
    connected: bool = False
    reconnects: int = 0
    lost_s: float = 0.0
    last_data_host_s: float = math.nan
    lost_host_s: float = math.nan  # host time the port vanished (while it stays away)
    answered: bool = False  # the device's first bytes decoded (frames, UBX messages)
    error: str = ""


@dataclass
class LiveStats:
    imu_samples: int = 0
    imu_lost: int = 0
    imu_flagged: int = 0
    fixes: int = 0
    fixes_usable: int = 0
    # frame arrival (host read time) → the real-time state at that read's samples is available
    # (the output predictor carried to them, ins/predictor.py), per port read while navigating
    latency_rt_s: list = field(default_factory=list)
    latency_s: list = field(default_factory=list)  # frame arrival → navigator done, per port read
    proc_s: list = field(default_factory=list)  # delayed filter + re-check + log time of each run of it
    process_batches: list = field(default_factory=list)  # reads (batches) per run of the delayed filter
    rt_from_recheck: int = 0  # reads whose real-time state came from the re-check, not the fast path
    # pieces (s): per batch the time mapping and the predictor over its samples (up to here:
    # the real-time latency); per run of the delayed filter (navigator), the predictor's
    # re-check of the delayed state, and the log writes + output
    part_s: dict = field(default_factory=lambda: {"map": [], "predictor": [], "navigator": [], "recheck": [],
                                                  "log": []})
    queue_wait_s: list = field(default_factory=list)  # reader's post → main loop takes the item
    timebase_sigma_s: list = field(default_factory=list)  # the time base's σ every 10 s
    # a sample's arrival → the navigator's first state at that sample's time (output rows only:
    # the solution at --nav-rate-hz); includes the hold for late fixes (PipelineConfig.hold_s)
    state_latency_s: list = field(default_factory=list)
