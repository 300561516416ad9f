"""Two complete streams (IMU, fixes) through one :class:`~ins.nav.navigator.Navigator`, time-merged
exactly as live pushes would: replay and drills use this, live pushes as data arrives."""
from __future__ import annotations

import math

import numpy as np

from ins.nav.navigator import Navigator, PipelineConfig, PipelineOutput
from ins.nav.withhold import window_events, withhold
from ins.types import GnssFix, ImuBatch, SolutionBatch

#: IMU pushed in chunks of about this span (s)
CHUNK_S = 10.0


def merge(outs: list[PipelineOutput]) -> PipelineOutput:
    return PipelineOutput(SolutionBatch.concat([o.solution for o in outs]),
                          [i for o in outs for i in o.innovations],
                          sorted([e for o in outs for e in o.events], key=lambda e: e.t_s))


def run(cfg: PipelineConfig, imu: ImuBatch, fixes: list[GnssFix], progress=None, _navigator=None) -> PipelineOutput:
    """Replay two complete streams; ``progress(n)`` (optional) is called with the number of IMU
    samples after each push. The fixes of ``cfg.withheld`` windows are withheld (a drill).

    Each fix is pushed before the IMU samples that follow its time (what a receiver with less
    latency than ``cfg.hold_s`` produces live), IMU in chunks between fixes.
    """
    nav = _navigator if _navigator is not None else Navigator(cfg)
    outs = []
    t_imu = imu.t_s
    fx = sorted(withhold(fixes, cfg.withheld), key=lambda f: f.t_s)
    # fix times on the IMU's clock (the navigator shifts IMU time by the mounting offset)
    ft = np.array([f.t_s for f in fx]) - nav.t_offset
    n = len(imu)
    j = 0
    i0 = 0
    while i0 < n:
        i1 = max(int(np.searchsorted(t_imu, t_imu[i0] + CHUNK_S, side="right")), i0 + 1)
        t_last = t_imu[i1 - 1]
        while j < len(fx) and ft[j] <= t_last:
            nav.queue_fix_lazy(fx[j])  # its output comes with the next push's
            j += 1
        outs.append(nav.push_imu(imu[i0:i1]))
        if progress is not None:
            progress(i1 - i0)
        i0 = i1
    while j < len(fx):
        outs.append(nav.push_fix(fx[j]))
        j += 1
    outs.append(nav.finish())
    out = merge(outs)
    if cfg.withheld:
        t_end = nav.t if math.isfinite(nav.t) else -math.inf
        out.events = sorted(out.events + window_events(out.solution, cfg.withheld, t_end), key=lambda e: e.t_s)
    return out
