"""The output predictor (ins/predictor.py): the real-time state at the newest IMU sample.

A simulated drive (30 s at rest, then driving) goes through a Navigator in small pushes as in
live use, the predictor after every push: once with the filter profile as shipped (GNSS 5 Hz,
NHC, ZUPT) and once "quiet" (GNSS 1 Hz, no NHC/ZUPT), where half the rows have no update
within the hold. Reference: the same
navigator's delayed solution at every sample (output_rate_hz=None). Checked:

- the predictor stands at the newest pushed sample after every push (never behind);
- where no update falls between the predictor's seed and a sample, its state there equals the
  delayed filter's. "No update between" is read off the biases: only an update changes them,
  so a predicted row whose biases equal the delayed row's bit for bit had none. Tolerances:
  1e-4 m, 1e-4 m/s, 1e-6 rad — the delayed filter used to split one sample at its horizon on
  every push while the predictor stepped it whole, ≤ 4e-6 m, 8e-6 m/s, 2.5e-8 rad here; it now
  stops on sample ends (ins.nav.navigator), and the two are equal (measured 0);
- where an update does fall between, the two differ (the comparison is not vacuous), by no more
  than the update's correction;
- a restart of alignment resets the predictor.
"""
from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest

from ins import predictor as pr
from ins.config import noise_model, resolve_profile
from ins.pipeline import Navigator, PipelineConfig
from ins.sim import trajectory
from ins.strapdown import quat_to_rpy
from ins.types import ImuBatch, SolutionBatch

RATE_HZ = 204.8  # 819.2/4 (an ADIS SMPL_PRD rate): 0.5 s is 102.4 samples, so the horizon falls inside a
# sample on every push, as at 819.2/s; a quarter of the rate keeps the test short
PUSH = 4  # samples per push (a reader's read at this rate)
FILTER_EVERY = 6  # fast path: the navigator runs every 6th push (~0.1 s here; ins-run: 50 ms)


def _run(quiet: bool, fast: bool = False) -> dict:
    """``fast``: as ins-run does it — each push's samples go through the predictor's fast path
    (:func:`ins.predictor.extend`) before the navigator has them, and the navigator takes
    them and runs every FILTER_EVERY pushes, after which the predictor is re-checked."""
    ip, fp = resolve_profile("adis16354", "imu"), resolve_profile("filter", "filter")
    mp, gp = resolve_profile("default", "mounting"), resolve_profile("lea-6t", "gnss")
    if quiet:
        data = copy.deepcopy(fp.data)
        data.setdefault("nhc", {})["enabled"] = False
        data.setdefault("zupt", {})["enabled"] = False
        fp = dataclasses.replace(fp, data=data)
    sim = trajectory.simulate_drive(duration_s=100.0, imu_rate_hz=RATE_HZ, gnss_rate_hz=1.0 if quiet else 5.0,
                                    seed=2, noise=noise_model(ip), static_s=30.0)
    nav = Navigator(PipelineConfig(ip, fp, mp, gp, output_rate_hz=None))
    st = pr.PredictorState()
    imu, fixes = sim.imu, sim.fixes
    rows_t, rows_nom, behind, sols = [], [], [], []
    fi = 0
    waiting_stale = [False]  # the fast path waits for the navigator (a flagged sample, the start)
    waiting = []  # fast path: batches the navigator has not had yet
    for k, i0 in enumerate(range(0, len(imu), PUSH)):
        b = imu[i0:i0 + PUSH]
        # fixes 0.1 s after their epoch, as the receiver and USB deliver them
        while fi < len(fixes) and fixes[fi].t_s <= b.t_s[-1] - 0.1:
            if waiting:
                nav.ingest_imu(ImuBatch.concat(waiting))
                waiting = []
            sols.append(nav.push_fix(fixes[fi]).solution)
            fi += 1
            t, n = pr.advance_navigator(st, nav)
            rows_t.append(t.copy())
            rows_nom.append(n.copy())
        if fast:
            smp = pr.body_samples(b, nav.t_offset, nav.C_b_imu, st.t_s) if st.valid and not waiting_stale[0] else None
            if smp is not None:
                t, n = pr.extend(st, *smp, True)
                rows_t.append(t.copy())
                rows_nom.append(n.copy())
            elif st.valid:
                waiting_stale[0] = True
            waiting.append(b)
            if k % FILTER_EVERY == 0:
                nav.ingest_imu(ImuBatch.concat(waiting))
                waiting = []
                sols.append(nav.process().solution)
                waiting_stale[0] = False
            else:
                if st.valid and not waiting_stale[0]:
                    behind.append(float(b.t_s[-1] + nav.t_offset - st.t_s))
                continue
        else:
            sols.append(nav.push_imu(b).solution)
        t, n = pr.advance_navigator(st, nav)
        rows_t.append(t.copy())
        rows_nom.append(n.copy())
        if st.valid:
            behind.append(float(b.t_s[-1] + nav.t_offset - st.t_s))
    if waiting:
        nav.ingest_imu(ImuBatch.concat(waiting))
    sols.append(nav.finish().solution)
    ref = SolutionBatch.concat([s for s in sols if len(s)])
    t, nom = np.concatenate(rows_t), np.vstack(rows_nom)
    i = np.searchsorted(ref.t_s, t)
    R = 6.371e6
    dpos = np.max(np.abs(np.column_stack([(nom[:, 0] - ref.lat_rad[i]) * R,
                                          (nom[:, 1] - ref.lon_rad[i]) * R * np.cos(nom[:, 0]),
                                          nom[:, 2] - ref.h_m[i]])), axis=1)
    dvel = np.max(np.abs(nom[:, 3:6] - ref.v_ned_mps[i]), axis=1)
    drpy = np.max(np.abs(np.angle(np.exp(1j * (quat_to_rpy(nom[:, 6:10]) - ref.rpy_rad[i])))), axis=1)
    # only an update changes the biases: equal biases bit for bit = no update between seed and row
    same = np.all(nom[:, 10:13] == ref.b_a_mps2[i], axis=1) & np.all(nom[:, 13:16] == ref.b_g_rps[i], axis=1)
    return dict(t=t, nom=nom, behind=np.array(behind), ref=ref, i=i, st=st, dpos=dpos, dvel=dvel, drpy=drpy,
                same=same)


@pytest.fixture(scope="module")
def drive():
    """The filter profile as shipped: GNSS 5 Hz, NHC 10 Hz, ZUPT at rest."""
    return _run(quiet=False)


@pytest.fixture(scope="module")
def quiet_fast():
    """As ``quiet``, the samples through the predictor's fast path as ins-run does."""
    return _run(quiet=True, fast=True)


@pytest.fixture(scope="module")
def quiet():
    """NHC and ZUPT off, GNSS 1 Hz: about half of the rows have no update within the 0.5 s hold."""
    return _run(quiet=True)


def test_predictor_stands_at_the_newest_sample(drive):
    b = drive["behind"]
    assert len(b) > 0.5 * 70 * RATE_HZ / PUSH  # navigating for most of the 70 s of driving
    assert np.all(b == 0.0)  # exactly at the newest sample after every push, never a sample behind
    # every sample while navigating got a predicted state, once, in time order
    t = drive["t"]
    assert np.all(np.diff(t) > 0)
    assert len(t) > 60 * RATE_HZ


def test_predicted_state_equals_delayed_state_without_update(quiet):
    r = quiet
    assert np.all(r["ref"].t_s[np.minimum(r["i"], len(r["ref"]) - 1)] == r["t"])  # a delayed row at every sample
    s = r["same"]
    # both cases are exercised: rows with and without an update since the seed
    assert 0.2 < s.mean() < 0.9, s.mean()
    assert r["dpos"][s].max() < 1e-4, r["dpos"][s].max()
    assert r["dvel"][s].max() < 1e-4, r["dvel"][s].max()
    assert r["drpy"][s].max() < 1e-6, r["drpy"][s].max()
    # with a GNSS update between: different (the comparison is not vacuous)
    assert np.median(r["dpos"][~s]) > 1e-4 and np.median(r["dvel"][~s]) > 1e-4


def test_fast_path_as_ins_run_equals_delayed_state_without_update(quiet_fast):
    # the fast path (samples predicted before the navigator has them, re-seeds that carry the
    # predictor over them again) gives the same states as pushing each read
    r = quiet_fast
    assert np.all(r["behind"] == 0.0) and len(r["behind"]) > 1000
    assert np.all(np.diff(r["t"]) > 0) and len(r["t"]) > 60 * RATE_HZ
    s = r["same"]
    assert 0.2 < s.mean() < 0.9, s.mean()
    assert r["dpos"][s].max() < 1e-4 and r["dvel"][s].max() < 1e-4 and r["drpy"][s].max() < 1e-6
    assert np.median(r["dpos"][~s]) > 1e-4


def test_predicted_state_with_updates_differs_by_the_corrections(drive):
    r = drive
    assert np.all(r["ref"].t_s[np.minimum(r["i"], len(r["ref"]) - 1)] == r["t"])
    s = r["same"]
    # NHC at 10 Hz and GNSS at 5 Hz: nearly every sample has an update within the hold after it
    assert s.mean() < 0.2
    if s.any():  # the few without one are equal, as above
        assert r["dpos"][s].max() < 1e-4 and r["dvel"][s].max() < 1e-4
    # the difference is what the updates of the last 0.5 s corrected: cm to dm, cm/s (a metre
    # at most: the first GNSS updates after the heading hand-over)
    assert np.median(r["dpos"][~s]) < 0.3 and np.median(r["dvel"][~s]) < 0.1
    assert r["dpos"].max() < 5.0 and r["dvel"].max() < 1.0


def test_predictor_reseeds_only_on_updates(drive):
    st = drive["st"]
    # re-seeded at the update rate (NHC 10 Hz + GNSS 5 Hz + ZUPT 10 Hz at most over ~70 s),
    # not on every push (there are ~3 500 pushes while navigating); advanced alone otherwise
    assert 50 < st.reseeds < 30 * 75
    assert st.advanced > 0.5 * len(drive["t"])


def test_predictor_resets_when_not_navigating():
    st = pr.PredictorState()

    class NotNavigating:
        def held(self):
            return None

    st.valid, st.t_s = True, 1.0
    t, n = pr.advance_navigator(st, NotNavigating())
    assert not st.valid and len(t) == 0 and n.shape == (0, 16)
    assert pr.newest_state(st) is None


def test_predictor_history_grows_past_its_initial_size():
    # a long hold at a high rate: more held samples than the history's 1024 rows
    st = pr.PredictorState()
    n = 3000
    nom = np.zeros(16)
    nom[0], nom[6] = math.radians(50.0), 1.0
    mem = np.zeros(22)
    P = np.eye(15) * 4.0
    t = 100.0 + np.arange(1, n + 1) * 1e-3
    w = np.zeros((n, 3))
    f = np.tile([0.0, 0.0, -9.81], (n, 1))
    out_t, out_nom = pr.advance(st, 100.0, nom, mem, P, t, np.full(n, 1e-3), w, f, True)
    assert len(out_t) == n and st.t_s == t[-1] and st.reseeds == 1
    assert np.allclose(st.sigma, 2.0)
    # the same delayed state again: advanced, not re-seeded, and nothing new
    out_t, _ = pr.advance(st, 100.0, nom, mem, P, t, np.full(n, 1e-3), w, f, True)
    assert st.reseeds == 1 and len(out_t) == 0
