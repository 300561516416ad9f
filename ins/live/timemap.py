"""The live session's clock and time base: host receive times → GPS time, the bridge clock of
each IMU batch → GPS time (slewed, stepped only by more than ``STEP_S``), and the GPS lock.

Shared by the reader threads (host → GPS for the raw frames) and the main loop, hence the lock
around the time base. The mapped times are slewed rather than stepped because the pipeline
takes each sample's interval from consecutive stamps.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Callable

import numpy as np

from ins.timebase import EnvelopeFit, HostClock, TimeBase
from ins.types import Event, GnssFix, ImuBatch

STEP_S = 5e-3  # larger corrections of the IMU time mapping are stepped (with an event), not slewed
SLEW_MAX = 5e-4  # s of correction per s of time: 0.05 % of dt, far below any sensor scale error


class LiveTimeBase:
    """:class:`ins.timebase.TimeBase` behind a lock, with the IMU time mapping of the session.

    ``on_event(Event)`` receives the mapping's step events. ``locked`` turns True (once) on the
    third fix with the time base on GPS time: :attr:`lock_host_t` is then the host time of the
    lock, before which samples were held and say nothing about the live latency.
    """

    def __init__(self, gnss_latency_s: float, imu_transport_s: float, on_event: Callable[[Event], None]) -> None:
        self.clock = HostClock()
        self.tb = TimeBase(gnss_latency_s=gnss_latency_s, imu_transport_s=imu_transport_s)
        self._lock = threading.Lock()
        self._on_event = on_event
        self._last_dev = math.nan  # bridge clock of the last mapped sample
        self._last_t = math.nan  # its GPS time
        self.locked = False
        self.lock_host_t = math.inf
        self.arrived_t = -math.inf  # the newest arrival handed to the navigator (GPS s)

    def now(self) -> float:
        return self.clock.now()

    def host_to_gps(self, host_t: float) -> float:
        with self._lock:
            return float(self.tb.host_to_gps(host_t))

    def arrival(self, host_t: float) -> float:
        """The GPS time the navigator takes as an arrival at host time ``host_t`` (locked only):
        its time map, never before an arrival already handed on. The navigator runs ``hold_s``
        behind these arrivals, and a fix's latency is its arrival − its time, so a fix that came
        within ``hold_s`` always finds the filter before its time (ins.nav.timing)."""
        self.arrived_t = max(self.arrived_t, self.host_to_gps(host_t))
        return self.arrived_t

    def unix_offset(self) -> float:
        """time.time() − clock.now() (to restamp frames read by driver helpers)."""
        return time.time() - self.clock.now()

    def status(self):
        return self.tb.status()

    def add_imu(self, device_time_s: np.ndarray, host_t: np.ndarray) -> None:
        with self._lock:
            self.tb.add_imu(device_time_s, host_t)

    def add_fix(self, fix: GnssFix) -> None:
        if math.isfinite(fix.t_s) and math.isfinite(fix.device_time_s):
            with self._lock:
                self.tb.add_fix(fix.t_s, fix.device_time_s)

    def reset_imu(self) -> None:
        """The bridge clock restarted (a replug): fit it afresh and map afresh (t stays monotonic)."""
        with self._lock:
            self.tb.imu = EnvelopeFit(block_s=self.tb.imu.block_s, window_s=self.tb.imu.window_s)
        self._last_dev = math.nan

    def try_lock(self) -> bool:
        """Lock on the third fix: the least delayed of three receive times, not whatever delay
        the first one had (start-up is when a host is busiest). True when it locks now."""
        if not self.locked and self.tb.gps_locked and self.tb.gnss.n_samples >= 3:
            self.locked = True
            self.lock_host_t = self.clock.now()
            return True
        return False

    def map(self, batch: ImuBatch) -> np.ndarray:
        """GPS times of a batch: the time-base fit, slewed into the previous mapping; the batch
        becomes the previous mapping."""
        t = self._map(batch)
        self._last_dev, self._last_t = float(batch.device_time_s[-1]), float(t[-1])
        return t

    def _map(self, batch: ImuBatch) -> np.ndarray:
        d = batch.device_time_s
        with self._lock:
            t_fit = np.asarray(self.tb.imu_to_gps(d), dtype=float)
            if not math.isfinite(self._last_dev):
                return self._after_last(t_fit, batch)
            t_pred = self._last_t + (t_fit - float(self.tb.imu_to_gps(self._last_dev)))
        err = float(t_fit[-1] - t_pred[-1])
        span = float(d[-1] - self._last_dev)
        if abs(err) > STEP_S or span <= 0:
            self._on_event(Event(float(t_fit[0]), "time_step", f"IMU time mapping stepped by {err * 1e3:.1f} ms",
                                 "info"))
            return self._after_last(t_fit, batch)
        c = float(np.clip(err, -SLEW_MAX * span, SLEW_MAX * span))
        return t_pred + c * (d - self._last_dev) / span

    def _after_last(self, t: np.ndarray, batch: ImuBatch) -> np.ndarray:
        """A step (or a fresh fit after the bridge restarted) never goes back: the batch starts
        at least half its first interval after the last mapped sample. Seen after a replug: the
        new bridge-clock fit rests on one or two points and its second batch stepped the
        mapping 10 ms back, 0.2 ms before the previous sample (the navigator would drop such
        samples as backward). Later batches slew onto the fit as usual."""
        if not (len(t) and math.isfinite(self._last_t)):
            return t
        dt0 = float(batch.dt_s[0]) if len(batch.dt_s) and batch.dt_s[0] > 0 else 1e-3
        if t[0] < self._last_t + 0.5 * dt0:
            t = t + (self._last_t + dt0 - t[0])
        return t
