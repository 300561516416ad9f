"""The live session behind ``ins-run``: two serial readers, one time base, the recorder, the
pipeline with its output predictor, a status line, the viewer.

Threads and data flow::

    ImuReader  (thread) ─ port → AdisDecoder → ImuBatch (bridge clock + host receive time) ─┐
                          (then the raw frames → log)                                        │
    GnssReader (thread) ─ port → UbxFramer → UbxEpochAssembler → GnssFix (+ host time) ──────┤ queue
                                                                                              ▼
    main loop: TimeBase (bridge clock → GPS) → output predictor over the new samples
               (the real-time state, /nav/state_rt) → 1 Hz status line, viewer
                  │ batches, fixes (in order)
                  ▼
    navigator thread: every 50 ms (and at each fix) Navigator (the delayed filter, 0.5 s
               behind) → predictor re-check (re-seed after an update) → /nav/state, innovations
                  │
                  ▼
    log thread: /imu, /nav/state, /nav/state_rt, /nav/innovation written in order

Each reader owns its port: it reads whatever is waiting, stamps it with the host monotonic
clock, queues the decoded samples, then writes the raw frames to the log (the log is
thread-safe and crash-safe). A vanished port (USB unplug: read error) is closed and reopened
every ``retry_s`` until it returns; the gap is an event in the log and the navigator keeps
going on whatever still arrives (INS only while the receiver is away). The bridge loses power
with its USB cable, so after a reconnect its clock and sequence restart: the decoder and the
bridge-clock fit are reset.

Latency (docs/live.md): a read's samples have a real-time state when the main loop has run the
predictor over them (~0.2 ms of work); nothing slower runs on the main loop. The delayed filter
(1-5 ms a run) and the log encoding (~2 ms per 50 ms of samples) are in their own threads;
the interpreter hands the main loop the GIL within its switch interval (0.5 ms).

IMU samples are held (at most ``max_unlocked_s``) until the first fixes put the time base on GPS
time, so /imu and the filter only ever see GPS time. The mapped times are slewed (at most
500 ppm) rather than stepped when the fit moves by less than ``step_s``, because the pipeline
takes each sample's interval from consecutive stamps.
"""
from __future__ import annotations

import gc
import math
import queue
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from drivers import adis16354 as adis
from drivers.serial_port import open_port, read_some
from gnss.ubx_decode import UbxEpochAssembler
from gnss.ubx_framing import UbxFramer
from ins import eskf
from ins.config import Profile
from ins.errors import DeviceError, InsError
from ins.predictor import TOPIC as RT_TOPIC
from ins.predictor import PredictorState, advance_navigator, body_samples, extend, newest_state
from ins.predictor import solution as predicted_solution
from ins.log.solution import encode_nav_state, first_in_bins, write_solution_fast
from ins.timebase import HostClock, TimeBase
from ins.types import Event, GnssFix, ImuBatch, SolutionBatch, FIX_3D

STEP_S = 5e-3  # larger corrections of the IMU time mapping are stepped (with an event), not slewed
SLEW_MAX = 5e-4  # s of correction per s of time: 0.05 % of dt, far below any sensor scale error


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
    output_rate_hz: float = 10.0  # /nav/state rate in the log and viewer
    hold_s: float = 0.5  # how long the navigator waits for a late fix
    process_interval_s: float = 0.05  # the delayed filter runs at most this often (see _flush_imu)
    retry_s: float = 0.5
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
    error: str = ""


class _Reader(threading.Thread):
    """Common open / read / reopen loop; subclasses decode."""

    def __init__(self, live: "LiveSession", st: PortState, baud: int) -> None:
        super().__init__(name=f"reader-{st.name}", daemon=True)
        self.live = live
        self.st = st
        self.baud = baud
        self.ser = None

    def run(self) -> None:
        lost_at = math.nan
        first = True
        while not self.live.stopping.is_set():
            try:
                self.ser = open_port(self.st.path, self.baud, timeout_s=0.02)
            except DeviceError as e:
                self.st.error = str(e)
                if first:
                    self.live.fail(e)
                    return
                self.live.stopping.wait(self.live.cfg.retry_s)
                continue
            now = self.live.clock.now()
            if not first:
                self.st.reconnects += 1
                gap = now - lost_at
                self.st.lost_s += gap
                # stamped at the return; the gap [lost, back] is its text and the port_lost event
                self.live.post("event", ("reconnect", f"{self.st.name} port {self.st.path} back after {gap:.1f} s",
                                         "warning", now, now))
            try:
                self.connected(first)
                self.st.connected = True
                self.st.error = ""
                first = False
                while not self.live.stopping.is_set():
                    data = read_some(self.ser, self.st.path)
                    if data:
                        t = self.live.clock.now()
                        self.st.last_data_host_s = t
                        self.handle(data, t)
                self.stopping()
            except DeviceError as e:
                if first:
                    self.live.fail(e)
                    return
                self.st.connected = False
                self.st.error = str(e)
                lost_at = self.live.clock.now()
                self.live.post("event", ("port_lost", f"{self.st.name} port {self.st.path} lost ({e}); "
                                         "reopening every {:.1f} s".format(self.live.cfg.retry_s), "warning",
                                         lost_at, lost_at))
            except InsError as e:
                self.live.fail(e)
                return
            finally:
                try:
                    self.ser.close()
                except Exception:
                    pass
                self.ser = None

    def connected(self, first: bool) -> None: ...

    def handle(self, data: bytes, host_t: float) -> None: ...

    def stopping(self) -> None: ...


class ImuReader(_Reader):
    def __init__(self, live, st, baud):
        super().__init__(live, st, baud)
        self.profile = live.cfg.imu_profile
        self.decoder = adis.AdisDecoder(self.profile)
        self.range_dps = float(self.profile.get("gyro.range_dps", 300))
        self.config: dict = {}

    def connected(self, first: bool) -> None:
        if not first:
            # the bridge was power-cycled with its cable: new clock, new sequence
            self.decoder.reset_sequence()
            self.live.post("imu_reset", None)
        if self.live.cfg.configure:
            bridge = adis.AdisBridge(self.ser, self.profile, self.decoder)
            rate = self.live.cfg.imu_rate_hz
            prd = adis.smpl_prd_for_rate(rate, self.profile) if rate else None
            self.config = bridge.configure(smpl_prd=prd)
            self.range_dps = self.config["range_dps"]
            # frames that came in before STOP took effect are stale and stamped with another
            # clock (time.time): the stream restarts at START
            bridge.pending.clear()
            self.decoder.reset_sequence()
            bridge.start()
            self.live.post("event", ("imu_configured", "ADIS bridge configured: " + ", ".join(
                f"{k}={v}" for k, v in self.config.items()), "info", math.nan, math.nan))

    def handle(self, data: bytes, host_t: float) -> None:
        frames = self.decoder.feed(data, host_t)
        if not frames:
            return
        batch = adis.frames_to_batch(frames, self.profile, self.range_dps)
        self.live.post("imu", (batch, np.array([f.host_time_s for f in frames]), host_t))
        # then the raw frames go to the log, here, as they arrive: they are the log's source of
        # truth and carry the crash-safety guarantee (flushed every 0.5 s) even when the main
        # loop runs behind (~30 µs a frame). After the post: waiting for the writer's lock
        # while the main loop writes /imu no longer delays the samples.
        w = self.live.writer
        t_est = self.live.host_to_gps(host_t)
        for f in frames:
            w.write_imu_raw(t_est, f.raw, host_t)

    def stopping(self) -> None:
        if self.live.cfg.configure and self.ser is not None:
            # stop streaming, then take what is still in flight
            try:
                self.ser.write(adis.encode_command(adis.CMD_STOP))
                self.ser.flush()
            except Exception:
                return
            t_end = time.monotonic() + 0.15
            while time.monotonic() < t_end:
                try:
                    data = read_some(self.ser, self.st.path)
                except DeviceError:
                    return
                if data:
                    self.handle(data, self.live.clock.now())


class GnssReader(_Reader):
    def __init__(self, live, st, baud):
        super().__init__(live, st, baud)
        self.framer = UbxFramer()
        self.assembler = UbxEpochAssembler(source="ubx")
        self.firmware = ""

    def connected(self, first: bool) -> None:
        if not self.live.cfg.configure:
            return
        from drivers.ublox import UbloxReceiver

        rx = UbloxReceiver(self.ser, baud=self.baud)
        rx.framer = self.framer
        rate = self.live.cfg.gnss_rate_hz or float(self.live.cfg.gnss_profile.get("rates.nav_rate_hz", 1.0))
        res = rx.configure(rate_hz=rate, strict=False)
        self.firmware = res.get("firmware", "")
        lvl = "warning" if (res["naks"] or res["timeouts"]) else "info"
        self.live.post("event", ("gnss_configured", f"u-blox configured at {rate:g} Hz: {len(res['acks'])} ACK, "
                                 f"NAK {res['naks']}, no answer {res['timeouts']}; firmware '{self.firmware}'",
                                 lvl, math.nan, math.nan))
        if res.get("mon_ver"):
            self.live.writer.write_metadata("gnss_receiver", {k: str(v) for k, v in res["mon_ver"].items()})
        # frames seen while configuring were stamped with time.time(): restamp on our clock
        off = self.live.clock_unix_offset()
        for fr, t in rx.pending:
            self._frame(fr, t - off)
        rx.pending.clear()

    def _frame(self, fr, host_t: float) -> None:
        self.live.writer.write_ubx_raw(self.live.host_to_gps(host_t), fr.raw, host_t)
        for fix in self.assembler.feed(fr, host_t):
            self.live.post("fix", fix)

    def handle(self, data: bytes, host_t: float) -> None:
        for fr in self.framer.feed(data):
            self._frame(fr, host_t)


class _LogThread(threading.Thread):
    """Writes the main loop's bulk topics (/imu, /nav/state, /nav/state_rt, innovations) in
    order, off the real-time path: ~33 µs a sample of /imu plus the solutions came to 2 ms per
    50 ms of samples, which every read arriving meanwhile waited for. Here, the interpreter
    hands the main loop the GIL within its switch interval (0.5 ms) instead. Jobs run in the
    order given; before the thread starts (and after it ends) they run at once."""

    def __init__(self, live: "LiveSession") -> None:
        super().__init__(name="log-writer", daemon=True)
        self.live = live
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        self.busy_s = 0.0

    def put(self, fn, *args) -> None:
        if self.is_alive():
            self.q.put((fn, args))
        else:
            fn(*args)

    def run(self) -> None:
        while True:
            job = self.q.get()
            if job is None:
                return
            fn, args = job
            t0 = time.perf_counter()
            try:
                fn(*args)
            except Exception as e:  # a log that cannot be written ends the session (disk full)
                self.live.fail(e if isinstance(e, InsError) else InsError(f"log write failed: {e}"))
            self.busy_s += time.perf_counter() - t0

    def close(self) -> None:
        if self.is_alive():
            self.q.put(None)
            self.join(timeout=60.0)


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


class LiveSession:
    def __init__(self, cfg: LiveConfig, writer=None, navigator=None, viewer=None) -> None:
        from ins.log import LogWriter
        from ins.pipeline import Navigator, PipelineConfig

        self.cfg = cfg
        self.clock = HostClock()
        self.stopping = threading.Event()
        self._q: queue.Queue = queue.Queue()
        self._error: BaseException | None = None
        gl = float(cfg.gnss_profile.si("timing.latency_s", 0.0) or 0.0)
        imu_baud = int(cfg.imu_baud or cfg.imu_profile.get("device.baud", 460800))
        gps_baud = int(cfg.gps_baud or cfg.gnss_profile.get("device.baud", 115200))
        self.tb = TimeBase(gnss_latency_s=gl, imu_transport_s=adis.DATA_FRAME_LEN * 10.0 / imu_baud)
        self._tb_lock = threading.Lock()
        profiles = {"imu": cfg.imu_profile, "gnss": cfg.gnss_profile, "mounting": cfg.mounting_profile,
                    "filter": cfg.filter_profile}
        self.writer = writer or LogWriter(cfg.record_path, profiles=profiles, source="ins-run live", config={
            "imu_port": cfg.imu_port, "gps_port": cfg.gps_port, "imu_baud": imu_baud, "gps_baud": gps_baud,
            "viewer": cfg.viewer_mode, "duration_s": cfg.duration_s})
        self.nav = navigator or Navigator(PipelineConfig(
            cfg.imu_profile, cfg.filter_profile, cfg.mounting_profile, cfg.gnss_profile,
            heading_deg=cfg.heading_deg, output_rate_hz=cfg.output_rate_hz, hold_s=cfg.hold_s))
        self.viewer = viewer
        if self.viewer is None and cfg.viewer_mode != "none":
            from ins.viewer import RerunSink

            self.viewer = RerunSink(cfg.viewer_mode, cfg.viewer_target, app_id="ins-run",
                                    gate_prob=float(cfg.filter_profile.get("gnss.gate_prob", 0.9999)),
                                    recording_name="live")
        self.imu_state = PortState("imu", cfg.imu_port)
        self.gps_state = PortState("gps", cfg.gps_port)
        self.imu_reader = ImuReader(self, self.imu_state, imu_baud)
        self.gps_reader = GnssReader(self, self.gps_state, gps_baud)
        self.stats = LiveStats()
        self._pending_imu: list[tuple[ImuBatch, np.ndarray, float]] = []  # before GPS lock
        self._arrivals: list[tuple[np.ndarray, np.ndarray]] = []  # (GPS time, host arrival) of live samples
        self._last_dev = math.nan
        self._last_t = math.nan
        self._last_fix: GnssFix | None = None
        self._last_fix_host = math.nan
        self._events_for_viewer: list[Event] = []
        self._rt_for_viewer: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (t, noms, σ)
        self._log = _LogThread(self)
        self.pred = PredictorState()
        self._rt_last_bin = -math.inf
        self._rt_rows: deque = deque()  # predicted rows not yet logged (both threads add)
        self._pred_lock = threading.Lock()  # the predictor: main loop (fast path) and navigator thread
        self._newest_t = math.nan  # navigator time of the newest sample the main loop has seen
        self._recent: deque = deque()  # (end time, body samples or None) of the last ~2 s of batches
        self._nav_q: queue.SimpleQueue = queue.SimpleQueue()
        self._nav_thread = threading.Thread(target=self._nav_loop, name="navigator", daemon=True)
        self._view_lock = threading.Lock()  # the viewer's lists: both threads add
        self._unprocessed: list = []  # batches in the navigator's buffer the filter has not run on
        self._last_process = -math.inf
        self._backlog: deque = deque()  # items taken off the queue, not yet dispatched (in order)
        par = getattr(self.nav, "par", None)
        self._coning = bool(par[eskf.P_CONING] > 0.5) if par is not None else True
        self._fix_for_viewer: list[GnssFix] = []
        self._t_start = self.clock.now()
        self._last_status = self._t_start
        self._last_tb_event = self._t_start
        self._locked = False
        self._lock_host_t = math.inf

    # --- called from reader threads ------------------------------------------------------
    def post(self, kind: str, item) -> None:
        self._q.put((kind, item, self.clock.now()))

    def fail(self, e: BaseException) -> None:
        self._error = e
        self.stopping.set()

    def host_to_gps(self, host_t: float) -> float:
        with self._tb_lock:
            return float(self.tb.host_to_gps(host_t))

    def clock_unix_offset(self) -> float:
        """time.time() − clock.now() (to restamp frames read by driver helpers)."""
        return time.time() - self.clock.now()

    def stop(self, *_a) -> None:
        self.stopping.set()

    # --- main loop -----------------------------------------------------------------------
    def warm_up(self) -> None:
        """Run throwaway navigators before the ports open: numba loads (or compiles) every kernel
        of the live path now, not while the first real samples wait (see :func:`warm_up_pipeline`)."""
        try:
            warm_up_pipeline(self.cfg.imu_profile, self.cfg.filter_profile, self.cfg.mounting_profile,
                             self.cfg.gnss_profile, self.cfg.hold_s)
        except Exception as e:  # a warm-up problem is not the user's: say so and go on
            print(f"ins-run: warning: pipeline warm-up failed ({type(e).__name__}: {e})", file=sys.stderr)

    def run(self) -> int:
        # Readers stamp arrivals when they get the GIL back: a shorter switch interval than
        # Python's 5 ms keeps the main loop's work out of the receive times.
        sys.setswitchinterval(5e-4)
        self.warm_up()
        # what exists now (modules, numba dispatchers, profiles) lives as long as the process:
        # out of the collector's reach, a full collection no longer walks it mid-run
        gc.collect()
        gc.freeze()
        self._t_start = self.clock.now()
        self._last_status = self._t_start
        self._log.start()
        self._nav_thread.start()
        self.imu_reader.start()
        self.gps_reader.start()
        t_end = self._t_start + self.cfg.duration_s if self.cfg.duration_s else math.inf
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
        if self._locked:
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
                k, item, _p = bl.popleft()
                self._dispatch(k, item)

    def _dispatch(self, kind: str, item) -> None:
        if kind == "imu":
            self._on_imu(*item)
        elif kind == "fix":
            self._on_fix(item)
        elif kind == "event":
            k, text, level, t0_host, _t1_host = item
            t = self.host_to_gps(t0_host if math.isfinite(t0_host) else self.clock.now())
            self._event(Event(t, k, text, level))
        elif kind == "imu_reset":
            with self._tb_lock:
                from ins.timebase import EnvelopeFit

                self.tb.imu = EnvelopeFit(block_s=self.tb.imu.block_s, window_s=self.tb.imu.window_s)
            self._last_dev = math.nan  # the bridge clock restarted: map afresh (t stays monotonic)

    def _event(self, ev: Event) -> None:
        self.writer.write_event(ev)
        with self._view_lock:
            self._events_for_viewer.append(ev)

    def _on_imu(self, batch: ImuBatch, host_t: np.ndarray, arrival_t) -> None:
        with self._tb_lock:
            self.tb.add_imu(batch.device_time_s, host_t)
        self.stats.imu_samples += len(batch)
        self.stats.imu_flagged += int(np.count_nonzero(~batch.usable))
        self._pending_imu.append((batch, host_t, arrival_t))
        if not self._locked:
            span = host_t[-1] - self._pending_imu[0][1][0]
            if span < self.cfg.max_unlocked_s:
                return
            if not getattr(self, "_warned_unlocked", False):
                self._warned_unlocked = True
                self._event(Event(self.host_to_gps(arrival_t), "time_unlocked",
                                  f"no GNSS time after {self.cfg.max_unlocked_s:g} s: IMU times are the host "
                                  "clock's GPS estimate until a fix arrives", "warning"))
        self._flush_imu()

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

    def _map(self, batch: ImuBatch) -> np.ndarray:
        """GPS times of a batch: the time-base fit, slewed into the previous mapping."""
        d = batch.device_time_s
        with self._tb_lock:
            t_fit = np.asarray(self.tb.imu_to_gps(d), dtype=float)
            if not math.isfinite(self._last_dev):
                return self._after_last(t_fit, batch)
            t_pred = self._last_t + (t_fit - float(self.tb.imu_to_gps(self._last_dev)))
        err = float(t_fit[-1] - t_pred[-1])
        span = float(d[-1] - self._last_dev)
        if abs(err) > STEP_S or span <= 0:
            self._event(Event(float(t_fit[0]), "time_step", f"IMU time mapping stepped by {err * 1e3:.1f} ms", "info"))
            return self._after_last(t_fit, batch)
        c = float(np.clip(err, -SLEW_MAX * span, SLEW_MAX * span))
        return t_pred + c * (d - self._last_dev) / span

    def _flush_imu(self, force: bool = False) -> None:
        """Map each pending batch and carry the real-time state over it; hand the batches to
        the navigator thread (which runs the delayed filter at most every
        ``process_interval_s``; ``force``: run it on what it has now).

        The order is the latency's. The output predictor advances over a batch's samples from
        its own newest state (:meth:`_predict_new`, ≈0.1 ms): that is when a state at those
        samples exists, stamped before the navigator sees them and before anything is written.
        The delayed filter, 0.5 s behind by design, takes everything that came in at most every
        ``process_interval_s`` (50 ms): one ``push`` costs ~2 ms almost whatever its size (its
        stationarity window and Python overhead; offline under load 2.5: 2.1 ms for 8 samples,
        2.5 ms for 32), so one per 50 ms instead of one per read (~170-350 reads/s) leaves the
        CPU to the readers and the predictor."""
        clock = self.clock
        for batch, host_t, arrival_t in self._pending_imu:
            t_begin = clock.now()
            batch.t_s = self._map(batch)
            self._last_dev, self._last_t = float(batch.device_time_s[-1]), float(batch.t_s[-1])
            t_map = clock.now()
            rows = self._predict_new(batch)
            t_rt = clock.now()
            arr = np.atleast_1d(arrival_t)
            # samples held for the GPS lock say nothing about the live latency
            live = arr >= self._lock_host_t
            if live.any():
                self.stats.part_s["map"].append(t_map - t_begin)
                if rows is not None:
                    self.stats.latency_rt_s.extend(t_rt - arr[live])
                    self.stats.part_s["predictor"].append(t_rt - t_map)
            if rows is not None:
                self._rt_rows.append(rows)
            self._newest_t = float(batch.t_s[-1] + self.nav.t_offset)  # (after _predict_new)
            self._nav_job("imu", (batch, host_t, arr[live], rows is not None))
        self._pending_imu.clear()
        if force:
            self._nav_job("flush", None)

    # --- the navigator thread -------------------------------------------------------------
    def _nav_job(self, kind: str, item) -> None:
        """To the navigator thread, in order (run here while it is not running: start, end)."""
        if self._nav_thread.is_alive():
            self._nav_q.put((kind, item))
        else:
            self._nav_do(kind, item)

    def _nav_do(self, kind: str, item) -> None:
        if kind == "imu":
            self._unprocessed.append(item)
            if self.clock.now() - self._last_process >= self.cfg.process_interval_s:
                self._process_nav()
        elif kind == "fix":
            self._process_nav(item)
        elif kind == "flush" and self._unprocessed:
            self._process_nav()

    def _nav_loop(self) -> None:
        """The delayed filter's thread: batches and fixes from the main loop in order; a filter
        run at most every ``process_interval_s`` (and at each fix). Off the main loop, a run
        (1-5 ms) no longer holds up the reads that come in meanwhile: the interpreter hands the
        main loop the GIL within its switch interval (0.5 ms), and the numba kernels release
        it."""
        try:
            while True:
                wait = 0.05
                if self._unprocessed:
                    wait = max(self.cfg.process_interval_s - (self.clock.now() - self._last_process), 0.0)
                try:
                    kind, item = self._nav_q.get(timeout=wait) if wait > 0 else self._nav_q.get_nowait()
                except queue.Empty:
                    kind, item = "flush", None
                if kind == "stop":
                    if self._unprocessed:
                        self._process_nav()
                    return
                self._nav_do(kind, item)
        except BaseException as e:  # the session ends with the error, the log finished
            self.fail(e if isinstance(e, InsError) else InsError(f"navigator thread: {type(e).__name__}: {e}"))

    def _predict_new(self, batch: ImuBatch):
        """The real-time state over a new batch before the navigator has it
        (:func:`ins.predictor.extend`): the samples moved into body axes and navigator time as
        ``Navigator._ingest`` moves clean samples. None — the predictor is then carried by the
        navigator thread's re-check — while it has no state, or when this batch or one since
        the predictor's newest sample holds what ``_ingest`` treats specially (flagged or
        non-finite samples, time not advancing) and the navigator has not had it yet."""
        st, nav = self.pred, self.nav
        # body-frame samples of every batch, chained on the previous batch's last sample (kept
        # ~2 s: what the navigator thread has not had yet), None for a batch _ingest treats
        # specially
        smp = body_samples(batch, nav.t_offset, nav.C_b_imu, self._newest_t) if math.isfinite(self._newest_t) else None
        t_end = float(batch.t_s[-1] + nav.t_offset)
        rec = self._recent
        rec.append((t_end, smp))
        while rec and rec[0][0] < t_end - 2.0:
            rec.popleft()
        with self._pred_lock:
            if not st.valid or smp is None:
                return None
            if st.t_s != self._newest_t:
                # behind (just seeded by the navigator thread, or after a flagged batch it has
                # now had): catch up through the batches since, if they are all clean
                todo = [x for x in rec if x[0] > st.t_s][:-1]
                if not todo or todo[0][1] is None or todo[0][1][1][0] != todo[0][1][0][0] - st.t_s \
                        or any(x[1] is None for x in todo):
                    return None
                for _t, x in todo:
                    t_c, n_c = extend(st, *x, self._coning)
                    self._rt_rows.append((t_c.copy(), n_c.copy()))  # rows /nav/state_rt lacks
                if st.t_s != self._newest_t:
                    return None
            t, noms = extend(st, *smp, self._coning)
            return t.copy(), noms.copy()  # the rows are views into the predictor's history

    def _process_nav(self, fix: GnssFix | None = None):
        """Give the navigator every batch since the last run and run the delayed filter (with
        ``fix`` queued after them), re-check the predictor against the delayed state (re-seed
        after an update), then log the batches and outputs."""
        clock = self.clock
        t_begin = clock.now()
        self._last_process = t_begin
        batches = self._unprocessed
        self._unprocessed = []
        if batches:
            self.nav.ingest_imu(batches[0][0] if len(batches) == 1 else ImuBatch.concat([b[0] for b in batches]))
        out = self.nav.push_fix(fix) if fix is not None else self.nav.process()
        t_nav = clock.now()
        with self._pred_lock:
            rt2_t, rt2_nom = advance_navigator(self.pred, self.nav)
            if len(rt2_t):
                self._rt_rows.append((rt2_t.copy(), rt2_nom.copy()))
        t_rt2 = clock.now()
        # --- the log and the delayed solution's bookkeeping
        live_reads = 0
        for batch, host_t, arr_live, predicted in batches:
            if len(arr_live):
                live_reads += 1
                self.stats.latency_s.extend(t_nav - arr_live)
                if not predicted and self.pred.valid:
                    # the real-time state at these samples came from the re-check
                    self.stats.latency_rt_s.extend(t_rt2 - arr_live)
                    self.stats.rt_from_recheck += len(arr_live)
            h = np.asarray(host_t, dtype=float)
            lv = h >= self._lock_host_t
            if lv.any():
                self._arrivals.append((batch.t_s[lv], h[lv]))
        if batches:
            self._log.put(self.writer.write_imu,
                          batches[0][0] if len(batches) == 1 else ImuBatch.concat([b[0] for b in batches]))
        self._state_latency(out, t_nav)
        self._output(out)
        rr = self._rt_rows
        while rr:
            self._output_rt(*rr.popleft())
        if live_reads:
            t_end = clock.now()
            self.stats.proc_s.append(t_end - t_begin)
            p = self.stats.part_s
            p["navigator"].append(t_nav - t_begin)
            p["recheck"].append(t_rt2 - t_nav)
            p["log"].append(t_end - t_rt2)
            self.stats.process_batches.append(live_reads)
        return out

    def _output_rt(self, t: np.ndarray, noms: np.ndarray) -> None:
        """Predicted rows to /nav/state_rt and the viewer: the first of each 1/output_rate bin
        (as /nav/state's rows are chosen), so both topics have the same rate."""
        if not len(t):
            return
        rate = self.cfg.output_rate_hz
        if rate and rate > 0:
            first, self._rt_last_bin = first_in_bins(t, rate, self._rt_last_bin, eps=1e-9)
            if not first.any():
                return
            t, noms = t[first], noms[first]
        sig = self.pred.sigma.copy()
        self._log.put(self._write_rt, t, noms, sig)
        with self._view_lock:
            self._rt_for_viewer.append((t, noms, sig))

    def _write_rt(self, t: np.ndarray, noms: np.ndarray, sigma: np.ndarray) -> None:
        if hasattr(self.writer, "write_encoded"):
            self.writer.write_encoded(RT_TOPIC, *encode_nav_state(predicted_solution(t, noms, sigma)))

    def _on_fix(self, fix: GnssFix) -> None:  # noqa: C901
        self.stats.fixes += 1
        if fix.usable:
            self.stats.fixes_usable += 1
        self.writer.write_fix(fix)
        with self._view_lock:
            self._fix_for_viewer.append(fix)
        self._last_fix, self._last_fix_host = fix, self.clock.now()
        if math.isfinite(fix.t_s) and math.isfinite(fix.device_time_s):
            with self._tb_lock:
                self.tb.add_fix(fix.t_s, fix.device_time_s)
        if not fix.usable:
            self._event(Event(fix.t_s, "fix_invalid", f"GNSS fix type {fix.fix_type}, valid={fix.valid}, "
                              f"{fix.num_sv} SV: logged, not fused", "debug"))
        # lock on the third fix: the least delayed of three receive times, not whatever delay the
        # first one had (start-up is when a host is busiest)
        if not self._locked and self.tb.gps_locked and self.tb.gnss.n_samples >= 3:
            self._locked = True
            self._lock_host_t = self.clock.now()
            st = self.tb.status()
            self._event(Event(fix.t_s, "time_locked", f"time base on GPS time: host − GPS "
                              f"{st.gnss_offset_s * 1e3:.1f} ms", "info"))
            self._flush_imu()
        if self._locked:
            # IMU samples first, so the navigator has them up to the fix's time
            self._flush_imu()
            # the delayed filter takes the fix (and runs over what is buffered); an update
            # re-seeds the real-time state
            self._nav_job("fix", fix)

    def _state_latency(self, out, done: float) -> None:
        """Arrival of each output row's sample → ``done`` (when the navigator returned that row)."""
        if out is None or not len(out.solution) or not self._arrivals:
            return
        t_gps = np.concatenate([a[0] for a in self._arrivals])
        h = np.concatenate([a[1] for a in self._arrivals])
        t = out.solution.t_s - float(getattr(self.nav, "t_offset", 0.0))
        i = np.clip(np.searchsorted(t_gps, t - 1e-7), 0, len(t_gps) - 1)
        ok = np.abs(t_gps[i] - t) < 1e-6  # the row is one of the recorded live samples
        self.stats.state_latency_s.extend(done - h[i[ok]])
        # keep only what later rows can still refer to (they are at or after this one's time)
        keep = [a for a in self._arrivals if a[0][-1] >= t[-1]]
        self._arrivals = keep

    def _output(self, out) -> None:
        if out is None:
            return
        if len(out.solution):
            # byte-identical to write_nav, ~5x cheaper; in the log thread
            self._log.put(write_solution_fast, self.writer, out.solution)
        if out.innovations:
            self._log.put(self.writer.write_innovations, out.innovations)
        for ev in out.events:
            self._event(ev)

    def _periodic(self) -> None:
        now = self.clock.now()
        if now - self._last_status < 1.0:
            return
        self._last_status = now
        with self._view_lock:
            rt, fx, evs = self._rt_for_viewer, self._fix_for_viewer, self._events_for_viewer
            self._rt_for_viewer, self._fix_for_viewer, self._events_for_viewer = [], [], []
        if self.viewer is not None:
            try:
                # the live pose is the real-time (predicted) state; the delayed solution is the
                # log's /nav/state, and what ins-replay shows
                if rt:
                    self.viewer.log_solution(SolutionBatch.concat([predicted_solution(*r) for r in rt]))
                if fx:
                    self.viewer.log_fixes(fx)
                if evs:
                    self.viewer.log_events(evs)
            except Exception as e:  # a viewer that went away must not stop the recording
                self._event(Event(self.host_to_gps(now), "viewer_error", f"viewer disabled: {e}", "warning"))
                self.viewer = None
        if now - self._last_tb_event >= 10.0 and self._locked:
            self._last_tb_event = now
            st = self.tb.status()
            self.stats.timebase_sigma_s.append(st.sigma_s)
            self._event(Event(self.host_to_gps(now), "timebase",
                              f"bridge→host drift {st.imu_drift_ppm:.2f} ppm, host−GPS {st.gnss_offset_s * 1e3:.2f} ms "
                              f"({st.gnss_drift_ppm:.2f} ppm), IMU→GPS σ {st.sigma_s * 1e3:.3f} ms", "debug"))
        if self.cfg.status:
            print(self.status_line(now), file=self.cfg.status_stream or sys.stdout, flush=True)

    def status_line(self, now: float | None = None) -> str:
        now = self.clock.now() if now is None else now
        el = now - self._t_start
        fx = self._last_fix
        if fx is None or now - self._last_fix_host > 3.0:
            fix_s = "fix none"
        else:
            fix_s = f"fix {'3D' if fx.fix_type >= FIX_3D and fx.valid else 'no'} sv {fx.num_sv:2d} hAcc {fx.h_acc_m:.1f} m"
        # the real-time state (the predictor at the newest sample), else the delayed filter's
        with self._pred_lock:
            s = newest_state(self.pred) if self.pred.valid else None
        if s is None and self.nav is not None:
            s = self.nav.state
        if s is not None:
            v = np.asarray(s.v_ned_mps)
            sig = s.sigma
            nav_s = (f"{float(np.hypot(v[0], v[1])):5.2f} m/s hdg {math.degrees(s.rpy_rad[2]) % 360:5.1f}° "
                     f"σpos {float(np.linalg.norm(sig[0:2])):.2f} m σhdg {math.degrees(sig[8]):.2f}°")
        else:
            nav_s = getattr(self.nav, "phase", "aligning")
        dec = self.imu_reader.decoder.stats
        ports = "".join(f" {p.name} DOWN" for p in (self.imu_state, self.gps_state) if not p.connected)
        tb = self.tb.status()
        tb_s = f"tb ±{tb.sigma_s * 1e3:.2f} ms" if tb.gps_locked and math.isfinite(tb.sigma_s) else "tb unlocked"
        return (f"[{el:6.1f} s] {fix_s} | {nav_s} | imu {self.stats.imu_samples} lost {dec.samples_lost} "
                f"(crc {dec.crc_errors}) flagged {self.stats.imu_flagged} | {tb_s}{ports}")

    def _finish(self) -> None:
        try:
            # everything queued or buffered through the filter and into the log
            self._drain()
            self._flush_imu(force=True)
            for fix in self.gps_reader.assembler.finish():
                self._on_fix(fix)
            # the navigator thread takes what it was given, then ends; from here on one thread
            if self._nav_thread.is_alive():
                self._nav_q.put(("stop", None))
                self._nav_thread.join(timeout=120.0)
            if self._unprocessed:
                self._process_nav()
            if self._locked or self.stats.imu_samples:
                self._output(self.nav.finish())
            dec = self.imu_reader.decoder.stats.as_dict()
            ubx = self.gps_reader.framer.stats.as_dict()
            st = self.tb.status()
            self.writer.write_metadata("live_summary", {
                "imu_samples": self.stats.imu_samples, "imu_flagged": self.stats.imu_flagged,
                "fixes": self.stats.fixes, "fixes_usable": self.stats.fixes_usable,
                "imu_reconnects": self.imu_state.reconnects, "gps_reconnects": self.gps_state.reconnects,
                "imu_decoder": str(dec), "ubx_framer": str(ubx),
                "timebase_sigma_s": st.sigma_s, "timebase_imu_drift_ppm": st.imu_drift_ppm,
                "timebase_host_minus_gps_s": st.gnss_offset_s, "gnss_firmware": self.gps_reader.firmware})
            if self.viewer is not None:
                self._periodic_force()
        finally:
            self._log.close()  # its queue written out first
            self.writer.close()
            if self.viewer is not None:
                try:
                    self.viewer.close()
                except Exception:
                    pass
            if self.cfg.stats_path:
                self._write_stats()

    def _periodic_force(self) -> None:
        self._last_status = -math.inf
        status, self.cfg.status = self.cfg.status, False
        try:
            self._periodic()
        finally:
            self.cfg.status = status

    def summary(self) -> dict:
        lat = np.asarray(self.stats.latency_s, dtype=float)
        proc = np.asarray(self.stats.proc_s, dtype=float)
        dec = self.imu_reader.decoder.stats
        st = self.tb.status()
        return {
            "imu_samples": self.stats.imu_samples, "imu_lost": dec.samples_lost, "imu_crc_errors": dec.crc_errors,
            "imu_flagged": self.stats.imu_flagged, "fixes": self.stats.fixes, "fixes_usable": self.stats.fixes_usable,
            "imu_reconnects": self.imu_state.reconnects, "gps_reconnects": self.gps_state.reconnects,
            "ubx_checksum_errors": self.gps_reader.framer.stats.checksum_errors,
            "latency_p50_ms": float(np.percentile(lat, 50) * 1e3) if len(lat) else math.nan,
            "latency_p99_ms": float(np.percentile(lat, 99) * 1e3) if len(lat) else math.nan,
            "latency_max_ms": float(lat.max() * 1e3) if len(lat) else math.nan,
            "latency_batches": int(len(lat)),
            "proc_p50_ms": float(np.percentile(proc, 50) * 1e3) if len(proc) else math.nan,
            "proc_p99_ms": float(np.percentile(proc, 99) * 1e3) if len(proc) else math.nan,
            "proc_batches": int(len(proc)),
            **_percentiles("state_latency", self.stats.state_latency_s),
            **_percentiles("rt_latency", self.stats.latency_rt_s),
            **_percentiles("queue_wait", self.stats.queue_wait_s),
            **{k: v for name, x in self.stats.part_s.items() for k, v in _percentiles(f"part_{name}", x).items()},
            "predictor_reseeds": self.pred.reseeds, "predictor_advanced_samples": self.pred.advanced,
            "rt_from_recheck_reads": self.stats.rt_from_recheck,
            "log_thread_busy_s": self._log.busy_s,
            "reads_per_filter_run": float(np.mean(self.stats.process_batches)) if self.stats.process_batches else math.nan,
            "samples_per_batch": float(self.stats.imu_samples / max(len(proc), 1)),
            "timebase_sigma_ms": st.sigma_s * 1e3, "timebase_imu_drift_ppm": st.imu_drift_ppm,
            **_percentiles("timebase_sigma", [x for x in self.stats.timebase_sigma_s if math.isfinite(x)]),
            "phase": getattr(self.nav, "phase", ""),
        }

    def _write_stats(self) -> None:
        import json

        with open(self.cfg.stats_path, "w") as f:
            json.dump(self.summary(), f, indent=1)


def _percentiles(name: str, x) -> dict:
    """{name_p50_ms, name_p99_ms, name_max_ms, name_n} of a list of seconds."""
    a = np.asarray(x, dtype=float)
    if not len(a):
        return {f"{name}_p50_ms": math.nan, f"{name}_p99_ms": math.nan, f"{name}_max_ms": math.nan, f"{name}_n": 0}
    return {f"{name}_p50_ms": float(np.percentile(a, 50) * 1e3), f"{name}_p99_ms": float(np.percentile(a, 99) * 1e3),
            f"{name}_max_ms": float(a.max() * 1e3), f"{name}_n": int(len(a))}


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


def warm_up_pipeline(imu_profile, filter_profile, mounting_profile, gnss_profile, hold_s: float = 0.5) -> list[str]:
    """Take every code path a live run meets once, on synthetic data in small pushes.

    Each first call of a numba kernel in a process costs 20-400 ms (cache load, or compilation
    after an edit), and the alignment steps run once per session: measured offline at 819.2
    samples/s they were single 80-480 ms pushes at the first sample, at the end of levelling
    (gyrocompass), at the heading hand-over (first filter and GNSS-update kernels) and at the
    first GNSS rejection (the Python update path). The script, at 100 samples/s whatever the
    live rate (kernels are compiled per argument type, not per rate; 20 s at 819.2/s would take
    4 s here): 6 s at rest (levelling; the gyrocompass is tried), 4 s at 1 m/s² north, 3 s at
    4 m/s (heading from the course over ground, navigating, GNSS updates in the compiled loop,
    one fix 200 m off: NIS gate and the event-by-event path), 4 s braking and 5 s at rest
    (ZUPT), fixes at 5 Hz. Returns the kinds of the events it produced (a test checks that it
    reached each stage).
    """
    from ins.pipeline import Navigator, PipelineConfig

    g = 9.80
    dt = 0.01
    t_rel = np.arange(1, int(22.0 / dt) + 1) * dt
    acc = np.where(t_rel < 6.0, 0.0, np.where(t_rel < 10.0, 1.0, np.where(t_rel < 13.0, 0.0,
                                                                          np.where(t_rel < 17.0, -1.0, 0.0))))
    n = len(t_rel)
    # sensor noise, and road vibration while moving (else the variance test sees rest throughout)
    rng = np.random.default_rng(0)
    moving = ((t_rel >= 6.0) & (t_rel < 17.0))[:, None]
    w = rng.normal(0.0, 1e-4, (n, 3)) + moving * rng.normal(0.0, 0.02, (n, 3))
    f = np.column_stack([acc, np.zeros(n), np.full(n, -g)]) + rng.normal(0.0, 1e-3, (n, 3)) \
        + moving * rng.normal(0.0, 0.3, (n, 3))
    t0 = 1.0e9
    b = ImuBatch(t_s=t0 + t_rel, dt_s=np.full(n, dt), omega_ib_b_rps=w, f_ib_b_mps2=f,
                 flags=np.full(n, 1, dtype=np.uint16))
    v = np.cumsum(acc) * dt
    x = np.cumsum(v) * dt
    lat0, lon, h = 0.9, 0.35, 100.0
    fixes = []
    for tf in np.arange(0.2, 22.0, 0.2):
        i = min(int(round(tf / dt)) - 1, n - 1)
        outlier = 200.0 if abs(tf - 12.0) < 0.01 else 0.0
        fixes.append(GnssFix(t_s=t0 + tf, lat_rad=lat0 + (x[i] + outlier) / 6.37e6, lon_rad=lon, h_m=h,
                             v_ned_mps=np.array([v[i], 0.0, 0.0]), h_acc_m=2.0, v_acc_m=3.0, s_acc_mps=0.2,
                             num_sv=8))
    nav = Navigator(PipelineConfig(imu_profile, filter_profile, mounting_profile, gnss_profile, hold_s=hold_s,
                                   output_rate_hz=10.0))
    k, j = 2, 0  # small pushes, as the reader delivers them
    kinds: list[str] = []
    # the output predictor too: its kernel's first call in a process is a 0.1-5 s compile or
    # cache load, which stalled a live run's main loop for 16 s at the heading hand-over
    pst = PredictorState()
    for i in range(0, n, k):
        kinds += [e.kind for e in nav.push_imu(b[i:i + k]).events]
        rt_t, rt_nom = advance_navigator(pst, nav)
        if len(rt_t):
            encode_nav_state(predicted_solution(rt_t, rt_nom, pst.sigma))
        while j < len(fixes) and fixes[j].t_s <= b.t_s[min(i + k, n) - 1] - 0.05:
            kinds += [e.kind for e in nav.push_fix(fixes[j]).events]
            advance_navigator(pst, nav)
            j += 1
    if pst.valid:  # the live fast path (ins.predictor.extend) on one more sample
        extend(pst, np.array([pst.t_s + dt]), np.array([dt]), np.zeros((1, 3)), np.array([[0.0, 0.0, -g]]), True)
    kinds += [e.kind for e in nav.finish().events]
    if pst.reseeds:
        kinds.append("predictor")
    return kinds
