"""One time base: the IMU bridge clock and the host clock mapped onto GPS time.

Two clocks are observed only through the host's receive times, which are the true event times
plus a non-negative, jittery transport latency (USB polling, the kernel's tty layer, the
scheduler)::

    h_i = a + b·x_i + L_i,   L_i ≥ L_min ≥ 0

with ``x`` the source's own time stamp (the bridge clock, or a fix's GPS time) and ``h`` the host
monotonic clock. The *lower envelope* of (x, h) is the line with the least latency; averaging,
as a plain least-squares fit would, biases the line by the mean latency and lets every 20 ms USB
stall pull it. So each :class:`EnvelopeFit` keeps the least-delayed point of each block of
``block_s`` source seconds and fits the line that stays below every point and is as high as
possible on average (a small linear programme, solved exactly on the lower convex hull).
Stalled frames lie above the hull and never move it.

:class:`TimeBase` chains two fits: bridge clock → host (``imu``) and GPS → host (``gnss``, from
the host receive time of each fix and the GPS time the receiver stamped on it, less the
receiver's known output latency ``gnss_latency_s`` from the GNSS profile ``timing.latency_s``).
IMU time in GPS seconds is then ``t = gnss⁻¹(imu(x))``. What no fit can see is the constant
minimum latency each path has (L_min of the USB-serial bridge, of the receiver's CDC-ACM port);
their difference is a fixed bias that only a PPS or a profile value removes. The mapping error
reported here is the statistical part, what jitter and drift produce.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from gnss.gpstime import GPS_UNIX_OFFSET_S, GPS_UTC_LEAP_S


class HostClock:
    """A monotonic host clock that reads like GPS seconds from the system clock at start.

    ``time.monotonic`` never steps (NTP slews it only), which a drift fit needs; the offset taken
    once at start makes its readings comparable to GPS time to within the system clock's error.
    """

    def __init__(self) -> None:
        self._offset_s = (time.time() - GPS_UNIX_OFFSET_S + GPS_UTC_LEAP_S) - time.monotonic()

    def now(self) -> float:
        return time.monotonic() + self._offset_s

    def to_gps_estimate(self, mono_s: float) -> float:
        return mono_s + self._offset_s


@dataclass
class LineFit:
    """``h ≈ x0_s + offset_s + (1 + drift)·(x − x0_s)``; ``drift`` is dimensionless (1e-6 = 1 ppm).

    ``mean_resid_s`` is the mean height of the points above the line (the mean latency above the
    floor), ``n_points`` and ``span_s`` the number and x-extent of the points it rests on.
    """

    x0_s: float
    offset_s: float
    drift: float
    n_points: int
    span_s: float
    mean_resid_s: float
    alternates: tuple[tuple[float, float], ...] = ()  # (offset_s, drift) without each support point

    def h(self, x):
        return self.offset_s + (1.0 + self.drift) * (np.asarray(x, dtype=float) - self.x0_s) + self.x0_s

    def x(self, h):
        """Inverse mapping: source time of host time ``h``."""
        return (np.asarray(h, dtype=float) - self.x0_s - self.offset_s) / (1.0 + self.drift) + self.x0_s

    def sigma(self, x) -> np.ndarray:
        """1σ of the line at ``x``: how far it moves when either point it rests on is dropped.

        The envelope line is fixed by two hull points; leaving each out in turn and refitting
        shows how much those two particular low-latency samples decide the answer (a jackknife
        on the support). This grows with distance from the centre, as extrapolation error does.
        Added to it, 2·r̄/√n: when latencies rarely come near their floor (a sum of jitters whose
        density starts at zero), the lowest of n points lies about that far above it.
        Coverage is checked against simulation in tests/test_timebase.py.
        """
        x = np.asarray(x, dtype=float)
        main = self.h(x)
        dev = np.zeros(np.shape(x))
        for off, drift in self.alternates:
            alt = off + (1.0 + drift) * (x - self.x0_s) + self.x0_s
            dev = np.maximum(dev, np.abs(alt - main))
        floor = 2.0 * self.mean_resid_s / np.sqrt(max(self.n_points, 1))
        return np.sqrt(dev ** 2 + floor ** 2 + (10e-6) ** 2)


class EnvelopeFit:
    """Online lower-envelope fit of host receive time ``h`` against source time ``x``.

    ``block_s``: source seconds per envelope point (only the least-delayed sample of each block
    is kept: this bounds memory, not accuracy). ``window_s``: how much history the line is
    fitted over (lets the drift follow temperature). ``min_span_s``: below this span of points
    only an offset is fitted (the drift is taken as zero).

    The line is the solution of the linear programme "stay below every point, as high as
    possible on average" (minimise Σ(d_i − a − s·x_i) subject to d_i ≥ a + s·x_i, the
    classic one-way-delay clock-skew estimator). Its optimum is the edge of the lower convex
    hull that spans the mean of x, so it is found exactly in O(n). Delayed points (stalls)
    lie above the hull and cannot move it, which is why no outlier rejection is needed.
    """

    def __init__(self, block_s: float = 1.0, window_s: float = 300.0, min_span_s: float = 2.0) -> None:
        self.block_s = float(block_s)
        self.window_s = float(window_s)
        self.min_span_s = float(min_span_s)
        self._blocks: deque[tuple[float, float]] = deque()  # (x, h - x) of each block minimum
        self._cur_start: float | None = None
        self._cur: tuple[float, float] | None = None  # running minimum of the open block
        self._first: tuple[float, float] | None = None  # least-delayed point so far (offset-only)
        self.fit: LineFit | None = None
        self.n_samples = 0

    def add(self, x, h) -> None:
        """Add observations (arrays or scalars, in time order)."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        h = np.atleast_1d(np.asarray(h, dtype=float))
        ok = np.isfinite(x) & np.isfinite(h)
        x, h = x[ok], h[ok]
        if not len(x):
            return
        self.n_samples += len(x)
        d = h - x
        if self._cur_start is None:
            self._cur_start = float(x[0])
        changed = False
        i = 0
        n = len(x)
        # split the incoming run at block boundaries so a chunk spanning two blocks is fair
        while i < n:
            end = self._cur_start + self.block_s
            j = i + int(np.searchsorted(x[i:], end, side="left"))
            if j > i:
                k = i + int(np.argmin(d[i:j]))
                if self._cur is None or d[k] < self._cur[1]:
                    self._cur = (float(x[k]), float(d[k]))
                if self._first is None or d[k] < self._first[1]:
                    self._first = (float(x[k]), float(d[k]))
            if j < n:  # the block is complete
                if self._cur is not None:
                    self._blocks.append(self._cur)
                    changed = True
                self._cur = None
                # next block starts at the grid point containing x[j] (a gap skips blocks)
                self._cur_start = end + self.block_s * np.floor((x[j] - end) / self.block_s)
            i = j
        if changed:
            while self._blocks and self._blocks[-1][0] - self._blocks[0][0] > self.window_s:
                self._blocks.popleft()
            self._refit()

    def _refit(self) -> None:
        pts = np.asarray(self._blocks, dtype=float).reshape(-1, 2)
        if len(pts) < 2:
            return
        x, d = pts[:, 0], pts[:, 1]
        span = float(x[-1] - x[0])
        if len(pts) < 3 or span < self.min_span_s:
            # too short a span to see a drift through the jitter: offset only (the least
            # delayed point), its jackknife the next-least delayed one
            k = int(np.argmin(d))
            off = float(d[k])
            second = float(np.min(np.delete(d, k)))
            x0 = float(x.mean())
            self.fit = LineFit(x0_s=x0, offset_s=off, drift=0.0, n_points=len(x), span_s=max(span, 1e-9),
                               mean_resid_s=float((d - off).mean()), alternates=((second, 0.0),))
            return
        off, slope, x0, support = _lower_envelope_line(x, d)
        r = d - (off + slope * (x - x0))
        alts = []
        for k in support:
            keep = np.ones(len(x), dtype=bool)
            keep[k] = False
            o2, s2, x02, _ = _lower_envelope_line(x[keep], d[keep])
            # re-express at this fit's x0 so LineFit.sigma can compare lines directly
            alts.append((o2 + s2 * (x0 - x02), s2))
        self.fit = LineFit(x0_s=x0, offset_s=off, drift=slope, n_points=len(x), span_s=span,
                           mean_resid_s=float(r.mean()), alternates=tuple(alts))

    # --- mapping ---------------------------------------------------------------------------
    @property
    def ready(self) -> bool:
        return self.fit is not None or self._first is not None

    def h_of_x(self, x):
        """Host time of source time ``x`` (the least-latency line)."""
        if self.fit is not None:
            return self.fit.h(x)
        if self._first is None:
            raise ValueError("no observations yet")
        return np.asarray(x, dtype=float) + self._first[1]

    def x_of_h(self, h):
        if self.fit is not None:
            return self.fit.x(h)
        if self._first is None:
            raise ValueError("no observations yet")
        return np.asarray(h, dtype=float) - self._first[1]

    def sigma(self, x) -> np.ndarray:
        """1σ of the mapped time at ``x``."""
        if self.fit is not None:
            return self.fit.sigma(x)
        if self._first is not None:
            # offset only, before the points span min_span_s: the least-delayed sample so far
            # is within a few milliseconds of the envelope, and the drift is not yet known
            return np.full(np.shape(x), 5e-3)
        return np.full(np.shape(x), np.inf)


def _lower_envelope_line(x: np.ndarray, d: np.ndarray) -> tuple[float, float, float, tuple[int, int]]:
    """The LP lower-envelope line ``d = off + s·(x − x0)`` with x0 = mean(x) (x ascending), and
    the indices of the two points it rests on.

    Maximising ``a + s·x̄`` under ``d_i ≥ a + s·x_i`` picks the lower-hull edge over x̄; the
    line's value at x̄ is then the hull's height there.
    """
    x0 = float(x.mean())
    xs = x - x0  # centred: keeps the cross products well conditioned at GPS-second magnitudes
    hull: list[int] = []
    for i in range(len(xs)):  # Andrew's monotone chain, lower half
        while len(hull) >= 2:
            o, a = hull[-2], hull[-1]
            cross = (xs[a] - xs[o]) * (d[i] - d[o]) - (d[a] - d[o]) * (xs[i] - xs[o])
            if cross <= 0.0:
                hull.pop()
            else:
                break
        hull.append(i)
    hx = xs[hull]
    k = int(np.searchsorted(hx, 0.0, side="right")) - 1
    k = min(max(k, 0), len(hull) - 2)
    i, j = hull[k], hull[k + 1]
    if xs[j] == xs[i]:
        return float(min(d[i], d[j])), 0.0, x0, (i, j)
    s = (d[j] - d[i]) / (xs[j] - xs[i])
    return float(d[i] - s * xs[i]), float(s), x0, (i, j)


@dataclass
class TimeBaseStatus:
    imu_offset_s: float  # host − bridge clock at the newest sample
    imu_drift_ppm: float
    gnss_offset_s: float  # host − GPS
    gnss_drift_ppm: float
    sigma_s: float  # 1σ of the IMU → GPS mapping at the newest sample
    gps_locked: bool


class TimeBase:
    """Bridge clock → host → GPS time, fitted online from receive times (see module docstring).

    ``add_imu(device_time_s, host_time_s)`` with the unwrapped bridge clock and the host receive
    time of each frame (``imu_transport_s``, the frame's serial transmission time, is taken
    off); ``add_fix(gps_t_s, host_time_s)`` with a fix's GPS time and when it
    arrived. ``imu_to_gps(device_time_s)`` maps samples; ``host_to_gps`` maps host times (raw
    frames). Until a fix arrives, GPS time is the host clock's own estimate (``gps_locked``
    False, σ = ``unlocked_sigma_s``).
    """

    def __init__(self, imu_block_s: float = 1.0, gnss_block_s: float = 0.9, window_s: float = 300.0,
                 gnss_latency_s: float = 0.0, unlocked_sigma_s: float = 1.0,
                 imu_transport_s: float = 0.0, gnss_drift_span_s: float = 30.0) -> None:
        self.imu = EnvelopeFit(block_s=imu_block_s, window_s=window_s)
        # GNSS epochs come at 1-5 Hz: a block of about one epoch keeps each as a hull point.
        # The host clock drifts against GPS by ppm at most (NTP slews it), which only a long
        # span can tell from the receiver's and the port's ms of jitter: offset only before.
        self.gnss = EnvelopeFit(block_s=gnss_block_s, window_s=window_s, min_span_s=gnss_drift_span_s)
        self.gnss_latency_s = float(gnss_latency_s)
        self.unlocked_sigma_s = float(unlocked_sigma_s)
        # a frame's last byte reaches the host its length × 10 bits / baud after the data-ready
        # edge (0.72 ms for 36 bytes at 500 000 baud): a known constant, removed here
        self.imu_transport_s = float(imu_transport_s)
        self._last_dev: float = np.nan

    def add_imu(self, device_time_s, host_time_s) -> None:
        self.imu.add(device_time_s, np.asarray(host_time_s, dtype=float) - self.imu_transport_s)
        dv = np.atleast_1d(device_time_s)
        if len(dv):
            self._last_dev = float(dv[-1])

    def add_fix(self, gps_t_s: float, host_time_s: float) -> None:
        # the receiver stamps the epoch, then computes and sends: its known output latency is
        # part of the path, not of the clock
        self.gnss.add(gps_t_s + self.gnss_latency_s, host_time_s)

    @property
    def gps_locked(self) -> bool:
        return self.gnss.ready

    @property
    def ready(self) -> bool:
        return self.imu.ready

    def host_to_gps(self, host_time_s):
        if not self.gnss.ready:
            return np.asarray(host_time_s, dtype=float)
        # the line maps the GPS time a message left the receiver (epoch + latency) to host time
        return self.gnss.x_of_h(host_time_s)

    def imu_to_host(self, device_time_s):
        return self.imu.h_of_x(device_time_s)

    def imu_to_gps(self, device_time_s):
        return self.host_to_gps(self.imu.h_of_x(device_time_s))

    def sigma_s(self, device_time_s) -> np.ndarray:
        """1σ of :meth:`imu_to_gps` (statistical part; see the module docstring)."""
        s_imu = self.imu.sigma(device_time_s)
        if not self.gnss.ready:
            return np.sqrt(s_imu ** 2 + self.unlocked_sigma_s ** 2)
        h = self.imu.h_of_x(device_time_s)
        s_g = self.gnss.sigma(self.gnss.x_of_h(h))
        return np.sqrt(s_imu ** 2 + s_g ** 2)

    def status(self) -> TimeBaseStatus:
        x = self._last_dev
        fi, fg = self.imu.fit, self.gnss.fit
        io = float(self.imu.h_of_x(x) - x) if self.imu.ready and np.isfinite(x) else np.nan
        go = np.nan
        if self.gnss.ready and np.isfinite(io):
            h = x + io
            go = float(h - self.host_to_gps(h))
        sig = float(self.sigma_s(x)) if self.imu.ready and np.isfinite(x) else np.inf
        return TimeBaseStatus(imu_offset_s=io, imu_drift_ppm=(fi.drift * 1e6 if fi else np.nan),
                              gnss_offset_s=go, gnss_drift_ppm=(fg.drift * 1e6 if fg else np.nan),
                              sigma_s=sig, gps_locked=self.gps_locked)
