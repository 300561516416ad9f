"""The update-timing policy, in one place (as KF-GINS keeps its in ``isToUpdate``): at which time
each part of a fix applies, which arrive too late, and what the navigator does when the filter
stops short of a queued measurement."""
from __future__ import annotations

import enum

import numpy as np

from ins.nav import layout as L
from ins.nav.filter import GnssEvents
from ins.nav.queue import POS, VEL, Measurement

#: two times closer than this are the same epoch (s)
SAME_EPOCH_S = 1e-6


class Next(enum.Enum):
    CONTINUE = "continue"  # run the next batch now
    WAIT = "wait"  # the samples up to the next measurement are not here yet
    DROP = "drop"  # the next measurement can never be reached (end of data): drop it


def fix_parts(t_fix: float, has_velocity: bool, use_velocity: bool, velocity_lag_s: float):
    """(time, kind) of what a fix gives: its position at the fix time, its velocity at the fix
    time minus the receiver's velocity lag (a receiver's velocity refers to an earlier instant
    than its position)."""
    parts = [(t_fix, POS)]
    if use_velocity and has_velocity:
        parts.append((t_fix - velocity_lag_s, VEL))
    return parts


def too_late(t_meas: float, t_filter: float) -> bool:
    """A measurement older than the filter's time cannot be applied at its own time."""
    return bool(np.isfinite(t_filter) and t_meas < t_filter - 1e-9)


def next_step(code: int, t_filter: float, t_next: float, final: bool) -> Next:
    """After a batch stopped with ``code`` (``BATCH_*``), the filter at ``t_filter`` and the next
    measurement due at ``t_next``."""
    if code in (L.BATCH_DONE, L.BATCH_REJECTED, L.BATCH_RECOVERED):
        return Next.CONTINUE
    if t_filter >= t_next - SAME_EPOCH_S:
        return Next.CONTINUE  # stopped at the measurement for the caller's event logic
    return Next.DROP if final else Next.WAIT


def gnss_events(meas: list[Measurement], pos_scale: float, rej_since_s: float, reanchor_after_s: float) -> GnssEvents:
    """The kernels' event arrays. A position fix comes with ``force`` once fixes have been gated
    for more than ``reanchor_after_s`` (the filter, not GNSS, is then wrong)."""
    ev = GnssEvents.empty(len(meas))
    for i, m in enumerate(meas):
        ev.t_s[i] = m.t_s
        if m.kind == POS:
            ev.kind[i] = L.EV_POS
            ev.z[i] = (m.fix.lat_rad, m.fix.lon_rad, m.fix.h_m)
            ev.R[i] = m.fix.pos_cov()
            ev.force[i] = np.isfinite(rej_since_s) and m.t_s - rej_since_s > reanchor_after_s
        else:
            ev.kind[i] = L.EV_VEL
            ev.z[i] = m.fix.v_ned_mps
            ev.R[i] = m.fix.vel_cov()
    ev.R[ev.kind == L.EV_POS] *= pos_scale
    return ev
