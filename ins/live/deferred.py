"""The session's log, created only once both devices have answered.

A start-up that fails (a wrong port, a device that never speaks) must leave no file behind, and
certainly not an emptied one where a recording was. Until :meth:`DeferredLog.open`, every write
waits in memory in its order (a few seconds of frames at most); afterwards the calls go straight
to the :class:`ins.log.LogWriter`.
"""
from __future__ import annotations

import threading
from typing import Callable


class DeferredLog:
    """Stands for a LogWriter made by ``make()`` at :meth:`open`; thread-safe like the writer."""

    def __init__(self, make: Callable[[], object]) -> None:
        self._make = make
        self._w = None
        self._pending: list = []
        self._lock = threading.Lock()

    @property
    def opened(self) -> bool:
        return self._w is not None

    def open(self) -> None:
        """Create the log and write what waited (in order); later calls go to it directly."""
        with self._lock:
            if self._w is not None:
                return
            w = self._make()
            for name, args, kw in self._pending:
                getattr(w, name)(*args, **kw)
            self._pending.clear()
            self._w = w

    def close(self) -> None:
        """Close the log if it was created; what waited without a log is dropped."""
        with self._lock:
            self._pending.clear()
            w = self._w
        if w is not None:
            w.close()

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        w = self.__dict__.get("_w")
        if w is not None:
            return getattr(w, name)

        def call(*args, **kw):
            with self._lock:
                if self._w is None:
                    self._pending.append((name, args, kw))
                    return None
            return getattr(self._w, name)(*args, **kw)

        return call
