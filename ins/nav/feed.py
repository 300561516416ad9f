"""Two complete streams (IMU, fixes) through one :class:`~ins.nav.navigator.Navigator`, time-merged
exactly as live pushes would: replay and drills use this, live pushes as data arrives.

A replay is a :class:`Feed` (where the merge has got to) moved on by :func:`advance` and closed
by :func:`conclude`; :func:`run` does all three. A feed can stop at a time and go on later, and
:func:`branch` continues a copy of it on other streams from the point it stopped (a drill: one
pass with GNSS, each window branched off it where its first withheld fix would be queued).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from ins.nav.navigator import Navigator, PipelineConfig, PipelineOutput
from ins.nav.withhold import window_events, withhold
from ins.types import GnssFix, ImuBatch, SolutionBatch

#: IMU pushed in chunks of about this span (s)
CHUNK_S = 10.0


def merge(outs: list[PipelineOutput]) -> PipelineOutput:
    return PipelineOutput(SolutionBatch.concat([o.solution for o in outs]),
                          [i for o in outs for i in o.innovations],
                          sorted([e for o in outs for e in o.events], key=lambda e: e.t_s),
                          next((o.installation for o in reversed(outs) if o.installation is not None), None))


@dataclass
class Feed:
    """A merge in progress: ``fixes[:j]`` are queued, ``imu[i0:]`` not pushed yet; the chunks start
    at fixed samples (from ``imu[0]``, every :data:`CHUNK_S`), so a stopped feed goes on exactly
    as if it had never stopped."""

    nav: Navigator
    imu: ImuBatch
    fixes: list[GnssFix]  # time-sorted: what this run hands the navigator
    ft: np.ndarray  # their times on the IMU clock (the navigator shifts IMU time by the mounting offset)
    i0: int = 0
    j: int = 0
    outs: list[PipelineOutput] = field(default_factory=list)


def begin(cfg: PipelineConfig, imu: ImuBatch, fixes: list[GnssFix], navigator: Navigator | None = None) -> Feed:
    """A feed at the start of both streams; the fixes of ``cfg.withheld`` windows are left out."""
    nav = navigator if navigator is not None else Navigator(cfg)
    fx = sorted(withhold(fixes, cfg.withheld), key=lambda f: f.t_s)
    return Feed(nav, imu, fx, np.array([f.t_s for f in fx]) - nav.t_offset)


def _chunk_end(fd: Feed) -> int:
    t = fd.imu.t_s
    return max(int(np.searchsorted(t, t[fd.i0] + CHUNK_S, side="right")), fd.i0 + 1)


def advance(fd: Feed, stop_fix_s: float = math.inf, stop_sample: int | None = None, progress=None) -> bool:
    """Push IMU chunks (each after the fixes whose time falls in it) until the IMU ends, or until
    the next fix to queue has ``t_s ≥ stop_fix_s`` (GPS s; it is not queued), or until the next
    chunk would push a sample at or beyond index ``stop_sample``. True when it stopped early.
    ``progress(n)`` (optional) gets the number of IMU samples of each push."""
    n = len(fd.imu)
    while fd.i0 < n:
        i1 = _chunk_end(fd)
        if stop_sample is not None and i1 > stop_sample:
            return True
        t_last = fd.imu.t_s[i1 - 1]
        while fd.j < len(fd.fixes) and fd.ft[fd.j] <= t_last:
            if fd.fixes[fd.j].t_s >= stop_fix_s:
                return True
            fd.nav.queue_fix_lazy(fd.fixes[fd.j])  # its output comes with the next push's
            fd.j += 1
        fd.outs.append(fd.nav.push_imu(fd.imu[fd.i0:i1]))
        if progress is not None:
            progress(i1 - fd.i0)
        fd.i0 = i1
    return False


def conclude(fd: Feed, withheld=()) -> PipelineOutput:
    """Push the fixes after the last IMU sample, finish, and merge every output; the events mark
    the ``withheld`` windows the run reached."""
    while fd.j < len(fd.fixes):
        fd.outs.append(fd.nav.push_fix(fd.fixes[fd.j]))
        fd.j += 1
    fd.outs.append(fd.nav.finish())
    out = merge(fd.outs)
    if withheld:
        t_end = fd.nav.t if math.isfinite(fd.nav.t) else -math.inf
        out.events = sorted(out.events + window_events(out.solution, withheld, t_end), key=lambda e: e.t_s)
    return out


def _last_time(o: PipelineOutput) -> float:
    ts = [float(o.solution.t_s[-1])] if len(o.solution) else []
    return max(ts + [e.t_s for e in o.events] + [i.t_s for i in o.innovations], default=-math.inf)


def recent(outs: list[PipelineOutput], keep_from_s: float) -> list[PipelineOutput]:
    """The outputs holding anything (solution, event, innovation) at or after ``keep_from_s``."""
    return [o for o in outs if _last_time(o) >= keep_from_s]


def branch(fd: Feed, imu: ImuBatch, fixes: list[GnssFix], keep_from_s: float = -math.inf) -> Feed:
    """A copy of a stopped feed that goes on with other streams: ``imu`` must begin as ``fd.imu``
    up to ``fd.i0`` and ``fixes`` (time-sorted) begin with ``fd.fixes[:fd.j]``. The navigator is
    deep-copied (nominal state, P, held samples, queues, rest detector); the outputs so far are
    shared, less those holding nothing at or after ``keep_from_s`` (GPS s), so that many branches
    of a long feed do not each carry its whole history."""
    memo = {id(fd.nav.cfg): fd.nav.cfg}  # the configuration is read, never changed
    nav = copy.deepcopy(fd.nav, memo)
    outs = recent(fd.outs, keep_from_s)
    return Feed(nav, imu, fixes, np.array([f.t_s for f in fixes]) - nav.t_offset, fd.i0, fd.j, outs)


def run(cfg: PipelineConfig, imu: ImuBatch, fixes: list[GnssFix], progress=None, _navigator=None) -> PipelineOutput:
    """Replay two complete streams; ``progress(n)`` (optional) is called with the number of IMU
    samples after each push. The fixes of ``cfg.withheld`` windows are withheld (a drill).

    Each fix is pushed before the IMU samples that follow its time (what a receiver with less
    latency than ``cfg.hold_s`` produces live), IMU in chunks between fixes. So no fix is ever
    passed by the filter here; a fix with a recorded arrival (a live log) more than ``hold_s``
    after its time is dropped by the navigator's latency rule, as live dropped it.
    """
    fd = begin(cfg, imu, fixes, _navigator)
    advance(fd, progress=progress)
    return conclude(fd, cfg.withheld)
