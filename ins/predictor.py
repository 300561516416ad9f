"""Output predictor: the real-time state at the newest IMU sample, ahead of the delayed filter.

The live :class:`ins.nav.navigator.Navigator` fuses on a *delayed horizon*: it holds IMU samples
``hold_s`` (0.5 s) so that a GNSS fix arriving late (receiver and USB latency) is applied at its
own epoch, exactly as replay does. Its state is therefore ``hold_s`` old. As in PX4 EKF2's
design (an output predictor carried at the newest IMU sample), this module propagates the
delayed filter's nominal state through the held samples with the same strapdown
(:func:`ins.strapdown.mech_step`, the same bias-corrected increments ω·dt − b_g·dt,
f·dt − b_a·dt as :func:`ins.nav.kernels._sample`) up to the newest sample:

- **advanced** one sample at a time while the delayed filter only propagates: the delayed
  filter then runs the same strapdown steps on the same samples, so the predicted state at
  every sample time equals the delayed state there, bit for bit (the delayed filter stops on
  sample ends, ins.nav.navigator; tests/test_predictor.py);
- **re-seeded** from the delayed state (and re-propagated through all held samples) whenever the
  delayed state at its own time differs from what the predictor had for that time: an update
  happened (GNSS, ZUPT/ZARU, NHC) or the filter restarted. The check compares the delayed
  state with the predictor's own history at the same time (any bias change, or more than
  :data:`TOL_POS_M` … apart), so nothing has to tell the predictor which updates ran.

No feedback filter (EKF2's complementary output correction) is needed: re-seeding puts each
correction into the real-time state at once, at the cost of a visible step of the size of the
correction (GNSS: cm to dm while navigating).

σ: the 1σ of the delayed filter's covariance, *without* the growth over the up-to-``hold_s``
of prediction (at 0.5 s that is a few mm of position and mm/s of velocity for this IMU class,
far below the GNSS-updated σ; not grown, to keep the real-time path at one copy of 15 numbers).

Time axis: the navigator's (GPS time + the mounting's ``imu.time_offset_s``), as /nav/state.

Arrays in, arrays out: :func:`advance` takes the delayed state and the held samples (from
``Navigator.held()``) and returns the predicted states of the samples that are new since the
previous call. The state lives in :class:`PredictorState`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ins.nav.layout import N_BA, N_BA0, N_BG, N_BG0, N_H, N_LAT, N_LON, N_Q, N_VEL, M_SCRATCH
from ins.strapdown import MEM_LEN, NOM_LEN, mech_step, nom_to_solution
from ins.types import SolutionBatch

#: kernel-memory entries that carry state between steps (Δθ, Δv, v of the previous step, valid
#: flag); the rest of MEM_LEN is per-step scratch and is not compared
MEM_STATE = M_SCRATCH

#: the log topic of the predicted state (same schema as /nav/state; ins.log.schemas.TOPICS, docs/log-format.md)
TOPIC = "/nav/state_rt"


@njit(nogil=True, cache=True)
def predict_loop(nom, mem, w, f, dt, i0, coning, out_nom, out_mem, j0):
    """Strapdown over held samples i0…n−1 from (nom, mem), in place; row j0 + (k − i0) of
    ``out_nom``/``out_mem`` gets the state after sample k.

    The increments are formed exactly as :func:`ins.nav.kernels._sample` forms them (raw ω·d, f·d,
    then the nominal biases · d taken off), and samples with d ≤ 0 are skipped as there, so an
    update-free stretch reproduces the delayed filter's nominal state bit for bit.
    """
    C = np.empty((3, 3))
    j = j0
    for k in range(i0, dt.shape[0]):
        d = dt[k]
        if d > 0.0:
            th0, th1, th2 = w[k, 0] * d, w[k, 1] * d, w[k, 2] * d
            u0, u1, u2 = f[k, 0] * d, f[k, 1] * d, f[k, 2] * d
            mech_step(nom, mem, th0 - nom[N_BG0] * d, th1 - nom[N_BG0 + 1] * d, th2 - nom[N_BG0 + 2] * d,
                      u0 - nom[N_BA0] * d, u1 - nom[N_BA0 + 1] * d, u2 - nom[N_BA0 + 2] * d, d, coning, C)
        out_nom[j, :] = nom
        for i in range(out_mem.shape[1]):
            out_mem[j, i] = mem[i]
        j += 1
    return j


@dataclass
class PredictorState:
    """The output predictor between calls of :func:`advance`.

    ``t_s``/``nom``/``mem``: the predicted nominal state (strapdown layout of
    :mod:`ins.strapdown`) at the newest sample; ``sigma``: the delayed filter's 1σ (15 error
    states); ``seed_t_s``: the time of the delayed state it was last seeded from. The history
    holds the predicted state after each sample from the delayed filter's time on (rows
    ``lo``…``n``−1), which is what the next call compares the delayed state with.
    """

    t_s: float = math.nan
    nom: np.ndarray = field(default_factory=lambda: np.zeros(NOM_LEN))
    mem: np.ndarray = field(default_factory=lambda: np.zeros(MEM_LEN))
    sigma: np.ndarray = field(default_factory=lambda: np.full(15, np.nan))
    seed_t_s: float = math.nan
    valid: bool = False
    hist_t: np.ndarray = field(default_factory=lambda: np.zeros(1024))
    hist_nom: np.ndarray = field(default_factory=lambda: np.zeros((1024, NOM_LEN)))
    hist_mem: np.ndarray = field(default_factory=lambda: np.zeros((1024, MEM_STATE)))
    # the sample of each row (interval, body rate, body specific force): a re-seed re-propagates
    # through the rows newer than the navigator's buffer (fast-path samples it has not had yet)
    hist_dt: np.ndarray = field(default_factory=lambda: np.zeros(1024))
    hist_w: np.ndarray = field(default_factory=lambda: np.zeros((1024, 3)))
    hist_f: np.ndarray = field(default_factory=lambda: np.zeros((1024, 3)))
    lo: int = 0
    n: int = 0
    reseeds: int = 0  # re-propagations from the delayed state (updates, splits, start)
    advanced: int = 0  # samples predicted by advancing alone

    def reset(self) -> None:
        """Forget everything (the navigator is not navigating: aligning, restarted)."""
        self.valid = False
        self.t_s = self.seed_t_s = math.nan
        self.lo = self.n = 0

    @property
    def state_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(times, nominal states) of the history from the delayed time on (views)."""
        return self.hist_t[self.lo:self.n], self.hist_nom[self.lo:self.n]


def _room(st: PredictorState, need: int) -> None:
    """Make rows for ``need`` more history entries after ``st.n``: drop rows before ``lo``,
    grow when the held buffer is longer than the arrays (a long hold, a high rate)."""
    if st.n + need <= len(st.hist_t):
        return
    k = st.n - st.lo
    cap = len(st.hist_t)
    names = ("hist_t", "hist_nom", "hist_mem", "hist_dt", "hist_w", "hist_f")
    if k + need > cap // 2:
        cap = 2 * (k + need) + 64
        new = [np.empty((cap,) + getattr(st, a).shape[1:]) for a in names]
    else:
        new = [getattr(st, a) for a in names]
    for a, arr in zip(names, new):
        arr[:k] = getattr(st, a)[st.lo:st.n]  # (overlapping forward copy: numpy buffers it)
        setattr(st, a, arr)
    st.lo, st.n = 0, k


#: re-seed when the delayed state differs from the predictor's state at the same time by more
#: than this (position m, velocity m/s, attitude quaternion components), or by any bias change.
#: Without an update the two are equal: the delayed filter stops on sample ends and the
#: predictor steps whole samples (when the filter stopped at its horizon mid-sample, with a
#: constant-rate split, they differed by at most 5e-9 m, 2e-7 m/s, 1.2e-9 at 819.2/s and
#: 4e-6 m, 8e-6 m/s, 2.5e-8 at 204.8/s); after an update by at least 1.2e-5 m, 2e-3 m/s, 3e-5
#: (819.2/s, 8-sample pushes, 8 000 comparisons). The bias check is what sees
#: the updates (every update moves the biases); the tolerances, above the split differences at
#: any rate the bridge runs, only catch a state that moved without them (a filter restart).
TOL_POS_M = 1e-4
TOL_VEL_MPS = 1e-4
TOL_QUAT = 1e-6
_R_M = 6.371e6  # metres per radian of latitude, for the position tolerance only


def _store(st: PredictorState, j0: int, t, dt, w, f) -> None:
    """Rows j0… of the history get these samples (time, interval, body rate, specific force)."""
    n = len(t)
    st.hist_t[j0:j0 + n] = t
    st.hist_dt[j0:j0 + n] = dt
    st.hist_w[j0:j0 + n] = w
    st.hist_f[j0:j0 + n] = f


def _at_delayed_time(st: PredictorState, t_s: float, held_t_s, held_dt_s, w, f, coning: bool):
    """The predictor's state at the delayed filter's time ``t_s``: its history row at or before
    ``t_s`` carried over the part of the straddling sample up to ``t_s`` (the delayed filter
    stops there, mid-sample). (row, nom, mem), or None when the history does not reach ``t_s``."""
    if not st.valid or st.n <= st.lo:
        return None
    ts = st.hist_t[st.lo:st.n]
    j = int(np.searchsorted(ts, t_s, side="right")) - 1
    if j < 0:
        return None
    row = st.lo + j
    nom = st.hist_nom[row].copy()
    mem = np.zeros(MEM_LEN)
    mem[:MEM_STATE] = st.hist_mem[row]
    d = float(t_s - ts[j])
    if d > 0.0:
        # the straddling sample is the first held one, and the predictor stepped it whole next
        if not len(held_t_s) or j + 1 >= len(ts) or ts[j + 1] != held_t_s[0]:
            return None
        one_nom, one_mem = np.empty((1, NOM_LEN)), np.empty((1, MEM_STATE))
        predict_loop(nom, mem, w[:1], f[:1], np.array([d]), 0, coning, one_nom, one_mem, 0)
    return row, nom, mem


def _differs(a_nom, a_mem, b_nom, b_mem) -> bool:
    """True when two nominal states differ by more than split rounding (see TOL_*)."""
    if not (np.array_equal(a_nom[N_BA], b_nom[N_BA]) and np.array_equal(a_nom[N_BG], b_nom[N_BG])):
        return True  # a bias moved: only an update does that
    dpos = max(abs(a_nom[N_LAT] - b_nom[N_LAT]) * _R_M, abs(a_nom[N_LON] - b_nom[N_LON]) * _R_M * math.cos(a_nom[N_LAT]),
               abs(a_nom[N_H] - b_nom[N_H]))
    dvel = float(np.max(np.abs(a_nom[N_VEL] - b_nom[N_VEL])))
    dq = float(np.max(np.abs(a_nom[N_Q] - b_nom[N_Q])))
    dmem = float(np.max(np.abs(a_mem[:MEM_STATE] - b_mem[:MEM_STATE])))
    return not (dpos <= TOL_POS_M and dvel <= TOL_VEL_MPS and dq <= TOL_QUAT and dmem <= TOL_VEL_MPS)


def advance(st: PredictorState, t_s: float, nom: np.ndarray, mem: np.ndarray, P: np.ndarray,
            held_t_s: np.ndarray, held_dt_s: np.ndarray, held_omega_b_rps: np.ndarray,
            held_f_b_mps2: np.ndarray, coning: bool) -> tuple[np.ndarray, np.ndarray]:
    """Carry the predictor to the newest held sample.

    ``t_s``, ``nom``, ``mem``, ``P``: the delayed filter's time, nominal state, strapdown
    memory and covariance; ``held_*``: the samples it holds after ``t_s`` (navigator time,
    interval, body-frame rate and specific force; the first interval is the remainder of a
    sample split at ``t_s`` when the filter stopped mid-sample), ``coning``: the filter's
    coning/sculling switch. Nothing is modified but ``st``.

    Returns (times, nominal states (k, NOM_LEN)) of the k samples newer than the previous
    call's newest (views into the history, valid until the next call).
    """
    t_prev = st.t_s if st.valid else -math.inf
    d = np.diag(P)[:15]  # the navigation states' (an augmented filter's installation states are not output)
    st.sigma = np.sqrt(np.where(d > 0.0, d, 0.0))
    coning = bool(coning)
    n_held = len(held_t_s)
    mine = _at_delayed_time(st, float(t_s), held_t_s, held_dt_s, held_omega_b_rps, held_f_b_mps2, coning)
    if mine is not None and not _differs(mine[1], mine[2], nom, mem):
        # no update since the predictor passed t_s: go on from its own newest state
        st.lo = mine[0]
        i0 = int(np.searchsorted(held_t_s, st.t_s, side="right"))
        if i0 < n_held:
            _room(st, n_held - i0)
            _store(st, st.n, held_t_s[i0:], held_dt_s[i0:], held_omega_b_rps[i0:], held_f_b_mps2[i0:])
            st.n = predict_loop(st.nom, st.mem, held_omega_b_rps, held_f_b_mps2, held_dt_s, i0, coning,
                                st.hist_nom, st.hist_mem, st.n)
            st.advanced += n_held - i0
    else:
        # the delayed state changed by an update (or this is the start): re-seed, re-propagate
        # through the held samples, then through the fast-path samples newer than them
        t_last = held_t_s[-1] if n_held else t_s
        tail = None
        if st.valid and st.n > st.lo and st.hist_t[st.n - 1] > t_last:
            k = int(np.searchsorted(st.hist_t[st.lo:st.n], t_last, side="right")) + st.lo
            tail = tuple(a[k:st.n].copy() for a in (st.hist_t, st.hist_dt, st.hist_w, st.hist_f))
        st.nom[:] = nom
        st.mem[:] = mem
        st.lo = st.n = 0
        _room(st, n_held + 1 + (len(tail[0]) if tail else 0))
        st.hist_t[0] = t_s
        st.hist_nom[0] = nom
        st.hist_mem[0] = mem[:MEM_STATE]
        st.hist_dt[0] = 0.0
        _store(st, 1, held_t_s, held_dt_s, held_omega_b_rps, held_f_b_mps2)
        st.n = predict_loop(st.nom, st.mem, held_omega_b_rps, held_f_b_mps2, held_dt_s, 0, coning,
                            st.hist_nom, st.hist_mem, 1)
        if tail is not None:
            j0 = st.n
            _store(st, j0, *tail)
            st.n = predict_loop(st.nom, st.mem, st.hist_w[j0:j0 + len(tail[0])], st.hist_f[j0:j0 + len(tail[0])],
                                st.hist_dt[j0:j0 + len(tail[0])], 0, coning, st.hist_nom, st.hist_mem, j0)
        st.seed_t_s = float(t_s)
        st.reseeds += 1
        st.valid = True
    st.t_s = float(st.hist_t[st.n - 1])
    # the samples after the previous newest (row lo is the delayed state itself, not a sample)
    k = max(int(np.searchsorted(st.hist_t[st.lo:st.n], t_prev, side="right")), 1) + st.lo
    return st.hist_t[k:st.n], st.hist_nom[k:st.n]


def extend(st: PredictorState, t_s: np.ndarray, dt_s: np.ndarray, omega_b_rps: np.ndarray, f_b_mps2: np.ndarray,
           coning: bool) -> tuple[np.ndarray, np.ndarray]:
    """The fast path: new samples (navigator time, interval, body-frame rate and specific
    force, right after ``st.t_s``) propagated from the predictor's own newest state, before
    the navigator has them. The next :func:`advance` checks the result against the delayed
    filter as usual. Returns (times, nominal states) of the new samples (views), or nothing
    when the predictor has no state yet."""
    n = len(t_s)
    if not st.valid or n == 0:
        return np.zeros(0), np.zeros((0, NOM_LEN))
    _room(st, n)
    j0 = st.n
    _store(st, j0, t_s, dt_s, omega_b_rps, f_b_mps2)
    st.n = predict_loop(st.nom, st.mem, st.hist_w[j0:j0 + n], st.hist_f[j0:j0 + n], st.hist_dt[j0:j0 + n],
                        0, bool(coning), st.hist_nom, st.hist_mem, j0)
    st.t_s = float(t_s[-1])
    st.advanced += n
    return st.hist_t[j0:st.n], st.hist_nom[j0:st.n]


def body_samples(batch, t_offset_s: float, C_b_imu: np.ndarray, t_prev_s: float):
    """A batch in IMU axes → (navigator time, interval, body rate, body specific force), as
    ``Navigator._ingest`` moves clean samples (same operations, same floats), for
    :func:`extend`. None when the batch holds anything ``_ingest`` treats specially (flagged
    or non-finite samples, a time that does not advance past ``t_prev_s``): the predictor then
    waits for the navigator's own buffer."""
    t = batch.t_s + t_offset_s
    w = batch.omega_ib_b_rps @ C_b_imu.T
    f = batch.f_ib_b_mps2 @ C_b_imu.T
    dt = np.diff(t, prepend=t_prev_s)
    if not (np.all(dt > 0) and batch.usable.all() and np.isfinite(w).all() and np.isfinite(f).all()):
        return None
    return t, dt, w, f


def advance_navigator(st: PredictorState, nav) -> tuple[np.ndarray, np.ndarray]:
    """:func:`advance` from a :class:`ins.nav.navigator.Navigator` (its ``held()``); resets the
    predictor and returns nothing while the navigator is not navigating."""
    h = nav.held()
    if h is None:
        st.reset()
        return np.zeros(0), np.zeros((0, NOM_LEN))
    return advance(st, *h)


def solution(t_s: np.ndarray, noms: np.ndarray, sigma: np.ndarray) -> SolutionBatch:
    """Predicted rows as a :class:`SolutionBatch` (each with the delayed filter's σ)."""
    return nom_to_solution(np.array(t_s, dtype=float), np.array(noms, dtype=float),
                           np.repeat(np.asarray(sigma, dtype=float)[None, :], len(t_s), axis=0))


def newest_state(st: PredictorState):
    """The predicted :class:`ins.types.NavState` at the newest sample (None before the first seed)."""
    if not st.valid:
        return None
    from ins.strapdown import nom_to_state

    # P: the delayed filter's variances (its σ is what the predictor carries)
    return nom_to_state(st.t_s, st.nom, np.diag(st.sigma ** 2))
