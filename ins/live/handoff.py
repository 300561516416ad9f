"""The live session's fixes on their way to the navigator, each with its arrival.

The navigator drops a fix whose arrival is more than ``hold_s`` after its time (ins.nav.timing),
so each fix goes to it, and to the log, with its arrival on GPS time (:meth:`LiveTimeBase.arrival`:
the host time it was posted, through the time map, never before an arrival already handed on).
The log then holds what the decision was made on, and ``ins-replay`` takes the same one. Before
the GPS lock there is no time map: the fixes wait and go at the lock, in the order they came
among the IMU batches waiting with them (docs/live.md).
"""
from __future__ import annotations

import math

from ins.types import GnssFix


class FixHandOff:
    """``time``: the session's :class:`ins.live.timemap.LiveTimeBase`; ``writer``: its log;
    ``worker``: its :class:`ins.live.navworker.NavWorker`."""

    def __init__(self, time, writer, worker) -> None:
        self.time, self.writer, self.worker = time, writer, worker
        # not handed on yet: (fix, host arrival, number of waiting IMU batches that came before it)
        self.pending: list[tuple[GnssFix, float, int]] = []

    def arrived(self, fix: GnssFix, host_t: float, imu_before: int) -> None:
        self.pending.append((fix, host_t, imu_before))

    def hand(self, before: float) -> None:
        """Once on GPS time, the fixes that came before waiting IMU batch ``before`` (∞: all)
        to the log and the navigator, each with its arrival."""
        if not self.time.locked:
            if before == math.inf:  # the IMU went on unlocked: these fixes came before what is left
                self.pending = [(f, h, 0) for f, h, _i in self.pending]
            return
        while self.pending and self.pending[0][2] <= before:
            fix, host_t, _i = self.pending.pop(0)
            fix.arrival_t_s = self.time.arrival(host_t)
            self.writer.write_fix(fix)
            # the delayed filter takes the fix (and runs over what is buffered); an update
            # re-seeds the real-time state
            self.worker.job("fix", fix)

    def log_rest(self) -> None:
        """At the end, fixes never on GPS time: logged (no arrival), not navigated."""
        for fix, _h, _i in self.pending:
            self.writer.write_fix(fix)
        self.pending.clear()
