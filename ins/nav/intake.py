"""IMU intake: raw batches in the IMU's own axes and clock → body-frame samples the filter may use.

Samples are moved onto GPS time (the mounting's ``imu_time_offset_s``) and into body FRD axes
(``C_b_imu``). Samples that must not be fused (flags, NaN) are bridged by holding the last good rate
over their interval; samples that carry no time (repeated or backward stamps) are dropped; each
with an event. A gap longer than a few sample intervals is announced.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ins.types import Event, ImuBatch


@dataclass
class IntakeState:
    """What intake carries from one batch to the next."""
    last_t: float = -math.inf  # last accepted sample time (navigator clock)
    last_good_w: np.ndarray | None = None
    last_good_f: np.ndarray | None = None
    events: list[Event] = field(default_factory=list)

    def event(self, t, kind, text, level="info") -> None:
        self.events.append(Event(float(t), kind, text, level))


def _drop_timeless(st: IntakeState, t: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Keep-mask of samples whose time advances; ``dt`` recomputed in place from the kept stamps
    (the source's dt may span dropped samples)."""
    last = st.last_t
    tt = np.where(np.isfinite(t), t, -math.inf)
    run_max = np.maximum.accumulate(np.r_[last, tt])[:-1]
    back = ~(tt > run_max)
    keep = ~back
    if back.any():
        k = np.nonzero(back)[0]
        st.event(t[k[0]] if np.isfinite(t[k[0]]) else last, "imu_bad",
                 f"{len(k)} IMU sample(s) with repeated or backward time dropped", "warning")
    tk = t[keep]
    if len(tk):
        prev = np.r_[last, tk[:-1]]
        dtk = tk - prev
        first_dt = dt[keep][0] if not np.isfinite(last) else dtk[0]
        dtk[0] = first_dt if np.isfinite(first_dt) and first_dt > 0 else (np.median(dtk[1:]) if len(dtk) > 1 else 0.01)
        dt[keep] = dtk
    return keep


def _bridge_unusable(st: IntakeState, t, dt, w, f, usable) -> None:
    """In place: unusable samples take the last good rate over their interval (none yet: the
    interval is skipped)."""
    bad = np.nonzero(~usable)[0]
    good_idx = np.maximum.accumulate(np.where(usable, np.arange(len(t)), -1))
    for i in bad:
        j = good_idx[i]
        if j >= 0:
            w[i], f[i] = w[j], f[j]
        elif st.last_good_w is not None:
            w[i], f[i] = st.last_good_w, st.last_good_f
        else:
            w[i], f[i] = 0.0, 0.0
            dt[i] = 0.0
    st.event(t[bad[0]], "imu_bad", f"{len(bad)} IMU sample(s) flagged or non-finite: not fused, "
             "last good rate held over their interval", "warning")


def body_samples(st: IntakeState, b: ImuBatch, C_b_imu: np.ndarray, t_offset_s: float):
    """(t, dt, ω_ib^b, f_ib^b) of one batch in navigator time and body axes, or None if nothing is
    left; events go to ``st.events``."""
    if len(b) == 0:
        return None
    t = b.t_s + t_offset_s
    dt = b.dt_s.astype(float).copy()
    w = b.omega_ib_b_rps @ C_b_imu.T
    f = b.f_ib_b_mps2 @ C_b_imu.T
    usable = b.usable & np.all(np.isfinite(w), 1) & np.all(np.isfinite(f), 1)
    keep = _drop_timeless(st, t, dt)
    t, dt, w, f, usable = t[keep], dt[keep], w[keep], f[keep], usable[keep]
    if len(t) == 0:
        return None
    if not usable.all():
        _bridge_unusable(st, t, dt, w, f, usable)
    if usable.any():
        j = np.nonzero(usable)[0][-1]
        st.last_good_w, st.last_good_f = w[j].copy(), f[j].copy()
    med = np.median(dt[dt > 0]) if np.any(dt > 0) else 0.01
    gaps = np.nonzero(dt > max(5.0 * med, 0.05))[0]
    for i in gaps[:20]:
        st.event(t[i] - dt[i], "imu_gap", f"IMU gap of {dt[i]:.3f} s (nominal {med * 1e3:.1f} ms): "
                 "propagated on the held rate", "warning")
    st.last_t = float(t[-1])
    return t, dt, w, f
