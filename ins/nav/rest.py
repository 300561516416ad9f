"""Rest detection and ZUPT arming, in one place.

Two flags per held sample, from one compiled pass of the windowed variance test of
:mod:`ins.stationary` (GLRT-style thresholds from the noise profile, the platform's vibration
allowance): ``still`` at the alignment threshold (``alignment.stationary_threshold_sigma``) and the
stricter ``rest`` at the ZUPT threshold (``zupt.threshold_sigma``). ``rest`` is also broken as soon
as the window-mean specific force or rate leaves the value it had when the rest began
(:func:`rest_reference`): a variance test alone cannot see a smooth start (constant acceleration),
and a ZUPT applied then turns acceleration into tilt. The kernels apply ZUPT/ZARU on ``rest``.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ins.nav.buffer import SampleBuffer
from ins.stationary import VIBRATION_ALLOWANCE, thresholds, window_masks
from ins.types import Event

# rest_reference's state vector
RR_HAVE = 0  # a reference is set
RR_REF = 1  # 6: window-mean specific force (3) and rate (3) at the start of the rest
RR_ARMED = 7  # the rest flag may be set
RR_CAND = 8  # a re-arm candidate is set
RR_CAND_REF = 9  # 6: its window means
RR_CAND_HELD = 15  # how long the candidate has held (s)
N_RR = 16


@njit(nogil=True, cache=True, inline="always")
def _departs(mf, mw, i, st, o, thr_f, thr_w):
    """Row i's window means leave the reference st[o:o+3] (force) / st[o+3:o+6] (rate)."""
    df = math.sqrt((mf[i, 0] - st[o]) ** 2 + (mf[i, 1] - st[o + 1]) ** 2 + (mf[i, 2] - st[o + 2]) ** 2)
    dw = math.sqrt((mw[i, 0] - st[o + 3]) ** 2 + (mw[i, 1] - st[o + 4]) ** 2 + (mw[i, 2] - st[o + 5]) ** 2)
    return df > thr_f or dw > thr_w


@njit(nogil=True, cache=True)
def rest_reference(z, mf, mw, thr_f, thr_w, dt, reset_s, rearm_s, st, off):
    """Break the rest mask z in place where the window-mean specific force (mf) or rate (mw)
    leaves its value at the start of the rest; re-arm it once the means have held steady for
    ``rearm_s`` since the break.

    The break keeps a ZUPT off through a smooth start (constant acceleration does not raise the
    variance). The re-arm is for the other order: a vehicle braking into a stop shows a rest-like
    variance while it still decelerates, the reference is taken there, and without a re-arm the
    whole stop would stay "moving". A re-arm inside a perfectly smooth acceleration held for over
    a second is the variance test's blind spot again: road vibration ends it within the first
    metres, and a GNSS velocity saying "moving" vetoes the ZUPT (``IO_ZUPT_GNSS_T``).
    ``st`` (N_RR, layout ``RR_*``) and ``off`` = [time the test has said moving] carry the state
    across calls."""
    for i in range(z.shape[0]):
        if not z[i]:
            off[0] += dt
            if off[0] > reset_s:
                st[RR_HAVE] = 0.0
                st[RR_CAND] = 0.0
            continue
        off[0] = 0.0
        if st[RR_HAVE] < 0.5:
            st[RR_HAVE] = 1.0
            st[RR_REF:RR_REF + 3] = mf[i]
            st[RR_REF + 3:RR_REF + 6] = mw[i]
            st[RR_ARMED] = 1.0
            st[RR_CAND] = 0.0
        if st[RR_ARMED] > 0.5:
            if _departs(mf, mw, i, st, RR_REF, thr_f, thr_w):
                st[RR_ARMED] = 0.0
                st[RR_CAND] = 0.0
        else:
            if st[RR_CAND] < 0.5 or _departs(mf, mw, i, st, RR_CAND_REF, thr_f, thr_w):
                st[RR_CAND] = 1.0
                st[RR_CAND_REF:RR_CAND_REF + 3] = mf[i]
                st[RR_CAND_REF + 3:RR_CAND_REF + 6] = mw[i]
                st[RR_CAND_HELD] = 0.0
            else:
                st[RR_CAND_HELD] += dt
                if st[RR_CAND_HELD] >= rearm_s:
                    st[RR_REF:RR_REF + 6] = st[RR_CAND_REF:RR_CAND_REF + 6]
                    st[RR_ARMED] = 1.0
                    st[RR_CAND] = 0.0
        z[i] = st[RR_ARMED] > 0.5


@njit(nogil=True, cache=True)
def moving_mean_rows(x, w, lo, hi):
    """(hi−lo, k) mean over a window of w samples centred on rows lo…hi−1 of x (clipped at the
    ends), from a running sum about x[lo] as the window slides: only the rows whose values are new
    are computed."""
    n, k = x.shape
    out = np.empty((max(hi - lo, 0), k))
    if hi <= lo:
        return out
    ref = x[min(lo, n - 1)].copy()
    s = np.zeros(k)
    a = b = min(max(lo - w // 2, 0), n)
    for i in range(lo, hi):
        na = min(max(i - w // 2, 0), n)
        nb = min(max(i - w // 2 + w, 0), n)
        while b < nb:
            for c in range(k):
                s[c] += x[b, c] - ref[c]
            b += 1
        while a < na:
            for c in range(k):
                s[c] -= x[a, c] - ref[c]
            a += 1
        for c in range(k):
            out[i - lo, c] = s[c] / (b - a) + ref[c]
    return out


def held_runs(z: np.ndarray, dt_s: float, min_s: float, carry_s: float):
    """(z where its run of True has lasted ≥ min_s, the run carried out): ``carry_s`` is the run
    that ended the previous call (s), samples ``dt_s`` apart."""
    k = np.arange(len(z))
    last_false = np.maximum.accumulate(np.where(~z, k, -1)) if len(z) else k
    run_s = (k - last_false) * dt_s + np.where(last_false < 0, carry_s, 0.0)
    out = z & (run_s >= min_s - 1e-9)
    return out, (float(run_s[-1]) if len(z) and z[-1] else 0.0)


class RestDetector:
    """Fills the buffer's ``rest``/``still`` flags as their detector windows complete."""

    #: the ZUPT's rest reference is forgotten after the detector says "moving" this long (s)
    REST_RESET_S = 1.0
    #: a broken rest is re-armed once the window means have held steady this long (s)
    REST_REARM_S = 1.0

    def __init__(self, noise, fp, platform: str) -> None:
        self.noise = noise
        self.window_s = float(fp.si("zupt.window_s", 0.5))
        self.zupt_sigma = float(fp.get("zupt.threshold_sigma", 3.0))
        self.align_sigma = float(fp.get("alignment.stationary_threshold_sigma", 5.0))
        self.zupt_on = bool(fp.get("zupt.enabled", True))
        self.vib = VIBRATION_ALLOWANCE.get(platform, (0.0, 0.0))
        #: a rest flag needs this long a run of rest (a one-sample "rest" while braking is the
        #: variance test flickering); one detector window by default
        self.min_rest_s = float(fp.si("zupt.min_rest_s", self.window_s))
        self._run_s = 0.0  # the rest run carried into the next call (s)
        self._st = np.zeros(N_RR)
        self._off = np.array([math.inf])
        self._thr_key = None
        self._thr = ()

    def _thresholds(self, med: float, wz: int):
        # the thresholds depend only on the rate and window: computed once per (rate, window)
        if self._thr_key != (med, wz):
            self._thr_key = (med, wz)
            self._thr = (thresholds(self.noise, 1.0 / med, wz, self.zupt_sigma, self.vib[0], self.vib[1])
                         + thresholds(self.noise, 1.0 / med, wz, self.align_sigma, self.vib[0], self.vib[1]))
        return self._thr

    def update(self, buf: SampleBuffer, final: bool) -> None:
        """Flags for the held samples whose centred window is complete (all of them if final)."""
        n = len(buf)
        if buf.n_ready >= n:
            return
        limit = buf.t[-1] - (0.0 if final else 0.5 * self.window_s)
        upto = n if final else int(np.searchsorted(buf.t, limit, side="right"))
        if upto <= buf.n_ready:
            return
        med = buf.median_dt()
        hw, hf = buf.history(int(self.window_s / med) + 4)
        # only the rows whose windows reach the new ones: [n_ready, upto) and one window either side
        wz = max(int(round(self.window_s / med)), 10)  # the detector's window (ins.stationary)
        pad = wz + 4
        lo, hi = max(buf.n_ready - pad, 0), min(upto + pad, n)
        if lo == 0:
            W, Fb, h = np.vstack([hw, buf.w[:hi]]), np.vstack([hf, buf.f[:hi]]), len(hw)
        else:
            W, Fb, h = buf.w[lo:hi], buf.f[lo:hi], -lo
        i0, i1 = h + buf.n_ready, h + upto
        mz = np.empty(i1 - i0, dtype=np.bool_)
        ma = np.empty(i1 - i0, dtype=np.bool_)
        window_masks(W, Fb, wz, *self._thresholds(med, wz), i0, i1, mz, ma)
        buf.still[buf.n_ready:upto] = ma
        if self.zupt_on:
            buf.rest[buf.n_ready:upto] = self._referenced(W, Fb, mz, med, i0, i1)
        buf.n_ready = upto

    def _referenced(self, W, Fb, mz, med, i0, i1):
        wn = max(int(round(self.window_s / med)), 3)
        mw = moving_mean_rows(W, wn, i0, i1)
        mf = moving_mean_rows(Fb, wn, i0, i1)
        z = mz.copy()
        T = wn * med
        thr_f = 5.0 * float(np.max(self.noise.accel_vrw_mps_sqrt_s)) / math.sqrt(T) + 0.02
        thr_w = 5.0 * float(np.max(self.noise.gyro_arw_rad_sqrt_s)) / math.sqrt(T) + math.radians(0.05)
        # the reference survives flickers of the variance test: it is reset only after the test
        # has said "moving" for REST_RESET_S without a break
        rest_reference(z, mf, mw, thr_f, thr_w, med, self.REST_RESET_S, self.REST_REARM_S, self._st, self._off)
        z, self._run_s = held_runs(z, med, self.min_rest_s, self._run_s)
        return z


class RestAnnouncer:
    """ZUPT on/off events for rest stretches of at least one detector window.

    The variance test flickers for a sample or two at speed (a smooth stretch of road), where the
    kernel's speed guard keeps the update off anyway: a stretch is announced once it has lasted
    ``zupt.window_s`` (stamped at its start), and its end only if it was announced.
    """

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self._t0: float | None = None
        self._on = False
        self._in = False

    def edges(self, rest: np.ndarray, t: np.ndarray) -> list[Event]:
        ev: list[Event] = []
        if not len(rest) or not (self._in or rest.any()):
            return ev
        edges = np.diff(np.r_[self._in, rest].astype(np.int8))
        for i in np.nonzero(edges)[0]:
            if edges[i] > 0:
                self._t0, self._on = float(t[i]), False
            else:
                self._announce_if_long(t[i], ev)
                if self._on:
                    ev.append(Event(float(t[i]), "zupt", "moving: zero-velocity updates off", "debug"))
                self._t0, self._on = None, False
        if rest[-1]:
            self._announce_if_long(t[len(rest) - 1], ev)
        self._in = bool(rest[-1])
        return ev

    def _announce_if_long(self, t_now, ev) -> None:
        if not self._on and self._t0 is not None and t_now - self._t0 >= self.window_s:
            ev.append(Event(self._t0, "zupt", "at rest: zero-velocity updates on", "debug"))
            self._on = True
