"""The live session's navigation worker: the delayed filter in its own thread.

Batches and fixes come from the main loop in order; the filter runs at most every
``process_interval_s`` (and at each fix). Off the main loop, a run no longer holds up the reads
that come in meanwhile: the interpreter hands the main loop the GIL within its switch interval
(0.5 ms), and the numba kernels release it. After each run the real-time output is re-checked
against the delayed state, and the batches, solution and predicted rows go to the log thread.
"""
from __future__ import annotations

import math
import queue
import threading
from typing import Callable

import numpy as np

from ins.errors import InsError
from ins.live.priority import lower_this_thread
from ins.log.solution import write_solution_fast
from ins.types import Event, GnssFix, ImuBatch


class NavWorker:
    """The navigator thread and what it owns: the batches the filter has not run on, the
    arrival times of live samples (for the state latency), the filter-run statistics.

    ``time``: the session's :class:`ins.live.timemap.LiveTimeBase` (clock, lock time); ``rt``:
    its :class:`ins.live.realtime.RealTimeOutput`; ``log``: its log thread; ``on_event(Event)``
    and ``fail(exc)``: the session's.
    """

    def __init__(self, nav, process_interval_s: float, time, rt, log, writer, stats,
                 on_event: Callable[[Event], None], fail: Callable[[BaseException], None]) -> None:
        self.nav = nav
        self.process_interval_s = process_interval_s
        self.time = time
        self.rt = rt
        self._log = log
        self.writer = writer
        self.stats = stats
        self._on_event = on_event
        self._fail = fail
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self.thread = threading.Thread(target=self._loop, name="navigator", daemon=True)
        self._unprocessed: list = []  # batches in the navigator's buffer the filter has not run on
        self._last_process = -math.inf
        self._arrivals: list[tuple[np.ndarray, np.ndarray]] = []  # (GPS time, host arrival) of live samples

    def start(self) -> None:
        self.thread.start()

    def job(self, kind: str, item) -> None:
        """To the navigator thread, in order (run here while it is not running: start, end).
        ``imu``: (batch, host times, live arrival times, predicted, arrival of its newest sample on
        GPS time or NaN); ``fix`` (its ``arrival_t_s`` set); ``flush``."""
        if self.thread.is_alive():
            self._q.put((kind, item))
        else:
            self._do(kind, item)

    def stop(self) -> None:
        """The thread takes what it was given, then ends; from here on one thread."""
        if self.thread.is_alive():
            self._q.put(("stop", None))
            self.thread.join(timeout=120.0)
        if self._unprocessed:
            self.process()

    def _do(self, kind: str, item) -> None:
        if kind == "imu":
            self._unprocessed.append(item)
            if self.time.now() - self._last_process >= self.process_interval_s:
                self.process()
        elif kind == "fix":
            self.process(item)
        elif kind == "flush" and self._unprocessed:
            self.process()

    def _loop(self) -> None:
        lower_this_thread()  # the delayed filter yields the CPU to the real-time path
        try:
            while True:
                wait = 0.05
                if self._unprocessed:
                    wait = max(self.process_interval_s - (self.time.now() - self._last_process), 0.0)
                try:
                    kind, item = self._q.get(timeout=wait) if wait > 0 else self._q.get_nowait()
                except queue.Empty:
                    kind, item = "flush", None
                if kind == "stop":
                    if self._unprocessed:
                        self.process()
                    return
                self._do(kind, item)
        except BaseException as e:  # the session ends with the error, the log finished
            self._fail(e if isinstance(e, InsError) else InsError(f"navigator thread: {type(e).__name__}: {e}"))

    def process(self, fix: GnssFix | None = None):
        """Give the navigator every batch since the last run and run the delayed filter (with
        ``fix`` queued after them), re-check the predictor against the delayed state (re-seed
        after an update), then log the batches and outputs."""
        now = self.time.now
        t_begin = now()
        self._last_process = t_begin
        batches = self._unprocessed
        self._unprocessed = []
        if batches:
            known = [b[4] for b in batches if math.isfinite(b[4])]  # NaN: mapped before the GPS lock
            arrived = max(known) if known else math.nan
            self.nav.ingest_imu(batches[0][0] if len(batches) == 1 else ImuBatch.concat([b[0] for b in batches]),
                                arrived)
        out = self.nav.push_fix(fix) if fix is not None else self.nav.process()
        t_nav = now()
        self.rt.recheck()
        t_rt2 = now()
        live_reads = self._account(batches, t_nav, t_rt2)
        if batches:
            self._log.put(self.writer.write_imu,
                          batches[0][0] if len(batches) == 1 else ImuBatch.concat([b[0] for b in batches]))
        self._state_latency(out, t_nav)
        self.output(out)
        self.rt.flush()
        if live_reads:
            t_end = now()
            self.stats.proc_s.append(t_end - t_begin)
            p = self.stats.part_s
            p["navigator"].append(t_nav - t_begin)
            p["recheck"].append(t_rt2 - t_nav)
            p["log"].append(t_end - t_rt2)
            self.stats.process_batches.append(live_reads)
        return out

    def _account(self, batches: list, t_nav: float, t_rt2: float) -> int:
        """Latencies of the live reads in ``batches`` (filter done at ``t_nav``, re-check done
        at ``t_rt2``) and their samples' arrivals for :meth:`_state_latency`; the number of
        live reads."""
        live_reads = 0
        for batch, host_t, arr_live, predicted, _arrived in batches:
            if len(arr_live):
                live_reads += 1
                self.stats.latency_s.extend(t_nav - arr_live)
                if not predicted and self.rt.pred.valid:
                    # the real-time state at these samples came from the re-check
                    self.stats.latency_rt_s.extend(t_rt2 - arr_live)
                    self.stats.rt_from_recheck += len(arr_live)
            h = np.asarray(host_t, dtype=float)
            lv = h >= self.time.lock_host_t
            if lv.any():
                self._arrivals.append((batch.t_s[lv], h[lv]))
        return live_reads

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

    def output(self, out) -> None:
        """A navigator output to the log: solution (the vectorized encoders, byte-identical to
        write_nav, in the log thread), innovations, events."""
        if out is None:
            return
        if len(out.solution):
            self._log.put(write_solution_fast, self.writer, out.solution)
        if out.innovations:
            self._log.put(self.writer.write_innovations, out.innovations)
        for ev in out.events:
            self._on_event(ev)
