"""The time-ordered queue of typed measurements waiting for the filter to reach their time
(robot_localization keeps one such queue; ties keep arrival order)."""
from __future__ import annotations

import bisect
from typing import NamedTuple

from ins.types import GnssFix

#: measurement kinds
POS = "pos"  # GNSS position of the fix's antenna, at the fix time
VEL = "vel"  # GNSS velocity, at the fix time minus the receiver's velocity lag


class Measurement(NamedTuple):
    t_s: float  # when it applies (navigator time)
    order: int  # arrival order: ties at one time keep it
    kind: str
    fix: GnssFix


class MeasurementQueue:
    def __init__(self) -> None:
        self._q: list[Measurement] = []
        self._order = 0

    def __len__(self) -> int:
        return len(self._q)

    def __getitem__(self, i: int) -> Measurement:
        return self._q[i]

    def push(self, t_s: float, kind: str, fix: GnssFix) -> None:
        m = Measurement(t_s, self._order, kind, fix)
        if not self._q or t_s >= self._q[-1].t_s:
            self._q.append(m)  # in time order (the usual case): the place insort would find
        else:
            bisect.insort(self._q, m, key=lambda m: (m.t_s, m.order))
        self._order += 1

    def head_t(self, default: float) -> float:
        return self._q[0].t_s if self._q else default

    def pop(self) -> Measurement:
        return self._q.pop(0)

    def drop(self, n: int) -> None:
        del self._q[:n]

    def up_to(self, t_s: float) -> list[Measurement]:
        """The leading measurements due at or before t_s."""
        out = []
        for m in self._q:
            if m.t_s > t_s:
                break
            out.append(m)
        return out
