"""IMU intake: raw batches in the IMU's own axes and clock → body-frame samples the filter may use.

Samples are moved onto GPS time (the mounting's ``imu_time_offset_s``) and into body FRD axes
(``C_b_imu``). Samples that must not be fused (flags, NaN) are left out, the next good sample's
interval spanning them; samples that carry no time (repeated or backward stamps) are dropped; each
with an event. A gap longer than a few nominal sample intervals (:class:`ins.nav.gap.GapModel`)
is announced with what the filter does over it: the first sample after it keeps the whole gap as
its interval, and the kernels propagate across it on the interpolated rates and inflate P
(:mod:`ins.nav.gap`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ins.nav.gap import GapModel, gap_sigmas
from ins.types import Event, ImuBatch

#: a batch with at least this many intervals sets the nominal interval (its median); a smaller
#: one (a live batch of a sample or two, which may be the gap itself) keeps the last
NOMINAL_MIN_SAMPLES = 5


@dataclass
class IntakeState:
    """What intake carries from one batch to the next."""
    last_t: float = -math.inf  # last accepted sample time (navigator clock)
    events: list[Event] = field(default_factory=list)
    gap: GapModel = field(default_factory=GapModel)
    nominal_dt_s: float = math.nan  # the stream's nominal sample interval (s)

    def gap_threshold_s(self) -> float:
        """The shortest interval that is a gap (s; 0, no gap handling, until the nominal interval
        is known)."""
        return self.gap.threshold_s(self.nominal_dt_s) if math.isfinite(self.nominal_dt_s) else 0.0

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


def _unusable_out(st: IntakeState, t: np.ndarray, dt: np.ndarray, usable: np.ndarray) -> np.ndarray:
    """Keep-mask without the unusable samples (flagged or non-finite: no measurement). The next
    kept sample's interval spans them (``dt`` in place; at a batch's end the next batch's first
    sample does, intake's last time staying before them), so the filter integrates that sample's
    rates over a few lost intervals, and crosses a run longer than a gap as a gap (interpolated
    rates, P grown), whatever batches the run came in."""
    bad = np.r_[False, ~usable, False].astype(np.int8)
    starts, ends = np.flatnonzero(np.diff(bad) == 1), np.flatnonzero(np.diff(bad) == -1)
    spans = t[ends - 1] - (t[starts] - dt[starts])  # each run i..j-1, from its first sample's start
    nxt = ends < len(t)
    dt[ends[nxt]] += spans[nxt]
    n = int((~usable).sum())
    thr = st.gap_threshold_s()
    how = "crossed as an IMU gap" if thr > 0.0 and spans.max() > thr else "the next good sample's rates span them"
    st.event(t[starts[0]] - dt[starts[0]], "imu_bad", f"{n} IMU sample(s) flagged or non-finite: not fused, {how}",
             "warning")
    return usable.copy()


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
    if len(t) and not usable.all():
        keep = _unusable_out(st, t, dt, usable)
        t, dt, w, f, usable = t[keep], dt[keep], w[keep], f[keep], usable[keep]
    if len(t) == 0:
        return None
    _announce_gaps(st, t, dt)
    st.last_t = float(t[-1])
    return t, dt, w, f


def _announce_gaps(st: IntakeState, t: np.ndarray, dt: np.ndarray) -> None:
    """Update the nominal interval and announce the gaps of one batch with the σ the filter adds."""
    pos = dt[dt > 0]
    if len(pos) >= NOMINAL_MIN_SAMPLES or (not math.isfinite(st.nominal_dt_s) and len(pos)):
        st.nominal_dt_s = float(np.median(pos))
    gaps = np.nonzero(dt > st.gap_threshold_s())[0] if st.gap_threshold_s() > 0 else []
    for i in gaps[:20]:
        sp, sv, sa = gap_sigmas(st.gap, float(dt[i]))
        st.event(t[i] - dt[i], "imu_gap", f"IMU gap of {dt[i]:.3f} s (nominal {st.nominal_dt_s * 1e3:.1f} ms): "
                 "propagated on the rates interpolated across it; covariance inflated by σ "
                 f"{sp:.2f} m position, {sv:.2f} m/s velocity per horizontal axis, "
                 f"{math.degrees(sa):.1f}° attitude", "warning")
