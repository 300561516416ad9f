"""The live session: the readers' queue, the main loop, the status line, the end of a run.

Its parts: :mod:`ins.live.readers` (a thread per port), :mod:`ins.live.timemap` (clock and time
base), :mod:`ins.live.realtime` (the output predictor, /nav/state_rt, the viewer feed),
:mod:`ins.live.navworker` (the delayed filter's thread), :mod:`ins.live.logthread` (bulk log
writes). The data flow is drawn in :mod:`ins.live`.
"""
from __future__ import annotations

import gc
import json
import math
import queue
import sys
import threading
from collections import deque

import numpy as np

from drivers import adis16354 as adis
from ins.errors import InsError
from ins.live.config import LiveConfig, LiveStats, PortState
from ins.live.console import Console
from ins.live.devices import DeviceWatch
from ins.live.deferred import DeferredLog
from ins.live.handoff import FixHandOff
from ins.live.logthread import _LogThread
from ins.live.navworker import NavWorker
from ins.live.readers import GnssReader, ImuReader
from ins.live.realtime import RealTimeOutput
from ins.live.timemap import LiveTimeBase
from ins.live.report import log_summary, run_summary, status_line
from ins.live.warmup import warm_up_session
from ins.types import Event, GnssFix, ImuBatch


class LiveSession:
    def __init__(self, cfg: LiveConfig, writer=None, navigator=None, viewer=None) -> None:
        from ins.log import LogWriter
        from ins.pipeline import Navigator, PipelineConfig

        self.cfg = cfg
        self.stopping = threading.Event()
        self._q: queue.Queue = queue.Queue()
        self._error: BaseException | None = None
        gl = float(cfg.gnss_profile.si("timing.latency_s", 0.0) or 0.0)
        imu_baud = int(cfg.imu_baud or cfg.imu_profile.get("device.baud", 500000))
        gps_baud = int(cfg.gps_baud or cfg.gnss_profile.get("device.baud", 115200))
        self.time = LiveTimeBase(gl, adis.DATA_FRAME_LEN * 10.0 / imu_baud, self._event)
        self.clock, self.tb = self.time.clock, self.time.tb
        self.t_created = self.clock.now()
        profiles = {"imu": cfg.imu_profile, "gnss": cfg.gnss_profile, "mounting": cfg.mounting_profile,
                    "filter": cfg.filter_profile}
        # the file is made only once both devices answered (ins.live.deferred)
        self.writer = writer or DeferredLog(lambda: LogWriter(
            cfg.record_path, profiles=profiles, source="ins-run live", config={
                "imu_port": cfg.imu_port, "gps_port": cfg.gps_port, "imu_baud": imu_baud, "gps_baud": gps_baud,
                "viewer": cfg.viewer_mode, "duration_s": cfg.duration_s, "hold_s": cfg.hold_s}))
        self.nav = navigator or Navigator(PipelineConfig(
            cfg.imu_profile, cfg.filter_profile, cfg.mounting_profile, cfg.gnss_profile,
            heading_deg=cfg.heading_deg, heading_sigma_deg=cfg.heading_sigma_deg,
            output_rate_hz=cfg.output_rate_hz, hold_s=cfg.hold_s, estimate=cfg.estimate))
        if viewer is None and cfg.viewer_mode != "none":
            from ins.viewer import RerunSink

            viewer = RerunSink(cfg.viewer_mode, cfg.viewer_target, app_id="ins-run",
                               gate_prob=float(cfg.filter_profile.get("gnss.gate_prob", 0.9999)),
                               recording_name="live")
        self.imu_state = PortState("imu", cfg.imu_port)
        self.gps_state = PortState("gps", cfg.gps_port)
        self.imu_reader = ImuReader(self, self.imu_state, imu_baud)
        self.gps_reader = GnssReader(self, self.gps_state, gps_baud)
        self.stats = LiveStats()
        self._pending_imu: list[tuple[ImuBatch, np.ndarray, float]] = []  # before GPS lock
        self.last_fix: GnssFix | None = None
        self.last_fix_host = math.nan
        self.log_thread = _LogThread(self)
        self.rt = RealTimeOutput(self.nav, cfg.output_rate_hz, self.log_thread, self.writer, viewer)
        self.worker = NavWorker(self.nav, cfg.process_interval_s, self.time, self.rt, self.log_thread, self.writer,
                                self.stats, self._event, self.fail)
        self.fixes = FixHandOff(self.time, self.writer, self.worker)
        self._backlog: deque = deque()  # items taken off the queue, not yet dispatched (in order)
        self._warned_unlocked = False
        self.t_start = self.clock.now()
        self._last_status = self.t_start
        self._last_tb_event = self.t_start
        self.console = Console(cfg.status_stream, events=cfg.status)
        self.devices = DeviceWatch(self)

    @property
    def viewer(self):
        return self.rt.viewer

    # --- called from reader threads ------------------------------------------------------
    def post(self, kind: str, item) -> None:
        self._q.put((kind, item, self.clock.now()))

    def fail(self, e: BaseException) -> None:
        self._error = e
        self.stopping.set()

    def host_to_gps(self, host_t: float) -> float:
        return self.time.host_to_gps(host_t)

    def clock_unix_offset(self) -> float:
        """time.time() − clock.now() (to restamp frames read by driver helpers)."""
        return self.time.unix_offset()

    def stop(self, *_a) -> None:
        self.stopping.set()

    # --- main loop -----------------------------------------------------------------------
    def run(self) -> int:
        # Readers stamp arrivals when they get the GIL back: a shorter switch interval than
        # Python's 5 ms keeps the main loop's work out of the receive times.
        sys.setswitchinterval(5e-4)
        warm_up_session(self)
        # what exists now (modules, numba dispatchers, profiles) lives as long as the process:
        # out of the collector's reach, a full collection no longer walks it mid-run
        gc.collect()
        gc.freeze()
        self.t_start = self.clock.now()
        self._last_status = self.t_start
        self.log_thread.start()
        self.worker.start()
        self.imu_reader.start()
        self.gps_reader.start()
        t_end = self.t_start + self.cfg.duration_s if self.cfg.duration_s else math.inf
        try:
            while True:
                now = self.clock.now()
                if now >= t_end:
                    self.stopping.set()
                if self.stopping.is_set() and not (self.imu_reader.is_alive() or self.gps_reader.is_alive()):
                    self._drain()
                    break
                items = []
                try:
                    if not self._backlog:
                        items.append(self._q.get(timeout=0.05))
                    while len(items) < 10000:  # take everything queued before the periodic work
                        items.append(self._q.get_nowait())
                except queue.Empty:
                    pass
                self._take(items)
                self._periodic()
        finally:
            self.stopping.set()
            for r in (self.imu_reader, self.gps_reader):
                r.join(timeout=2.0)
            self._drain()
            self._finish()
        if self._error is not None:
            raise self._error if isinstance(self._error, InsError) else InsError(str(self._error))
        return 0

    def _drain(self) -> None:
        items = []
        while True:
            try:
                items.append(self._q.get_nowait())
            except queue.Empty:
                break
        self._take(items)

    def _take(self, items: list) -> None:
        """Dispatch queued (kind, item, post time) tuples in order, after what is waiting in the
        backlog; each run of IMU reads is coalesced into one batch."""
        if self.time.locked:
            now = self.clock.now()
            self.stats.queue_wait_s.extend(now - p for k, _i, p in items if k == "imu")
        self._backlog.extend(items)
        bl = self._backlog
        while bl:
            if bl[0][0] == "imu":
                run = []
                while bl and bl[0][0] == "imu":
                    k, item, _p = bl.popleft()
                    run.append((k, item))
                for kind, item in _coalesce(run):
                    self._dispatch(kind, item)
            else:
                k, item, p = bl.popleft()
                self._dispatch(k, item, p)

    def _dispatch(self, kind: str, item, post_t: float = math.nan) -> None:
        if kind == "imu":
            self._on_imu(*item)
        elif kind == "fix":
            self._on_fix(item, post_t)
        elif kind == "event":
            k, text, level, t0_host, _t1_host = item
            t = self.host_to_gps(t0_host if math.isfinite(t0_host) else self.clock.now())
            self._event(Event(t, k, text, level))
        elif kind == "imu_reset":
            self.time.reset_imu()

    def _event(self, ev: Event) -> None:
        self.writer.write_event(ev)
        self.rt.add_event(ev)
        self.console.event(ev)

    def _on_imu(self, batch: ImuBatch, host_t: np.ndarray, arrival_t) -> None:
        self.time.add_imu(batch.device_time_s, host_t)
        self.stats.imu_samples += len(batch)
        self.stats.imu_flagged += int(np.count_nonzero(~batch.usable))
        self._pending_imu.append((batch, host_t, arrival_t))
        if not self.time.locked:
            span = host_t[-1] - self._pending_imu[0][1][0]
            if span < self.cfg.max_unlocked_s:
                return
            if not self._warned_unlocked:
                self._warned_unlocked = True
                self._event(Event(self.host_to_gps(arrival_t), "time_unlocked",
                                  f"no GNSS time after {self.cfg.max_unlocked_s:g} s: IMU times are the host "
                                  "clock's GPS estimate until a fix arrives", "warning"))
        self._flush_imu()

    def _flush_imu(self, force: bool = False) -> None:
        """Map each pending batch and carry the real-time state over it; hand the batches to
        the navigator thread (which runs the delayed filter at most every
        ``process_interval_s``; ``force``: run it on what it has now).

        The order is the latency's. The output predictor advances over a batch's samples from
        its own newest state (:meth:`RealTimeOutput.predict_new`): that is when a state at those
        samples exists, stamped before the navigator sees them and before anything is written.
        The delayed filter, 0.5 s behind by design, takes everything that came in at most every
        ``process_interval_s``: one ``push`` costs about the same almost whatever its size (its
        stationarity window and Python overhead, docs/live.md), so one per interval instead of
        one per read leaves the CPU to the readers and the predictor."""
        clock = self.clock
        for i, (batch, host_t, arrival_t) in enumerate(self._pending_imu):
            self.fixes.hand(i)
            t_begin = clock.now()
            batch.t_s = self.time.map(batch)
            t_map = clock.now()
            rows = self.rt.predict_new(batch)
            t_rt = clock.now()
            arr = np.atleast_1d(arrival_t)
            # samples held for the GPS lock say nothing about the live latency
            live = arr >= self.time.lock_host_t
            if live.any():
                self.stats.part_s["map"].append(t_map - t_begin)
                if rows is not None:
                    self.stats.latency_rt_s.extend(t_rt - arr[live])
                    self.stats.part_s["predictor"].append(t_rt - t_map)
            self.rt.seen(batch, rows)
            arrived = self.time.arrival(float(np.max(host_t))) if self.time.locked else math.nan
            self.worker.job("imu", (batch, host_t, arr[live], rows is not None, arrived))
        self._pending_imu.clear()
        self.fixes.hand(math.inf)
        if force:
            self.worker.job("flush", None)

    def _on_fix(self, fix: GnssFix, post_t: float = math.nan) -> None:
        """A fix from the reader (posted at host time ``post_t``: its arrival, once decoded)."""
        self.stats.fixes += 1
        if fix.usable:
            self.stats.fixes_usable += 1
        self.rt.add_fix(fix)
        self.last_fix, self.last_fix_host = fix, self.clock.now()
        self.time.add_fix(fix)
        self.fixes.arrived(fix, post_t if math.isfinite(post_t) else self.last_fix_host, len(self._pending_imu))
        if not fix.usable:
            self._event(Event(fix.t_s, "fix_invalid", f"GNSS fix type {fix.fix_type}, valid={fix.valid}, "
                              f"{fix.num_sv} SV: logged, not fused", "debug"))
        if self.time.try_lock():
            st = self.tb.status()
            self._event(Event(fix.t_s, "time_locked", f"time base on GPS time: host − GPS "
                              f"{st.gnss_offset_s * 1e3:.1f} ms", "info"))
        if self.time.locked:
            self._flush_imu()  # waiting IMU and fixes in the order they came, this fix last

    def _periodic(self) -> None:
        now = self.clock.now()
        self.devices.check(now)
        if now - self._last_status < 1.0:
            return
        self._last_status = now
        err = self.rt.feed_viewer()
        if err:
            self._event(Event(self.host_to_gps(now), "viewer_error", f"viewer disabled: {err}", "warning"))
        if now - self._last_tb_event >= 10.0 and self.time.locked:
            self._last_tb_event = now
            st = self.tb.status()
            self.stats.timebase_sigma_s.append(st.sigma_s)
            self._event(Event(self.host_to_gps(now), "timebase",
                              f"bridge→host drift {st.imu_drift_ppm:.2f} ppm, host−GPS {st.gnss_offset_s * 1e3:.2f} ms "
                              f"({st.gnss_drift_ppm:.2f} ppm), IMU→GPS σ {st.sigma_s * 1e3:.3f} ms", "debug"))
        if self.cfg.status:
            print(self.status_line(now), file=self.cfg.status_stream or sys.stdout, flush=True)

    def status_line(self, now: float | None = None) -> str:
        return status_line(self, self.clock.now() if now is None else now)

    def _finish(self) -> None:
        try:
            # everything queued or buffered through the filter and into the log
            self._drain()
            self._flush_imu(force=True)
            for fix in self.gps_reader.assembler.finish():
                self._on_fix(fix)
            self.fixes.log_rest()
            self.worker.stop()
            if self.time.locked or self.stats.imu_samples:
                self.worker.output(self.nav.finish())
            self.writer.write_metadata("live_summary", log_summary(self))
            if self.imu_state.answered or self.gps_state.answered:
                # what one device sent is kept, even if the other never answered
                self.devices.open_log("at the end")
            if self.viewer is not None:
                self._periodic_force()
        finally:
            self.log_thread.close()  # its queue written out first
            self.writer.close()
            if self.viewer is not None:
                try:
                    self.viewer.close()
                except Exception:
                    pass
            if self.cfg.stats_path:
                with open(self.cfg.stats_path, "w") as f:
                    json.dump(self.summary(), f, indent=1)

    def _periodic_force(self) -> None:
        self._last_status = -math.inf
        status, self.cfg.status = self.cfg.status, False
        try:
            self._periodic()
        finally:
            self.cfg.status = status

    def summary(self) -> dict:
        """The run's figures (counts, latency percentiles): ``--stats`` JSON, benchmarks."""
        return run_summary(self)


def _coalesce(items: list) -> list:
    """Merge runs of queued IMU batches into one (one navigator call for all that waited),
    keeping each original read's arrival time for the latency figures."""
    out: list = []
    run: list = []

    def close():
        if not run:
            return
        if len(run) == 1:
            b, h, a = run[0]
            out.append(("imu", (b, h, np.atleast_1d(a))))
        else:
            out.append(("imu", (ImuBatch.concat([r[0] for r in run]), np.concatenate([r[1] for r in run]),
                                np.concatenate([np.atleast_1d(r[2]) for r in run]))))
        run.clear()

    for kind, item in items:
        if kind == "imu":
            run.append(item)
        else:
            close()
            out.append((kind, item))
    close()
    return out
