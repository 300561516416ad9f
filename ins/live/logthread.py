"""The live session's log thread: bulk topics written in order, off the real-time path."""
from __future__ import annotations

import queue
import threading
import time

from ins.errors import InsError
from ins.live.priority import lower_this_thread


class _LogThread(threading.Thread):
    """Writes the main loop's bulk topics (/imu, /nav/state, /nav/state_rt, innovations) in
    order, off the real-time path: encoding them on the main loop held up every read arriving
    meanwhile (docs/live.md has the cost). Here, the interpreter hands the main loop the GIL
    within its switch interval instead. Jobs run in the order given; before the thread starts
    (and after it ends) they run at once."""

    def __init__(self, live) -> None:  # live: the LiveSession (its fail())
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
        lower_this_thread()  # writing can wait; the readers and the predictor cannot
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
