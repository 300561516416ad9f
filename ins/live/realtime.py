"""The live session's real-time output: the output predictor over each new batch (the
real-time state, /nav/state_rt), its re-check against the delayed filter, and the viewer feed.

The main loop carries the predictor over each batch before the navigator has it
(:meth:`RealTimeOutput.predict_new`); the navigator thread re-checks it after each run of the
delayed filter (:meth:`RealTimeOutput.recheck`, a re-seed after an update) and writes the rows
(:meth:`RealTimeOutput.flush`). Both threads add rows and viewer items, hence the locks.
"""
from __future__ import annotations

import math
import threading
from collections import deque

import numpy as np

from ins import eskf
from ins.log.solution import encode_nav_state, first_in_bins
from ins.predictor import TOPIC as RT_TOPIC
from ins.predictor import PredictorState, advance_navigator, body_samples, extend, newest_state
from ins.predictor import solution as predicted_solution
from ins.types import Event, GnssFix, ImuBatch, SolutionBatch


class RealTimeOutput:
    """Predictor state, the predicted rows not yet logged, and what the viewer has not shown.

    ``nav``: the navigator (its ``t_offset``, ``C_b_imu``, ``par``); ``log``: the session's log
    thread (``put(fn, *args)``); ``writer``: the log; ``viewer``: a RerunSink or None.
    """

    def __init__(self, nav, output_rate_hz: float, log, writer, viewer=None) -> None:
        self.nav = nav
        self.output_rate_hz = output_rate_hz
        self._log = log
        self.writer = writer
        self.viewer = viewer
        self.pred = PredictorState()
        self.lock = threading.Lock()  # the predictor: main loop (fast path) and navigator thread
        self._last_bin = -math.inf
        self.rows: deque = deque()  # predicted rows not yet logged (both threads add)
        self.newest_t = math.nan  # navigator time of the newest sample the main loop has seen
        self._recent: deque = deque()  # (end time, body samples or None) of the last ~2 s of batches
        par = getattr(nav, "par", None)
        self._coning = bool(par[eskf.P_CONING] > 0.5) if par is not None else True
        self._view_lock = threading.Lock()  # the viewer's lists: both threads add
        self._rt_for_viewer: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (t, noms, σ)
        self._fix_for_viewer: list[GnssFix] = []
        self._events_for_viewer: list[Event] = []

    # --- the main loop's fast path ---------------------------------------------------------
    def predict_new(self, batch: ImuBatch):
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
        smp = body_samples(batch, nav.t_offset, nav.C_b_imu, self.newest_t) if math.isfinite(self.newest_t) else None
        t_end = float(batch.t_s[-1] + nav.t_offset)
        rec = self._recent
        rec.append((t_end, smp))
        while rec and rec[0][0] < t_end - 2.0:
            rec.popleft()
        with self.lock:
            if not st.valid or smp is None:
                return None
            if st.t_s != self.newest_t:
                # behind (just seeded by the navigator thread, or after a flagged batch it has
                # now had): catch up through the batches since, if they are all clean
                todo = [x for x in rec if x[0] > st.t_s][:-1]
                if not todo or todo[0][1] is None or todo[0][1][1][0] != todo[0][1][0][0] - st.t_s \
                        or any(x[1] is None for x in todo):
                    return None
                for _t, x in todo:
                    t_c, n_c = extend(st, *x, self._coning)
                    self.rows.append((t_c.copy(), n_c.copy()))  # rows /nav/state_rt lacks
                if st.t_s != self.newest_t:
                    return None
            t, noms = extend(st, *smp, self._coning)
            return t.copy(), noms.copy()  # the rows are views into the predictor's history

    def seen(self, batch: ImuBatch, rows) -> None:
        """After :meth:`predict_new`: keep its rows for the log, and the batch's end as the
        newest sample the main loop has seen."""
        if rows is not None:
            self.rows.append(rows)
        self.newest_t = float(batch.t_s[-1] + self.nav.t_offset)

    def newest_state(self):
        """The predictor's state at the newest sample, None while it has none."""
        with self.lock:
            return newest_state(self.pred) if self.pred.valid else None

    # --- the navigator thread --------------------------------------------------------------
    def recheck(self) -> None:
        """Carry the predictor from the delayed filter's new state (a re-seed after an update)."""
        with self.lock:
            t, nom = advance_navigator(self.pred, self.nav)
            if len(t):
                self.rows.append((t.copy(), nom.copy()))

    def flush(self) -> None:
        """Every predicted row not yet written to /nav/state_rt and the viewer."""
        rr = self.rows
        while rr:
            self._output(*rr.popleft())

    def _output(self, t: np.ndarray, noms: np.ndarray) -> None:
        """Predicted rows to /nav/state_rt and the viewer: the first of each 1/output_rate bin
        (as /nav/state's rows are chosen), so both topics have the same rate."""
        if not len(t):
            return
        F = getattr(self.nav, "filter", None)
        if F is not None:
            t = F.gps_time(t)  # as /nav/state's rows: plus the time offset an augmented filter learnt
        rate = self.output_rate_hz
        if rate and rate > 0:
            first, self._last_bin = first_in_bins(t, rate, self._last_bin, eps=1e-9)
            if not first.any():
                return
            t, noms = t[first], noms[first]
        sig = self.pred.sigma.copy()
        self._log.put(self._write, t, noms, sig)
        with self._view_lock:
            self._rt_for_viewer.append((t, noms, sig))

    def _write(self, t: np.ndarray, noms: np.ndarray, sigma: np.ndarray) -> None:
        if hasattr(self.writer, "write_encoded"):
            self.writer.write_encoded(RT_TOPIC, *encode_nav_state(predicted_solution(t, noms, sigma)))

    # --- the viewer feed -------------------------------------------------------------------
    def add_fix(self, fix: GnssFix) -> None:
        with self._view_lock:
            self._fix_for_viewer.append(fix)

    def add_event(self, ev: Event) -> None:
        with self._view_lock:
            self._events_for_viewer.append(ev)

    def feed_viewer(self) -> str:
        """Show what came since the last call; "" or, when the viewer failed (it is then
        dropped: a viewer that went away must not stop the recording), the error's text."""
        with self._view_lock:
            rt, fx, evs = self._rt_for_viewer, self._fix_for_viewer, self._events_for_viewer
            self._rt_for_viewer, self._fix_for_viewer, self._events_for_viewer = [], [], []
        if self.viewer is None:
            return ""
        try:
            # the live pose is the real-time (predicted) state; the delayed solution is the
            # log's /nav/state, and what ins-replay shows
            if rt:
                self.viewer.log_solution(SolutionBatch.concat([predicted_solution(*r) for r in rt]))
            if fx:
                self.viewer.log_fixes(fx)
            if evs:
                self.viewer.log_events(evs)
        except Exception as e:
            self.viewer = None
            return str(e)
        return ""
