"""The update-timing policy, in one place (as KF-GINS keeps its in ``isToUpdate``): at which time
each part of a fix applies, which arrive too late, and what the navigator does when the filter
stops short of a queued measurement."""
from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from ins.nav import layout as L
from ins.nav.kernel_args import GnssEvents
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


def reweighted_position_cov(fix, white_sigma_m: float, k: float):
    """(the fix's position covariance with each axis' correlated part multiplied by ``k`` and its
    white part kept, the per-axis factor applied to the variances, the correlated variance per
    axis m²), or None for a non-finite covariance. The white part is ``white_sigma_m``² on the
    horizontal axis with the larger variance, the others (the vertical) in proportion to their
    own variance, never more than the axis' variance; the rest is correlated. The axes are scaled
    by √factor, so the correlations between them stay."""
    R = np.asarray(fix.pos_cov(), dtype=float)
    if not np.all(np.isfinite(R)):
        return None
    var = np.diag(R).copy()
    white = white_sigma_m**2 * var / max(var[0], var[1], 1e-12)
    a = np.where(var > 0, (np.minimum(white, var) + np.maximum(var - white, 0.0) * k) / np.where(var > 0, var, 1.0), 1.0)
    s = np.sqrt(a)
    return R * np.outer(s, s), a, np.maximum(var - white, 0.0)


def correlated_position_error(fix, dt_s: float, tau_s: float, white_sigma_m: float):
    """The fix with its position covariance as a filter that takes fixes as white must see it when
    their error is mostly a first-order Gauss–Markov process (correlation time τ) plus white noise.

    N samples of an AR(1) error with ρ = exp(−Δt/τ) average to a variance ≈ σ²(1+ρ)/(1−ρ)/N
    instead of σ²/N: each fix carries (1−ρ)/(1+ρ) of a white fix's information. So the correlated
    part of each axis' variance (the fix's own minus ``white_sigma_m``², per horizontal axis, and
    scaled with the axis' σ for the vertical) is inflated by (1+ρ)/(1−ρ); the white part stays.
    Averaging over a window shorter than 2τ then never brings σ below the correlated error.
    """
    rho = math.exp(-max(dt_s, 1e-3) / tau_s)
    r = reweighted_position_cov(fix, white_sigma_m, (1.0 + rho) / (1.0 - rho))
    if r is None:
        return fix
    R, a, _ = r
    return dataclasses.replace(fix, pos_cov_ned_m2=R, gate_scale=float(1.0 / np.max(a)))


def too_late(t_meas: float, t_filter: float) -> bool:
    """A measurement older than the filter's time cannot be applied at its own time."""
    return bool(np.isfinite(t_filter) and t_meas < t_filter - 1e-9)


def horizon(t_newest_sample_s: float, t_arrived_s: float, hold_s: float) -> float:
    """How far the filter may run: ``hold_s`` before the newest held sample and, when the
    arrival clock is known (live), before the newest arrival handed to the navigator. Every fix
    then arrives no later than ``hold_s`` after the filter time, so a fix whose latency is at most
    ``hold_s`` is never passed (the bound is the arrival's, not the IMU's: a time base that puts
    samples ahead of their arrival would otherwise run the filter past such a fix)."""
    t = t_newest_sample_s if not math.isfinite(t_arrived_s) else min(t_newest_sample_s, t_arrived_s)
    return t - hold_s


def late_part(kind: str, t_part_s: float, t_arrival_s: float, hold_s: float, t_filter_s: float,
              t_newest_sample_s: float) -> str:
    """Why a fix part (at ``t_part_s``) is not fused, or "" to queue it.

    With an arrival time (live, and the replay of a live log) the decision is the fix's own
    latency, arrival − part time, against ``hold_s``: recorded data alone, so a replay takes the
    decision live took. Without one (imported, simulated), a part the filter has already passed
    is dropped; it came after samples up to the newest one, so that newest sample − its time is
    a lower bound of its latency (above ``hold_s``, since the filter stays ``hold_s`` behind)."""
    if math.isfinite(t_arrival_s):
        lat = t_arrival_s - t_part_s
        if lat > hold_s + SAME_EPOCH_S:
            return f"{kind} of fix {lat:.3f} s late (arrival − its time), above hold_s = {hold_s:g} s: not fused"
        if too_late(t_part_s, t_filter_s):  # arrivals not handed on in order: never in ins-run
            return (f"{kind} of fix {lat:.3f} s late, within hold_s = {hold_s:g} s, but the filter had passed its time "
                    f"by {t_filter_s - t_part_s:.3f} s (data handed on out of arrival order): not fused")
        return ""
    if too_late(t_part_s, t_filter_s):
        return (f"{kind} of fix at least {t_newest_sample_s - t_part_s:.3f} s late (newest IMU sample − its time), "
                f"above hold_s = {hold_s:g} s: not fused")
    return ""


def next_step(code: int, t_filter: float, t_next: float, final: bool) -> Next:
    """After a batch stopped with ``code`` (``BATCH_*``), the filter at ``t_filter`` and the next
    measurement due at ``t_next``."""
    if code in (L.BATCH_DONE, L.BATCH_REJECTED, L.BATCH_RECOVERED):
        return Next.CONTINUE
    if t_filter >= t_next - SAME_EPOCH_S:
        return Next.CONTINUE  # stopped at the measurement for the caller's event logic
    return Next.DROP if final else Next.WAIT


def gnss_events(meas: list[Measurement], pos_scale: float, rej_since_s: float, reanchor_after_s: float,
                vel_var_add_m2ps2: float = 0.0) -> GnssEvents:
    """The kernels' event arrays. A position fix comes with ``force`` once fixes have been gated
    for more than ``reanchor_after_s`` (the filter, not GNSS, is then wrong). A velocity's R
    gets ``vel_var_add_m2ps2`` on its diagonal: the rate noise of the lever-arm term
    (:func:`ins.nav.aids.lever_rate_variance`)."""
    ev = GnssEvents.empty(len(meas))
    for i, m in enumerate(meas):
        ev.t_s[i] = m.t_s
        if m.kind == POS:
            ev.kind[i] = L.EV_POS
            ev.z[i] = (m.fix.lat_rad, m.fix.lon_rad, m.fix.h_m)
            ev.R[i] = m.fix.pos_cov()
            ev.force[i] = np.isfinite(rej_since_s) and m.t_s - rej_since_s > reanchor_after_s
            ev.gate_scale[i] = m.fix.gate_scale
        else:
            ev.kind[i] = L.EV_VEL
            ev.z[i] = m.fix.v_ned_mps
            ev.R[i] = m.fix.vel_cov() + vel_var_add_m2ps2 * np.eye(3)
    ev.R[ev.kind == L.EV_POS] *= pos_scale
    return ev
